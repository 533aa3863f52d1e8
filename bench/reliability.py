"""How likely is a stop to leave the path? The figures of RELIABILITY.md's rare-event section.

Sections (each written into OUT.json as it finishes):

* ``analytic``: subset simulation and cross-entropy importance sampling on limit states with an
  exact answer (20 seeds each: mean p̂, mean CoV, coverage of the 95 % interval, mean
  evaluations) and OpenTURNS' SubsetSampling and cross-entropy sampling on the same problems.
* ``campaign``: per (law, profile, speed) on the realistic plant, subset simulation, and crude
  sampling of ``--crude`` points from the same seed: p̂, CoV, interval, simulations, wall time,
  the most likely failure's inputs in physical units.
* ``falsify``: the worst case within ‖u‖ ≤ 4 (CMA-ES) per speed.
* ``dask``: one estimate in this process and on a 2-worker Dask LocalCluster, same seed.

    python -m bench.reliability OUT.json [--sections analytic campaign falsify dask]
        [--speeds 13.4 15 17] [--laws lqr mpc] [--crude 4000] [--budget 50000]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

import estop
from estop.reliability_cli import SHOWN_INPUTS


def analytic(seeds: int = 20) -> list[dict[str, Any]]:
    # The tests' problems with an exact answer, and their OpenTURNS runs.
    from tests.test_reliability import PROBLEMS, linear, openturns

    rows = []
    for problem in [*PROBLEMS[:6], linear(20, 1e-6), *PROBLEMS[6:]]:
        name, d, exact, g = problem.name, problem.dimension, problem.exact, problem.g
        for method in ("subset", "cross_entropy"):
            p, cov, sims, covered = [], [], [], 0
            for seed in range(seeds):
                r = estop.failure_probability(
                    limit_state=g,
                    dimension=d,
                    method=method,
                    seed=seed,
                    target_cov=0.2,
                    max_simulations=200_000,
                )
                p.append(r.probability)
                cov.append(r.cov)
                sims.append(r.simulations)
                covered += r.interval[0] <= exact <= r.interval[1]
            ot_p, ot_cov, ot_calls = openturns(problem, method, 11)
            rows.append(
                {
                    "problem": name,
                    "method": method,
                    "exact": exact,
                    "mean_probability": float(np.mean(p)),
                    "spread_cov": float(np.std(p) / np.mean(p)),
                    "mean_cov": float(np.mean(cov)),
                    "covered": covered,
                    "seeds": seeds,
                    "mean_simulations": float(np.mean(sims)),
                    "max_simulations": int(np.max(sims)),
                    "openturns_probability": ot_p,
                    "openturns_cov": ot_cov,
                    "openturns_simulations": ot_calls,
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    return rows


def _point(point: Any) -> dict[str, Any] | None:
    if point is None:
        return None
    return {
        "norm": point.norm,
        "margin": point.margin,
        "inputs": {k: point.inputs[k] for k in SHOWN_INPUTS if point.inputs and k in point.inputs},
        "u": [float(x) for x in point.u],
    }


def _summary(r: estop.FailureProbability) -> dict[str, Any]:
    return {
        "method": r.method,
        "probability": r.probability,
        "cov": r.cov,
        "interval": list(r.interval),
        "converged": r.converged,
        "simulations": r.simulations,
        "runs": r.runs,
        "failures": r.failures,
        "numerical_failures": r.numerical_failures,
        "wall_time_s": r.wall_time,
        "levels": [[lv.threshold, lv.probability] for lv in r.levels],
        "most_likely_failure": _point(r.most_likely_failure),
    }


def campaign(
    speeds: list[float], laws: list[str], crude: int, budget: int, seed: int, subset: bool
) -> list[dict[str, Any]]:
    """Subset simulation from `seed` and crude sampling from `seed` + 1 (independent points:
    the same seed would give crude sampling the first level's points)."""
    lane = estop.scenarios.lane_change()
    profile = str(estop.DEFAULTS["profile"])
    rows = []
    for law in laws:
        for speed in speeds:
            row: dict[str, Any] = {"law": law, "profile": profile, "speed": speed}
            common: dict[str, Any] = {"law": law, "profile": profile}
            if subset:
                s = estop.failure_probability(
                    lane,
                    speed,
                    method="subset",
                    target_cov=0.2,
                    max_simulations=budget,
                    seed=seed,
                    **common,
                )
                row["subset"] = _summary(s)
                print(json.dumps(row), flush=True)
            if crude:
                c = estop.failure_probability(
                    lane,
                    speed,
                    method="crude",
                    target_cov=1e-3,
                    max_simulations=crude,
                    seed=seed + 1,
                    **common,
                )
                row["crude"] = _summary(c)
                print(json.dumps(row["crude"]), flush=True)
            rows.append(row)
    return rows


def falsify(speeds: list[float], laws: list[str], budget: int) -> list[dict[str, Any]]:
    lane = estop.scenarios.lane_change()
    profile = str(estop.DEFAULTS["profile"])
    rows = []
    for law in laws:
        for speed in speeds:
            w = estop.worst_case(
                lane, speed, radius=4.0, budget=budget, law=law, profile=profile, seed=0
            )
            rows.append(
                {
                    "law": law,
                    "speed": speed,
                    "margin": w.margin,
                    "simulations": w.simulations,
                    "wall_time_s": w.wall_time,
                    "point": _point(w.point),
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    return rows


def dask(speed: float, law: str, budget: int) -> dict[str, Any]:
    from dask.distributed import Client, LocalCluster

    lane = estop.scenarios.lane_change()
    kwargs: dict[str, Any] = {
        "method": "subset",
        "target_cov": 0.2,
        "max_simulations": budget,
        "law": law,
        "profile": str(estop.DEFAULTS["profile"]),
        "seed": 3,
    }
    here = estop.failure_probability(lane, speed, **kwargs)
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster,  # type: ignore[no-untyped-call]
        Client(cluster) as client,  # type: ignore[no-untyped-call]
    ):
        there = estop.failure_probability(lane, speed, executor=client, **kwargs)
    return {
        "speed": speed,
        "law": law,
        "here": _summary(here),
        "dask": _summary(there),
        "same": (here.probability, here.cov, here.simulations)
        == (there.probability, there.cov, there.simulations),
    }


def _g(x: float) -> str:
    return f"{x:.3g}"


def markdown(result: dict[str, Any]) -> str:
    """RELIABILITY.md's tables from a result."""
    out = [
        "| Problem | Method | Exact | Mean p̂ | CoV (stated, mean) | CoV (20 seeds' spread) "
        "| Covered | Evaluations (mean, max) | OpenTURNS p̂ (CoV, evaluations) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result.get("analytic", []):
        out.append(
            f"| {r['problem']} | {r['method']} | {_g(r['exact'])} | {_g(r['mean_probability'])} "
            f"| {r['mean_cov']:.2f} | {r['spread_cov']:.2f} | {r['covered']}/{r['seeds']} "
            f"| {r['mean_simulations']:.0f}, {r['max_simulations']} "
            f"| {_g(r['openturns_probability'])} ({r['openturns_cov']:.2f}, "
            f"{r['openturns_simulations']}) |"
        )
    out += [
        "",
        "| Law | Speed m/s | Method | p̂ | CoV | 95 % interval | Simulations | Wall time s "
        "| Most likely failure ‖u‖ |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in result.get("campaign", []):
        for method in ("subset", "crude"):
            e = row.get(method)
            if e is None:
                continue
            low, high = e["interval"]
            p = _g(e["probability"]) if e["converged"] else f"≤ {_g(e['probability'])}"
            point = e["most_likely_failure"]
            norm = "none" if point is None else f"{point['norm']:.2f}"
            out.append(
                f"| {row['law']} | {row['speed']:g} | {method} | {p} | {e['cov']:.3f} "
                f"| {_g(low)} – {_g(high)} | {e['simulations']} | {e['wall_time_s']:.0f} "
                f"| {norm} |"
            )
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--sections", nargs="+", default=["analytic", "campaign", "falsify", "dask"])
    ap.add_argument("--speeds", nargs="+", type=float, default=[13.4, 15.0, 17.0])
    ap.add_argument("--laws", nargs="+", default=["lqr", "mpc"])
    ap.add_argument("--crude", type=int, default=4000, help="crude points per case (0: none)")
    ap.add_argument("--budget", type=int, default=50_000, help="subset's simulations per case")
    ap.add_argument("--falsify-budget", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-subset", action="store_true", help="crude sampling only")
    args = ap.parse_args()
    result: dict[str, Any] = json.loads(args.out.read_text()) if args.out.exists() else {}
    result["cores"] = os.cpu_count()
    for section in args.sections:
        start = time.perf_counter()
        if section == "analytic":
            result["analytic"] = analytic()
        elif section == "campaign":
            result.setdefault("campaign", []).extend(
                campaign(
                    args.speeds, args.laws, args.crude, args.budget, args.seed, not args.no_subset
                )
            )
        elif section == "falsify":
            result.setdefault("falsify", []).extend(
                falsify(args.speeds, args.laws, args.falsify_budget)
            )
        elif section == "markdown":
            print(markdown(result))
            continue
        elif section == "dask":
            result["dask"] = dask(args.speeds[0], args.laws[0], args.budget)
        else:
            raise SystemExit(f"unknown section {section!r}")
        result.setdefault("wall_time_s", {})[section] = time.perf_counter() - start
        args.out.write_text(json.dumps(result, indent=2, default=float) + "\n")


if __name__ == "__main__":
    main()
