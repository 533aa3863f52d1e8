"""The command line of rare-event estimation: ``estop monte-carlo --method subset|cross_entropy|
crude`` (:func:`estop.failure_probability` of the campaign), ``estop simulate --u FILE`` (the run
at one point of its input space) and ``estop falsify`` (:func:`estop.worst_case`).

Each writes ``summary.json`` and ``summary.txt`` into ``--out``; the estimate and the
falsification also write the point they found (``most_likely_failure.json``,
``worst_case.json``: u, its inputs in physical units, its margin) and print the ``estop simulate
--u`` line that re-runs it alone.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from estop import reliability, verdicts
from estop.inputs import Scenario


@dataclass(frozen=True)
class CliTools:
    """What these commands share with :mod:`estop.cli`, handed over by it (it imports this
    module, so this one cannot import it): its output directory rules, its first line of a
    summary, its re-run command and its scenario of a command line."""

    create: Callable[[Path], Path]
    header: Callable[[Scenario, str], str]
    rerun_command: Callable[[argparse.Namespace, Scenario, str], str]
    output_directory: Callable[[str], Path]
    setup: Callable[..., Scenario]


#: The inputs a failing point's summary shows, in physical units.
SHOWN_INPUTS = (
    "mu",
    "brake_efficiency",
    "steering_time_constant",
    "steering_delay",
    "steering_rate_limit",
    "torque_time_constant",
    "torque_delay",
    "a",
    "b",
    "m",
    "c_af",
    "c_ar",
    "speed",
    "trigger",
)


def add_estimate_arguments(p: argparse.ArgumentParser) -> None:
    """``--method``, ``--target-cov``, ``--max-simulations`` of ``estop monte-carlo``."""
    group = p.add_argument_group(
        "rare-event estimation",
        "with --method, estimate the failure probability in the campaign's standard-normal "
        "inputs instead of running --trials trials (estop.failure_probability)",
    )
    group.add_argument(
        "--method",
        choices=reliability.METHODS,
        help="subset simulation, cross-entropy importance sampling or crude sampling",
    )
    group.add_argument(
        "--target-cov",
        type=float,
        default=reliability.TARGET_COV,
        metavar="C",
        help=f"stop at this coefficient of variation (default {reliability.TARGET_COV:g})",
    )
    group.add_argument(
        "--max-simulations",
        type=int,
        default=reliability.MAX_SIMULATIONS,
        metavar="N",
        help=f"most simulations (default {reliability.MAX_SIMULATIONS})",
    )


def add_falsify_parser(sub: Any, add_scenario: Any, tools: CliTools) -> None:
    """The ``estop falsify`` subcommand."""
    f = sub.add_parser(
        "falsify",
        help="search the campaign's worst case (smallest margin) within a radius",
        description="Search the point of the campaign's standard-normal inputs with the "
        "smallest margin (failure at margin <= 0) within --radius of the nominal trial, by "
        "CMA-ES (estop.worst_case); write its inputs in physical units and the line that "
        "re-runs it. Exit code 1 when the worst case found fails.",
    )
    add_scenario(f)
    f.add_argument(
        "--radius",
        type=float,
        default=reliability.RADIUS,
        help=f"search within ||u|| <= R standard deviations (default {reliability.RADIUS:g})",
    )
    f.add_argument(
        "--budget",
        type=int,
        default=reliability.BUDGET,
        help=f"simulations (default {reliability.BUDGET})",
    )
    f.add_argument("--threads", type=int, help="worker threads (default: all cores)")
    f.set_defaults(func=lambda args: cmd_falsify(args, tools))


def kwargs(setup: Scenario) -> dict[str, Any]:
    return {
        "seed": setup.seed,
        "profile": setup.profile,
        "mu": setup.friction,
        "vehicle": setup.vehicle,
        "plant": setup.plant,
        "noise": setup.noise,
        "law": setup.law,
    }


def _write_point(path: Path, point: reliability.FailurePoint, setup: Scenario) -> None:
    settings = {k: v for k, v in kwargs(setup).items() if k != "seed"}
    inputs = reliability.campaign_inputs(setup.waypoints, setup.speed, **settings)
    names = [d.name for d in inputs]
    data = {**point.as_dict(), "names": names, "seed": setup.seed}
    path.write_text(json.dumps(data, indent=2, default=float) + "\n")


def _rerun_line(args: argparse.Namespace, setup: Scenario, path: Path, tools: CliTools) -> str:
    line = tools.rerun_command(args, setup, f"{setup.seed}:0")
    # The campaign's arguments, with the point instead of a trial.
    line = line.replace(
        f"--trial {setup.seed}:0", f"--u {shlex.quote(str(path))} --seed {setup.seed}"
    )
    return line.replace(f"out/trial-{setup.seed}-0", f"{path.parent}/rerun")


def _inputs_text(point: reliability.FailurePoint) -> str:
    if point.inputs is None:
        return ""
    parts = [f"{k} {point.inputs[k]:.4g}" for k in SHOWN_INPUTS if k in point.inputs]
    return "  inputs: " + ", ".join(parts) + "\n"


def cmd_estimate(
    args: argparse.Namespace, setup: Scenario, out: Path, client: Any, tools: CliTools
) -> int:
    """``estop monte-carlo --method``: the campaign's failure probability."""
    _create, _header = tools.create, tools.header
    result = reliability.failure_probability(
        setup.waypoints,
        setup.speed,
        method=args.method,
        target_cov=args.target_cov,
        max_simulations=args.max_simulations,
        executor=client,
        threads=args.threads,
        **kwargs(setup),
    )
    _create(out)
    summary: dict[str, Any] = {"estimate": result.as_dict()}
    low, high = result.interval
    what = "p_fail" if result.converged else "p_fail <= (no failure reached: a bound)"
    text = (
        f"{_header(setup, f'{result.method} estimate, seed {setup.seed},')}\n"
        f"  {what} {result.probability:.3g}  CoV {result.cov:.3g}  95 % interval "
        f"{low:.3g} to {high:.3g}\n"
        f"  simulations {result.simulations} ({result.runs} run(s)), numerical failures "
        f"{result.numerical_failures}, wall time {result.wall_time:.1f} s\n"
    )
    point = result.most_likely_failure
    if point is not None:
        path = out / "most_likely_failure.json"
        _write_point(path, point, setup)
        line = _rerun_line(args, setup, path, tools)
        summary["estimate"]["most_likely_failure"]["command"] = line
        text += (
            f"  most likely failure: ||u|| {point.norm:.2f}, margin {point.margin:.3g}\n"
            + _inputs_text(point)
            + f"  re-run it alone:  {line}\n"
        )
    (out / "summary.json").write_text(verdicts.strict_json(summary, {}))
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"wrote summary.json, summary.txt to {out}\n")
    return 0


def cmd_falsify(args: argparse.Namespace, tools: CliTools) -> int:
    """``estop falsify``: the worst case within the radius."""
    from estop import DEFAULTS

    _create, _header = tools.create, tools.header
    setup = tools.setup(args, default_profile=str(DEFAULTS["profile"]), default_speed=15.0)
    out = tools.output_directory(args.out)
    start = time.perf_counter()
    w = reliability.worst_case(
        setup.waypoints,
        setup.speed,
        radius=args.radius,
        budget=args.budget,
        threads=args.threads,
        **kwargs(setup),
    )
    _create(out)
    path = out / "worst_case.json"
    _write_point(path, w.point, setup)
    line = _rerun_line(args, setup, path, tools)
    summary = {"worst_case": {**w.as_dict(), "command": line}}
    (out / "summary.json").write_text(verdicts.strict_json(summary, {}))
    verdict = "FAILS" if w.margin <= 0 else "holds"
    text = (
        f"{_header(setup, f'worst case within ||u|| <= {w.radius:g},')}\n"
        f"  margin {w.margin:.4g} ({verdict}) at ||u|| {w.point.norm:.2f}, "
        f"{w.simulations} simulations, {time.perf_counter() - start:.1f} s\n"
        + _inputs_text(w.point)
        + f"  re-run it alone:  {line}\n"
    )
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    return verdicts.EXIT_FAIL if w.margin <= 0 else 0


def load_point(path: str) -> np.ndarray[Any, np.dtype[np.float64]]:
    """The u of a point file (``most_likely_failure.json``, ``worst_case.json``) or of a CSV
    of its coordinates. A file that is not one raises ``ValueError`` naming ``--u``."""
    _UsageError = ValueError
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ValueError(f"--u {path}: cannot read it ({e.strerror})") from e
    try:
        u = json.loads(text)["u"] if p.suffix == ".json" else text.replace(",", " ").split()
        values = np.asarray(u, dtype=float)
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"--u {path}: not a point (a JSON with 'u' or numbers): {e}") from e
    if values.ndim != 1 or not np.isfinite(values).all():
        raise ValueError(f"--u {path}: expected one finite point, got shape {values.shape}")
    return values


__all__ = [
    "SHOWN_INPUTS",
    "CliTools",
    "add_estimate_arguments",
    "add_falsify_parser",
    "cmd_estimate",
    "cmd_falsify",
    "kwargs",
    "load_point",
]
