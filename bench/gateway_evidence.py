"""The evidence behind estop's default configuration: realistic campaigns through the gateway
loop (the gateway's own supervisor driving estop's plant through the frames of both buses),
profile x law x entry speed, each with its failure probability and Wilson interval, the tails
of the distance to the path, the reaction time and the fallback stops.

    python -m bench.gateway_evidence --trials 2000 --out out/evidence/gateway_loop.json
    python -m bench.gateway_evidence --trials 10000 --speeds 13.4 15 --profiles friction_aware \\
        --laws mpc --out out/evidence/default_1e4.json

Each cell is ``estop.monte_carlo(lane_change, speed, trials=N, seed=SEED, plant="realistic",
loop="gateway", profile=..., law=..., noise={"position": 0.01})``: Table 3's spreads, Fiala
tyres, road friction 0.8-1.0, brake efficiency 0.85 +- 0.05, the DBW actuators' lags and
delays drawn per trial, 1 cm INS position noise, the SafePath at 20 Hz and the autonomy falling
silent at the first waypoint. A failed stop is one more than 0.3 m off the path, within 1 % of
a friction circle, or not at rest before the timeout. The JSON is written after every cell, so
a long run can be read while it goes on.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import estop

#: 1 cm of INS position noise on top of the paper's heading and yaw-rate noise.
NOISE = {"position": 0.01}


def cell(speed: float, profile: str, law: str, trials: int, seed: int) -> dict[str, Any]:
    """One campaign of the table."""
    w = estop.scenarios.lane_change()
    start = time.perf_counter()
    mc = estop.monte_carlo(
        w,
        speed,
        trials=trials,
        seed=seed,
        plant="realistic",
        loop="gateway",
        profile=profile,
        law=law,
        noise=NOISE,
    )
    wall = time.perf_counter() - start
    f = mc.failure_probability()
    e1 = np.asarray(mc.max_lateral_error)
    reaction = np.asarray(mc.reaction_time)
    return {
        "speed": speed,
        "profile": profile,
        "law": law,
        "trials": int(f["trials"]),
        "failures": int(f["failures"]),
        "p_fail": float(f["estimate"]),
        "wilson": [float(x) for x in f["wilson"]],
        "p99_e1_m": float(np.quantile(e1, 0.99)),
        "max_e1_m": float(e1.max()),
        "reaction_p99_s": float(np.quantile(reaction, 0.99)),
        "fallback_stops": int(np.count_nonzero(mc.fallback_stop)),
        "timeouts": int(np.count_nonzero(mc.timed_out)),
        "wall_s": wall,
    }


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table as BENCHMARKS.md and the closing notes show it."""
    out = [
        "| speed | profile | law | failed | P(fail) (95 % Wilson) | p99 / max distance to "
        "the path | reaction p99 | fallbacks |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lo, hi = r["wilson"]
        out.append(
            f"| {r['speed']:g} m/s | {r['profile']} | {r['law']} | {r['failures']} / "
            f"{r['trials']} | {r['p_fail']:.4f} ({lo:.4f}-{hi:.4f}) | {r['p99_e1_m']:.3f} / "
            f"{r['max_e1_m']:.3f} m | {1e3 * r['reaction_p99_s']:.1f} ms | "
            f"{r['fallback_stops']} |"
        )
    return "\n".join(out) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=2000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--speeds", type=float, nargs="+", default=[13.4, 15.0, 17.0, 18.0])
    p.add_argument(
        "--profiles", nargs="+", default=["constant", "friction_aware", "optimal"]
    )
    p.add_argument("--laws", nargs="+", default=["lqr", "lag_lqr", "mpc"])
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for speed in args.speeds:
        for profile in args.profiles:
            for law in args.laws:
                rows.append(cell(speed, profile, law, args.trials, args.seed))
                r = rows[-1]
                print(
                    f"{speed:g} m/s {profile} {law}: {r['failures']}/{r['trials']} failed, "
                    f"max {r['max_e1_m']:.3f} m, {r['wall_s']:.0f} s",
                    flush=True,
                )
                args.out.write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    args.out.with_suffix(".md").write_text(markdown(rows))


if __name__ == "__main__":
    main()
