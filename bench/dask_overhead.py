"""What running a campaign on Dask costs: the same realistic campaign in one process (two
threads) and on a LocalCluster of two single-threaded worker processes, with the cluster's
start-up timed apart; the results must be identical.

    python -m bench.dask_overhead OUT.json [--trials N] [--chunk C]
"""

from __future__ import annotations

import argparse
import sys
import time

import estop
from bench.timing import write_result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?")
    parser.add_argument("--trials", type=int, default=2000)
    parser.add_argument("--chunk", type=int, default=100)
    args = parser.parse_args()
    from distributed import Client, LocalCluster

    lane = estop.scenarios.lane_change()
    kwargs = {"trials": args.trials, "seed": 1, "plant": "realistic"}
    start = time.perf_counter()
    single = estop.monte_carlo(lane, 15.0, threads=2, **kwargs)  # type: ignore[arg-type]
    single_wall = time.perf_counter() - start
    start = time.perf_counter()
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        startup = time.perf_counter() - start
        start = time.perf_counter()
        on_dask = estop.monte_carlo(
            lane,
            15.0,
            executor=client,
            chunk=args.chunk,
            **kwargs,  # type: ignore[arg-type]
        )
        dask_wall = time.perf_counter() - start
    sys.argv = [sys.argv[0], *([args.out] if args.out else [])]
    write_result(
        {
            "trials": args.trials,
            "chunk": args.chunk,
            "single_process_s": single_wall,
            "cluster_startup_s": startup,
            "dask_s": dask_wall,
            "overhead": dask_wall / single_wall - 1.0,
            "identical": on_dask == single,
        }
    )


if __name__ == "__main__":
    main()
