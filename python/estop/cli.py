"""The ``estop`` command line.

Commands: ``plan`` (figures and a summary of the planned stops), ``simulate`` (one closed-loop
e-stop), ``monte-carlo`` (section 4.3's campaign), ``report`` (one self-contained HTML page with
every figure and the results beside the paper's), ``demo`` (the plan summary and the report) and
``monitor`` (the gateway's EstopStatus, live, from any python-can bus).

``simulate`` and ``monte-carlo`` judge the stop against limits (:mod:`estop.verdicts`) and print
PASS/FAIL per limit. Exit codes: 0 every limit passed, 1 a limit failed or the vehicle did not
stop, 2 bad arguments or input files (a message on stderr naming the file, line or argument), 3
an internal error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import numpy.typing as npt

from estop import figures, scenarios, verdicts
from estop._core import EstopError, PlantSettings, SolverError, Vehicle, __version__, plan_stop
from estop.inputs import load_scenario, load_waypoints
from estop.simulation import (
    MonteCarloResult,
    SimResult,
    monte_carlo,
    simulate,
    trial_chunks,
)

#: The paper's speeds: the live test (30 mph), the simulation, and the high-speed case.
PAPER_SPEEDS = (13.4, 15.0, 20.0)

#: Figure resolution of files and of the report.
DPI = 100


class _UsageError(Exception):
    """A command line that cannot be run; reported like argparse's errors (exit code 2)."""


def _output_directory(value: str) -> Path:
    """``--out``: an existing or creatable, writable directory (created here, before any work,
    so that a bad path fails at once and not after the simulation)."""
    out = Path(value)
    if out.exists() and not out.is_dir():
        raise _UsageError(f"--out {value}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _UsageError(f"--out {value}: cannot create the directory ({e.strerror})") from e
    if not os.access(out, os.W_OK | os.X_OK):
        raise _UsageError(f"--out {value}: the directory is not writable")
    return out


def _limit(value: str) -> float:
    """A limit's bound on the command line: a finite number > 0."""
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {value}")
    return v


def _plan_summary(speeds: Sequence[float], mu: float) -> list[dict[str, object]]:
    waypoints = scenarios.lane_change()
    rows: list[dict[str, object]] = []
    for speed in speeds:
        for profile in ("constant", "friction_aware"):
            plan = plan_stop(waypoints, speed, profile=profile, mu=mu)
            details = plan.friction_aware
            rows.append(
                {
                    "speed": speed,
                    "profile": profile,
                    "outcome": details.outcome if details else None,
                    "peak_lateral_acceleration": plan.peak_lateral_acceleration,
                    "peak_acceleration": plan.peak_acceleration,
                    "peak_friction_utilization": plan.peak_friction_utilization,
                    "peak_front_utilization": plan.peak_front_utilization,
                    "peak_rear_utilization": plan.peak_rear_utilization,
                    "exceeds_friction": plan.exceeds_friction,
                    "duration": plan.trajectory.duration,
                    "transition_speed": details.transition_speed if details else None,
                }
            )
    return rows


def _format_summary(rows: list[dict[str, object]], mu: float) -> str:
    lines = [
        f"Planned e-stop on the paper's 4 m single lane change (mu = {mu:g})",
        "",
        f"{'speed':>6} {'profile':<15} {'outcome':<10} {'peak a_lat':>10} {'peak |a|':>9} "
        f"{'|a|/mu g':>9} {'front':>6} {'rear':>6}  inside?",
    ]
    for r in rows:
        lines.append(
            f"{r['speed']:>6} {r['profile']!s:<15} {r['outcome'] or '-'!s:<10} "
            f"{r['peak_lateral_acceleration']:>10.3f} {r['peak_acceleration']:>9.3f} "
            f"{r['peak_friction_utilization']:>9.3f} {r['peak_front_utilization']:>6.3f} "
            f"{r['peak_rear_utilization']:>6.3f}  {'no' if r['exceeds_friction'] else 'yes'}"
        )
    lines.append("")
    lines.append("Accelerations in m/s^2; front/rear: per-axle utilisation with static loads.")
    return "\n".join(lines) + "\n"


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan the canonical lane change and write Figure 5, speed profiles and a summary."""
    out = _output_directory(args.out)
    speeds = tuple(args.speeds)
    waypoints = scenarios.lane_change()
    figures.min_jerk_vs_cubic(waypoints, speeds, mu=args.mu).savefig(
        out / "fig5_min_jerk_vs_cubic.png", dpi=110
    )
    plans = [
        plan_stop(waypoints, s, profile=p, mu=args.mu)
        for s in speeds
        for p in ("constant", "friction_aware")
    ]
    figures.speed_profiles(plans).savefig(out / "speed_profiles.png", dpi=110)
    rows = _plan_summary(speeds, args.mu)
    (out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    text = _format_summary(rows, args.mu)
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"\nwrote {out}/fig5_min_jerk_vs_cubic.png, speed_profiles.png, summary.*\n")
    return 0


# --- Scenario arguments shared by simulate and monte-carlo ---------------------------------------


@dataclass(frozen=True)
class _Setup:
    """The resolved scenario of a command line."""

    name: str
    waypoints: npt.NDArray[np.float64]
    speed: float
    profile: str
    mu: float
    vehicle: Vehicle
    seed: int
    noise: bool
    plant: PlantSettings | None


def _plant(args: argparse.Namespace, vehicle: Vehicle) -> PlantSettings | None:
    tire = args.tire or "linear"
    if args.actuators == "dbw":
        return PlantSettings.dbw(vehicle, tire=tire)
    if args.tire is not None:
        return PlantSettings(tire=tire)
    return None


def _setup(
    args: argparse.Namespace, *, default_profile: str, default_speed: float | None
) -> _Setup:
    name = "lane change"
    waypoints = scenarios.lane_change()
    speed, profile, mu, seed, noise = default_speed, default_profile, 1.0, 0, True
    vehicle = Vehicle.mkz()
    if args.scenario is not None:
        s = load_scenario(args.scenario)
        name, waypoints, speed, profile = s.name, s.waypoints, s.speed, s.profile
        mu, seed, noise, vehicle = s.mu, s.seed, s.noise, s.vehicle
    if args.waypoints is not None:
        waypoints = load_waypoints(args.waypoints)
        name = Path(args.waypoints).stem
    if args.speed is not None:
        speed = args.speed
    if speed is None:
        raise _UsageError("--speed is required unless --scenario gives one")
    if args.profile is not None:
        profile = args.profile
    if args.mu is not None:
        mu = args.mu
    if args.seed is not None:
        seed = args.seed
    if args.no_noise:
        noise = False
    return _Setup(
        name=name,
        waypoints=waypoints,
        speed=float(speed),
        profile=profile.replace("-", "_"),
        mu=float(mu),
        vehicle=vehicle,
        seed=int(seed),
        noise=noise,
        plant=_plant(args, vehicle),
    )


def _add_scenario_arguments(p: argparse.ArgumentParser, *, profile: str) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--waypoints", metavar="CSV", help="waypoints, one 'x,y' per line")
    where.add_argument("--scenario", metavar="TOML", help="a scenario file (see estop.inputs)")
    p.add_argument("--speed", type=float, help="speed at the trigger, m/s")
    p.add_argument(
        "--profile",
        choices=("constant", "friction-aware", "friction_aware"),
        help=f"braking profile (default: {profile.replace('_', '-')}, or the scenario's)",
    )
    p.add_argument("--mu", type=float, help="road friction coefficient (default 1.0)")
    p.add_argument("--seed", type=int, help="noise (and Monte Carlo) seed (default 0)")
    p.add_argument("--no-noise", action="store_true", help="exact measurements")
    p.add_argument(
        "--actuators",
        choices=("ideal", "dbw"),
        default="ideal",
        help="ideal (the paper's simulations, default) or the documented drive-by-wire estimates",
    )
    p.add_argument("--tire", choices=("linear", "fiala"), help="tyre model (default linear)")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (created if missing)"
    )


def _actuator(settings: tuple[float, float, float]) -> dict[str, float]:
    tau, rate, delay = settings
    return {"time_constant_s": tau, "rate_limit": rate, "delay_s": delay}


def _describe(setup: _Setup) -> dict[str, Any]:
    plant = setup.plant
    ideal = (0.0, math.inf, 0.0)
    return {
        "scenario": setup.name,
        "speed": setup.speed,
        "profile": setup.profile,
        "mu": setup.mu,
        "seed": setup.seed,
        "noise": setup.noise,
        "tire": plant.tire if plant else "linear",
        "steering_actuator": _actuator(plant.steering if plant else ideal),
        "torque_actuator": _actuator(plant.torque if plant else ideal),
        "waypoints": len(setup.waypoints),
    }


#: Why a value of a summary is null (strict JSON has no Infinity).
_NULL_REASONS = {
    "settings.steering_actuator.rate_limit": "unlimited (no rate limit, rad/s)",
    "settings.torque_actuator.rate_limit": "unlimited (no rate limit, N·m/s)",
}


def _add_limit_arguments(p: argparse.ArgumentParser, limits: Sequence[verdicts.Limit]) -> None:
    group = p.add_argument_group(
        "limits", "the run passes (exit code 0) only if every limit holds and the vehicle stops"
    )
    for lim in limits:
        unit = f" {lim.unit}" if lim.unit else ""
        group.add_argument(
            lim.option,
            type=_limit,
            metavar="M" if lim.unit == "m" else ("S" if lim.unit == "s" else "U"),
            help=f"fail if the {lim.quantity} exceeds this{unit and ','}{unit} "
            f"(default {lim.default:g}{unit}: {lim.source})",
        )


def _limits(args: argparse.Namespace) -> dict[str, float]:
    return verdicts.resolve_limits({k: getattr(args, k, None) for k in verdicts.LIMITS})


def _run_simulation(setup: _Setup) -> SimResult:
    return simulate(
        setup.waypoints,
        setup.speed,
        profile=setup.profile,
        mu=setup.mu,
        vehicle=setup.vehicle,
        plant=setup.plant,
        seed=setup.seed,
        noise=setup.noise,
    )


def _sim_summary(result: SimResult, waypoints: npt.NDArray[np.float64]) -> dict[str, Any]:
    return {
        "max_lateral_error_m": result.max_lateral_error,
        "max_heading_error_rad": float(result.summary["max_heading_error"]),
        "max_front_utilization": result.max_front_utilization,
        "max_rear_utilization": result.max_rear_utilization,
        "violated": result.violated,
        "stop_position_m": [float(v) for v in result.stop_position],
        "stop_error_m": result.stop_error,
        "overshoot_m": float(verdicts.overshoot(waypoints, result.stop_position)[0]),
        "stop_time_s": result.stop_time,
        "planned_duration_s": result.plan.trajectory.duration,
        "fallbacks": result.fallbacks,
        "timed_out": result.timed_out,
    }


def _plan_summary_of(plan: Any) -> dict[str, Any]:
    findings = verdicts.plan_findings(plan)
    return {
        "feasible": not findings,
        "exceeds_friction": plan.exceeds_friction,
        "exceeds_brake_limit": plan.exceeds_brake_limit,
        "peak_friction_utilization": plan.peak_friction_utilization,
        "peak_front_utilization": plan.peak_front_utilization,
        "peak_rear_utilization": plan.peak_rear_utilization,
        "findings": [f.text for f in findings],
    }


def cmd_simulate(args: argparse.Namespace) -> int:
    """One closed-loop e-stop: figures, a summary, the time series and the verdict."""
    setup = _setup(args, default_profile="constant", default_speed=None)
    out = _output_directory(args.out)
    limits = _limits(args)
    result = _run_simulation(setup)
    written: dict[str, Any] = {}
    if not args.no_figures:
        written = {
            "fig7_lane_change_stop.png": figures.lane_change_stop(result, name=setup.name),
            "fig8_tracking_errors.png": figures.tracking_errors(result, name=setup.name),
            "fig10_11_tire_forces.png": figures.friction_circles(result, name=setup.name),
            "velocity.png": figures.velocity_profile([result]),
        }
    for name, fig in written.items():
        fig.savefig(out / name, dpi=DPI)
    series = out / f"timeseries.{args.format}"
    if args.format == "csv":
        result.save_csv(series)
    else:
        result.save_npz(series)
    verdict = verdicts.simulation_verdict(result, setup.waypoints, limits)
    summary = {
        "settings": _describe(setup),
        "limits": limits,
        "plan": _plan_summary_of(result.plan),
        "results": _sim_summary(result, setup.waypoints),
        "verdict": verdict.as_dict(),
    }
    (out / "summary.json").write_text(verdicts.strict_json(summary, _NULL_REASONS))
    r = summary["results"]
    text = (
        f"e-stop '{setup.name}' at {setup.speed:g} m/s, {setup.profile} profile, mu {setup.mu:g}\n"
        f"  peak |e1|          {100 * r['max_lateral_error_m']:.2f} cm\n"
        f"  stop error         {r['stop_error_m']:.3f} m after {r['stop_time_s']:.2f} s\n"
        f"  peak utilisation   front {r['max_front_utilization']:.3f}, "
        f"rear {r['max_rear_utilization']:.3f}"
        f"{'  (OUTSIDE the friction circle)' if r['violated'] else ''}\n"
        f"  fallbacks {r['fallbacks']}, timed out: {'yes' if r['timed_out'] else 'no'}\n"
        + "".join(line + "\n" for line in verdict.lines())
    )
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"wrote {', '.join([*written, series.name])}, summary.* to {out}\n")
    return verdict.exit_code


# --- Monte Carlo ---------------------------------------------------------------------------------


class _Progress:
    """A one-line progress bar on a terminal; silent elsewhere."""

    def __init__(self, total: int, stream: TextIO, enabled: bool):
        self.total, self.stream, self.enabled = total, stream, enabled
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * done / max(self.total, 1))
        elapsed = time.perf_counter() - self.start
        eta = elapsed / done * (self.total - done) if done else 0.0
        self.stream.write(
            f"\rmonte-carlo [{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
            f"{elapsed:5.1f} s (eta {eta:4.1f} s)"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def run_campaign(
    setup: _Setup,
    trials: int,
    *,
    traces: bool,
    chunk: int = 100,
    threads: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> MonteCarloResult:
    """Run a campaign in chunks (results are identical to one call), reporting progress."""
    parts: list[MonteCarloResult] = []
    done = 0
    for indices in trial_chunks(trials, chunk) or [[]]:
        parts.append(
            monte_carlo(
                setup.waypoints,
                setup.speed,
                trials=indices,
                seed=setup.seed,
                profile=setup.profile,
                mu=setup.mu,
                vehicle=setup.vehicle,
                plant=setup.plant,
                noise=setup.noise,
                traces=traces,
                threads=threads,
            )
        )
        done += len(indices)
        if progress is not None:
            progress(done)
    return MonteCarloResult.concatenate(parts)


class _ChunkLog:
    """Progress where there is no terminal (a pipe, a CI log): one line per chunk of trials."""

    def __init__(self, total: int, stream: TextIO, label: str = "monte-carlo"):
        self.total, self.stream, self.label = total, stream, label
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        elapsed = time.perf_counter() - self.start
        eta = elapsed / done * (self.total - done) if done else 0.0
        self.stream.write(
            f"{self.label}: {done}/{self.total} trials, {elapsed:.1f} s (eta {eta:.1f} s)\n"
        )
        self.stream.flush()

    def close(self) -> None:
        pass


def _progress(args: argparse.Namespace, total: int) -> _Progress | _ChunkLog:
    """A bar on a terminal, a line per chunk elsewhere, nothing with --no-progress."""
    if args.no_progress:
        return _Progress(total, sys.stderr, enabled=False)
    if sys.stderr.isatty():
        return _Progress(total, sys.stderr, enabled=True)
    return _ChunkLog(total, sys.stderr)


def _mc_summary(mc: MonteCarloResult, wall: float) -> dict[str, Any]:
    s: dict[str, Any] = dict(mc.summary())
    s["wall_time_s"] = wall
    return s


def _write_trials(mc: MonteCarloResult, path: Path) -> None:
    names = (
        "trial",
        "max_lateral_error",
        "max_front_utilization",
        "max_rear_utilization",
        "stop_error",
        "stop_time",
        "violated",
        "timed_out",
        "fallbacks",
    )
    columns = [
        mc.trial,
        mc.max_lateral_error,
        mc.max_front_utilization,
        mc.max_rear_utilization,
        mc.stop_error,
        mc.stop_time,
        mc.violated.astype(int),
        mc.timed_out.astype(int),
        mc.fallbacks,
    ]
    params = [mc.parameters[k] for k in ("a", "b", "m", "iz", "c_af", "c_ar", "brake_efficiency")]
    data = np.column_stack([*(np.asarray(c, dtype=float) for c in columns), *params])
    header = ",".join((*names, "a", "b", "m", "iz", "c_af", "c_ar", "brake_efficiency"))
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.9g")


def cmd_monte_carlo(args: argparse.Namespace) -> int:
    """Section 4.3's campaign: per-trial results, Figures 12-14 and a summary."""
    if args.trials < 1:
        raise _UsageError(f"--trials must be at least 1, got {args.trials}")
    setup = _setup(args, default_profile="friction_aware", default_speed=15.0)
    out = _output_directory(args.out)
    limits = _limits(args)
    bar = _progress(args, args.trials)
    start = time.perf_counter()
    mc = run_campaign(
        setup,
        args.trials,
        traces=not args.no_figures,
        chunk=args.chunk,
        threads=args.threads,
        progress=bar.update,
    )
    wall = time.perf_counter() - start
    bar.close()
    written = ["trials.csv", "summary.json", "summary.txt"]
    _write_trials(mc, out / "trials.csv")
    if not args.no_figures:
        for name, fig in {
            "fig12_monte_carlo_paths.png": figures.monte_carlo_paths(mc, name=setup.name),
            "fig13_monte_carlo_lateral_errors.png": figures.monte_carlo_lateral_errors(
                mc, name=setup.name
            ),
            "fig14_monte_carlo_tire_forces.png": figures.monte_carlo_tire_forces(
                mc, name=setup.name
            ),
        }.items():
            fig.savefig(out / name, dpi=DPI)
            written.append(name)
    s = _mc_summary(mc, wall)
    verdict = verdicts.campaign_verdict(mc, limits)
    summary = {
        "settings": _describe(setup),
        "limits": limits,
        "plan": _plan_summary_of(mc.plan),
        "results": s,
        "verdict": verdict.as_dict(),
    }
    (out / "summary.json").write_text(
        verdicts.strict_json(summary, {**_NULL_REASONS, "results.mean_lateral_error": "no trials"})
    )
    text = (
        f"Monte Carlo: {s['trials']} trials, '{setup.name}' at {setup.speed:g} m/s, "
        f"{setup.profile}, seed {setup.seed}\n"
        f"  worst |e1|               {100 * s['worst_lateral_error']:.2f} cm "
        f"(mean of peaks {100 * s['mean_lateral_error']:.2f} cm)\n"
        f"  worst utilisation        front {s['worst_front_utilization']:.3f}, "
        f"rear {s['worst_rear_utilization']:.3f}\n"
        f"  trials outside a circle  {s['violations']}\n"
        f"  worst stop error         {s['worst_stop_error']:.3f} m; timeouts {s['timeouts']}\n"
        f"  wall time                {wall:.2f} s\n"
        + "".join(line + "\n" for line in verdict.lines())
    )
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"wrote {', '.join(written)} to {out}\n")
    return verdict.exit_code


def _add_progress_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress on stderr (default: a bar on a terminal, a line per chunk elsewhere)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``estop`` command."""
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(
        prog="estop",
        description="Plan, simulate and verify an intelligent emergency stop.",
        epilog=verdicts.EXIT_CODES_TEXT,
        formatter_class=formatter,
    )
    parser.add_argument("--version", action="version", version=f"estop {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "plan",
        help="plan the canonical lane change, write figures and a summary",
        description="Plan the stop on the paper's 4 m single lane change at each speed, with "
        "the constant and the friction-aware braking profiles; write Figure 5, the planned "
        "speed profiles and a summary (peak accelerations in m/s², friction utilisation).",
    )
    p.add_argument(
        "--speeds",
        type=float,
        nargs="+",
        default=list(PAPER_SPEEDS),
        metavar="V",
        help="speeds at the trigger, m/s (default: "
        + " ".join(f"{v:g}" for v in PAPER_SPEEDS)
        + ", the paper's live test, simulation and high-speed case)",
    )
    p.add_argument(
        "--mu",
        type=float,
        default=scenarios.DRY_ASPHALT_MU,
        help=f"road friction coefficient μ, dimensionless (default {scenarios.DRY_ASPHALT_MU:g}, "
        "dry asphalt)",
    )
    p.add_argument(
        "--out", default="out/plan", metavar="DIR", help="output directory (default out/plan)"
    )
    p.set_defaults(func=cmd_plan)

    s = sub.add_parser(
        "simulate",
        help="simulate one e-stop in closed loop and judge it against limits",
        description="Simulate one e-stop in closed loop (plan, 500 Hz LQR tracking, plant) and "
        "judge it against the limits below.",
        epilog=verdicts.EXIT_CODES_TEXT,
        formatter_class=formatter,
    )
    _add_scenario_arguments(s, profile="constant")
    s.add_argument("--format", choices=("csv", "npz"), default="csv", help="time-series file")
    s.add_argument("--no-figures", action="store_true", help="summary and time series only")
    _add_limit_arguments(s, verdicts.SIMULATION_LIMITS)
    s.set_defaults(func=cmd_simulate)

    m = sub.add_parser(
        "monte-carlo",
        help="the Monte Carlo robustness campaign (section 4.3), judged against limits",
        description="Section 4.3's campaign: the e-stop on plants drawn from Table 3; every "
        "limit below applies to the worst trial.",
        epilog=verdicts.EXIT_CODES_TEXT,
        formatter_class=formatter,
    )
    _add_scenario_arguments(m, profile="friction_aware")
    m.add_argument("--trials", type=int, default=1000, help="number of trials (default 1000)")
    m.add_argument("--chunk", type=int, default=100, help="trials per call (progress updates)")
    m.add_argument("--threads", type=int, help="worker threads (default: all cores)")
    _add_progress_argument(m)
    m.add_argument("--no-figures", action="store_true", help="summaries only, no traces")
    _add_limit_arguments(m, verdicts.SIMULATION_LIMITS)
    m.set_defaults(func=cmd_monte_carlo)

    r = sub.add_parser("report", help="one self-contained HTML report of every result")
    r.add_argument("--out", required=True, metavar="DIR", help="output directory (report.html)")
    r.add_argument("--trials", type=int, default=1000, help="Monte Carlo trials")
    r.add_argument("--seed", type=int, default=1, help="Monte Carlo seed")
    r.add_argument(
        "--sil",
        default="out/sil",
        metavar="DIR",
        help="where the SIL tests wrote their results (default out/sil; shown when present)",
    )
    _add_progress_argument(r)
    r.set_defaults(func=cmd_report)

    d = sub.add_parser("demo", help="the main job: plan and simulate the lane change, report")
    d.add_argument("--out", default="out/demo", metavar="DIR", help="output directory")
    d.add_argument("--trials", type=int, default=1000, help="Monte Carlo trials")
    d.add_argument("--seed", type=int, default=1, help="Monte Carlo seed")
    d.add_argument("--sil", default="out/sil", metavar="DIR", help="SIL results (see report)")
    _add_progress_argument(d)
    d.set_defaults(func=cmd_demo, speeds=list(PAPER_SPEEDS), mu=scenarios.DRY_ASPHALT_MU)

    from estop.monitor import add_monitor_arguments, cmd_monitor

    mon = sub.add_parser(
        "monitor",
        help="the gateway's EstopStatus, live, from any python-can bus",
        description="Print one line per EstopStatus heartbeat of the gateway (state, cause, "
        "plan, plan age, armed, commands/s) read from a python-can bus. Ctrl-C ends it.",
        formatter_class=formatter,
        epilog="example: estop monitor --interface socketcand --channel autonomy "
        "--host 127.0.0.1 --port 29536\n"
        "exit codes: 0 done, 2 bad arguments or a bus that cannot be opened, 3 internal error",
    )
    add_monitor_arguments(mon)
    mon.set_defaults(func=cmd_monitor)
    return parser


def cmd_report(args: argparse.Namespace) -> int:
    """Write report.html: every figure and the results beside the paper's."""
    from estop.paper_report import build_report

    if args.trials < 1:
        raise _UsageError(f"--trials must be at least 1, got {args.trials}")
    out = _output_directory(args.out)
    command = "estop " + " ".join(shlex.quote(a) for a in args.argv)
    bar = _progress(args, args.trials)
    page, rows = build_report(
        trials=args.trials,
        seed=args.seed,
        progress=bar.update,
        command=command,
        sil=Path(args.sil),
    )
    bar.close()
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    (out / "report.json").write_text(verdicts.strict_json({"rows": rows}))
    for row in rows:
        sys.stdout.write(
            f"  {row['quantity']:<58} {row['ours']:<26} {row['reproduces']:<12} {row['safe']}\n"
        )
    sys.stdout.write(f"wrote {path}\n")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: the plan summary and figures, then the full report."""
    code = cmd_plan(args)
    return code or cmd_report(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``estop`` console script; returns the exit code (0 pass, 1 a limit
    failed, 2 bad input, 3 internal error)."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        code: int = args.func(args)
    except _UsageError as e:
        print(f"estop {args.command}: error: {e}", file=sys.stderr)
        return verdicts.EXIT_BAD_INPUT
    except SolverError as e:
        print(f"estop: internal error: a numerical solver failed: {e}", file=sys.stderr)
        return verdicts.EXIT_INTERNAL
    except EstopError as e:
        print(f"estop: error: {e}", file=sys.stderr)
        return verdicts.EXIT_BAD_INPUT
    except Exception as e:
        traceback.print_exc(file=sys.stderr)
        print(f"estop: internal error: {type(e).__name__}: {e}", file=sys.stderr)
        return verdicts.EXIT_INTERNAL
    return code


if __name__ == "__main__":
    sys.exit(main())
