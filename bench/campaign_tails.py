"""The realistic campaign at scale: 10^5 trials per speed and profile through the Python API
(the CLI's path: chunks, bounded memory), each in its own process so that its peak resident
memory is its own.

For each (speed, profile) it records the wall time, the peak RSS (the child's
``ru_maxrss``), trials/s, the failure probability with its Wilson and Clopper-Pearson
intervals, and the tail quantiles of peak |e1|, stop error, worst-axle utilisation and time
off the path. A profile the planner does not know (``optimal``, until it exists) is recorded
as unavailable, not run.

    python -m bench.campaign_tails OUT.json [--trials N] [--speeds 13.4 18] \
        [--profiles friction_aware optimal]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench.timing import write_result

ROOT = Path(__file__).resolve().parents[1]


def child(
    trials: int, speed: float, profile: str, seed: int, chunk: int, plant: str
) -> dict[str, Any]:
    """One campaign, in this process (run as a child by `main`): ``plant`` "realistic" or
    "paper" (Table 3 draws on `estop.PlantSettings()`)."""
    import estop

    lane = estop.scenarios.lane_change()
    try:
        estop.plan_stop(lane, speed, profile=profile)
    except estop.PlanningError as e:
        return {"available": False, "reason": str(e)}
    start = time.perf_counter()
    mc = estop.monte_carlo(
        lane,
        speed,
        trials=trials,
        seed=seed,
        profile=profile,
        plant="realistic" if plant == "realistic" else estop.PlantSettings(),
        chunk=chunk,
    )
    wall = time.perf_counter() - start
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "available": True,
        "trials": mc.trials,
        "seed": seed,
        "wall_s": wall,
        "cores": os.cpu_count() or 1,
        "trials_per_s": mc.trials / wall,
        "peak_rss_mb": peak_kib / 1024,
        "control_steps": int(mc.steps.sum()),
        "traced": len(mc.traced),
        "failure_probability": mc.failure_probability(),
        "quantiles": mc.quantiles(),
        "summary": mc.summary(),
        "load_average": list(os.getloadavg()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?")
    parser.add_argument("--trials", type=int, default=100_000)
    parser.add_argument("--speeds", type=float, nargs="+", default=[13.4, 18.0])
    parser.add_argument("--profiles", nargs="+", default=["friction_aware", "optimal"])
    parser.add_argument("--plants", nargs="+", default=["paper", "realistic"])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--chunk", type=int, default=2000)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--speed", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--profile", help=argparse.SUPPRESS)
    parser.add_argument("--plant", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        result = child(args.trials, args.speed, args.profile, args.seed, args.chunk, args.plant)
        sys.stdout.write(json.dumps(result) + "\n")
        return
    command = "python -m bench.campaign_tails " + " ".join(sys.argv[1:])
    runs = []
    for speed, profile, plant in itertools.product(args.speeds, args.profiles, args.plants):
        argv = [sys.executable, "-m", "bench.campaign_tails", "--child", "--plant", plant]
        argv += ["--trials", str(args.trials), "--speed", str(speed), "--profile", profile]
        argv += ["--seed", str(args.seed), "--chunk", str(args.chunk)]
        done = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, check=True)
        result = json.loads(done.stdout.strip().splitlines()[-1])
        result |= {"speed": speed, "profile": profile, "plant": plant}
        runs.append(result)
        print(
            f"{speed:g} m/s {profile} {plant}: "
            + (
                f"{result['wall_s']:.0f} s, {result['peak_rss_mb']:.0f} MB, "
                f"{result['failure_probability']['failures']} failures"
                if result["available"]
                else "not available"
            ),
            file=sys.stderr,
        )
    sys.argv = [sys.argv[0], *([args.out] if args.out else [])]
    write_result({"command": command, "runs": runs})


if __name__ == "__main__":
    main()
