"""The report of ``estop report`` / ``make demo``: every figure of the paper's section 4, a table
of results beside the paper's values, the stops judged against the limits on both plants, and
the software-in-the-loop result when ``out/sil`` holds one, as one self-contained HTML page.

Two judgements are kept apart: whether a result *reproduces the paper* (our number against the
paper's claim), and whether the stop is *safe* by the limits of ``estop simulate``
(:mod:`estop.verdicts`). The paper's own 20 m/s constant stop leaves the friction circle: it is
reproduced, and it fails.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from estop import figures, scenarios, verdicts
from estop._core import DEFAULTS, PlantSettings, Vehicle, plan_stop, utilization_bound
from estop.campaign import run_campaign
from estop.inputs import Scenario
from estop.report import Row, Section, render
from estop.report_reliability import DEFAULT_PATH as RELIABILITY_PATH
from estop.report_reliability import reliability_section
from estop.report_summary import summary_rows, summary_section
from estop.simulation import MonteCarloResult, SimResult, simulate

#: The paper's design vehicle (Table 3, brake efficiency 1.0): the controller's vehicle of every
#: result that reproduces the paper.
PAPER = Vehicle.paper()
#: The realistic plant's vehicle: the MKZ with brake efficiency 0.85 (controller and plant).
MKZ = Vehicle.mkz()

#: The paper's configuration, asked for by name wherever the report reproduces the paper: the
#: constant braking of eq. (11) unless a row names its profile, and the LQR of eq. (15).
#: estop's defaults (``estop.DEFAULTS``) are the safer configuration the realistic campaign
#: judges; the paper's figures stay the paper's whatever those defaults are.
PAPER_PROFILE = "constant"
PAPER_LAW = "lqr"


def _paper_stop(waypoints: Any, speed: float, **options: Any) -> SimResult:
    """``estop.simulate`` in the paper's configuration (:data:`PAPER_PROFILE`,
    :data:`PAPER_LAW`)."""
    options.setdefault("profile", PAPER_PROFILE)
    return simulate(waypoints, speed, law=PAPER_LAW, **options)


#: The settings every nominal result uses, stated in the report.
SETTINGS_TEXT = (
    "Unless a section says otherwise: the paper's 4 m single lane change (waypoints every 5 m to "
    "x = 70 m), trigger at the first waypoint heading +x, the plan from estop.plan_stop, the LQR "
    "controller and Kalman filter at 500 Hz with the nominal MKZ parameters (Table 3 design "
    "values), and a plant with the paper's linear tyres, ideal actuators, mu = 1, brake "
    "efficiency 1 and the controller's exact parameters (RK4, 2 ms sub-steps, kinematic hand-over "
    "below 1.5 m/s, the run ends when v_x reaches 0). Utilisation is eq. (20) per axle with the "
    "instantaneous normal load (longitudinal load transfer, CG height 0.55 m, 70 % front brake "
    "share), sampled at every control step."
)

READING_TEXT = (
    'Each table has two separate judgements. "Reproduces the paper?" compares our number '
    'with the paper\'s claim (yes, partly, no — with the reason). "Safe?" judges the stop '
    "against the default limits of estop simulate and estop monte-carlo: peak |e1| ≤ "
    f"{100 * verdicts.LATERAL_ERROR.default:g} cm ({verdicts.LATERAL_ERROR.source}), stop "
    f"error ≤ {verdicts.STOP_ERROR.default:g} m, peak axle utilisation ≤ "
    f"{verdicts.UTILIZATION.default:g} (the friction circle), and the vehicle at rest before "
    "the timeout; only this column is green or red. A result can reproduce the paper and fail: "
    "the paper's own 20 m/s stop with constant braking leaves the friction circle."
)


def _cm(x: float) -> str:
    return f"{100 * x:.2f} cm"


def _limits() -> dict[str, float]:
    return verdicts.resolve_limits({})


def _safe(result: SimResult, waypoints: Any) -> str:
    """ "pass", or "fail: " and the checks that failed, by the default limits."""
    verdict = verdicts.simulation_verdict(result, waypoints, _limits())
    if verdict.passed:
        return "pass"
    failed = [c for c in verdict.checks if not c.passed]
    return "fail: " + "; ".join(c.line().removeprefix("FAIL  ") for c in failed)


def _safe_limit(ok: bool, what: str) -> str:
    return ("pass" if ok else "fail") + f" ({what})"


def _realistic() -> PlantSettings:
    """The realistic plant: Fiala tyres, the drive-by-wire actuator estimates, the MKZ's brake
    efficiency 0.85."""
    return PlantSettings.dbw(MKZ, tire="fiala")


OPTIMAL_TEXT = (
    "The three profiles on the canonical lane change at μ = 1, for the paper's design vehicle "
    "(brake efficiency 1, brake limit 5.24 m/s²) and the MKZ as simulated (brake efficiency "
    "0.85, 4.45 m/s²). The bound is the lowest worse-axle loaded peak any speed profile can "
    "reach while stopping by the end of the path (estop.utilization_bound, bisection on a "
    "forward max-braking pass, independent of the optimiser); the optimal profile minimises that "
    "peak subject to the brakes, a jerk bound and the steering actuator's angle and rate. The "
    "verdict is feasible at or below a 0.9 peak, marginal up to 1, infeasible beyond the circle "
    "or the steering limits (max steering rate 0.59 rad/s). The bound does not limit the "
    "steering, so a plan that keeps the steering rate may lie a little above it."
)


def _optimal_planning(lane: Any) -> Section:
    """The three profiles against the bound and the verdict, for both vehicles."""
    vehicles = (("paper", PAPER), ("MKZ", MKZ))
    cells = []
    for name, vehicle in vehicles:
        for speed in (13.4, 15.0, 18.0, 20.0):
            bound, _ = utilization_bound(lane, speed, vehicle=vehicle)
            row = [name, f"{speed:g}", f"{bound:.3f}"]
            for profile in figures.PROFILES:
                plan = plan_stop(lane, speed, profile=profile, vehicle=vehicle)
                row.append(
                    f"{plan.peak_worse_axle_utilization:.3f}, "
                    f"{plan.peak_steering_rate:.2f} rad/s, {plan.verdict}"
                )
            cells.append(row)
    return Section(
        "Planning: the optimal profile against the bound",
        OPTIMAL_TEXT,
        columns=[
            "vehicle",
            "entry speed (m/s)",
            "bound (worse axle, loaded)",
            *(f"{p}: peak, steering rate, verdict" for p in figures.PROFILES),
        ],
        cells=cells,
        figures=[
            (
                "The three profiles at 20 m/s against the bound, both vehicles",
                figures.plan_comparison(lane, 20.0, vehicles),
            )
        ],
    )


def _both_plants(lane: Any) -> Section:
    """The key stops on the paper's plant and on the realistic one, judged by the limits."""
    cases = (
        (13.4, "friction_aware"),
        (15.0, "constant"),
        (15.0, "friction_aware"),
        (20.0, "constant"),
        (20.0, "friction_aware"),
    )
    plants = (
        ("paper's (linear tyres, ideal actuators, η 1)", PAPER, None),
        ("realistic (Fiala tyres, DBW actuators, η 0.85)", MKZ, _realistic()),
    )
    cells: list[list[str]] = []
    for speed, profile in cases:
        for label, vehicle, plant in plants:
            r = _paper_stop(lane, speed, profile=profile, noise=False, vehicle=vehicle, plant=plant)
            cells.append(
                [
                    f"{speed:g} m/s, {profile.replace('_', '-')}",
                    label,
                    _cm(r.max_lateral_error)
                    if r.max_lateral_error < 1
                    else f"{r.max_lateral_error:.1f} m",
                    f"{r.stop_error:.3f} m",
                    f"{r.max_front_utilization:.3f} / {r.max_rear_utilization:.3f}",
                    "no (timed out)" if r.timed_out else "yes",
                    _safe(r, lane),
                ]
            )
    sweep = [
        (
            speed,
            _paper_stop(
                lane, speed, profile="friction_aware", noise=False, vehicle=MKZ, plant=_realistic()
            ),
        )
        for speed in (16.0, 17.0, 18.0, 19.0)
    ]
    unsafe = [v for v, r in sweep if _safe(r, lane) != "pass"]
    sweep_text = (
        f"In a sweep of the paper's friction-aware stop on the realistic plant (16-19 m/s; one "
        f"nominal stop per speed, the paper's law, not a campaign) the first unsafe speed is "
        f"{unsafe[0]:g} m/s; "
        + ", ".join(f"{v:g} m/s: {_safe(r, lane).split(':')[0]}" for v, r in sweep)
        + "."
        if unsafe
        else "A sweep of the paper's friction-aware stop on the realistic plant (16-19 m/s; one "
        "nominal stop per speed, the paper's law, not a campaign) passes at every speed."
    )
    return Section(
        "Safety: every stop on both plants, judged by the limits",
        "The same stops on the paper's plant and on the realistic one, without sensor noise, "
        "each judged by the default limits of estop simulate (the same module, "
        "estop.verdicts, judges the command line runs). On the realistic plant the saturating "
        "Fiala tyres cannot give what a linear tyre gives beyond the friction circle: at 20 m/s "
        "the front axle saturates under braking and lateral demand (70 % of the braking on the "
        "front axle, load transfer) and the car leaves the path, with either braking profile. "
        "The friction-aware plan keeps the static friction circle (its planned utilisation is "
        "below 1) but not the loaded front axle of this plant. " + sweep_text + " These are "
        "nominal stops of the paper's configuration, one draw each: whether a configuration "
        "is safe is the campaigns' answer (the summary at the top).",
        columns=[
            "stop",
            "plant",
            "peak |e1|",
            "stop error",
            "peak utilisation front / rear",
            "stopped",
            "safe (limits)?",
        ],
        cells=cells,
    )


def _peak_rate(result: SimResult) -> float:
    """Peak road-wheel steering rate, rad/s, differenced from the recorded angle."""
    return float(np.max(np.abs(np.gradient(result.steering, result.t))))


def _drawn_vehicles(mc: MonteCarloResult) -> list[Vehicle]:
    """Each trial's vehicle: the paper's, with every parameter of it the trial drew."""
    nominal = dict(PAPER.as_dict())
    drawn = [k for k in nominal if k in mc.parameters]
    return [
        Vehicle(**{**nominal, **{k: float(mc.parameters[k][i]) for k in drawn}})
        for i in range(mc.trials)
    ]


def _understeer_text(mc: MonteCarloResult) -> str:
    """How the campaign's peak |e1| follows each drawn plant's understeer gradient."""
    gradient = np.array([drawn.understeer_gradient for drawn in _drawn_vehicles(mc)])
    nominal = PAPER.understeer_gradient
    if mc.trials < 3:
        return "too few trials to say more."
    r = float(np.corrcoef(gradient, mc.max_lateral_error)[0, 1])
    worst = int(np.argmax(mc.max_lateral_error))
    if r < -0.1:
        reading = "plants that understeer less than the model make the largest errors."
    elif r > 0.1:
        reading = "plants that understeer more than the model make the largest errors."
    else:
        reading = "the understeer gradient alone does not explain the spread."
    return (
        f"the peak |e1| correlates with the drawn understeer gradient K = m/L (b/C_af − "
        f"a/C_ar) at r = {r:+.2f}, and the worst trial's K is {1e3 * gradient[worst]:.2f} "
        f"mrad/(m/s²) against the nominal {1e3 * nominal:.2f}: {reading}"
    )


def _steering_actuator(lane: Any, rate: float) -> Section:
    """How each part of the steering actuator model changes the tracking error (15 m/s)."""
    variants: tuple[tuple[str, dict[str, float]], ...] = (
        ("ideal", {}),
        ("delay 20 ms", {"steering_delay": 0.02}),
        ("lag 50 ms", {"steering_time_constant": 0.05}),
        ("rate limit only", {"steering_rate_limit": rate}),
        (
            "DBW estimate (all three)",
            {"steering_time_constant": 0.05, "steering_delay": 0.02, "steering_rate_limit": rate},
        ),
        ("delay 40 ms", {"steering_delay": 0.04}),
        ("lag 100 ms", {"steering_time_constant": 0.1}),
    )
    cells: list[list[str]] = []
    peaks: dict[tuple[str, str], float] = {}
    rates: dict[tuple[str, str], float] = {}
    for tire in ("linear", "fiala"):
        for label, settings in variants:
            plant = PlantSettings(MKZ, tire=tire, **settings)
            r = _paper_stop(lane, 15.0, noise=False, vehicle=MKZ, plant=plant)
            peaks[(tire, label)] = r.max_lateral_error
            rates[(tire, label)] = _peak_rate(r)
            i = int(np.argmax(np.abs(r.lateral_error)))
            cells.append(
                [
                    label,
                    f"{tire} tyres",
                    _cm(r.max_lateral_error)
                    if r.max_lateral_error < 1
                    else f"{r.max_lateral_error:.1f} m",
                    f"x = {r.position[i, 0]:.0f} m",
                    f"{rates[(tire, label)]:.2f} rad/s",
                    _safe(r, lane),
                ]
            )
    ideal, lag = peaks[("linear", "ideal")], peaks[("linear", "lag 50 ms")]
    delay20 = peaks[("linear", "delay 20 ms")]
    diverging = [f"{label} on {tire} tyres" for (tire, label), v in peaks.items() if v > 1.0]
    dbw_rates = [rates[(tire, "DBW estimate (all three)")] for tire in ("linear", "fiala")]
    rate_text = (
        f"The rate limit ({rate:.2f} rad/s) is not reached on this lane change with the DBW "
        f"estimate (peak {max(dbw_rates):.2f} rad/s), so it costs nothing here."
        if max(dbw_rates) < 0.999 * rate
        else f"The rate limit ({rate:.2f} rad/s) is reached with the DBW estimate."
    )
    return Section(
        "Why the drive-by-wire actuator model changes the tracking error",
        "The LQR gains and the feed-forward are designed on the path-error model of eq. 5-10, in "
        "which the commanded road-wheel angle acts at once. The drive-by-wire estimate adds "
        "three things between the command and the wheel; the table takes them one at a time "
        "(15 m/s, constant braking, no noise, the MKZ controller).\n\n"
        f"A first-order lag smooths the command and, on this manoeuvre, lowers the peak "
        f"(linear tyres: {_cm(ideal)} ideal, {_cm(lag)} with a 50 ms lag): the ideal loop's "
        "peak is its own quick correction of the transient that the steady-state feed-forward "
        "of eq. 19 leaves, and the lag softens that correction. A pure delay takes phase margin "
        f"from a loop that has no model of it: 20 ms costs little ({_cm(delay20)}), but "
        + (
            "the loop diverges in these runs: " + "; ".join(diverging) + "."
            if diverging
            else "every run in the table stays stable."
        )
        + f" {rate_text} So the actuator model does not simply add error — here it lowers "
        "the peak — but its delay and lag take most of the stability margin, which is why the "
        "gateway uses lower LQR weights on e1 through the real DBW (GATEWAY_LQR_Q) and why the "
        "paper names the actuator's bandwidth as the cause of its live deviation.",
        columns=[
            "steering actuator",
            "tyres",
            "peak |e1|",
            "where",
            "peak steering rate",
            "safe (limits)?",
        ],
        cells=cells,
    )


def _ms(value: Any) -> str:
    return "—" if value is None else f"{1e3 * float(value):.1f} ms"


def _sil_row(kind: str, r: dict[str, Any], limits: dict[str, float]) -> list[str]:
    """One SIL run: what it measured and its verdict on the limits that apply."""
    e1 = r.get("max_abs_e1_m", r.get("max_lateral_m"))
    stop = r.get("stop_position_error_m")
    gap = r.get("reaction_s")  # the SIL tests' name of the command gap
    measured = [
        (e1, limits[verdicts.LATERAL_ERROR.key]),
        (stop, limits[verdicts.STOP_ERROR.key]),
        (gap, limits[verdicts.COMMAND_GAP.key]),
    ]
    ok = all(float(v) <= bound for v, bound in measured if v is not None)
    misses, replans = r.get("deadline_misses"), r.get("replans")
    law = r.get("law") or ("none (straight)" if kind.startswith("straight") else "not recorded")
    return [
        kind,
        str(r.get("variant", "?")),
        str(law),
        "—" if e1 is None else _cm(float(e1)),
        _ms(gap),
        _ms(r.get("trigger_to_first_command_s")),
        "—" if stop is None else f"{float(stop):.3f} m",
        str(r.get("gateway_commands", "—")),
        f"{'—' if misses is None else misses} / {'—' if replans is None else replans}",
        "pass" if ok else "fail",
    ]


def _sil_section(sil: Path) -> Section:
    """The software-in-the-loop results the gateway's SIL tests wrote to ``sil``, if any."""
    title = "Software in the loop: the gateway binary"
    kinds = (
        ("lane_change_stop_*.json", "lane change along the SafePath, 13.4 m/s"),
        ("fallback_stop_*.json", "straight fallback (no SafePath), 13.4 m/s"),
        ("autonomy_example_*.json", "autonomy example on estop.can, 8 m/s"),
    )
    found = [
        (kind, path)
        for pattern, kind in kinds
        for path in (sorted(sil.glob(pattern)) if sil.is_dir() else [])
    ]
    if not found:
        return Section(
            title,
            f"No SIL result in {sil} (make test, or pytest tests/sil, writes "
            "lane_change_stop_<variant>.json and the others there).",
        )
    limits = verdicts.resolve_limits({}, verdicts.LIMITS.values())
    cells = [_sil_row(kind, json.loads(path.read_text()), limits) for kind, path in found]
    text = (
        "The gateway binary (estop-gateway --sil, on its socketcand server on loopback) stops "
        "estop's plant with Fiala tyres, the DBW actuator estimates and brake efficiency 0.85, "
        "stepped in real time by the DBW emulator; the autonomy (the emulator, or "
        "examples/autonomy_loop.py on estop.can) streams the SafePath, then falls silent. Path "
        "deviation: the largest distance of the driven path from the stop planned from the "
        "car's state at the gateway's first command (for the straight fallback: from the "
        "straight line); command_gap: the autonomy's last DBW command to the gateway's first "
        "(the 50 ms command timeout included; the limit is the DBW modules' 100 ms); "
        "reaction_time: the trigger to the gateway's first command (as estop replay "
        "measures it); "
        "commands: the gateway's own DBW commands during the stop. The verdict applies the "
        "default limits to what each run measured. "
        f"From {', '.join(p.name for _, p in found)} in {sil}; the gateway's candump logs of "
        "these runs are beside them."
    )
    pre = ""
    monitor = sorted(sil.glob("monitor_*.txt"))
    if monitor:
        lines = monitor[0].read_text().splitlines()
        pre = f"$ estop monitor ... ({monitor[0].name}, {len(lines)} lines; excerpt)\n" + "\n".join(
            _excerpt(lines)
        )
        text += (
            "\n\nBelow: estop monitor on the SIL gateway's autonomy bus during the autonomy "
            "example's run (examples/autonomy_loop.py), from PASSIVE to STOPPED."
        )
    return Section(
        title,
        text,
        columns=[
            "stop",
            "gateway (architecture)",
            "law",
            "max_lateral_error",
            "command_gap",
            "reaction_time",
            "stop_error",
            "commands",
            "deadline misses / replans",
            "safe (limits)?",
        ],
        cells=cells,
        preformatted=pre,
    )


def _excerpt(lines: list[str], keep: int = 3) -> list[str]:
    """The first lines of each run of monitor lines with the same state, armed flag and plan,
    so that every transition shows."""
    out: list[str] = []
    phase: tuple[str, ...] | None = None
    run = 0
    for line in lines:
        words = line.split()
        current = tuple(words[1:2] + words[3:4] + words[7:8])  # state, armed, plan source
        if current != phase:
            if run > keep:
                out.append(f"   ... {run - keep} more lines like these")
            phase, run = current, 0
        run += 1
        if run <= keep:
            out.append(line)
    if run > keep:
        out.append(f"   ... {run - keep} more lines like these")
    return out


def build_report(
    *,
    trials: int = 1000,
    seed: int = 1,
    progress: Callable[[int], None] | None = None,
    command: str = "",
    sil: Path | None = None,
    law: str | None = None,
    profile: str | None = None,
    reliability: Path | None = None,
) -> tuple[str, list[dict[str, str]]]:
    """Run every simulation of the report and render it; returns (HTML, table rows).

    ``progress(done)`` is called after each chunk of the 2 × ``trials`` Monte Carlo trials
    (the paper's plant, then the realistic one); ``sil`` is where the SIL tests wrote their
    results (default ``out/sil``) and ``reliability`` where ``make reliability`` wrote its
    rare-event estimates (default ``out/bench/reliability.json``); ``law`` and ``profile``
    configure the realistic campaign (default: estop's defaults, the configuration that
    ships). The paper's reproduction runs the paper's configuration whatever they are.
    """
    lane = scenarios.lane_change()
    sections: list[Section] = []

    # Planning (section 3.2 and 4.2).
    plans = [
        plan_stop(lane, s, profile=p, vehicle=PAPER)
        for s in (13.4, 15.0, 20.0)
        for p in ("constant", "friction_aware")
    ]
    start = time.perf_counter()
    repeats = 20
    for _ in range(repeats):
        plan_stop(lane, 13.4, profile="friction_aware")
    plan_time = (time.perf_counter() - start) / repeats
    sections.append(Section("Settings", SETTINGS_TEXT))
    sections.append(Section("How to read the tables", READING_TEXT))
    sections.append(
        Section(
            "Planning: minimum jerk and the friction-aware profile",
            "Figure 5 compares the minimum-jerk plan with a cubic spline through the same knots; "
            "the speed plot shows the constant and two-segment braking profiles.",
            figures=[
                (
                    "Figure 5: minimum jerk vs cubic spline",
                    figures.min_jerk_vs_cubic(lane, (15.0, 20.0)),
                ),
                ("Planned speed and friction utilisation", figures.speed_profiles(plans)),
            ],
        )
    )

    sections.append(_optimal_planning(lane))

    # Baseline (section 4.1).
    base = _paper_stop(lane, 15.0, noise=False, vehicle=PAPER)
    noisy = _paper_stop(lane, 15.0, seed=seed, vehicle=PAPER)
    base_rows = [
        Row(
            "Peak |e1|, 15 m/s, constant, exact parameters, no noise",
            _cm(base.max_lateral_error),
            "≈ 5 cm",
            f"no: {0.05 / base.max_lateral_error:.0f}× smaller (see below)",
            _safe_limit(base.max_lateral_error <= verdicts.LATERAL_ERROR.default, "≤ 15 cm"),
        ),
        Row(
            "Stop error (distance to the last waypoint)",
            f"{base.stop_error:.3f} m after {base.stop_time:.2f} s",
            "stops at the end",
            "yes",
            _safe_limit(base.stop_error <= verdicts.STOP_ERROR.default, "≤ 0.5 m"),
        ),
        Row(
            "Peak |e1|, same with the paper's sensor noise",
            _cm(noisy.max_lateral_error),
            "—",
            "n/a (not given)",
            _safe_limit(noisy.max_lateral_error <= verdicts.LATERAL_ERROR.default, "≤ 15 cm"),
        ),
        Row(
            "Peak utilisation front / rear (15 m/s, constant)",
            f"{base.max_front_utilization:.3f} / {base.max_rear_utilization:.3f}",
            "inside",
            "yes" if not base.violated else "no",
            _safe_limit(
                max(base.max_front_utilization, base.max_rear_utilization)
                <= verdicts.UTILIZATION.default,
                f"≤ {verdicts.UTILIZATION.default:g}",
            ),
        ),
        Row("Whole stop by the limits (15 m/s, constant)", "—", "—", "", _safe(base, lane)),
    ]
    sections.append(
        Section(
            "Baseline: single lane change at 15 m/s (section 4.1)",
            "Exact parameters, no sensor noise, constant braking profile.",
            rows=base_rows,
            figures=[
                ("Figure 7: single lane change e-stop (15 m/s)", figures.lane_change_stop(base)),
                ("Figure 8: path-tracking error states", figures.tracking_errors(base)),
            ],
        )
    )

    # Friction-aware planning at 20 m/s (section 4.2).
    const20 = _paper_stop(lane, 20.0, noise=False, vehicle=PAPER)
    aware20 = _paper_stop(lane, 20.0, profile="friction_aware", noise=False, vehicle=PAPER)
    aware13 = _paper_stop(lane, 13.4, profile="friction_aware", noise=False, vehicle=PAPER)
    fa_rows = [
        Row(
            "Peak front utilisation, 20 m/s, constant profile",
            f"{const20.max_front_utilization:.3f}",
            "exceeds the circle",
            "yes" if const20.max_front_utilization > 1.0 else "no: inside",
            _safe(const20, lane),
        ),
        Row(
            "Peak front utilisation, 20 m/s, friction-aware profile",
            f"{aware20.max_front_utilization:.3f}",
            "inside the circle",
            "yes" if aware20.max_front_utilization <= 1.0 else "no: outside",
            _safe(aware20, lane),
        ),
        Row(
            "Peak rear utilisation, 20 m/s, constant / friction-aware",
            f"{const20.max_rear_utilization:.3f} / {aware20.max_rear_utilization:.3f}",
            "not shown (inside expected)",
            "partly: the constant plan's rear also leaves the circle"
            if const20.max_rear_utilization > 1.0
            else "yes",
            _safe_limit(
                aware20.max_rear_utilization <= verdicts.UTILIZATION.default,
                f"friction-aware ≤ {verdicts.UTILIZATION.default:g}",
            ),
        ),
        Row(
            "Peak |e1| and stop error, 20 m/s friction-aware",
            f"{_cm(aware20.max_lateral_error)}, {aware20.stop_error:.3f} m",
            "—",
            "n/a (not given)",
            _safe_limit(
                aware20.max_lateral_error <= verdicts.LATERAL_ERROR.default
                and aware20.stop_error <= verdicts.STOP_ERROR.default,
                "≤ 15 cm, ≤ 0.5 m",
            ),
        ),
    ]
    sections.append(
        Section(
            "Friction-aware velocity planning at 20 m/s (section 4.2)",
            "The paper's Figures 10-11 show the front tyre forces. The rear axle is also drawn. "
            "The friction-aware plan balances the worse of the two axles under the plant's "
            "70/30 brake split and longitudinal load transfer, and no phase brakes harder "
            "than the brake system's torque limit (Vehicle.max_deceleration); at 20 m/s that "
            "limit, not the friction circle, sets the transition speed. The constant stop "
            "reproduces the paper's Figure 10 — it leaves the friction circle — and is "
            "therefore a reproduced result that fails the utilisation limit, not a pass.",
            rows=fa_rows,
            figures=[
                (
                    "Figure 10: front and rear forces, constant profile (20 m/s)",
                    figures.friction_circles(const20),
                ),
                (
                    "Figure 11: front and rear forces, friction-aware profile (20 m/s)",
                    figures.friction_circles(aware20),
                ),
                (
                    "Velocity response (cf. Figure 18): the two-segment profile against the plan",
                    figures.velocity_profile([aware13, aware20, const20]),
                ),
            ],
        )
    )

    # Monte Carlo (section 4.3).
    setup = Scenario(
        name="lane change",
        waypoints=lane,
        speed=15.0,
        profile="friction_aware",
        mu=1.0,
        vehicle=PAPER,
        seed=seed,
        noise=True,
        plant=None,
        law=PAPER_LAW,
    )
    start = time.perf_counter()
    mc: MonteCarloResult = run_campaign(setup, trials, traces=True, progress=progress)
    wall = time.perf_counter() - start
    # The realistic campaign runs estop's default configuration (the one that ships) unless
    # another is asked for.
    realistic_setup = Scenario(
        name="lane change",
        waypoints=lane,
        speed=15.0,
        profile=str(DEFAULTS["profile"]) if profile is None else profile,
        mu=1.0,
        vehicle=Vehicle.mkz(),
        seed=seed,
        noise=True,
        plant="realistic",
        law=law,
    )
    after_paper = None if progress is None else (lambda done: progress(trials + done))
    realistic: MonteCarloResult = run_campaign(realistic_setup, trials, progress=after_paper)
    s = mc.summary()
    mc_verdict = verdicts.campaign_verdict(mc, _limits())
    cores = os.cpu_count() or 1
    per_step = wall * cores / max(int(mc.steps.sum()), 1)
    worst = float(s["worst_lateral_error"])
    mc_rows = [
        Row(
            f"Worst |e1| over {s['trials']} trials (15 m/s, friction-aware)",
            _cm(worst),
            "≈ 10 cm",
            f"partly: under 10 cm as claimed, {0.10 / worst:.0f}× smaller"
            if worst < 0.10
            else "no: above 10 cm",
            _safe_limit(worst <= verdicts.LATERAL_ERROR.default, "≤ 15 cm"),
        ),
        Row(
            "Trials with a tyre outside its friction circle (front or rear)",
            f"{s['violations']} (front only: {s['front_violations']})",
            "0",
            "yes" if s["violations"] == 0 else "no",
            _safe_limit(
                float(np.max(np.maximum(mc.max_front_utilization, mc.max_rear_utilization)))
                <= verdicts.UTILIZATION.default,
                f"utilisation ≤ {verdicts.UTILIZATION.default:g} in every trial",
            ),
        ),
        Row(
            "Worst utilisation front / rear",
            f"{float(s['worst_front_utilization']):.3f} / {float(s['worst_rear_utilization']):.3f}",
            "< 1",
            "yes"
            if max(float(s["worst_front_utilization"]), float(s["worst_rear_utilization"])) < 1
            else "no",
            _safe_limit(
                max(float(s["worst_front_utilization"]), float(s["worst_rear_utilization"]))
                <= verdicts.UTILIZATION.default,
                f"≤ {verdicts.UTILIZATION.default:g}",
            ),
        ),
        Row(
            "Worst stop error",
            f"{float(s['worst_stop_error']):.3f} m",
            "—",
            "n/a (not given)",
            _safe_limit(float(s["worst_stop_error"]) <= verdicts.STOP_ERROR.default, "≤ 0.5 m"),
        ),
        Row(
            "Timeouts / fallback commands",
            f"{s['timeouts']} / {s['fallbacks']}",
            "—",
            "n/a",
            _safe_limit(s["timeouts"] == 0, "every trial stopped"),
        ),
        Row(
            "Campaign by the limits (worst trial)",
            "—",
            "—",
            "",
            "pass" if mc_verdict.passed else "fail",
        ),
        Row(
            f"Wall time ({cores} cores, including traces for the figures)",
            f"{wall:.2f} s",
            "—",
            "n/a",
            "",
        ),
    ]
    sections.append(
        Section(
            "Monte Carlo robustness (section 4.3)",
            f"{s['trials']} trials, seed {seed}: each plant drawn from Table 3 (a, b, m, I_z, "
            "C_af, C_ar Gaussian, brake efficiency 0.85), the paper's sensor noise (yaw 0.004 "
            "rad, yaw rate 0.000192 rad/s), the controller and plan on the nominal values. "
            "Traces are drawn at 25 Hz; the table's maxima use every 500 Hz step.",
            rows=mc_rows,
            figures=[
                ("Figure 12: Monte Carlo path tracking", figures.monte_carlo_paths(mc)),
                ("Figure 13: Monte Carlo lateral errors", figures.monte_carlo_lateral_errors(mc)),
                (
                    "Figure 14: Monte Carlo tyre forces with each run's friction circle",
                    figures.monte_carlo_tire_forces(mc),
                ),
            ],
        )
    )

    sections.append(_tail_section(mc, realistic))
    sections.append(reliability_section(RELIABILITY_PATH if reliability is None else reliability))

    # Why our tracking errors are smaller than the paper's.
    sections.append(
        Section(
            "Why our tracking errors are far below the paper's",
            f"The nominal peak |e1| here is {_cm(base.max_lateral_error)} against the paper's "
            f"≈ 5 cm (Figure 8), and the Monte Carlo worst {_cm(worst)} against its ≈ 10 cm. "
            "These gaps are not a claim that this controller is better than the paper's: they "
            "come from choices the paper does not publish. The paper gives neither its LQR "
            "weights Q and R nor the rate and discretisation of its simulated controller. Our "
            "defaults (Q = diag(30, 0, 1, 1), R = 1, the controller at 500 Hz with the "
            "feed-forward of eq. 18-19 evaluated on the exact curvature of the minimum-jerk "
            "spline) were chosen on this very lane change; the design table in estop-core "
            "(control/lqr.rs, LqrWeights::mkz) gives between 0.02 cm and 3.0 cm for the "
            "weightings it lists, on the same loop.\n\n"
            "On the paper's plant the model the controller is designed on is the plant itself "
            "(linear tyres, exact parameters, steering applied at once), so the feed-forward "
            "cancels the steady-state curvature almost exactly and the feedback only corrects "
            "the transient that eq. 19's steady-state solution does not model (the change of "
            "the desired yaw rate). A controller with a lighter weight on e1, a slower loop or "
            "a feed-forward from a noisier curvature estimate leaves centimetres, which is what "
            "the paper's ≈ 5 cm suggests. In the Monte Carlo the feed-forward is computed "
            "on the nominal vehicle, so a drawn plant that steers differently leaves an error "
            "the feedback must carry: "
            + _understeer_text(mc)
            + " The paper's numbers are therefore reproduced in kind (errors of centimetres, "
            "largest in the lane change, converging at the stop; the parameter spread widening "
            "them) but not number for number.",
        )
    )

    # Actuator bandwidth and the live test (section 5).
    dbw = PlantSettings.dbw()
    dbw15 = _paper_stop(lane, 15.0, noise=False, plant=dbw)
    real15 = _paper_stop(lane, 15.0, noise=False, vehicle=MKZ, plant=_realistic())
    live_ideal = _paper_stop(lane, 13.4, profile="friction_aware", seed=seed)
    live_dbw = _paper_stop(lane, 13.4, profile="friction_aware", seed=seed, plant=dbw)
    live_real = _paper_stop(
        lane, 13.4, profile="friction_aware", seed=seed, vehicle=MKZ, plant=_realistic()
    )
    tau, rate, delay = dbw.steering
    live_rows = [
        Row(
            "Peak |e1|, 15 m/s constant, no noise: ideal / DBW steering (linear tyres)",
            f"{_cm(base.max_lateral_error)} / {_cm(dbw15.max_lateral_error)}",
            "—",
            "n/a (not given)",
            _safe_limit(dbw15.max_lateral_error <= verdicts.LATERAL_ERROR.default, "≤ 15 cm"),
        ),
        Row(
            "Peak |e1|, same on the realistic plant (Fiala tyres, DBW, η 0.85)",
            _cm(real15.max_lateral_error),
            "—",
            "n/a (not given)",
            _safe(real15, lane),
        ),
        Row(
            "Peak |e1|, 13.4 m/s friction-aware, noise: ideal / DBW / realistic plant",
            f"{_cm(live_ideal.max_lateral_error)} / {_cm(live_dbw.max_lateral_error)} / "
            f"{_cm(live_real.max_lateral_error)}",
            "< 15 cm (live test)",
            "yes (simulated, not a live test)"
            if live_real.max_lateral_error < 0.15
            else "no (simulated)",
            _safe(live_real, lane),
        ),
    ]
    sections.append(
        Section(
            "Actuator bandwidth (the live test of section 5)",
            f"The paper's live test was dominated by the steering actuator's bandwidth. Here the "
            f"documented drive-by-wire estimates: steering lag {tau} s, rate limit {rate:.2f} "
            f"rad/s (road wheel), delay {delay} s; brake lag 0.1 s, delay 0.02 s (assumptions, "
            f"not measurements).",
            rows=live_rows,
            figures=[
                (
                    "Ideal vs drive-by-wire steering, 15 m/s",
                    figures.actuator_comparison([("ideal", base), ("DBW estimate", dbw15)]),
                ),
            ],
        )
    )
    sections.append(_steering_actuator(lane, rate))

    sections.append(_both_plants(lane))
    sections.append(_sil_section(Path("out/sil") if sil is None else sil))

    # Embedded figures (section 5): what this machine measures, not the Pi.
    sections.append(
        Section(
            "Real-time figures",
            "The paper's numbers are from a Raspberry Pi Zero 2; ours are measured on the machine "
            "that wrote this report (x86), so they are context, not a comparison.",
            rows=[
                Row(
                    "Trajectory QP (plan_stop, friction-aware, 13.4 m/s)",
                    f"{1e3 * plan_time:.2f} ms here",
                    "≈ 0.5 s on the Pi",
                    "n/a (not a Pi)",
                    "",
                ),
                Row(
                    "Closed-loop step (controller + plant + sensors), per core",
                    f"{1e6 * per_step:.1f} µs here ({1e-3 / per_step:.0f} kHz)",
                    "700 Hz loop on the Pi",
                    "n/a (not a Pi)",
                    "",
                ),
            ],
        )
    )
    summary = summary_section(
        [r for sec in sections for r in sec.rows],
        [
            ("paper's plant (linear tyres, ideal actuators, η 1)", mc, setup),
            ("realistic plant (Fiala tyres, DBW actuators, η 0.85)", realistic, realistic_setup),
        ],
    )
    sections.insert(0, summary)
    page = render("estop: e-stop simulation report", sections, command=command)
    rows: list[dict[str, Any]] = summary_rows(summary) + [
        {
            "section": sec.title,
            "quantity": r.quantity,
            "ours": r.ours,
            "paper": r.paper,
            "reproduces": r.reproduces,
            "safe": r.safe,
        }
        for sec in sections
        for r in sec.rows
    ]
    return page, rows


def _interval(row: dict[str, float], scale: float, unit: str) -> str:
    return (
        f"{scale * row['value']:.3g} {unit} [{scale * row['low']:.3g}, {scale * row['high']:.3g}]"
    )


def _tail_section(paper: MonteCarloResult, realistic: MonteCarloResult) -> Section:
    """The same stop on both plants: failure probability, tail quantiles, exceedance."""
    rows = []
    failures = [
        (name, mc.failure_probability())
        for name, mc in (("paper", paper), ("realistic", realistic))
    ]
    target = verdicts.FAILURE_PROBABILITY_TARGET
    for (name, f), mc in zip(failures, (paper, realistic), strict=True):
        lo, hi = f["clopper_pearson"]
        check = verdicts.failure_probability_check(f, target)
        rows.append(
            Row(
                f"Failed stops, {name} plant, {mc.scenario.profile.replace('_', '-')} "
                f"profile and the {mc.scenario.law or DEFAULTS['law']} law (off the path by "
                f"more than {100 * f['criteria']['lateral_limit_m']:g} cm, an axle within 1 % "
                "of its circle, or a timeout)",
                f"{f['failures']} of {f['trials']}: {f['estimate']:.3g} "
                f"(95 % CI {lo:.3g}-{hi:.3g})",
                "—",
                "",
                _safe_limit(check.passed, f"P(fail) ≤ {target:g} at 95 % confidence"),
            )
        )
    units = {"max_lateral_error": (100.0, "cm"), "stop_error": (1.0, "m")}
    units |= {"max_utilization": (1.0, ""), "time_off_path": (1.0, "s")}
    tables = {name: mc.quantiles() for name, mc in (("paper", paper), ("realistic", realistic))}
    for metric, (scale, unit) in units.items():
        for level in ("p50", "p99", "p99.9", "max"):
            cells = " / ".join(
                _interval(tables[name][metric][level], scale, unit) for name in tables
            )
            rows.append(Row(f"{metric} {level} (paper / realistic plant)", cells, "—", ""))
    limit = realistic.scenario.path_tolerance
    return Section(
        "Tail statistics on both plants (the same stop at 15 m/s)",
        f"The paper's campaign above (Table 3 draws, linear tyres, ideal actuators) beside the "
        f"realistic plant's ({realistic.trials} trials, seed {realistic.scenario.seed}, the "
        "MKZ controller with its brake efficiency 0.85): Fiala tyres, drive-by-wire actuators "
        "around PlantSettings.dbw() (steering lag 0.05 ± 0.02 s, delay 0.02 ± 0.01 s, rate "
        "limit 80-100 % of the vehicle's; brake lag 0.10 ± 0.04 s, delay 0.02 ± 0.01 s), "
        "brake efficiency 0.85 ± 0.05, road friction 0.8-1.0 and the sensor noise scaled "
        "0.5-2× per trial (estop.RealisticPlant). Quantiles are "
        "of each trial's peak over every 500 Hz step, with 95 % bootstrap intervals in "
        "brackets; the failure probability has its exact (Clopper-Pearson) interval.",
        rows=rows,
        figures=[
            (
                "Exceedance of the peak lateral error on both plants (log scale)",
                figures.exceedance([("paper", paper), ("realistic", realistic)], limit=limit),
            )
        ],
    )


__all__ = ["SETTINGS_TEXT", "build_report"]
