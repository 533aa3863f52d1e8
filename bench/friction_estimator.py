"""How well the online friction estimator knows the road: realistic-plant stops (Fiala tyres,
the drive-by-wire actuators, Table 3's vehicles, the accelerometer's noise) on roads of a fixed
μ, the estimator knowing only the nominal vehicle. The table of RELIABILITY.md's "What the
stop learns about the road".

For each true μ and speed (the default law and profile, the planner told the default μ): at
0.5, 1, 2 and 3 s after the trigger, the share of stops with an upper bound and with a point
estimate, the share whose interval holds the true μ, and the median and 95th percentile of
|estimate − μ|; and the issue's criterion: among the stops whose worse axle stayed at a
utilisation ≥ 0.6 for 0.5 s, the share whose estimate lies within ±0.1 of μ at the end of the
first such window, and by the end of the stop.

    python -m bench.friction_estimator OUT.json [--trials 200] [--speeds 13.4 15]
        [--mus 0.3 0.5 0.7 0.9 1.0] [--loop core|gateway]

With ``--loop gateway`` the shipped configuration's supervisor estimates from the DBW's Accel
and BrakeInfo reports (``estop_supervisor::road``) in the gateway loop.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import estop

TIMES = (0.5, 1.0, 2.0, 3.0)
RECORD_EVERY = 5  # 100 Hz, the Accel report's rate


def first_window(t: np.ndarray, utilization: np.ndarray, level: float, hold: float) -> int | None:
    """Index at the end of the first stretch of ``hold`` s with utilisation ≥ ``level``."""
    start = None
    for k, (tk, u) in enumerate(zip(t, utilization, strict=True)):
        if u >= level:
            start = tk if start is None else start
            if tk - start >= hold - 1e-9:
                return k
        else:
            start = None
    return None


def trial(w: np.ndarray, speed: float, mu: float, index: int, loop: str) -> dict[str, Any]:
    result = estop.simulate(
        w,
        speed,
        trial=index,
        seed=1,
        plant=estop.RealisticPlant(mu_range=(mu, mu)),
        record_every=RECORD_EVERY,
        loop=loop,
    )
    c = result.columns()
    t = c["t"]
    worse = np.maximum(c["front_utilization"], c["rear_utilization"])
    at = {}
    for tau in TIMES:
        k = min(int(np.searchsorted(t, tau)), len(t) - 1)
        at[tau] = (c["mu_lower"][k], c["mu_upper"][k], c["mu_estimate"][k])
    window = first_window(t, worse, 0.6, 0.5)
    return {
        "at": at,
        "window_estimate": None if window is None else float(c["mu_estimate"][window]),
        "final": (c["mu_lower"][-1], c["mu_upper"][-1], c["mu_estimate"][-1]),
        "failed": bool(result.failed) if hasattr(result, "failed") else None,
    }


def summarise(mu: float, rows: list[tuple[float, float, float]]) -> dict[str, Any]:
    lower = np.array([r[0] for r in rows])
    upper = np.array([r[1] for r in rows])
    estimate = np.array([r[2] for r in rows])
    bounded = np.isfinite(upper)
    has = np.isfinite(estimate)
    # Within 0.01: the accelerometer's noise and a locked axle's force split (2 % at most,
    # see the estimator's tests) move a bound by less.
    holds = (lower <= mu + 0.01) & (~bounded | (upper >= mu - 0.01))
    error = np.abs(estimate[has] - mu)
    return {
        "bounded": float(bounded.mean()),
        "estimated": float(has.mean()),
        "holds": float(holds.mean()),
        "median_error": float(np.median(error)) if error.size else None,
        "p95_error": float(np.quantile(error, 0.95)) if error.size else None,
        "within_0_1": float((np.abs(estimate - mu) <= 0.1).mean()),
        "median_lower": float(np.median(lower)),
    }


def run(speed: float, mu: float, trials: int, loop: str) -> dict[str, Any]:
    w = estop.scenarios.lane_change()
    started = time.perf_counter()
    results = [trial(w, speed, mu, i, loop) for i in range(trials)]
    windows = [r["window_estimate"] for r in results if r["window_estimate"] is not None]
    windowed = [r for r in results if r["window_estimate"] is not None]
    at_window = [abs(e - mu) <= 0.1 for e in windows if np.isfinite(e)]
    by_end = [abs(r["final"][2] - mu) <= 0.1 for r in windowed if np.isfinite(r["final"][2])]
    return {
        "speed": speed,
        "mu": mu,
        "loop": loop,
        "trials": trials,
        "at": {str(tau): summarise(mu, [r["at"][tau] for r in results]) for tau in TIMES},
        "final": summarise(mu, [r["final"] for r in results]),
        "saturating_stops": len(windows),
        "within_0_1_at_window": (sum(at_window) / len(windows)) if windows else None,
        "within_0_1_by_end": (sum(by_end) / len(windowed)) if windowed else None,
        "seconds": time.perf_counter() - started,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--speeds", type=float, nargs="+", default=[13.4, 15.0])
    parser.add_argument("--mus", type=float, nargs="+", default=[0.3, 0.5, 0.7, 0.9, 1.0])
    parser.add_argument("--loop", choices=("core", "gateway"), default="core")
    args = parser.parse_args()
    rows = []
    for speed in args.speeds:
        for mu in args.mus:
            row = run(speed, mu, args.trials, args.loop)
            rows.append(row)
            f = row["final"]
            print(
                f"{speed:5.1f} m/s μ {mu:.1f}: "
                + " | ".join(
                    f"{tau}s est {row['at'][str(tau)]['estimated']:.2f} "
                    f"holds {row['at'][str(tau)]['holds']:.2f} "
                    f"±0.1 {row['at'][str(tau)]['within_0_1']:.2f}"
                    for tau in TIMES
                )
                + f" | end est {f['estimated']:.2f} holds {f['holds']:.2f} "
                f"med err {f['median_error']} | sat {row['saturating_stops']} "
                f"±0.1@window {row['within_0_1_at_window']} by end {row['within_0_1_by_end']}"
                f" ({row['seconds']:.0f} s)",
                flush=True,
            )
    args.out.write_text(json.dumps({"rows": rows}, indent=1))


if __name__ == "__main__":
    main()
