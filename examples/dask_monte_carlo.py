"""A Monte Carlo campaign mapped over a Dask cluster (section 4.3 beyond one machine).

Trial i of a campaign depends only on (seed, i), so a campaign splits into chunks of trial
indices that run anywhere, in any order; joining the chunks' results in order gives exactly the
single-process result. This example runs on a local cluster; point ``Client`` at a real scheduler
(``Client("tcp://scheduler:8786")``) to spread a campaign over many machines, each with estop
installed.

    python examples/dask_monte_carlo.py --trials 1000 --chunk 100
"""

from __future__ import annotations

import argparse
import time

import numpy as np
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
) -> estop.MonteCarloResult:
    """Run ``trials`` trials in chunks of ``chunk`` on the cluster behind ``client``."""
    w = np.asarray(waypoints, dtype=float)
    futures = [
        # One thread per task: Dask already runs one task per worker thread.
        client.submit(
            estop.monte_carlo,
            w,
            speed,
            trials=indices,
            seed=seed,
            profile=profile,
            threads=1,
            key=f"estop-mc-{seed}-{indices[0]}-{indices[-1]}",
        )
        for indices in estop.trial_chunks(trials, chunk)
    ]
    return estop.MonteCarloResult.concatenate(client.gather(futures))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--chunk", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    waypoints = estop.scenarios.lane_change()
    with (
        LocalCluster(
            n_workers=args.workers, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        start = time.perf_counter()
        mc = run_on(client, waypoints, 15.0, trials=args.trials, seed=args.seed, chunk=args.chunk)
        wall = time.perf_counter() - start
    print(mc)
    print(f"{mc.trials} trials in {wall:.2f} s on {args.workers} workers")
    single = estop.monte_carlo(waypoints, 15.0, trials=args.trials, seed=args.seed)
    print("identical to one process:", mc == single)


if __name__ == "__main__":
    main()
