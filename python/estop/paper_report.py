"""The report of ``estop report`` / ``make demo``: every figure of the paper's section 4 and a
table of results beside the paper's values, as one self-contained HTML page."""

from __future__ import annotations

import os
import sys
import time
from typing import Any

from estop import figures, scenarios
from estop._core import PlantSettings, Vehicle, plan_stop
from estop.campaign import Progress, Setup, run_campaign
from estop.report import Row, Section, render
from estop.simulation import MonteCarloResult, simulate

#: The paper's design vehicle (Table 3, brake efficiency 1.0): the controller's vehicle of every
#: result that reproduces the paper.
PAPER = Vehicle.paper()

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


def _verdict(ok: bool) -> str:
    return "pass" if ok else "fail"


def _cm(x: float) -> str:
    return f"{100 * x:.2f} cm"


def build_report(
    *, trials: int = 1000, seed: int = 1, progress: bool = False, command: str = ""
) -> tuple[str, list[dict[str, str]]]:
    """Run every simulation of the report and render it; returns (HTML, table rows)."""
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
    sections.append(
        Section(
            "Settings",
            SETTINGS_TEXT,
        )
    )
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

    # Baseline (section 4.1).
    base = simulate(lane, 15.0, noise=False, vehicle=PAPER)
    noisy = simulate(lane, 15.0, seed=seed, vehicle=PAPER)
    base_rows = [
        Row(
            "Peak |e1|, 15 m/s, constant, exact parameters, no noise",
            _cm(base.max_lateral_error),
            "≈ 5 cm",
            _verdict(base.max_lateral_error <= 0.02) + " (target ≤ 2 cm)",
        ),
        Row(
            "Stop error (distance to the last waypoint)",
            f"{base.stop_error:.3f} m after {base.stop_time:.2f} s",
            "—",
            _verdict(base.stop_error <= 0.5) + " (target ≤ 0.5 m)",
        ),
        Row(
            "Peak |e1|, same with the paper's sensor noise",
            _cm(noisy.max_lateral_error),
            "—",
            "",
        ),
        Row(
            "Peak utilisation front / rear (15 m/s, constant)",
            f"{base.max_front_utilization:.3f} / {base.max_rear_utilization:.3f}",
            "inside",
            _verdict(not base.violated),
        ),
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
    const20 = simulate(lane, 20.0, noise=False, vehicle=PAPER)
    aware20 = simulate(lane, 20.0, profile="friction_aware", noise=False, vehicle=PAPER)
    aware13 = simulate(lane, 13.4, profile="friction_aware", noise=False, vehicle=PAPER)
    fa_rows = [
        Row(
            "Peak front utilisation, 20 m/s, constant profile",
            f"{const20.max_front_utilization:.3f}",
            "exceeds the circle",
            _verdict(const20.max_front_utilization > 1.0),
        ),
        Row(
            "Peak front utilisation, 20 m/s, friction-aware profile",
            f"{aware20.max_front_utilization:.3f}",
            "inside the circle",
            _verdict(aware20.max_front_utilization <= 1.0),
        ),
        Row(
            "Peak rear utilisation, 20 m/s, constant / friction-aware",
            f"{const20.max_rear_utilization:.3f} / {aware20.max_rear_utilization:.3f}",
            "not shown (inside expected)",
            _verdict(aware20.max_rear_utilization <= 1.0),
        ),
        Row(
            "Peak |e1| and stop error, 20 m/s friction-aware",
            f"{_cm(aware20.max_lateral_error)}, {aware20.stop_error:.3f} m",
            "—",
            "",
        ),
    ]
    sections.append(
        Section(
            "Friction-aware velocity planning at 20 m/s (section 4.2)",
            "The paper's Figures 10-11 show the front tyre forces. The rear axle is also drawn. "
            "The friction-aware plan balances the worse of the two axles under the plant's "
            "70/30 brake split and longitudinal load transfer, and no phase brakes harder "
            "than the brake system's torque limit (Vehicle.max_deceleration); at 20 m/s that "
            "limit, not the friction circle, sets the transition speed.",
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
    setup = Setup(
        name="lane change",
        waypoints=lane,
        speed=15.0,
        profile="friction_aware",
        mu=1.0,
        vehicle=PAPER,
        seed=seed,
        noise=True,
        plant=None,
    )
    bar = Progress(trials, sys.stderr, progress)
    start = time.perf_counter()
    mc: MonteCarloResult = run_campaign(setup, trials, traces=True, progress=bar.update)
    wall = time.perf_counter() - start
    bar.close()
    realistic_setup = Setup(
        name="lane change",
        waypoints=lane,
        speed=15.0,
        profile="friction_aware",
        mu=1.0,
        vehicle=Vehicle.mkz(),
        seed=seed,
        noise=True,
        plant="realistic",
    )
    bar = Progress(trials, sys.stderr, progress)
    realistic: MonteCarloResult = run_campaign(realistic_setup, trials, progress=bar.update)
    bar.close()
    s = mc.summary()
    cores = os.cpu_count() or 1
    per_step = wall * cores / max(int(mc.steps.sum()), 1)
    mc_rows = [
        Row(
            f"Worst |e1| over {s['trials']} trials (15 m/s, friction-aware)",
            _cm(float(s["worst_lateral_error"])),
            "≈ 10 cm",
            _verdict(float(s["worst_lateral_error"]) <= 0.05) + " (target ≤ 5 cm)",
        ),
        Row(
            "Trials with a tyre outside its friction circle (front or rear)",
            f"{s['violations']} (front only: {s['front_violations']})",
            "0",
            _verdict(s["violations"] == 0),
        ),
        Row(
            "Worst utilisation front / rear",
            f"{float(s['worst_front_utilization']):.3f} / {float(s['worst_rear_utilization']):.3f}",
            "< 1",
            "",
        ),
        Row("Worst stop error", f"{float(s['worst_stop_error']):.3f} m", "—", ""),
        Row("Timeouts / fallback commands", f"{s['timeouts']} / {s['fallbacks']}", "—", ""),
        Row(
            f"Wall time ({cores} cores, including traces for the figures)",
            f"{wall:.2f} s",
            "—",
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

    # Actuator bandwidth and the live test (section 5).
    dbw = PlantSettings.dbw()
    dbw15 = simulate(lane, 15.0, noise=False, plant=dbw)
    live_ideal = simulate(lane, 13.4, profile="friction_aware", seed=seed)
    live_dbw = simulate(lane, 13.4, profile="friction_aware", seed=seed, plant=dbw)
    tau, rate, delay = dbw.steering
    live_rows = [
        Row(
            "Peak |e1|, 15 m/s constant, no noise: ideal / DBW steering",
            f"{_cm(base.max_lateral_error)} / {_cm(dbw15.max_lateral_error)}",
            "—",
            "",
        ),
        Row(
            "Peak |e1|, 13.4 m/s friction-aware, noise: ideal / DBW actuators",
            f"{_cm(live_ideal.max_lateral_error)} / {_cm(live_dbw.max_lateral_error)}",
            "< 15 cm (live test)",
            _verdict(live_dbw.max_lateral_error < 0.15) + " (simulated, not a live test)",
        ),
    ]
    sections.append(
        Section(
            "Actuator bandwidth (the live test of section 5)",
            f"The paper's live test was dominated by the steering actuator's bandwidth. Here the "
            f"documented drive-by-wire estimates: steering lag {tau} s, rate limit {rate:.2f} "
            f"rad/s, delay {delay} s; brake lag 0.1 s, delay 0.02 s (assumptions, not "
            f"measurements). These runs are shown, not tested against a threshold.",
            rows=live_rows,
            figures=[
                (
                    "Ideal vs drive-by-wire steering, 15 m/s",
                    figures.actuator_comparison([("ideal", base), ("DBW estimate", dbw15)]),
                ),
            ],
        )
    )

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
                ),
                Row(
                    "Closed-loop step (controller + plant + sensors), per core",
                    f"{1e6 * per_step:.1f} µs here ({1e-3 / per_step:.0f} kHz)",
                    "700 Hz loop on the Pi",
                    "n/a (not a Pi)",
                ),
            ],
        )
    )
    page = render("estop: e-stop simulation report", sections, command=command)
    rows: list[dict[str, Any]] = [
        {
            "section": sec.title,
            "quantity": r.quantity,
            "ours": r.ours,
            "paper": r.paper,
            "verdict": r.verdict,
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
    for name, f in failures:
        lo, hi = f["clopper_pearson"]
        rows.append(
            Row(
                f"Failed stops, {name} plant (off the path by more than "
                f"{100 * f['criteria']['lateral_limit_m']:g} cm, an axle at its circle, or "
                "a timeout)",
                f"{f['failures']} of {f['trials']}: {f['estimate']:.3g} "
                f"(95 % CI {lo:.3g}-{hi:.3g})",
                "—",
                "",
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
