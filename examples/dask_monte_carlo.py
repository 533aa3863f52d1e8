"""A Monte Carlo campaign on a Dask cluster (section 4.3 beyond one machine).

Trial i of a campaign depends only on (seed, i), so a campaign splits into chunks of trial
indices that run anywhere, in any order; ``estop.monte_carlo(..., executor=client)`` submits the
chunks, merges each result as it completes (the per-trial summaries, and only the worst and a
uniform sample of the traces, so the client's memory does not grow with the traces) and gives
exactly the single-process result. This example runs on a local cluster of worker processes:

    python examples/dask_monte_carlo.py --trials 1000 --chunk 100

On a real cluster (every machine with ``pip install 'estop[dask]'``; the workers need the same
estop version as the client):

    dask scheduler                                  # on the scheduler host: tcp://host:8786
    dask worker tcp://host:8786 --nthreads 1 --nworkers auto   # on every worker machine
    estop monte-carlo --trials 1000000 --scheduler tcp://host:8786 --chunk 2000 --out out/mc

A million trials of the realistic plant are about 8·10⁹ control steps with today's LQR (a lost
stop runs on to the timeout): two to three core-hours at about 1 µs per step, so a few minutes
on a hundred worker cores (BENCHMARKS.md has this machine's trials/s per core). The client
keeps every trial's scalar summary (41 fields, about 300 MB for 10⁶ trials) and only the kept
traces (the worst and a uniform sample, merged as the chunks complete); the worst trials'
``estop simulate --trial SEED:INDEX`` lines in summary.json re-run any of them on one machine.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy.typing as npt
from distributed import Client, LocalCluster

import estop


def run_on(
    client: Client,
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    trials: int,
    seed: int,
    chunk: int = 100,
    profile: str = "friction_aware",
    **kwargs: Any,
) -> estop.MonteCarloResult:
    """Run ``trials`` trials in chunks of ``chunk`` on the cluster behind ``client`` (the
    other keywords are :func:`estop.monte_carlo`'s)."""
    return estop.monte_carlo(
        waypoints,
        speed,
        trials=trials,
        seed=seed,
        profile=profile,
        executor=client,
        chunk=chunk,
        **kwargs,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--chunk", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--plant", choices=("realistic", "paper"), default="realistic")
    args = parser.parse_args()
    waypoints = estop.scenarios.lane_change()
    with (
        LocalCluster(
            n_workers=args.workers, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        start = time.perf_counter()
        mc = run_on(
            client,
            waypoints,
            15.0,
            trials=args.trials,
            seed=args.seed,
            chunk=args.chunk,
            plant=args.plant,
        )
        wall = time.perf_counter() - start
    print(mc)
    print(f"{mc.trials} trials in {wall:.2f} s on {args.workers} workers")
    start = time.perf_counter()
    single = estop.monte_carlo(
        waypoints, 15.0, trials=args.trials, seed=args.seed, plant=args.plant
    )
    print(f"one process: {time.perf_counter() - start:.2f} s; identical: {mc == single}")


if __name__ == "__main__":
    main()
