"""Stops on roads slipperier than planned: the realistic campaign with the true μ drawn in a
range, the planner given a single μ or the friction interval. The figures of RELIABILITY.md's
friction-interval section.

For each road (the true μ drawn uniformly in ``--roads``, e.g. 0.8-1.0 and 0.5-1.0, and the
bottom of each range alone), each speed and each profile, with the default law: the campaign
planned at μ = the range's top (``before``) and planned for the interval (``after``, ``mu=(lo,
hi)``): failures with their 95 % interval, the plan's verdict at μ_min, and, for the wet road,
the failures among the trials whose true-μ plan is feasible (worse axle ≤ 0.9 at the trial's
own μ).

    python -m bench.friction_interval OUT.json [--trials 1000] [--speeds 13.4 15 18]
        [--roads 0.8:1.0 0.5:1.0 0.5:0.5] [--plans single interval]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import estop
from estop.tails import clopper_pearson_interval

PROFILES = ("constant", "friction_aware", "optimal")


def campaign(
    speed: float,
    profile: str,
    planned: float | tuple[float, float],
    road: tuple[float, float],
    trials: int,
) -> dict[str, Any]:
    w = estop.scenarios.lane_change()
    plant = estop.RealisticPlant(mu_range=road)
    started = time.perf_counter()
    mc = estop.monte_carlo(
        w, speed, trials=trials, seed=1, profile=profile, mu=planned, plant=plant
    )
    plan = mc.plan
    failed = np.asarray(mc.failed, dtype=bool)
    mu = np.asarray(mc.mu, dtype=float)
    # The plan's worse axle at each trial's own μ (eq. 20 scales as 1/μ).
    at_true = plan.peak_worse_axle_utilization * plan.mu / mu
    feasible = at_true <= 0.9
    low, high = clopper_pearson_interval(int(failed.sum()), trials)
    return {
        "speed": speed,
        "profile": profile,
        "planned": list(planned) if isinstance(planned, tuple) else planned,
        "road": list(road),
        "trials": trials,
        "failures": int(failed.sum()),
        "p_fail": float(failed.mean()),
        "interval": [low, high],
        "verdict": plan.verdict,
        "verdict_statement": plan.verdict_statement,
        "max_lateral_error_p99": float(np.quantile(mc.max_lateral_error, 0.99)),
        "max_lateral_error_max": float(np.max(mc.max_lateral_error)),
        "true_mu_feasible_trials": int(feasible.sum()),
        "failures_among_true_mu_feasible": int((failed & feasible).sum()),
        "max_lateral_error_not_feasible": float(
            np.max(np.asarray(mc.max_lateral_error)[~feasible]) if (~feasible).any() else 0.0
        ),
        "seconds": time.perf_counter() - started,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out", type=Path)
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--speeds", type=float, nargs="+", default=[13.4, 15.0, 18.0])
    ap.add_argument("--roads", nargs="+", default=["0.8:1.0", "0.5:1.0", "0.5:0.5"])
    ap.add_argument("--profiles", nargs="+", default=list(PROFILES))
    ap.add_argument(
        "--plans",
        nargs="+",
        choices=("single", "interval"),
        default=["single", "interval"],
        help="planned at the road's top μ (single), for the interval, or both",
    )
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    for text in args.roads:
        lo, hi = (float(x) for x in text.split(":"))
        # The road 0.5:0.5 is the bottom of the wet interval: planned for [0.5, 1.0].
        top = 1.0 if lo == hi else hi
        for speed in args.speeds:
            for profile in args.profiles:
                plans = {"single": top, "interval": (lo, top)}
                for planned in (plans[p] for p in args.plans):
                    row = campaign(speed, profile, planned, (lo, hi), args.trials)
                    rows.append(row)
                    print(
                        f"road {lo:g}-{hi:g} {speed:g} m/s {profile:<15} planned {planned!s:<11}"
                        f" {row['failures']:>4}/{row['trials']} "
                        f"[{row['interval'][0]:.4f}, {row['interval'][1]:.4f}]"
                        f" true-mu-feasible {row['true_mu_feasible_trials']}"
                        f" failing {row['failures_among_true_mu_feasible']}"
                        f" | {row['verdict_statement']} ({row['seconds']:.0f} s)",
                        flush=True,
                    )
                    args.out.parent.mkdir(parents=True, exist_ok=True)
                    args.out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
