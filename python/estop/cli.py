"""The ``estop`` command line.

Commands: ``plan`` (figures and a summary of the planned stops), ``simulate`` (one closed-loop
e-stop), ``monte-carlo`` (section 4.3's campaign), ``report`` (one self-contained HTML page with
every figure and the results beside the paper's), ``demo`` (the plan summary and the report) and
``monitor`` (the gateway's EstopStatus, live, from any python-can bus) and ``replay`` (a
recorded CAN log through the gateway's own supervisor, compared frame by frame with the log).

``simulate``, ``monte-carlo`` and ``replay`` judge the stop against limits
(:mod:`estop.verdicts`) and print PASS/FAIL per limit. Exit codes: 0 every limit passed, 1 a
limit failed or the vehicle did not stop, 2 bad arguments or input files (a message on stderr
naming the file, line or argument), 3 an internal error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shlex
import signal
import sys
import threading
import time
import traceback
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop import executor, figures, reliability_cli, scenarios, timeseries, verdicts
from estop._core import (
    DEFAULTS,
    EstopError,
    PlantSettings,
    RealisticPlant,
    SolverError,
    Vehicle,
    __version__,
    max_entry_speed,
    plan_stop,
)
from estop.campaign import (
    INTERRUPTED,
    Campaigns,
    ChunkLog,
    Progress,
    drawn,
    run_campaign,
    tail_summary,
)
from estop.inputs import Scenario, load_path, load_scenario, load_waypoints
from estop.reliability import simulate_at
from estop.ros import AUTOWARE_TRAJECTORY_TOPIC
from estop.simulation import (
    COLUMN_UNITS,
    FIELD_UNITS,
    TRIAL_FIELDS,
    MonteCarloResult,
    PlantArgument,
    SimResult,
    header,
    simulate,
)

#: The paper's speeds: the live test (30 mph), the simulation, and the high-speed case.
PAPER_SPEEDS = (13.4, 15.0, 20.0)

#: Figure resolution of files and of the report.
DPI = 100


class _UsageError(Exception):
    """A command line that cannot be run; reported like argparse's errors (exit code 2)."""


def _output_directory(value: str) -> Path:
    """``--out``, checked before any work (so that a bad path fails at once, not after the
    simulation) but not created: an existing writable directory, or a path whose nearest
    existing ancestor is one. :func:`_create` makes it once the inputs proved valid, so that a
    rejected command line leaves nothing behind."""
    out = Path(value)
    if out.exists() and not out.is_dir():
        raise _UsageError(f"--out {value}: exists and is not a directory")
    ancestor = out.absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise _UsageError(f"--out {value}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        what = "the directory" if ancestor == out.absolute() else f"{ancestor}"
        raise _UsageError(f"--out {value}: {what} is not writable")
    return out


def _create(out: Path) -> Path:
    """Make the ``--out`` directory checked by :func:`_output_directory` (once the run
    succeeded)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _UsageError(f"--out {out}: cannot create the directory ({e.strerror})") from e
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


#: ``--mu-min``: the bottom of the road's friction interval.
MU_MIN_HELP = (
    "the lowest road friction coefficient expected: the road's friction lies in [MU_MIN, MU] "
    "and every plan is judged at MU_MIN (default: MU, a road exactly at MU)"
)

#: The profiles ``estop plan`` compares.
PLAN_PROFILES = ("constant", "friction_aware", "optimal")


def _friction(args: argparse.Namespace) -> float | tuple[float, float]:
    """``--mu`` alone, or the road's friction interval (``--mu-min``, ``--mu``)."""
    mu_min = getattr(args, "mu_min", None)
    return args.mu if mu_min is None else (mu_min, args.mu)


def _friction_words(mu: float | tuple[float, float], equals: str = " ") -> str:
    """``mu 1`` (``mu = 1`` with ``equals=" = "``), or the interval and the μ planned at."""
    if isinstance(mu, tuple):
        return f"mu in [{mu[0]:g}, {mu[1]:g}], judged at mu_min {mu[0]:g}"
    return f"mu{equals}{mu:g}"


def _plan_summary(
    speeds: Sequence[float], mu: float | tuple[float, float]
) -> list[dict[str, object]]:
    waypoints = scenarios.lane_change()
    rows: list[dict[str, object]] = []
    for speed in speeds:
        for profile in PLAN_PROFILES:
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
                    "peak_worse_axle_utilization": plan.peak_worse_axle_utilization,
                    "peak_steering_rate": plan.peak_steering_rate,
                    "exceeds_friction": plan.exceeds_friction,
                    "verdict": plan.verdict,
                    "verdict_statement": plan.verdict_statement,
                    "feasible_down_to_mu": plan.feasible_down_to,
                    "duration": plan.trajectory.duration,
                    "transition_speed": details.transition_speed if details else None,
                }
            )
    return rows


def _format_summary(rows: list[dict[str, object]], mu: float | tuple[float, float]) -> str:
    at = " at mu_min" if isinstance(mu, tuple) else ""
    lines = [
        f"Planned e-stop on the paper's 4 m single lane change ({_friction_words(mu, ' = ')})",
        "",
        f"{'speed':>6} {'profile':<15} {'outcome':<10} {'peak a_lat':>10} {'peak |a|':>9} "
        f"{'|a|/mu g':>9} {'front':>6} {'rear':>6} {'loaded':>6}  verdict",
    ]
    for r in rows:
        lines.append(
            f"{r['speed']:>6} {r['profile']!s:<15} {r['outcome'] or '-'!s:<10} "
            f"{r['peak_lateral_acceleration']:>10.3f} {r['peak_acceleration']:>9.3f} "
            f"{r['peak_friction_utilization']:>9.3f} {r['peak_front_utilization']:>6.3f} "
            f"{r['peak_rear_utilization']:>6.3f} {r['peak_worse_axle_utilization']:>6.3f}  "
            f"{r['verdict']}{at}"
        )
    lines.append("")
    lines.append(
        "Accelerations in m/s^2; front/rear: per-axle utilisation with static loads; loaded: the\n"
        "worse axle with the longitudinal load transfer. Verdict: feasible (loaded <= 0.9),\n"
        "marginal (<= 1: no margin left for transients), infeasible (beyond the circle or the\n"
        "steering limits)."
    )
    return "\n".join(lines) + "\n"


def _entry_speeds(
    rows: list[dict[str, object]],
    waypoints: npt.NDArray[np.float64],
    mu: float | tuple[float, float],
) -> str:
    """Where a plan is not feasible: the largest entry speed each profile's plan keeps inside
    the circles at the μ planned at, and the lowest μ the plans would need."""
    if all(r["verdict"] == "feasible" for r in rows):
        return ""
    low = mu[0] if isinstance(mu, tuple) else mu
    speeds = ", ".join(
        f"{p} {max_entry_speed(waypoints, mu=low, profile=p):.1f} m/s" for p in PLAN_PROFILES
    )
    return (
        f"\nNot every plan is feasible at mu {low:g}. The largest entry speed whose plan keeps "
        "the\n"
        f"worse axle inside its circle at mu {low:g}: {speeds}.\n"
    )


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan the canonical lane change and write Figure 5, speed profiles and a summary."""
    out = _output_directory(args.out)
    speeds = tuple(args.speeds)
    waypoints = scenarios.lane_change()
    mu = _friction(args)
    rows = _plan_summary(speeds, mu)  # plans every speed: bad input fails here
    fig5 = figures.min_jerk_vs_cubic(waypoints, speeds, mu=mu)
    plans = [plan_stop(waypoints, s, profile=p, mu=mu) for s in speeds for p in PLAN_PROFILES]
    profiles = figures.speed_profiles(plans)
    _create(out)
    fig5.savefig(out / "fig5_min_jerk_vs_cubic.png", dpi=110)
    profiles.savefig(out / "speed_profiles.png", dpi=110)
    (out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    text = _format_summary(rows, mu) + _entry_speeds(rows, waypoints, mu)
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"\nwrote {out}/fig5_min_jerk_vs_cubic.png, speed_profiles.png, summary.*\n")
    return 0


# --- Scenario arguments shared by simulate and monte-carlo ---------------------------------------


#: Seconds to wait for a Dask scheduler before giving up.
SCHEDULER_TIMEOUT = 10.0


def _realistic(args: argparse.Namespace) -> RealisticPlant:
    """The realistic plant of the campaign arguments (None: the core's defaults)."""

    def pair(name: str) -> tuple[float, float] | None:
        value = getattr(args, name, None)
        return None if value is None else (float(value[0]), float(value[1]))

    return RealisticPlant(
        mu_range=pair("mu_range"),
        brake_efficiency_spread=getattr(args, "brake_efficiency_spread", None),
        speed_range=pair("speed_range"),
        trigger_range=pair("trigger_range"),
    )


def _plant_kind(args: argparse.Namespace) -> str:
    """ "paper" or "realistic": `--plant`, else realistic for a campaign (and for `simulate
    --trial`, which re-runs one of its trials), paper for a single `simulate`."""
    kind: str | None = getattr(args, "plant", None)
    if kind is not None:
        return kind
    if args.command in ("monte-carlo", "falsify") or _campaign_run(args):
        return "realistic"
    return "paper"


def _campaign_run(args: argparse.Namespace) -> bool:
    """Whether `simulate` re-runs a campaign's run: a trial (--trial) or a point (--u)."""
    return getattr(args, "trial", None) is not None or getattr(args, "u", None) is not None


def _plant(args: argparse.Namespace, vehicle: Vehicle) -> PlantArgument:
    kind = _plant_kind(args)
    if kind == "realistic":
        if args.actuators != "ideal" or args.tire is not None:
            raise _UsageError(
                "--actuators and --tire describe the paper's nominal plant; the realistic plant "
                "draws its own (use --plant paper to set them)"
            )
        if args.command == "simulate" and not _campaign_run(args):
            return "realistic"
        return _realistic(args)
    ranges = ("mu_range", "speed_range", "trigger_range", "brake_efficiency_spread")
    given = [r for r in ranges if getattr(args, r, None) is not None]
    if given:
        raise _UsageError(
            f"--{given[0].replace('_', '-')} describes the realistic plant's draws "
            "(use --plant realistic)"
        )
    tire = args.tire or "linear"
    if args.actuators == "dbw":
        return PlantSettings.dbw(vehicle, tire=tire)
    if args.tire is not None:
        return PlantSettings(tire=tire)
    return None


def _setup(
    args: argparse.Namespace, *, default_profile: str, default_speed: float | None
) -> Scenario:
    name = "lane change"
    waypoints = scenarios.lane_change()
    speed, profile, mu, seed, noise = default_speed, default_profile, float(DEFAULTS["mu"]), 0, True
    mu_min: float | None = None
    vehicle = Vehicle.mkz()
    if args.scenario is not None:
        s = load_scenario(args.scenario)
        name, waypoints, speed, profile = s.name, s.waypoints, s.speed, s.profile
        mu, mu_min, seed, noise, vehicle = s.mu, s.mu_min, s.seed, s.noise, s.vehicle
    if args.waypoints is not None:
        waypoints = load_waypoints(args.waypoints)
        name = Path(args.waypoints).stem
    if getattr(args, "path", None) is not None:
        file, topic, at = args.path
        recorded = load_path(file, topic=topic, at=at)
        waypoints, speed = recorded.waypoints, recorded.speed
        name = f"{Path(file).name}:{topic}@{recorded.time:.3f}"
        if speed is None and args.speed is None:
            raise _UsageError(
                f"--path {file}: a {recorded.message_type} carries no speed; give --speed"
            )
    if args.speed is not None:
        speed = args.speed
    if speed is None:
        raise _UsageError("--speed is required unless --scenario gives one")
    if args.profile is not None:
        profile = args.profile
    if args.mu is not None:
        mu = args.mu
    if args.mu_min is not None:
        mu_min = args.mu_min
    if args.seed is not None:
        seed = args.seed
    trial = getattr(args, "trial", None)
    if trial is not None:
        seed = trial[0]
    if args.no_noise:
        noise = False
    return Scenario(
        name=name,
        waypoints=waypoints,
        speed=float(speed),
        profile=profile.replace("-", "_"),
        mu=float(mu),
        mu_min=None if mu_min is None else float(mu_min),
        vehicle=vehicle,
        seed=int(seed),
        noise=noise,
        plant=_plant(args, vehicle),
        law=getattr(args, "law", None),
        **_loop(args),
    )


def _loop(args: argparse.Namespace) -> dict[str, Any]:
    """The loop options of a command line: ``--gateway-config``, ``--fault`` and
    ``--fault-duration`` describe the gateway loop and need ``--loop gateway``."""
    loop = getattr(args, "loop", None) or str(DEFAULTS["loop"])
    options = {
        "gateway_config": getattr(args, "gateway_config", None),
        "fault": getattr(args, "fault", None),
        "fault_duration": getattr(args, "fault_duration", None),
    }
    given = [k for k, v in options.items() if v is not None]
    if loop != "gateway" and given:
        raise _UsageError(
            f"--{given[0].replace('_', '-')} describes the gateway loop (use --loop gateway)"
        )
    config = options["gateway_config"]
    if config is not None and not Path(config).is_file():
        raise _UsageError(f"--gateway-config {config}: no such file")
    return {"loop": loop, **options}


#: The path-tracking laws (the core's names, as summary.json and the gateway's TOML spell them).
LAWS = ("lqr", "lag_lqr", "mpc")


def _name(names: Sequence[str], what: str) -> Any:
    """An argparse type: one of ``names``, a '-' standing for a '_' (``lag-lqr``)."""

    def parse(text: str) -> str:
        name = text.strip().lower().replace("-", "_")
        if name not in names:
            raise argparse.ArgumentTypeError(
                f"unknown {what} {text!r}; expected one of {', '.join(names)}"
            )
        return name

    parse.__name__ = what
    return parse


def _range(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _recorded_path(text: str) -> tuple[str, str, float | None]:
    """``BAG[:TOPIC][@T]`` of ``--path``: the file, the topic (a ROS name, from its ``/``) and
    the time."""
    at: float | None = None
    head, sep, tail = text.rpartition("@")
    if sep:
        try:
            at = float(tail)
        except ValueError:
            at = math.nan
        if not (math.isfinite(at) and at >= 0.0):
            raise argparse.ArgumentTypeError(
                f"@{tail}: not a time in seconds at or after the start"
            ) from None
        text = head
    file, sep, topic = text.partition(":/")
    return file, ("/" + topic) if sep else AUTOWARE_TRAJECTORY_TOPIC, at


def _add_scenario_arguments(p: argparse.ArgumentParser, *, profile: str) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--waypoints", metavar="CSV", help="waypoints, one 'x,y' per line")
    where.add_argument("--scenario", metavar="TOML", help="a scenario file (see estop.inputs)")
    where.add_argument(
        "--path",
        type=_recorded_path,
        metavar="BAG[:TOPIC][@T]",
        help="the path of a ROS 2 recording (a rosbag2 directory, .mcap or .db3; needs "
        "estop[ros]): the autoware_planning_msgs/msg/Trajectory or nav_msgs/msg/Path on TOPIC "
        f"(default {AUTOWARE_TRAJECTORY_TOPIC}), the last message at or before T s after the "
        "start (default: the last); --speed defaults to the trajectory's speed at its first point",
    )
    p.add_argument("--speed", type=float, help="speed at the trigger, m/s")
    p.add_argument(
        "--profile",
        help=f"braking profile: constant, friction_aware or optimal, as estop.plan_stop accepts "
        f"(a '-' may stand for a '_'; default: {profile}, or the scenario's)",
    )
    p.add_argument(
        "--mu", type=float, help=f"road friction coefficient (default {DEFAULTS['mu']:g})"
    )
    p.add_argument("--mu-min", type=float, help=MU_MIN_HELP)
    p.add_argument(
        "--law",
        type=_name(LAWS, "law"),
        metavar="{" + ",".join(LAWS) + "}",
        help="path-tracking law: the paper's LQR, the steering-lag-aware LQR or the "
        f"model-predictive stop control (default {DEFAULTS['law']}; mpc stays on the path "
        "where the actuators or the tyres are near their limits; a '-' may stand for a '_')",
    )
    p.add_argument(
        "--loop",
        type=_name(tuple(DEFAULTS["loops"]), "loop"),
        metavar="{" + ",".join(DEFAULTS["loops"]) + "}",
        help="what runs the stop: core (estop's controller at its control rate, direct "
        "actuation) or gateway (the gateway's own supervisor, as shipped or as --gateway-config "
        "configures it, driving the plant through the frames of both buses: the INS, the "
        f"drive-by-wire modules, the autonomy until its fault) (default {DEFAULTS['loop']})",
    )
    p.add_argument(
        "--gateway-config",
        metavar="TOML",
        help="the gateway loop's configuration, a file as estop-gateway --config reads it "
        "(default: the gateway's defaults, deploy/estop-gateway.toml)",
    )
    p.add_argument(
        "--fault",
        type=_name(tuple(DEFAULTS["faults"]), "fault"),
        metavar="{" + ",".join(DEFAULTS["faults"]) + "}",
        help=f"the gateway loop's fault (default {DEFAULTS['fault']}: the autonomy falls silent)",
    )
    p.add_argument(
        "--fault-duration",
        type=float,
        metavar="S",
        help="the gateway loop: seconds of a stale_path's age or of nonsense before the silence",
    )
    p.add_argument("--seed", type=int, help="noise (and Monte Carlo) seed (default 0)")
    p.add_argument("--no-noise", action="store_true", help="exact measurements")
    p.add_argument(
        "--actuators",
        choices=("ideal", "dbw"),
        default="ideal",
        help="the paper's plant: ideal (its simulations, default) or the documented "
        "drive-by-wire estimates",
    )
    p.add_argument("--tire", choices=("linear", "fiala"), help="the paper's plant: tyre model")
    p.add_argument(
        "--plant",
        choices=("realistic", "paper"),
        help="realistic: Fiala tyres, drive-by-wire actuators, brakes, road and sensors drawn "
        "per trial (estop.RealisticPlant); paper: Table 3 only (section 4.3). Default: "
        "realistic for monte-carlo and simulate --trial, paper for simulate",
    )
    p.add_argument(
        "--mu-range",
        nargs=2,
        type=_range,
        metavar=("LO", "HI"),
        help=f"realistic plant: road friction drawn in [LO, HI] within (0, 2] (default "
        f"{DEFAULTS['mu_range'][0]:g} {DEFAULTS['mu_range'][1]:g}; the plan uses --mu)",
    )
    p.add_argument(
        "--speed-range",
        nargs=2,
        type=_range,
        metavar=("LO", "HI"),
        help="realistic plant: entry speed drawn in [LO, HI] m/s (default: --speed)",
    )
    p.add_argument(
        "--trigger-range",
        nargs=2,
        type=_range,
        metavar=("LO", "HI"),
        help="realistic plant: trigger point drawn LO to HI m along the path (default: its start)",
    )
    p.add_argument(
        "--brake-efficiency-spread",
        type=float,
        metavar="S",
        help=f"realistic plant: brake efficiency drawn in {DEFAULTS['brake_efficiency']:g} ± S "
        f"(default {DEFAULTS['brake_efficiency_spread']:g})",
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (created if missing)"
    )


def _actuator(settings: tuple[float, float, float]) -> dict[str, float]:
    tau, rate, delay = settings
    return {"time_constant_s": tau, "rate_limit": rate, "delay_s": delay}


def _trial_id(text: str) -> tuple[int, int]:
    """SEED:INDEX of a campaign's trial."""
    seed, sep, index = text.partition(":")
    try:
        if not sep:
            raise ValueError
        s, i = int(seed), int(index)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected SEED:INDEX (two integers), got {text!r}"
        ) from None
    if s < 0 or i < 0:
        raise argparse.ArgumentTypeError(f"SEED and INDEX must be >= 0, got {text!r}")
    return s, i


def _describe(setup: Scenario) -> dict[str, Any]:
    plant = setup.plant
    out: dict[str, Any] = {
        "scenario": setup.name,
        "speed": setup.speed,
        "profile": setup.profile,
        "mu": setup.mu,
        "mu_min": setup.mu if setup.mu_min is None else setup.mu_min,
        "seed": setup.seed,
        "noise": setup.noise,
        "law": setup.law if setup.law is not None else DEFAULTS["law"],
        "loop": setup.loop,
        "waypoints": len(setup.waypoints),
    }
    if setup.loop == "gateway":
        out["gateway_config"] = setup.gateway_config or "the gateway's defaults"
        out["fault"] = setup.fault or DEFAULTS["fault"]
        if setup.fault_duration is not None:
            out["fault_duration"] = setup.fault_duration
    if isinstance(plant, RealisticPlant):
        out["plant"] = "realistic"
        out["realistic"] = plant.as_dict()
    elif plant == "realistic":
        nominal = PlantSettings.dbw(setup.vehicle, tire="fiala")
        out |= {"plant": "realistic (nominal)", "tire": nominal.tire}
        out["steering_actuator"] = _actuator(nominal.steering)
        out["torque_actuator"] = _actuator(nominal.torque)
    else:
        settings = plant if isinstance(plant, PlantSettings) else None
        out["plant"] = "paper"
        out["tire"] = settings.tire if settings else "linear"
        ideal = (0.0, math.inf, 0.0)
        out["steering_actuator"] = _actuator(settings.steering if settings else ideal)
        out["torque_actuator"] = _actuator(settings.torque if settings else ideal)
    return out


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


def _run_simulation(setup: Scenario, trial: int | None = None) -> SimResult:
    return simulate(
        setup.waypoints,
        setup.speed,
        profile=setup.profile,
        mu=setup.friction,
        vehicle=setup.vehicle,
        plant=setup.plant,
        seed=setup.seed,
        noise=setup.noise,
        trial=trial,
        law=setup.law,
        **setup.loop_arguments(),
    )


#: A run's results in summary.json: the schema's per-trial fields from the peak |e1| to the
#: control steps (what the run measured; what it drew follows them), each under its one name.
RESULT_FIELDS = TRIAL_FIELDS[TRIAL_FIELDS.index("max_lateral_error") : TRIAL_FIELDS.index("steps")]
#: Results summary.json adds to the schema's, with their units.
DERIVED_UNITS = {"overshoot": "m", "planned_duration": "s"}


def _sim_summary(result: SimResult, waypoints: npt.NDArray[np.float64]) -> dict[str, Any]:
    out: dict[str, Any] = {name: result.summary[name] for name in RESULT_FIELDS}
    out["overshoot"] = float(verdicts.overshoot(waypoints, result.stop_position)[0])
    out["planned_duration"] = result.plan.trajectory.duration
    return out


def _units(names: Sequence[str]) -> dict[str, str]:
    """summary.json's ``units``: the unit of each result ("1" a ratio, "" a flag or count)."""
    return {name: FIELD_UNITS.get(name) or DERIVED_UNITS.get(name, "") for name in names}


def _row(name: str, value: str, words: str = "") -> str:
    return f"  {name:<22} {value:<12}  {words}".rstrip() + "\n"


def _m(value: float) -> str:
    return verdicts.format_value(value, "m")


def _header(setup: Scenario, what: str) -> str:
    """The first line of a run's summary: what ran, on which plant, with which law."""
    d = _describe(setup)
    return (
        f"{what} '{setup.name}' at {setup.speed:g} m/s: {d['plant']} plant, law {d['law']}, "
        f"profile {setup.profile}, {_friction_words(setup.friction)}"
        + (f", through the gateway loop (fault {d['fault']})" if setup.loop == "gateway" else "")
    )


def _plan_summary_of(plan: Any) -> dict[str, Any]:
    findings = verdicts.plan_findings(plan)
    return {
        "feasible": not findings,
        "verdict": plan.verdict,
        "verdict_statement": plan.verdict_statement,
        "mu_interval": list(plan.mu_interval),
        "feasible_down_to_mu": plan.feasible_down_to,
        "peak_worse_axle_utilization": plan.peak_worse_axle_utilization,
        "peak_steering_rate_rad_s": plan.peak_steering_rate,
        "exceeds_friction": plan.exceeds_friction,
        "exceeds_brake_limit": plan.exceeds_brake_limit,
        "peak_friction_utilization": plan.peak_friction_utilization,
        "peak_front_utilization": plan.peak_front_utilization,
        "peak_rear_utilization": plan.peak_rear_utilization,
        "findings": [f.text for f in findings],
    }


def cmd_simulate(args: argparse.Namespace) -> int:
    """One closed-loop e-stop: figures, a summary, the time series and the verdict."""
    default_profile = str(DEFAULTS["profile"])
    setup = _setup(args, default_profile=default_profile, default_speed=None)
    out = _output_directory(args.out)
    limits = _limits(args)
    if args.format in timeseries.FORMATS:
        timeseries.check_format(args.format)
    trial = None if args.trial is None else args.trial[1]
    if args.u is not None:
        if trial is not None:
            raise _UsageError("--u and --trial each say which run to re-run: give one")
        try:
            u = reliability_cli.load_point(args.u)
        except ValueError as e:
            raise _UsageError(str(e)) from e
        result = simulate_at(setup.waypoints, setup.speed, u, **reliability_cli.kwargs(setup))
    else:
        result = _run_simulation(setup, trial)
    _create(out)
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
    elif args.format == "npz":
        result.save_npz(series)
    else:
        timeseries.write(
            series,
            result.columns(),
            COLUMN_UNITS,
            fmt=args.format,
            comment=f"estop simulate {setup.name}",
        )
    verdict = verdicts.simulation_verdict(result, setup.waypoints, limits)
    summary: dict[str, Any] = {
        "settings": _describe(setup),
        "limits": limits,
        "plan": _plan_summary_of(result.plan),
        "results": _sim_summary(result, setup.waypoints),
        "units": _units([*RESULT_FIELDS, *DERIVED_UNITS]),
        "verdict": verdict.as_dict(),
    }
    if trial is not None:
        summary["trial"] = f"{setup.seed}:{trial}"
    if args.u is not None:
        summary["point"] = {"u": args.u, "margin": result.summary["margin"]}
    if _campaign_run(args):
        summary["drawn"] = drawn({k: result.summary[k] for k in _DRAWN})
    (out / "summary.json").write_text(verdicts.strict_json(summary, _NULL_REASONS))
    r = summary["results"]
    which = "e-stop" if trial is None else f"trial {setup.seed}:{trial} of the campaign"
    if args.u is not None:
        which = f"the campaign's run at {args.u}"
    header = _header(replace(setup, speed=result.speed_at_trigger), which)
    text = (
        header
        + "\n"
        + _row("max_lateral_error", _m(r["max_lateral_error"]), "peak |e1|: distance to the plan")
        + _row(
            "stop_error",
            _m(r["stop_error"]),
            f"rest position to the path's end, at stop_time {r['stop_time']:.2f} s",
        )
        + _row(
            "max_front_utilization",
            f"{r['max_front_utilization']:.3f}",
            verdicts.circle(r["max_front_utilization"]),
        )
        + _row(
            "max_rear_utilization",
            f"{r['max_rear_utilization']:.3f}",
            verdicts.circle(r["max_rear_utilization"]),
        )
        + _row(
            "plan",
            result.plan.verdict,
            verdicts.worse_axle(result.plan.peak_worse_axle_utilization)
            + (f" at mu_min {result.plan.mu:g}" if setup.mu_min is not None else ""),
        )
        + _row("fallbacks", str(r["fallbacks"]), f"timed_out {'yes' if r['timed_out'] else 'no'}")
        + "".join(line + "\n" for line in verdict.lines())
    )
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"wrote {', '.join([*written, series.name])}, summary.* to {out}\n")
    return verdict.exit_code


# --- Monte Carlo ---------------------------------------------------------------------------------

#: The per-trial fields that say what a trial drew, listed with a re-run trial.
_DRAWN = tuple(TRIAL_FIELDS[TRIAL_FIELDS.index("steps") + 1 : TRIAL_FIELDS.index("sample_key")])


def _progress(
    args: argparse.Namespace, total: int, label: str = "monte-carlo"
) -> Progress | ChunkLog:
    """A bar on a terminal, a line per chunk elsewhere, nothing with --no-progress."""
    if args.no_progress:
        return Progress(total, sys.stderr, enabled=False, label=label)
    if sys.stderr.isatty():
        return Progress(total, sys.stderr, enabled=True, label=label)
    return ChunkLog(total, sys.stderr, label=label)


def _write_trials(mc: MonteCarloResult, path: Path) -> None:
    """Every per-trial field, one row per trial, headers with units."""
    data = np.column_stack([np.asarray(getattr(mc, k), dtype=float) for k in TRIAL_FIELDS])
    names = ",".join(header(k, FIELD_UNITS[k]) for k in TRIAL_FIELDS)
    np.savetxt(path, data, delimiter=",", header=names, comments="", fmt="%.17g")


def _rerun_command(args: argparse.Namespace, setup: Scenario, trial: str) -> str:
    """The `estop simulate --trial` line that re-runs one trial of this campaign alone."""
    argv = ["estop", "simulate", "--trial", trial, "--speed", f"{setup.speed!r}"]
    argv += ["--profile", setup.profile, "--mu", f"{setup.mu!r}", "--plant", _plant_kind(args)]
    if setup.mu_min is not None:
        argv += ["--mu-min", f"{setup.mu_min!r}"]
    if setup.law is not None:
        argv += ["--law", setup.law]
    if setup.loop != DEFAULTS["loop"]:
        argv += ["--loop", setup.loop]
    for name in ("gateway_config", "fault"):
        if getattr(setup, name) is not None:
            argv += [f"--{name.replace('_', '-')}", str(getattr(setup, name))]
    if setup.fault_duration is not None:
        argv += ["--fault-duration", f"{setup.fault_duration!r}"]
    for name in ("waypoints", "scenario"):
        if getattr(args, name) is not None:
            argv += [f"--{name}", str(getattr(args, name))]
    for name in ("mu_range", "speed_range", "trigger_range"):
        value = getattr(args, name)
        if value is not None:
            argv += [f"--{name.replace('_', '-')}", *(f"{v!r}" for v in value)]
    if args.brake_efficiency_spread is not None:
        argv += ["--brake-efficiency-spread", f"{args.brake_efficiency_spread!r}"]
    if args.actuators != "ideal":
        argv += ["--actuators", args.actuators]
    if args.tire is not None:
        argv += ["--tire", args.tire]
    if not setup.noise:
        argv.append("--no-noise")
    return " ".join(
        shlex.quote(a) for a in [*argv, "--out", f"out/trial-{trial.replace(':', '-')}"]
    )


def cmd_monte_carlo(args: argparse.Namespace) -> int:
    """Section 4.3's campaign: per-trial results, tail statistics, Figures 12-14, the
    exceedance curve and a summary. Nothing is written unless the whole campaign ran."""
    if args.trials < 1:
        raise _UsageError(f"--trials must be at least 1, got {args.trials}")
    setup = _setup(args, default_profile=str(DEFAULTS["profile"]), default_speed=15.0)
    out = _output_directory(args.out)
    limits = _limits(args)
    client = None
    if args.scheduler is not None:
        client = executor.connect(args.scheduler, timeout=args.scheduler_timeout)
    if args.method is not None:
        try:
            return reliability_cli.cmd_estimate(args, setup, out, client, _reliability_tools())
        finally:
            if client is not None:
                client.close()
    bar = _progress(args, args.trials)
    start = time.perf_counter()
    try:
        mc = run_campaign(
            setup,
            args.trials,
            traces=False,
            chunk=args.chunk,
            threads=args.threads,
            progress=bar.update,
            executor=client,
            worst=args.worst,
            sample_traces=0 if args.no_figures else args.sample_traces,
        )
    finally:
        if client is not None:
            client.close()
    wall = time.perf_counter() - start
    bar.close()
    report = tail_summary(mc, wall)
    for row in report["worst_trials"]:
        row["command"] = _rerun_command(args, setup, row["trial"])
    _create(out)
    written = ["trials.csv", "summary.json", "summary.txt"]
    _write_trials(mc, out / "trials.csv")
    if not args.no_figures:
        limit = mc.scenario.path_tolerance
        for name, fig in {
            "fig12_monte_carlo_paths.png": figures.monte_carlo_paths(mc, name=setup.name),
            "fig13_monte_carlo_lateral_errors.png": figures.monte_carlo_lateral_errors(
                mc, name=setup.name
            ),
            "fig14_monte_carlo_tire_forces.png": figures.monte_carlo_tire_forces(
                mc, name=setup.name
            ),
            "exceedance.png": figures.exceedance([(mc.scenario.draws, mc)], limit=limit),
        }.items():
            fig.savefig(out / name, dpi=DPI)
            written.append(name)
    verdict = verdicts.campaign_verdict(mc, limits)
    summary = {
        "settings": _describe(setup),
        "limits": limits,
        "plan": _plan_summary_of(mc.plan),
        **report,
        "verdict": verdict.as_dict(),
    }
    summary["over_limits"] = verdicts.over_limits(mc, limits)
    (out / "summary.json").write_text(verdicts.strict_json(summary, _NULL_REASONS))
    text = _campaign_text(setup, mc, report, summary["over_limits"], verdict, wall)
    if report["worst_trials"]:
        text += f"  re-run the worst alone:  {report['worst_trials'][0]['command']}\n"
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"wrote {', '.join(written)} to {out}\n")
    return verdict.exit_code


def _campaign_text(
    setup: Scenario,
    mc: MonteCarloResult,
    report: dict[str, Any],
    over: dict[str, int],
    verdict: verdicts.Verdict,
    wall: float,
) -> str:
    """summary.txt of a campaign: its tails, its two counts (failed trials and trials over a
    limit, each with its criterion) and the verdict on its worst trial."""
    s, f, q = report["results"], report["failure_probability"], report["quantiles"]
    n = s["trials"]

    def tails(name: str, show: Any) -> str:
        t = q[name]
        return ", ".join(f"{p} {show(t[p]['value'])}" for p in ("p50", "p99", "max"))

    saturated = int(np.count_nonzero(mc.max_utilization >= 1.0 - verdicts.TOLERANCE))
    worst_u = s["worst"]["max_utilization"]
    low, high = f["clopper_pearson"]
    over_text = ", ".join(f"{verdicts.LIMITS[k].name} {v}" for k, v in over.items() if k != "any")
    text = (
        f"{_header(setup, f'Monte Carlo of {n} trials, seed {setup.seed},')}\n"
        + _row("max_lateral_error", tails("max_lateral_error", _m))
        + _row("stop_error", tails("stop_error", _m))
        + _row(
            "max_utilization",
            tails("max_utilization", lambda v: f"{v:.3f}"),
            f"worst {verdicts.circle(worst_u)}; {saturated} trials on or outside a circle",
        )
        + _row("timed_out", str(int(np.count_nonzero(mc.timed_out))), "trials still moving")
        + _row(
            "failed",
            f"{f['failures']} of {f['trials']}",
            f"failure_probability {f['estimate']:.3g} (95 % Clopper-Pearson {low:.3g} to "
            f"{high:.3g}); failed: {verdicts.failure_criteria(f)}",
        )
        + _row(
            "over a limit",
            f"{over['any']} of {n}",
            f"({over_text}; or still moving): the limits below",
        )
        + _row("wall time", f"{wall:.2f} s")
        + "".join(line + "\n" for line in verdict.lines())
    )
    return text


def _add_progress_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress on stderr (default: a bar on a terminal, a line per chunk elsewhere)",
    )


#: The report's campaigns: trials (each of the two) and seed.
REPORT_TRIALS = 1000
REPORT_SEED = 1


def _add_report_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--trials",
        type=int,
        default=REPORT_TRIALS,
        help=f"trials of each of the two Monte Carlo campaigns, the paper's plant and the "
        f"realistic one (default {REPORT_TRIALS})",
    )
    p.add_argument(
        "--seed", type=int, default=REPORT_SEED, help=f"Monte Carlo seed (default {REPORT_SEED})"
    )
    p.add_argument(
        "--sil",
        default="out/sil",
        metavar="DIR",
        help="where the SIL tests wrote their results (default out/sil; shown when present)",
    )
    p.add_argument(
        "--reliability",
        default="out/bench/reliability.json",
        metavar="FILE",
        help="the rare-event estimates of make reliability (default "
        "out/bench/reliability.json; shown when present)",
    )
    p.add_argument(
        "--law",
        type=_name(LAWS, "law"),
        metavar="{" + ",".join(LAWS) + "}",
        help=f"the realistic campaign's path-tracking law (default {DEFAULTS['law']}); the "
        "paper's reproduction runs the paper's LQR whatever this is",
    )
    p.add_argument(
        "--profile",
        type=_name(PLAN_PROFILES, "profile"),
        metavar="{" + ",".join(PLAN_PROFILES) + "}",
        help=f"the realistic campaign's braking profile (default {DEFAULTS['profile']})",
    )
    _add_progress_argument(p)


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
        "the constant, the friction-aware and the optimal braking profiles; write Figure 5, the "
        "planned speed profiles and a summary (peak accelerations in m/s², friction utilisation, "
        "the verdict).",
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
    p.add_argument("--mu-min", type=float, help=MU_MIN_HELP)
    p.add_argument(
        "--out", default="out/plan", metavar="DIR", help="output directory (default out/plan)"
    )
    p.set_defaults(func=cmd_plan)

    s = sub.add_parser(
        "simulate",
        help="simulate one e-stop in closed loop and judge it against limits",
        description="Simulate one e-stop in closed loop (plan, 500 Hz path tracking by --law, "
        "plant) and "
        "judge it against the limits below; with --trial, re-run one trial of a campaign.",
        epilog=verdicts.EXIT_CODES_TEXT,
        formatter_class=formatter,
    )
    _add_scenario_arguments(s, profile=str(DEFAULTS["profile"]))
    s.add_argument(
        "--format",
        choices=("csv", "npz", "mf4", "mcap"),
        default="csv",
        help="time-series file: timeseries.csv, .npz, .mf4 (ASAM MDF 4, needs estop[mf4]) or "
        ".mcap (Foxglove, needs estop[ros]); default csv",
    )
    s.add_argument("--no-figures", action="store_true", help="summary and time series only")
    s.add_argument(
        "--trial",
        type=_trial_id,
        metavar="SEED:INDEX",
        help="re-run trial INDEX of the Monte Carlo campaign seeded SEED alone (the same "
        "campaign arguments as monte-carlo; its summary.json lists the worst trials' lines)",
    )
    s.add_argument(
        "--u",
        metavar="FILE",
        help="re-run the campaign's run at one point of its standard-normal inputs alone (a "
        "most_likely_failure.json or worst_case.json of monte-carlo --method or falsify)",
    )
    _add_limit_arguments(s, verdicts.SIMULATION_LIMITS)
    s.set_defaults(func=cmd_simulate)

    m = sub.add_parser(
        "monte-carlo",
        help="the Monte Carlo robustness campaign (section 4.3), judged against limits",
        description="Section 4.3's campaign: the e-stop on plants drawn per trial (the "
        "realistic plant by default, Table 3 alone with --plant paper), with tail statistics "
        "and the failure probability; every limit below applies to the worst trial.",
        epilog=verdicts.EXIT_CODES_TEXT,
        formatter_class=formatter,
    )
    _add_scenario_arguments(m, profile=str(DEFAULTS["profile"]))
    m.add_argument(
        "--trials",
        type=int,
        default=int(DEFAULTS["trials"]),
        help=f"number of trials (default {DEFAULTS['trials']})",
    )
    m.add_argument(
        "--chunk",
        type=int,
        default=100,
        help="trials per call: per progress update, per Dask task (default 100)",
    )
    m.add_argument("--threads", type=int, help="worker threads (default: all cores)")
    _add_progress_argument(m)
    m.add_argument("--no-figures", action="store_true", help="summaries only, no traces")
    m.add_argument(
        "--worst",
        type=int,
        help=f"traces kept of the worst trials (default {DEFAULTS['worst']})",
    )
    m.add_argument(
        "--sample-traces",
        type=int,
        help=f"traces kept of a uniform sample for the figures (default "
        f"{DEFAULTS['sample_traces']})",
    )
    m.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster behind this scheduler (tcp://host:8786; needs "
        "estop[dask] and estop on every worker)",
    )
    m.add_argument(
        "--scheduler-timeout",
        type=float,
        default=SCHEDULER_TIMEOUT,
        metavar="S",
        help=f"seconds to wait for the scheduler (default {SCHEDULER_TIMEOUT:g})",
    )
    reliability_cli.add_estimate_arguments(m)
    _add_limit_arguments(m, verdicts.SIMULATION_LIMITS)
    m.set_defaults(func=cmd_monte_carlo)

    reliability_cli.add_falsify_parser(
        sub,
        lambda p: _add_scenario_arguments(p, profile=str(DEFAULTS["profile"])),
        _reliability_tools(),
    )

    r = sub.add_parser(
        "report",
        help="one self-contained HTML report of every result",
        description="Reproduce the paper's figures and numbers (its plans, the closed-loop "
        "stops, section 4.3's Monte Carlo on the paper's plant), judge the key stops on the "
        "paper's and on the realistic plant (a second campaign of --trials trials), and write "
        "DIR/report.html (one page, every figure embedded) and DIR/report.json (its rows).",
    )
    r.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (report.html, report.json)"
    )
    _add_report_arguments(r)
    r.set_defaults(func=cmd_report)

    d = sub.add_parser(
        "demo",
        help="the main job: plan and simulate the lane change, report",
        description="What `make demo` runs: `estop plan` (Figure 5, the planned speed "
        "profiles and their summary at the paper's three speeds), then `estop report` into "
        "the same directory.",
    )
    d.add_argument(
        "--out", default="out/demo", metavar="DIR", help="output directory (default out/demo)"
    )
    _add_report_arguments(d)
    d.set_defaults(func=cmd_demo, speeds=list(PAPER_SPEEDS), mu=scenarios.DRY_ASPHALT_MU)

    from estop.monitor import add_monitor_arguments, cmd_monitor

    mon = sub.add_parser(
        "monitor",
        help="the gateway's EstopStatus, live, from any python-can bus",
        description="Print one line per EstopStatus heartbeat of the gateway (state, cause, "
        "plan, plan age, armed, commands/s) read from a python-can bus. Ctrl-C ends it (like "
        "--duration).",
        formatter_class=formatter,
        epilog="example: estop monitor --interface socketcand --channel autonomy "
        "--host 127.0.0.1 --port 29536\n"
        "A bus that is not there yet is retried with back-off (one line on stderr per change: "
        "not open, open, lost), within --duration or --open-timeout; a bus lost after it "
        "opened is reopened.\n"
        "exit codes: 0 statuses were printed, 1 the bus opened but no EstopStatus came, 2 bad "
        "arguments or a bus that never opened, 3 internal error",
    )
    add_monitor_arguments(mon)
    mon.set_defaults(func=cmd_monitor)

    rp = sub.add_parser(
        "replay",
        help="replay a recorded CAN log through the gateway's supervisor and judge the stop",
        description="Feed every frame of LOG (the gateway's candump log, or any log python-can "
        "reads: candump, Vector ASC and BLF, MF4, TRC, CSV) with its timestamp into the "
        "gateway's own supervisor, "
        "configured by the gateway's TOML. With the gateway's journal beside the log "
        "(LOG.journal) the replay makes the run's very calls at their recorded microseconds and "
        "compares every output frame with the log's. Writes DIR/summary.json, "
        "DIR/timeline.csv and DIR/report.html.",
        epilog=verdicts.EXIT_CODES_TEXT,
        formatter_class=formatter,
    )
    rp.add_argument("log", metavar="LOG", help="the CAN log")
    rp.add_argument(
        "--config",
        required=True,
        metavar="FILE",
        help="the gateway's TOML (the one the run used)",
    )
    rp.add_argument("--out", required=True, metavar="DIR", help="output directory")
    group = rp.add_mutually_exclusive_group()
    group.add_argument(
        "--journal", metavar="FILE", help="the gateway's journal (default: LOG.journal if present)"
    )
    group.add_argument(
        "--no-journal",
        action="store_true",
        help="ignore the journal: tick at the deadlines and deliver each plan at once",
    )
    rp.add_argument(
        "--bus-map",
        metavar="CH=BUS,...",
        help="which channel of LOG is which bus, as the logging tool numbers them (BLF and ASC "
        "from 1): 1=autonomy,2=vehicle; a channel mapped to 'ignore' is left out (default: "
        "channels named autonomy and vehicle, or the [buses] interfaces of --config)",
    )
    rp.add_argument(
        "--format",
        choices=("csv", "mf4", "mcap"),
        default="csv",
        help="timeline file: timeline.csv, .mf4 (ASAM MDF 4, needs estop[mf4]) or .mcap "
        "(Foxglove, needs estop[ros]); default csv",
    )
    _add_limit_arguments(rp, replay_limits())
    rp.set_defaults(func=cmd_replay)
    return parser


def replay_limits() -> tuple[verdicts.Limit, ...]:
    """The limits ``estop replay`` applies."""
    from estop.replay import REPLAY_LIMITS

    return REPLAY_LIMITS


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay LOG through the supervisor; summary.json, timeline.csv, report.html, verdict."""
    from estop import replay

    config = Path(args.config)
    try:
        config_text = config.read_text()
    except OSError as e:
        raise _UsageError(f"--config {args.config}: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise _UsageError(f"--config {args.config}: not text ({e.reason})") from e
    out = _output_directory(args.out)
    limits = verdicts.resolve_limits(
        {lim.key: getattr(args, lim.key) for lim in replay_limits()}, replay_limits()
    )
    journal = "" if args.no_journal else args.journal
    if args.format != "csv":
        timeseries.check_format(args.format)
    result = replay.replay(args.log, config_text, journal=journal, bus_map=args.bus_map)
    command = "estop " + " ".join(shlex.quote(a) for a in args.argv)
    measured, judged = result.write(_create(out), limits, command=command, fmt=args.format)
    reasons = measured["reasons"]
    recording = result.recording
    match = result.compare()

    def show(key: str, unit: str = "", display: str = "") -> str:
        v = measured.get(key)
        if v is None:
            return f"— ({reasons.get(key, 'not measured')})"
        return verdicts.format_value(v, unit, display) if isinstance(v, float) else str(v)

    def row(key: str, unit: str = "", display: str = "", words: str = "") -> str:
        return _row(key, show(key, unit, display), words)

    gap, reaction = verdicts.COMMAND_GAP, verdicts.REACTION_TIME
    text = (
        f"replay of {recording.path} ({recording.format}, "
        f"{'with' if recording.journal is not None else 'without'} journal)\n"
        + _row("frames", f"in {measured['frames_in']}, out {measured['frames_out']}")
        + row("armed_at", "s", words="supervisor time")
        + row("triggered_at", "s", words=f"cause {show('cause')}, stop {show('plan_source')}")
        + row("reaction_time", "s", reaction.display, reaction.quantity.split(", ", 1)[1])
        + row("command_gap", "s", gap.display, gap.quantity.split(", ", 1)[1])
        + row("max_lateral_error", "m", words="peak distance of the INS pose to the plan")
        + row("stop_error", "m", words="rest position to the SafePath's end")
        + row("stopped_at", "s")
        + row("mrm_state", words="Autoware's MRM state at the end of the log")
        + f"  match: {match.line()}\n"
        + "".join(f"  cannot prove: {c}\n" for c in measured["cannot_prove"])
        + "".join(f"  problem: {p}\n" for p in result.problems)
        + "".join(line + "\n" for line in judged.lines())
    )
    sys.stdout.write(text)
    sys.stdout.write(f"wrote summary.json, timeline.{args.format}, report.html to {out}\n")
    return judged.exit_code


def cmd_report(args: argparse.Namespace) -> int:
    """Write report.html: every figure and the results beside the paper's."""
    from estop.paper_report import build_report

    if args.trials < 1:
        raise _UsageError(f"--trials must be at least 1, got {args.trials}")
    out = _output_directory(args.out)
    command = "estop " + " ".join(shlex.quote(a) for a in args.argv)
    bar = Campaigns(  # the report's two campaigns, each shown out of its own --trials
        [_progress(args, args.trials, f"{plant} campaign") for plant in ("paper", "realistic")],
        args.trials,
    )
    page, rows = build_report(
        trials=args.trials,
        seed=args.seed,
        progress=bar.update,
        command=command,
        sil=Path(args.sil),
        reliability=Path(args.reliability),
        law=args.law,
        profile=args.profile,
    )
    bar.close()
    path = _create(out) / "report.html"
    path.write_text(page, encoding="utf-8")
    (out / "report.json").write_text(verdicts.strict_json({"rows": rows}))
    for row in rows:
        sys.stdout.write(
            f"  {row['quantity']:<58} {row['ours']:<26} {row['reproduces']:<12} {row['safe']}\n"
        )
    sys.stdout.write(f"wrote {path}\n")
    return 0


def _reliability_tools() -> reliability_cli.CliTools:
    return reliability_cli.CliTools(
        create=_create,
        header=_header,
        rerun_command=_rerun_command,
        output_directory=_output_directory,
        setup=_setup,
    )


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: the plan summary and figures, then the full report."""
    code = cmd_plan(args)
    return code or cmd_report(args)


#: The exit code of a command ended by Ctrl-C (SIGINT), as a shell reports it: 128 + 2.
EXIT_INTERRUPTED = 130
#: The exit code of a command whose standard output was closed by its reader (``| head``), as a
#: shell reports a process ended by SIGPIPE: 128 + 13.
EXIT_BROKEN_PIPE = 141

#: Where a command's option is not the argument's name with dashes.
_FLAGS = {("plan", "speed"): "--speeds"}


def _flag_names(message: str, command: str, argv: Sequence[str]) -> str:
    """``message`` (an error naming arguments as ```mu_range```) with each argument the user
    gave on the command line named by the option typed (``--mu-range``)."""

    def typed(flag: str) -> bool:
        return any(a == flag or a.startswith(flag + "=") for a in argv)

    def name(match: re.Match[str]) -> str:
        argument = match.group(1)
        flag = _FLAGS.get((command, argument), "--" + argument.replace("_", "-"))
        return flag if typed(flag) else match.group(0)

    return re.sub(r"`(\w+)`", name, message)


def _on_interrupt(signum: int, frame: Any) -> None:
    INTERRUPTED.set()
    raise KeyboardInterrupt


def _catch_interrupts() -> Any:
    """Ctrl-C raises KeyboardInterrupt as before and also sets ``INTERRUPTED``, so that one
    raised where Python drops it still ends a campaign at its next chunk; returns the handler
    it replaced (None off the main thread, where none can be set)."""
    INTERRUPTED.clear()
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, _on_interrupt)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``estop`` console script; returns the exit code (0 pass, 1 a limit
    failed, 2 bad input, 3 internal error, 130 interrupted, 141 output closed by its reader)."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    previous = _catch_interrupts()
    try:
        code: int = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
    except KeyboardInterrupt:
        print(f"estop {args.command}: interrupted (nothing written)", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader is gone: nothing more can be shown, and the interpreter's own flush of
        # stdout at exit must not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print(f"estop {args.command}: output closed by its reader; stopped", file=sys.stderr)
        return EXIT_BROKEN_PIPE
    except _UsageError as e:
        print(f"estop {args.command}: error: {e}", file=sys.stderr)
        return verdicts.EXIT_BAD_INPUT
    except SolverError as e:
        print(f"estop: internal error: a numerical solver failed: {e}", file=sys.stderr)
        return verdicts.EXIT_INTERNAL
    except EstopError as e:
        message = _flag_names(str(e), args.command, argv)
        print(f"estop {args.command}: error: {message}", file=sys.stderr)
        return verdicts.EXIT_BAD_INPUT
    except Exception as e:
        traceback.print_exc(file=sys.stderr)
        print(f"estop: internal error: {type(e).__name__}: {e}", file=sys.stderr)
        return verdicts.EXIT_INTERNAL
    finally:
        INTERRUPTED.clear()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return code


if __name__ == "__main__":
    sys.exit(main())
