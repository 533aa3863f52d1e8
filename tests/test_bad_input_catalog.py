"""The catalogue of bad inputs for every public Python entry point, and the worker that runs it.

Every public callable of ``estop`` (the names of ``estop.__all__``, the public methods and
constructors of its classes, the functions of ``estop.scenarios`` and ``estop.inputs``, and the
``estop`` command line) has an :class:`Entry`: a valid call and the kind of each argument. Each
kind expands into bad values (NaN, ±inf, absurd magnitudes, wrong types, shapes and dtypes,
empty, duplicate and non-monotone arrays, lists and scalars where arrays are expected), each an
expectation:

* ``reject``: a typed error (an ``estop.EstopError`` subclass, or ``TypeError`` for a wrong type)
  whose message names the argument;
* ``accept``: a valid spelling of a valid value (a list for an array): must succeed;
* ``either``: succeed, or a typed error naming the argument.

A Rust panic (``pyo3_runtime.PanicException``) or any other exception is a failure. The cases run
in worker processes (``python -m tests.test_bad_input_catalog``) so that a crash fails its case
instead of killing the test runner; ``tests/test_bad_input.py`` drives them and checks that every
public name has an entry. Huge inputs (10^6 waypoints, samples or steps) each run alone in a
process with a 3 GiB address-space limit, so an unbounded allocation fails too.
"""

from __future__ import annotations

import atexit
import contextlib
import inspect
import io
import json
import math
import os
import re
import resource
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import estop
import estop.can
import estop.cli
import estop.gateway
import estop.inputs
import estop.replay
import estop.ros
import estop.scenarios
import estop.timeseries

W = estop.scenarios.lane_change()
N = len(W)
T = np.linspace(0.0, 6.0, N)
HUGE = 1_000_000
#: Address-space limit of an isolated (huge-input) case.
MEMORY_LIMIT = 3 * 2**30


# --------------------------------------------------------------------------------------------
# Cases.


@dataclass(frozen=True)
class Case:
    """One call with one bad (or oddly spelled) argument."""

    label: str
    value: Any
    expect: str  # "reject", "accept" or "either"
    isolated: bool = False  # run alone, memory-limited (huge inputs)


def _reals(*, bounded: bool = True, positive: bool = False) -> list[Case]:
    cases = [
        Case("nan", math.nan, "reject"),
        Case("inf", math.inf, "reject"),
        Case("-inf", -math.inf, "reject"),
        Case("numpy nan", np.float64("nan"), "reject"),
        Case("str", "1.0", "reject"),
        Case("None", None, "reject"),
        Case("list", [1.0], "reject"),
        Case("array", np.ones(2), "reject"),
        Case("complex", 1 + 1j, "reject"),
        Case("1e308", 1e308, "reject" if bounded else "either"),
        Case("-1e308", -1e308, "reject" if bounded or positive else "either"),
        Case("numpy scalar", None, "accept"),  # the valid value as a numpy float64
    ]
    if positive:
        cases += [Case("zero", 0.0, "reject"), Case("negative", -1.0, "reject")]
    return cases


def _friction() -> list[Case]:
    """``mu=``: a friction coefficient, None (the default), or the interval (mu_min, mu)."""
    singles = [c for c in _optional_reals(positive=True) if c.label not in ("array", "list")]
    return [
        *singles,
        Case("interval", (0.8, 1.0), "accept"),
        Case("array interval", np.array([0.8, 1.0]), "accept"),
        Case("exact interval", [0.9, 0.9], "accept"),
        Case("inverted interval", (1.0, 0.8), "reject"),
        Case("one-element", (0.8,), "reject"),
        Case("empty", (), "reject"),
        Case("three values", (0.5, 0.7, 1.0), "reject"),
        Case("nan in interval", (math.nan, 1.0), "reject"),
        Case("zero in interval", (0.0, 1.0), "reject"),
        Case("above 2 in interval", (0.5, 3.0), "reject"),
        Case("str in interval", (0.5, "1"), "reject"),
    ]


def _unlimited() -> list[Case]:
    """A positive limit where +inf means "none"."""
    return [
        Case(c.label, c.value, "accept" if c.label == "inf" else "either")
        if c.label in ("inf", "1e308")
        else c
        for c in _reals(positive=True)
    ]


def _optional(cases: list[Case]) -> list[Case]:
    """The same cases with None accepted (the core's default)."""
    return [c for c in cases if c.label != "None"] + [Case("None", None, "accept")]


def _optional_reals(*, bounded: bool = True, positive: bool = False) -> list[Case]:
    return [c for c in _reals(bounded=bounded, positive=positive) if c.label != "None"] + [
        Case("None", None, "accept")
    ]


def _ints(*, big: int = 10**12) -> list[Case]:
    return [
        Case("negative", -1, "reject"),
        Case("2**64", 2**64, "reject"),
        Case("2**200", 2**200, "reject"),
        Case("absurd", big, "reject"),
        Case("float", 1.5, "reject"),
        Case("nan", math.nan, "reject"),
        Case("str", "3", "reject"),
        Case("None", None, "reject"),
        Case("list", [1, 2], "reject"),
    ]


def _points(valid: np.ndarray, *, huge: bool = True) -> list[Case]:
    n = len(valid)
    nan = valid.copy()
    nan[n // 2, 1] = math.nan
    inf = valid.copy()
    inf[n // 2, 0] = math.inf
    dup = valid.copy()
    dup[2] = dup[1]
    cases = [
        Case("nan", nan, "reject"),
        Case("inf", inf, "reject"),
        Case("empty", np.zeros((0, 2)), "reject"),
        Case("one point", valid[:1], "reject"),
        Case("duplicate", dup, "reject"),
        Case("all duplicates", np.zeros((n, 2)), "reject"),
        Case("(n, 3)", np.zeros((n, 3)), "reject"),
        Case("1-D", valid[:, 0], "reject"),
        Case("flat", valid.ravel(), "reject"),
        Case("3-D", valid[None], "reject"),
        Case("scalar", 3.0, "reject"),
        Case("None", None, "reject"),
        Case("str", "0,0;1,1", "reject"),
        Case("strings", [["a", "b"], ["c", "d"]], "reject"),
        Case("ragged", [[0.0, 0.0], [1.0]], "reject"),
        Case("objects", np.array([[0.0, None], [1.0, 1.0]], dtype=object), "reject"),
        Case("complex", valid.astype(complex) + 1j, "reject"),
        Case("1e300", valid * 1e300, "reject"),
        Case("list", valid.tolist(), "accept"),
        Case("float32", valid.astype(np.float32), "accept"),
        Case("int", np.round(valid).astype(np.int64), "either"),
        Case("fortran order", np.asfortranarray(valid), "accept"),
        Case("strided", np.repeat(valid, 2, axis=0)[::2], "accept"),
        Case("reversed", valid[::-1].copy(), "either"),
    ]
    if huge:
        big = np.column_stack([np.arange(HUGE) * 0.1, np.zeros(HUGE)])
        cases.append(Case("10^6 points", big, "either", isolated=True))
    return cases


def _knot_times(valid: np.ndarray) -> list[Case]:
    nan = valid.copy()
    nan[3] = math.nan
    dup = valid.copy()
    dup[3] = dup[2]
    return [
        Case("nan", nan, "reject"),
        Case("inf", np.where(np.arange(len(valid)) == 4, math.inf, valid), "reject"),
        Case("empty", np.zeros(0), "reject"),
        Case("short", valid[:-1], "reject"),
        Case("long", np.append(valid, valid[-1] + 1), "reject"),
        Case("decreasing", valid[::-1].copy(), "reject"),
        Case("duplicate", dup, "reject"),
        Case("2-D", valid.reshape(1, -1), "reject"),
        Case("scalar", 1.0, "reject"),
        Case("None", None, "reject"),
        Case("strings", ["a"] * len(valid), "reject"),
        Case("1e300", valid * 1e300, "reject"),
        Case("list", valid.tolist(), "accept"),
    ]


def _sample_times() -> list[Case]:
    return [
        Case("nan", [0.0, math.nan], "reject"),
        Case("inf", [0.0, math.inf], "reject"),
        Case("2-D", np.zeros((2, 2)), "reject"),
        Case("None", None, "reject"),
        Case("str", "0.5", "reject"),
        Case("strings", ["a", "b"], "reject"),
        Case("complex", [1j], "reject"),
        Case("empty", [], "either"),
        Case("scalar", 0.5, "either"),
        Case("list", [0.0, 1.0], "accept"),
        Case("unsorted", [2.0, 0.0, 1.0, 1.0], "accept"),
        Case("outside", [-1e9, 1e9], "either"),
        Case("1e308", [1e308], "either"),
        Case("10^6 times", np.linspace(0.0, 5.0, HUGE), "either", isolated=True),
    ]


def _series(n: int) -> list[Case]:
    return [
        Case("nan", np.where(np.arange(n) == 1, math.nan, 0.0), "reject"),
        Case("inf", np.where(np.arange(n) == 1, math.inf, 0.0), "reject"),
        Case("2-D", np.zeros((n, 2)), "reject"),
        Case("None", None, "reject"),
        Case("str", "left", "reject"),
        Case("wrong length", np.zeros(n + 1), "reject"),
        Case("1e308", np.full(n, 1e308), "either"),
        Case("list", [0.0] * n, "accept"),
    ]


def _samples() -> list[Case]:
    """A 1-D array of finite values of any length (at least one)."""
    return [
        *(c for c in _series(5) if c.label not in ("wrong length", "1e308")),
        Case("empty", [], "reject"),
        Case("one", [3.0], "accept"),
    ]


def _pairs(*, optional: bool = False, bounded: bool = True) -> list[Case]:
    cases = [
        Case("nan", (math.nan, 0.0), "reject"),
        Case("inf", (0.0, math.inf), "reject"),
        Case("three", (1.0, 2.0, 3.0), "reject"),
        Case("one", (1.0,), "reject"),
        Case("2-D", np.zeros((2, 2)), "reject"),
        Case("scalar", 1.0, "reject"),
        Case("str", "ab", "reject"),
        Case("strings", ("a", "b"), "reject"),
        Case("1e308", (1e308, 0.0), "reject" if bounded else "either"),
        Case("list", [1.0, 0.0], "accept"),
        Case("array", np.array([1.0, 0.0]), "accept"),
    ]
    cases.append(Case("None", None, "accept" if optional else "reject"))
    return cases


def _vector(n: int) -> list[Case]:
    return [
        Case("nan", np.where(np.arange(n) == 0, math.nan, 0.1), "reject"),
        Case("inf", np.where(np.arange(n) == 0, math.inf, 0.1), "reject"),
        Case("short", np.zeros(n - 1), "reject"),
        Case("long", np.zeros(n + 1), "reject"),
        Case("2-D", np.zeros((n, n)), "reject"),
        Case("scalar", 1.0, "reject"),
        Case("None", None, "reject"),
        Case("strings", ["a"] * n, "reject"),
        Case("list", [0.0] * n, "accept"),
    ]


def _matrix(r: int, c: int, *, optional: bool = False, valid: Any = None) -> list[Case]:
    ok = np.eye(r, c) if valid is None else np.asarray(valid, dtype=float)
    nan = ok.copy()
    nan[0, 0] = math.nan
    inf = ok.copy()
    inf[-1, -1] = math.inf
    cases = [
        Case("nan", nan, "reject"),
        Case("inf", inf, "reject"),
        Case("wrong shape", np.eye(r + 1), "reject"),
        Case("1-D", np.ones(r * c + 1), "reject"),
        Case("strings", [["a"] * c] * r, "reject"),
        Case("list", ok.tolist(), "accept"),
        Case("1e308", ok * 1e308, "either"),
    ]
    cases.append(Case("None", None, "accept" if optional else "reject"))
    return cases


def _choices(valid: str) -> list[Case]:
    return [
        Case("unknown", "bogus", "reject"),
        Case("empty", "", "reject"),
        Case("None", None, "reject"),
        Case("int", 3, "reject"),
        Case("bytes", valid.encode(), "reject"),
        Case("upper case", valid.upper(), "either"),
        Case("padded", f" {valid} ", "either"),
    ]


def _objects(kind: str, *, optional: bool) -> list[Case]:
    cases = [
        Case("str", kind, "reject"),
        Case("int", 3, "reject"),
        Case("dict", {}, "reject"),
        Case("list", [1.0], "reject"),
        Case("object", object(), "reject"),
    ]
    if not optional:
        cases.append(Case("None", None, "reject"))
    return cases


def _bools() -> list[Case]:
    return [
        Case("str", "yes", "reject"),
        Case("int", 2, "either"),
        Case("None", None, "either"),
        Case("list", [True], "reject"),
    ]


def _noise() -> list[Case]:
    return [
        Case("str", "yes", "reject"),
        Case("int", 3, "reject"),
        Case("unknown key", {"wind": 1.0}, "reject"),
        Case("nan", {"heading": math.nan}, "reject"),
        Case("negative", {"heading": -1.0}, "reject"),
        Case("inf", {"yaw_rate": math.inf}, "reject"),
        Case("str value", {"heading": "a lot"}, "reject"),
        Case("dict", {"heading": 0.001}, "accept"),
    ]


def _plant_mappings() -> list[Case]:
    return [
        Case("str", "dbw", "reject"),
        Case("int", 3, "reject"),
        Case("unknown key", {"wind": 1.0}, "reject"),
        Case("bad mu", {"mu": math.nan}, "reject"),
        Case("bad tire", {"tire": "slick"}, "reject"),
        Case("bad delay", {"steering_delay": -1.0}, "reject"),
        Case("dict", {"mu": 0.9}, "accept"),
        Case("None", None, "accept"),
    ]


def _trials() -> list[Case]:
    return [
        Case("negative", -1, "reject"),
        Case("zero", 0, "reject"),
        Case("absurd", 10**12, "reject"),
        Case("2**64", 2**64, "reject"),
        Case("float", 1.5, "reject"),
        Case("str", "3", "reject"),
        Case("None", None, "accept"),  # the core's default (1000 trials)
        Case("negative index", [0, -1], "reject"),
        Case("huge index", [2**64], "reject"),
        Case("float index", [0.5], "either"),
        Case("duplicate indices", [1, 1], "either"),
        Case("unsorted indices", [3, 1], "accept"),
        Case("empty", [], "reject"),
    ]


def _paths(kind: str) -> list[Case]:
    d = Path(tempfile.gettempdir()) / f"estop-bad-input-{os.getpid()}"
    return [
        Case("missing", d / "missing.file", "reject"),
        Case("directory", "DIRECTORY", "reject"),
        Case("empty file", "FILE:", "reject"),
        Case("binary", "FILE:\x00\xff\xfe garbage \x00", "reject"),
        Case(
            "nan",
            "FILE:0,0\nnan,1\n"
            if kind == "csv"
            else "[scenario]\nspeed = nan\npoints = [[0,0],[1,1]]\n",
            "reject",
        ),
        Case(
            "inf",
            "FILE:0,0\n1,inf\n"
            if kind == "csv"
            else "[scenario]\nspeed = inf\npoints = [[0,0],[1,1]]\n",
            "reject",
        ),
        Case(
            "wrong shape",
            "FILE:0,0,0\n1,1,1\n"
            if kind == "csv"
            else "FILE:[scenario]\nspeed = 10.0\npoints = [[0,0,0],[1,1,1]]\n",
            "reject",
        ),
        Case(
            "duplicates",
            "FILE:0,0\n0,0\n0,0\n"
            if kind == "csv"
            else "FILE:[scenario]\nspeed = 10.0\npoints = [[0,0],[0,0],[0,0]]\n",
            "either",
        ),
        Case("None", None, "reject"),
        Case("int", 3, "reject"),
    ]


# --------------------------------------------------------------------------------------------
# Entries.


@dataclass(frozen=True)
class Arg:
    """One argument: its valid value and its bad values."""

    valid: Any
    cases: list[Case]
    #: Other spellings of the argument's name that an error may use (a field of it, say).
    aliases: tuple[str, ...] = ()


@dataclass(frozen=True)
class Entry:
    """A public callable: how to reach it and its arguments."""

    name: str
    target: Callable[[], Callable[..., Any]]
    args: dict[str, Arg] = field(default_factory=dict)
    #: A hand-written check of a successful result (e.g. "no NaN out").
    check: Callable[[Any], str | None] | None = None
    #: Pass arguments positionally (in order) instead of by keyword.
    positional: bool = False

    def cases(self) -> Iterator[tuple[str, str, Case]]:
        for arg, spec in self.args.items():
            for case in spec.cases:
                yield f"{self.name}:{arg}:{case.label}", arg, case
        # Every entry: an unknown keyword and too many arguments are TypeErrors.
        if self.name == "cli.main":
            return
        if not self.positional:
            yield f"{self.name}:*:unknown keyword", "*", Case("unknown keyword", None, "reject")
        yield f"{self.name}:*:extra positional", "*", Case("extra positional", None, "reject")

    def call(self, arg: str, case: Case) -> Any:
        kwargs = {k: v.valid for k, v in self.args.items()}
        fn = self.target()
        if arg == "*":
            if case.label == "unknown keyword":
                return fn(**kwargs, no_such_argument=1.0)
            return fn(*kwargs.values(), *([object()] * 30))
        value = case.value
        if case.label == "numpy scalar":
            value = np.float64(1.0 if kwargs[arg] is None else kwargs[arg])
        kwargs[arg] = _materialize(value)
        _LAST_VALUE[:] = [kwargs[arg]]
        if self.positional:
            return fn(*kwargs.values())
        return fn(**kwargs)


#: The value of the last call's mutated argument (a file's path, say).
_LAST_VALUE: list[Any] = []
_TMP = Path(tempfile.gettempdir()) / f"estop-bad-input-{os.getpid()}"
# Removed when the process exits normally (a crashed worker leaves its files behind).
atexit.register(shutil.rmtree, _TMP, ignore_errors=True)


def _materialize(value: Any) -> Any:
    """File-content cases become files; "DIRECTORY" a directory."""
    if isinstance(value, str) and value == "DIRECTORY":
        _TMP.mkdir(parents=True, exist_ok=True)
        return _TMP
    if isinstance(value, str) and value.startswith("FILE:"):
        _TMP.mkdir(parents=True, exist_ok=True)
        path = _TMP / f"case-{abs(hash(value))}.txt"
        path.write_bytes(value[5:].encode("utf-8", "surrogateescape"))
        return path
    if isinstance(value, str) and value.startswith("[scenario]"):
        _TMP.mkdir(parents=True, exist_ok=True)
        path = _TMP / f"case-{abs(hash(value))}.toml"
        path.write_text(value)
        return path
    return value


def _finite(result: Any) -> str | None:
    """Fails a result that carries NaN or infinity (a bad input that slipped through)."""
    values: list[float] = []
    if isinstance(result, float | int):
        values = [float(result)]
    elif isinstance(result, np.ndarray):
        values = result.astype(float).ravel().tolist()
    elif isinstance(result, tuple):
        for r in result:
            message = _finite(r)
            if message:
                return message
    if any(not math.isfinite(v) for v in values):
        return f"returned a non-finite value {result!r}"
    return None


def _command_safe(result: Any) -> str | None:
    """A controller step returns a finite command; from invalid measurements, a fallback."""
    values = [result.steering_angle, result.wheel_torque, result.brake_torque, result.throttle]
    if not all(math.isfinite(v) for v in values):
        return f"non-finite command {values}"
    return None


def _plan() -> estop.Plan:
    return estop.plan_stop(W, 15.0)


def _plant() -> estop.Plant:
    return estop.Plant(speed=10.0)


def _friction_estimator() -> estop.FrictionEstimator:
    e = estop.FrictionEstimator()
    e.update(0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return e


def _finite_estimate(result: Any) -> str | None:
    lower, upper = result["lower"], result["upper"]
    if not math.isfinite(lower) or (upper is not None and not math.isfinite(upper)):
        return f"non-finite interval {result}"
    return None


def _filter() -> estop.LateralVelocityFilter:
    f = estop.LateralVelocityFilter()
    f.update(0.0, 0.0)
    return f


_SIM: list[estop.SimResult] = []
_MC: list[estop.MonteCarloResult] = []


def _sim() -> estop.SimResult:
    if not _SIM:
        _SIM.append(estop.simulate(W, 10.0, noise=False, record_every=50))
    return _SIM[0]


def _mc() -> estop.MonteCarloResult:
    if not _MC:
        _MC.append(estop.monte_carlo(W, 10.0, trials=2, seed=1, traces=True, record_every=50))
    return _MC[0]


V = estop.Vehicle.mkz()
REAL = Arg(1.0, _reals())
SPEED = Arg(15.0, _reals(positive=True))
VEHICLE = Arg(V, _objects("mkz", optional=False))
OPT_VEHICLE = Arg(None, _objects("mkz", optional=True))


def _vehicle_args() -> dict[str, Arg]:
    non_negative = {"cg_height", "front_brake_share"}
    return {
        name: Arg(value, _reals(positive=name not in non_negative)) for name, value in V.as_dict()
    }


def _plant_args(*, with_state: bool) -> dict[str, Arg]:
    args: dict[str, Arg] = {"vehicle": OPT_VEHICLE}
    if with_state:
        args |= {
            "speed": Arg(10.0, _reals()),
            "position": Arg((0.0, 0.0), _pairs(optional=True)),
            "heading": Arg(0.0, _reals()),
            "lateral_velocity": Arg(0.0, _reals()),
            "yaw_rate": Arg(0.0, _reals()),
        }
    # Every setting of the plant is optional: None is the core's default.
    args |= {
        "mu": Arg(None, _optional_reals(positive=True)),
        "brake_efficiency": Arg(None, _optional_reals(positive=True)),
        "tire": Arg("linear", _optional(_choices("linear"))),
        "steering_time_constant": Arg(0.0, _optional_reals()),
        "steering_rate_limit": Arg(1.0, _optional(_unlimited())),
        "steering_delay": Arg(0.0, _optional_reals()),
        "torque_time_constant": Arg(0.0, _optional_reals()),
        "torque_rate_limit": Arg(1e5, _optional(_unlimited())),
        "torque_delay": Arg(0.0, _optional_reals()),
        "max_substep": Arg(0.002, _optional_reals(positive=True)),
    }
    if with_state:
        args |= {
            "kinematic_speed": Arg(0.5, _optional_reals(positive=True)),
            "dynamic_speed": Arg(1.5, _optional_reals(positive=True)),
        }
    return args


def _campaign_plants() -> list[Case]:
    return [
        *_plant_mappings(),
        Case("paper", "paper", "accept"),
        Case("realistic", "realistic", "accept"),
        Case("realistic plant", estop.RealisticPlant(mu_range=(0.9, 1.0)), "accept"),
    ]


def _ranges(*, lo: float = 0.5, hi: float = 1.0) -> list[Case]:
    return [
        Case("nan", (math.nan, hi), "reject"),
        Case("inf", (lo, math.inf), "reject"),
        Case("reversed", (hi, lo), "reject"),
        Case("negative", (-1.0, hi), "reject"),
        Case("1e308", (lo, 1e308), "reject"),
        Case("three", (lo, hi, hi), "reject"),
        Case("scalar", lo, "reject"),
        Case("str", "ab", "reject"),
        Case("list", [lo, hi], "accept"),
        Case("None", None, "accept"),
    ]


def _scenario_args(*, monte_carlo: bool) -> dict[str, Arg]:
    args = {
        "waypoints": Arg(W, _points(W)),
        "speed": Arg(10.0, _reals(positive=True)),
        "profile": Arg("constant", _optional(_choices("constant"))),
        "mu": Arg(1.0, _friction()),
        "vehicle": OPT_VEHICLE,
        "plant": Arg(None, _campaign_plants() if monte_carlo else _plant_mappings()),
        "seed": Arg(0, _ints(big=2**64)),
        "noise": Arg(False, [*_noise(), Case("None", None, "accept")]),
        "control_rate": Arg(500.0, _optional_reals(positive=True)),
        "timeout": Arg(5.0, _optional_reals(positive=True)),
        "record_every": Arg(
            50,
            _optional(
                [Case(c.label, c.value, "either") if c.label == "absurd" else c for c in _ints()]
            ),
        ),
        "path_tolerance": Arg(0.3, _optional_reals(positive=True)),
        "law": Arg("lqr", _optional(_choices("lag_lqr"))),
        "loop": Arg("core", _optional(_choices("gateway"))),
        # The gateway loop's options without the gateway loop.
        "gateway_config": Arg(
            None, [Case("core loop", "", "reject"), Case("None", None, "accept")]
        ),
        "fault": Arg(None, [Case("core loop", "silence", "reject"), Case("None", None, "accept")]),
        "fault_duration": Arg(
            None, [Case("core loop", 0.5, "reject"), Case("None", None, "accept")]
        ),
    }
    if monte_carlo:
        args["seed"] = Arg(0, [c for c in _ints(big=2**64) if c.label != "absurd"])
        args |= {
            "trials": Arg(2, _trials()),
            "traces": Arg(False, _bools()),
            "threads": Arg(1, [c for c in _ints(big=10**6) if c.label != "None"]),
            "worst": Arg(1, _optional(_ints(big=10**9))),
            "sample_traces": Arg(1, _optional(_ints(big=10**9))),
            "chunk": Arg(
                None,
                [
                    Case("zero", 0, "reject"),
                    Case("negative", -1, "reject"),
                    Case("float", 1.5, "reject"),
                    Case("str", "3", "reject"),
                    Case("huge", 2**64, "accept"),  # one chunk
                    Case("one", 1, "accept"),
                    Case("None", None, "accept"),
                ],
            ),
            "executor": Arg(None, _objects("executor", optional=True)),
        }
    else:
        args["trial"] = Arg(None, _optional([c for c in _ints() if c.label != "absurd"]))
    return args


def _gateway_loop_args(*, monte_carlo: bool) -> dict[str, Arg]:
    """The gateway loop's own options (the rest as :func:`_scenario_args` checks them)."""
    args = {
        "waypoints": Arg(W, []),
        "speed": Arg(10.0, []),
        "loop": Arg("gateway", []),
        "noise": Arg(False, []),
        "gateway_config": Arg("", _optional(_configs())),
        # (None is the silence, which takes no fault_duration: that error names the duration.)
        "fault": Arg("nonsense", [c for c in _choices("nonsense") if c.label != "None"]),
        "fault_duration": Arg(
            0.2, [c for c in _optional_reals(positive=True) if c.label != "None"]
        ),
        "control_rate": Arg(None, [Case("any", 500.0, "reject")]),
    }
    if monte_carlo:
        args["trials"] = Arg(2, [])
    return args


def _cli(argv: list[str]) -> Case:
    return Case(" ".join(argv), argv, "reject")


CLI_CASES = [
    _cli(["simulate", "--speed", "10", "--loop", "bogus", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--fault", "silence", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--loop", "gateway", "--fault", "bogus", "--out", "OUT"]),
    _cli(
        [
            "simulate",
            "--speed",
            "10",
            "--loop",
            "gateway",
            "--gateway-config",
            "/nonexistent.toml",
            "--out",
            "OUT",
        ]
    ),
    _cli(
        [
            "simulate",
            "--speed",
            "10",
            "--loop",
            "gateway",
            "--fault",
            "nonsense",
            "--fault-duration",
            "nan",
            "--out",
            "OUT",
        ]
    ),
    _cli(["simulate", "--speed", "nan", "--out", "OUT"]),
    _cli(["simulate", "--speed", "inf", "--out", "OUT"]),
    _cli(["simulate", "--speed", "-3", "--out", "OUT"]),
    _cli(["simulate", "--speed", "1e308", "--out", "OUT"]),
    _cli(["simulate", "--speed", "fast", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--mu", "nan", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--mu", "0", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--seed", "-1", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--profile", "wild", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--waypoints", "/nonexistent.csv", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--scenario", "/nonexistent.toml", "--out", "OUT"]),
    _cli(["simulate", "--out", "OUT"]),
    _cli(["monte-carlo", "--speed", "10", "--trials", "-5", "--out", "OUT"]),
    _cli(["monte-carlo", "--speed", "10", "--trials", "1000000000000", "--out", "OUT"]),
    _cli(["monte-carlo", "--speed", "10", "--trials", "2", "--chunk", "0", "--out", "OUT"]),
    _cli(["monte-carlo", "--speed", "10", "--trials", "2", "--threads", "-1", "--out", "OUT"]),
    _cli(["monte-carlo", "--speed", "10", "--trials", "2", "--threads", "100000", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--mu-range", "0", "1", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--mu-range", "1", "0.5", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--mu-range", "nan", "1", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--brake-efficiency-spread", "-1", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--speed-range", "-5", "10", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--worst", "-1", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--plant", "wet", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--trial", "1", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--trial", "a:b", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--trial", "-1:3", "--out", "OUT"]),
    _cli(["monte-carlo", "--method", "importance", "--out", "OUT"]),
    _cli(["monte-carlo", "--method", "subset", "--target-cov", "0", "--out", "OUT"]),
    _cli(["monte-carlo", "--method", "subset", "--target-cov", "nan", "--out", "OUT"]),
    _cli(["monte-carlo", "--method", "subset", "--max-simulations", "10", "--out", "OUT"]),
    _cli(["monte-carlo", "--method", "crude", "--max-simulations", "-1", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--u", "/nonexistent.json", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--u", "FILE:0,0,0", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--u", "FILE:nan", "--out", "OUT"]),
    _cli(["falsify", "--radius", "0", "--out", "OUT"]),
    _cli(["falsify", "--radius", "100", "--out", "OUT"]),
    _cli(["falsify", "--budget", "1", "--out", "OUT"]),
    _cli(["plan", "--speeds", "nan", "--out", "OUT"]),
    _cli(["plan", "--speeds", "-1", "--out", "OUT"]),
    _cli(["plan", "--mu", "inf", "--out", "OUT"]),
    _cli(["report", "--trials", "-1", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--max-lateral-error", "nan", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--max-utilization", "0", "--out", "OUT"]),
    _cli(["monte-carlo", "--trials", "2", "--max-stop-error", "-1", "--out", "OUT"]),
    _cli(["monitor", "--interface", "no-such-interface", "--channel", "x", "--count", "1"]),
    _cli(["monitor", "--interface", "virtual", "--channel", "x", "--count", "0"]),
    _cli(["monitor", "--interface", "virtual"]),
    _cli(["simulate", "--path", "/nonexistent.mcap", "--out", "OUT"]),
    _cli(["simulate", "--path", "/nonexistent.mcap:/planning@x", "--out", "OUT"]),
    _cli(["simulate", "--speed", "10", "--format", "mdf", "--out", "OUT"]),
    _cli(["replay", "/nonexistent.blf", "--config", "/nonexistent.toml", "--out", "OUT"]),
    _cli(["frobnicate"]),
    _cli([]),
]


def _safe_path_points() -> list[Case]:
    """A SafePath's points: like waypoints, but repeated points are the autonomy's business
    (the codec carries them), at most 255 points within ±8388.607 m."""
    lenient = {"duplicate", "all duplicates", "reversed", "int"}
    cases = [
        Case(c.label, c.value, "either") if c.label in lenient else c
        for c in _points(W, huge=False)
    ]
    return [
        *cases,
        Case("256 points", np.zeros((256, 2)), "reject"),
        Case("beyond the range", W + 9000.0, "reject"),
    ]


def _payloads() -> list[Case]:
    return [
        Case("empty", b"", "reject"),
        Case("7 bytes", bytes(7), "reject"),
        Case("9 bytes", bytes(9), "reject"),
        Case("STATE 3", bytes([3, 0, 0, 0, 0, 0, 0, 0]), "reject"),
        Case("CAUSE 15", bytes([0xF0, 0, 0, 0, 0, 0, 0, 0]), "reject"),
        Case("str", "00" * 8, "reject"),
        Case("int", 0, "reject"),
        Case("None", None, "reject"),
        Case("bytearray", bytearray(8), "accept"),
        Case("list", [0] * 8, "reject"),
    ]


def _times() -> list[Case]:
    """A supervisor time, s: finite, >= 0, at most 1e9."""
    return [*_reals(), Case("negative", -0.5, "reject"), Case("zero", 0.0, "accept")]


def _configs() -> list[Case]:
    """The gateway's TOML (text, or the path of a .toml file)."""
    return [
        Case("empty", "", "accept"),
        Case("unknown key", "[timming]\n", "reject"),
        Case("invalid value", '[planning]\nprofile = "aggressive"\n', "reject"),
        Case("negative", "[timing]\ncommand_timeout_s = -5.0\n", "reject"),
        Case("not TOML", "[timing\n", "reject"),
        Case("missing file", "/nonexistent/gateway.toml", "reject"),
        Case("int", 3, "reject"),
        Case("None", None, "reject"),
        Case("bytes", b"", "reject"),
    ]


def _frame_data() -> list[Case]:
    return [
        Case("9 bytes", bytes(9), "reject"),
        Case("empty", b"", "accept"),
        Case("str", "01", "reject"),
        Case("int", 1, "reject"),
        Case("None", None, "reject"),
        Case("list", [1], "either"),
        Case("bytearray", bytearray(1), "either"),
    ]


def _valid_log() -> Path:
    """A small gateway candump log (no journal beside it)."""
    _TMP.mkdir(parents=True, exist_ok=True)
    path = _TMP / "valid.candump.log"
    path.write_text("(1.000000) autonomy-rx 123#01\n(1.000000) vehicle-tx 123#01\n")
    return path


def _logs() -> list[Case]:
    """A CAN log: the gateway's candump log or any python-can format."""
    return [
        Case("missing", _TMP / "missing.log", "reject"),
        Case("directory", "DIRECTORY", "reject"),
        Case("empty file", "FILE:", "reject"),
        Case("binary", "FILE:\x00\xff\xfe garbage \x00", "reject"),
        Case("not a log", "FILE:0,0\n1,1\n", "reject"),
        Case("bad line", "FILE:(1.000000) autonomy-rx 123#01\nnonsense\n", "reject"),
        Case("unknown channel", "FILE:(1.000000) chassis 123#01\n", "reject"),
        Case("None", None, "reject"),
        Case("int", 3, "reject"),
    ]


def _journals(*, optional: bool = True) -> list[Case]:
    return [
        Case("missing", _TMP / "missing.journal", "reject"),
        Case("empty file", "FILE:", "reject"),
        Case("no start", "FILE:12 0 tick\n", "reject"),
        Case("bad call", "FILE:start 1\n12 0 jump\n", "reject"),
        Case("bad number", "FILE:start 1\nx 0 tick\n", "reject"),
        Case("int", 3, "reject"),
        Case("None", None, "accept" if optional else "reject"),
    ]


def _bus_map_texts() -> list[Case]:
    return [
        Case("no pair", "autonomy", "reject"),
        Case("unknown bus", "1=chassis,2=vehicle", "reject"),
        Case("a bus twice", "1=autonomy,2=autonomy", "reject"),
        Case("empty channel", "=autonomy", "reject"),
        Case("int", 3, "reject"),
        Case("None", None, "reject"),
        Case("ignore", "1=autonomy,2=vehicle,3=ignore", "accept"),
    ]


def _bus_maps() -> list[Case]:
    return [
        *[c for c in _bus_map_texts() if c.label not in ("None", "ignore")],
        Case("dict", {"1": "autonomy", "2": "vehicle"}, "either"),
        Case("dict with a bad bus", {"1": "chassis"}, "reject"),
        Case("list", ["1=autonomy"], "reject"),
    ]


def _valid_bag() -> Path:
    """A small MCAP recording (rosbags' writer) with a nav_msgs path at 1.5 s."""
    from tests import bags

    directory = _TMP / "bag"
    if not directory.exists():
        _TMP.mkdir(parents=True, exist_ok=True)
        store = estop.ros._typestore()
        t = bags.START_NS + 1_500_000_000
        path = bags.nav_path(store, np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 1.0]]), t)
        header = store.types["std_msgs/msg/String"](data="start")
        bags.write_bag(
            directory,
            [
                ("/start", "std_msgs/msg/String", bags.START_NS, header),
                ("/planning/path", estop.ros.PATH, t, path),
            ],
        )
    (storage,) = directory.glob("*.mcap")
    return storage


def _valid_csv() -> Path:
    """A small waypoint CSV."""
    _TMP.mkdir(parents=True, exist_ok=True)
    path = _TMP / "valid.csv"
    path.write_text("0,0\n10,0\n20,1\n")
    return path


def _signal_values() -> list[Case]:
    return [
        Case("missing", {}, "reject"),
        Case("unknown signal", {"TOKEN": 1, "PIN": 2}, "reject"),
        Case("nan", {"TOKEN": math.nan}, "reject"),
        Case("inf", {"TOKEN": math.inf}, "reject"),
        Case("negative", {"TOKEN": -1}, "reject"),
        Case("too big", {"TOKEN": 2**32}, "reject"),
        Case("str", {"TOKEN": "1"}, "reject"),
        Case("bool", {"TOKEN": True}, "reject"),
        Case("None", None, "reject"),
        Case("list", [1], "reject"),
        Case("numpy", {"TOKEN": np.uint32(7)}, "accept"),
    ]


# --------------------------------------------------------------------------------------------
# Rare-event estimation (estop.reliability).

#: The realistic campaign's input space at the catalogue's speed (its dimension d).
D_REAL = len(estop.campaign_inputs(W, 10.0, plant="realistic", law="lqr"))


def _point_plants() -> list[Case]:
    """A campaign's plants for a call that also takes a point u of the realistic plant's
    dimension: a valid plant with another input space (the paper's) may reject u instead."""
    out = []
    for c in _campaign_plants():
        if c.expect == "accept":
            d = len(estop.campaign_inputs(W, 10.0, plant=c.value, law="lqr"))
            if d != D_REAL:
                c = Case(c.label, c.value, "either")
        out.append(c)
    return out


def _points_u(*, single: bool) -> list[Case]:
    """Points of the input space: one of d (single) or rows of d."""
    d = D_REAL
    ok = np.zeros(d) if single else np.zeros((2, d))
    nan = ok.copy()
    nan.flat[3] = math.nan
    inf = ok.copy()
    inf.flat[-1] = -math.inf
    cases = [
        Case("nan", nan, "reject"),
        Case("inf", inf, "reject"),
        Case("short", np.zeros(d - 1), "reject"),
        Case("long", np.zeros(d + 1), "reject"),
        Case("wide rows", np.zeros((2, d + 1)), "reject"),
        Case("3-D", np.zeros((1, 2, d)), "reject"),
        Case("scalar", 0.0, "reject"),
        Case("None", None, "reject"),
        Case("str", "0", "reject"),
        Case("strings", ["a"] * d, "reject"),
        Case("complex", ok + 1j, "reject"),
        Case("list", ok.tolist(), "accept"),
        Case("int", np.zeros(d, dtype=np.int64), "accept"),
        # Far tails: each input at the end of its range (a truncated Gaussian's floor).
        Case("8 sigma", np.full(d, 8.0), "either"),
        Case("-8 sigma", np.full(d, -8.0), "either"),
        Case("40 sigma", np.full(d, 40.0), "reject"),
        Case("1e308", np.full(d, 1e308), "reject"),
    ]
    if single:
        cases.append(Case("rows", np.zeros((2, d)), "reject"))
    else:
        cases += [
            Case("empty", np.zeros((0, d)), "reject"),
            Case("one point", np.zeros(d), "accept"),
        ]
    return cases


def _point_args(*, single: bool) -> dict[str, Arg]:
    """The arguments of run_trial_at and simulate_at: a campaign and a point of it."""
    args = _scenario_args(monte_carlo=False)
    del args["trial"]
    # A point of a campaign is a point of the core loop's inputs.
    for name in ("loop", "gateway_config", "fault", "fault_duration"):
        del args[name]
    if not single:
        del args["record_every"]
    args["u"] = Arg(np.zeros(D_REAL) if single else np.zeros((2, D_REAL)), _points_u(single=single))
    args["plant"] = Arg("realistic", _point_plants(), aliases=("u",))
    args["seed"] = Arg(0, [c for c in _ints(big=2**64) if c.label != "absurd"])
    if not single:
        args["threads"] = Arg(1, _optional([c for c in _ints(big=10**6)]))
    return args


def _estimator_args() -> dict[str, Arg]:
    """failure_probability's and worst_case's shared arguments on a small realistic campaign
    (a few LQR runs at 10 m/s per call)."""
    return {
        "waypoints": Arg(W, _points(W, huge=False)),
        "speed": Arg(10.0, _reals(positive=True)),
        "plant": Arg("realistic", _campaign_plants()),
        "law": Arg("lqr", _optional(_choices("lag_lqr"))),
        "profile": Arg("constant", _optional(_choices("constant"))),
        "mu": Arg(None, _friction()),
        "vehicle": OPT_VEHICLE,
        "noise": Arg(None, [*_noise(), Case("None", None, "accept")]),
        "control_rate": Arg(500.0, _optional_reals(positive=True)),
        "timeout": Arg(5.0, _optional_reals(positive=True)),
        "path_tolerance": Arg(0.3, _optional_reals(positive=True)),
        "threads": Arg(1, _optional([c for c in _ints(big=10**6)])),
        "chunk": Arg(
            None,
            [
                Case("zero", 0, "reject"),
                Case("negative", -1, "reject"),
                Case("float", 1.5, "reject"),
                Case("str", "3", "reject"),
                Case("one", 1, "accept"),
                Case("None", None, "accept"),
            ],
        ),
        "executor": Arg(None, _objects("executor", optional=True)),
        # A limit state or a dimension beside a campaign: one or the other.
        "limit_state": Arg(
            None,
            [
                Case("with a campaign", lambda u: np.ones(len(u)), "reject"),
                Case("int", 3, "reject"),
                Case("None", None, "accept"),
            ],
        ),
        "dimension": Arg(
            None, [Case("with a campaign", D_REAL, "reject"), Case("None", None, "accept")]
        ),
    }


def _failure_probability_args() -> dict[str, Arg]:
    return {
        **_estimator_args(),
        "method": Arg("crude", _choices("crude")),
        "target_cov": Arg(0.5, _reals(positive=True)),
        "max_simulations": Arg(4, [*_ints(big=10**12), Case("fewer than one level", 1, "reject")]),
        "samples_per_level": Arg(
            2,
            [
                *_optional([c for c in _ints(big=10**12) if c.label != "absurd"]),
                Case("zero", 0, "reject"),
                Case("more than the budget", 5, "reject"),
            ],
            aliases=("max_simulations",),
        ),
        "seed": Arg(0, [c for c in _ints(big=2**64) if c.label != "absurd"]),
        "p0": Arg(0.1, [*_reals(positive=True), Case("above a half", 0.9, "reject")]),
        "chain": Arg("acs", _choices("acs")),
        "components": Arg(None, _optional(_ints())),
    }


def _worst_case_args() -> dict[str, Arg]:
    return {
        **_estimator_args(),
        "radius": Arg(3.0, _reals(positive=True)),
        "budget": Arg(4, [*_ints(big=10**12), Case("one", 1, "reject"), Case("zero", 0, "reject")]),
        "seed": Arg(0, [c for c in _ints(big=2**64) if c.label not in ("absurd",)]),
        "population": Arg(None, _optional([*_ints(), Case("zero", 0, "reject")])),
    }


def _fp() -> Any:
    return estop.failure_probability(
        limit_state=lambda u: 3.0 - u.sum(axis=1), dimension=2, method="subset", seed=1
    )


def _wc() -> Any:
    return estop.worst_case(
        limit_state=lambda u: 3.0 - u.sum(axis=1), dimension=2, budget=40, seed=1
    )


#: What `_run_cli` writes on stderr when a rejected command line left its --out behind.
_CREATED_OUT = "catalogue: --out was created"


def _run_cli(argv: list[str]) -> int:
    out = _TMP / "cli-out"
    shutil.rmtree(out, ignore_errors=True)
    # "FILE:..." arguments become files with that content.
    argv = [str(out) if a == "OUT" else str(_materialize(a)) for a in argv]
    try:
        return estop.cli.main(argv)
    except SystemExit as e:
        return int(e.code or 0)
    finally:
        if out.exists():
            print(_CREATED_OUT, file=sys.stderr)


ENTRIES: list[Entry] = [
    # Planning.
    Entry(
        "constant_acceleration",
        lambda: estop.constant_acceleration,
        {
            "speed": SPEED,
            "distance": Arg(50.0, _reals(positive=True)),
            "final_speed": Arg(0.0, _reals()),
        },
        check=_finite,
    ),
    Entry(
        "arrival_times",
        lambda: estop.arrival_times,
        {"waypoints": Arg(W, _points(W)), "speed": SPEED, "acceleration": Arg(-1.0, _reals())},
        check=_finite,
    ),
    Entry(
        "min_jerk",
        lambda: estop.min_jerk,
        {
            "waypoints": Arg(W, _points(W, huge=False)),
            "knot_times": Arg(T, _knot_times(T)),
            "start_velocity": Arg((15.0, 0.0), _pairs()),
            "start_acceleration": Arg(None, _pairs(optional=True)),
            "end_velocity": Arg(None, _pairs(optional=True)),
            "end_acceleration": Arg(None, _pairs(optional=True)),
            "solver": Arg("banded", _choices("banded")),
        },
    ),
    Entry(
        "cubic_spline",
        lambda: estop.cubic_spline,
        {"waypoints": Arg(W, _points(W, huge=False)), "knot_times": Arg(T, _knot_times(T))},
    ),
    Entry(
        "plan_stop",
        lambda: estop.plan_stop,
        {
            "waypoints": Arg(W, _points(W)),
            "speed": SPEED,
            "heading": Arg(None, _optional_reals(bounded=False)),
            "acceleration": Arg(0.0, _reals()),
            # The optimal profile: its programs see every bad waypoint set, speed and vehicle.
            "profile": Arg("optimal", _choices("optimal")),
            "mu": Arg(1.0, _friction()),
            "vehicle": OPT_VEHICLE,
            "solver": Arg("banded", _choices("banded")),
            "margin": Arg(0.9, _reals(positive=True)),
        },
    ),
    Entry(
        "utilization_bound",
        lambda: estop.utilization_bound,
        {
            "waypoints": Arg(W, _points(W)),
            "speed": SPEED,
            "mu": Arg(1.0, _friction()),
            "vehicle": OPT_VEHICLE,
        },
    ),
    Entry(
        "max_entry_speed",
        lambda: estop.max_entry_speed,
        {
            "waypoints": Arg(W, _points(W)),
            "mu": Arg(1.0, _friction()),
            "vehicle": OPT_VEHICLE,
            "profile": Arg(None, [c for c in _choices("optimal") if c.label != "None"]),
        },
    ),
    Entry(
        "axle_utilization",
        lambda: estop.axle_utilization,
        {
            "fx": Arg(1000.0, _reals()),
            "fy": Arg(1000.0, _reals()),
            "fz": Arg(8000.0, _reals(positive=True)),
            "mu": Arg(1.0, _reals(positive=True)),
        },
        check=_finite,
    ),
    Entry(
        "static_axle_utilization",
        lambda: estop.static_axle_utilization,
        {
            "vehicle": VEHICLE,
            "longitudinal": Arg(-3.0, _reals()),
            "lateral": Arg(2.0, _reals()),
            "mu": Arg(1.0, _reals(positive=True)),
        },
        check=_finite,
    ),
    Entry(
        "loaded_axle_utilization",
        lambda: estop.loaded_axle_utilization,
        {
            "vehicle": VEHICLE,
            "longitudinal": Arg(-3.0, _reals()),
            "lateral": Arg(2.0, _reals()),
            "mu": Arg(1.0, _reals(positive=True)),
        },
        check=_finite,
    ),
    Entry(
        "Trajectory.sample", lambda: _plan().trajectory.sample, {"t": Arg([0.0], _sample_times())}
    ),
    Entry(
        "Trajectory.lateral_acceleration",
        lambda: _plan().trajectory.lateral_acceleration,
        {"t": Arg([0.0], _sample_times())},
        check=_finite,
    ),
    Entry(
        "Trajectory.tangential_acceleration",
        lambda: _plan().trajectory.tangential_acceleration,
        {"t": Arg([0.0], _sample_times())},
        check=_finite,
    ),
    Entry(
        "Trajectory.curvature",
        lambda: _plan().trajectory.curvature,
        {"t": Arg([0.0], _sample_times())},
        check=_finite,
    ),
    Entry(
        "Trajectory.speed",
        lambda: _plan().trajectory.speed,
        {"t": Arg([0.0], _sample_times())},
        check=_finite,
    ),
    Entry(
        "Trajectory.arc_length",
        lambda: _plan().trajectory.arc_length,
        {"t": Arg([0.0], _sample_times())},
        check=_finite,
    ),
    Entry(
        "Plan.friction_utilization",
        lambda: _plan().friction_utilization,
        {"t": Arg([0.0], _sample_times())},
        check=_finite,
    ),
    Entry(
        "Plan.axle_utilization",
        lambda: _plan().axle_utilization,
        {
            "t": Arg([0.0], _sample_times()),
            "load_transfer": Arg(
                False, [Case("str", "yes", "reject"), Case("list", [True], "reject")]
            ),
        },
        check=_finite,
    ),
    # Vehicle.
    Entry("Vehicle", lambda: estop.Vehicle, _vehicle_args()),
    Entry("Vehicle.mkz", lambda: estop.Vehicle.mkz),
    Entry("Vehicle.paper", lambda: estop.Vehicle.paper),
    Entry("Vehicle.as_dict", lambda: V.as_dict),
    # Control.
    Entry(
        "path_model",
        lambda: estop.path_model,
        {"vehicle": VEHICLE, "speed": SPEED},
        check=_finite,
    ),
    Entry(
        "lqr_gain",
        lambda: estop.lqr_gain,
        {
            "vehicle": VEHICLE,
            "speed": SPEED,
            "q": Arg(None, _matrix(4, 4, optional=True)),
            "r": Arg(None, _matrix(1, 1, optional=True)),
        },
        check=_finite,
    ),
    Entry(
        "lag_lqr_gain",
        lambda: estop.lag_lqr_gain,
        {
            "vehicle": VEHICLE,
            "speed": SPEED,
            "steering_time_constant": Arg(0.05, _reals()),
            "steering_delay": Arg(0.02, _reals()),
            "q": Arg(
                None,
                [c for c in _vector(6) if c.label not in ("None", "list")]
                + [
                    Case("None", None, "accept"),
                    Case("list", [30.0, 0.0, 1.0, 1.0, 0.0, 1.0], "accept"),
                    Case("negative", [30.0, 0.0, -1.0, 1.0, 0.0, 1.0], "reject"),
                ],
            ),
            "r": Arg(None, _optional_reals(positive=True)),
        },
        check=_finite,
    ),
    Entry(
        "steering_feedforward",
        lambda: estop.steering_feedforward,
        {
            "vehicle": VEHICLE,
            "speed": Arg(
                15.0,
                [
                    Case(c.label, c.value, "accept") if c.label == "zero" else c
                    for c in _reals(positive=True)
                ],
            ),
            "curvature": Arg(0.01, _reals()),
            "k3": Arg(0.5, _reals()),
        },
        check=_finite,
    ),
    Entry("default_lqr_weights", lambda: estop.default_lqr_weights),
    Entry(
        "GainSchedule",
        lambda: estop.GainSchedule,
        {
            "vehicle": OPT_VEHICLE,
            "speeds": Arg(
                None,
                [
                    *(
                        c
                        for c in _knot_times(np.linspace(1.0, 30.0, 8))
                        if c.label not in ("short", "long", "None")
                    ),
                    Case("None", None, "accept"),
                    Case("negative", [-1.0, 1.0], "reject"),
                ],
            ),
            "q": Arg(None, _matrix(4, 4, optional=True)),
            "r": Arg(None, _matrix(1, 1, optional=True)),
        },
    ),
    Entry(
        "GainSchedule.gain",
        lambda: estop.GainSchedule().gain,
        {
            "speed": Arg(
                10.0,
                [
                    Case(c.label, c.value, "either") if c.label in ("inf", "-inf") else c
                    for c in _reals(bounded=False)
                ],
            )
        },
        check=_finite,
    ),
    Entry(
        "Controller",
        lambda: estop.Controller,
        {
            "trajectory": Arg(_plan(), _objects("plan", optional=False)),
            "vehicle": OPT_VEHICLE,
            "schedule": Arg(None, _objects("schedule", optional=True)),
            "kp": Arg(None, _optional_reals()),
            "ki": Arg(None, _optional_reals()),
            "kd": Arg(None, _optional_reals()),
            "fallback_deceleration": Arg(None, _optional_reals(positive=True)),
            "steering_hold_speed": Arg(None, _optional_reals()),
            "use_filtered_heading": Arg(True, _bools()),
            "law": Arg("mpc", _choices("mpc")),
            "mu": Arg(1.0, _reals(positive=True)),
        },
    ),
    Entry(
        "Controller.step",
        lambda: estop.Controller(_plan()).step,
        {
            # Measurements are sensor readings: an invalid one gives a safe fallback command,
            # never an exception mid-stop; the time is the caller's and must be valid.
            "t": Arg(
                0.0,
                [
                    Case(c.label, c.value, "either")
                    if c.label in ("nan", "inf", "-inf", "numpy nan", "1e308", "-1e308")
                    else c
                    for c in _reals()
                ],
            ),
            "position": Arg(
                (0.0, 0.0),
                [
                    *(
                        c
                        if c.label in ("three", "one", "2-D", "scalar", "str", "strings", "None")
                        else Case(c.label, c.value, "either")
                        for c in _pairs()
                    )
                ],
            ),
            "heading": Arg(
                0.0,
                [
                    Case(
                        c.label,
                        c.value,
                        "either"
                        if c.expect == "reject"
                        and c.label in ("nan", "inf", "-inf", "numpy nan", "1e308", "-1e308")
                        else c.expect,
                    )
                    for c in _reals()
                ],
            ),
            "yaw_rate": Arg(
                0.0,
                [
                    Case(
                        c.label,
                        c.value,
                        "either"
                        if c.label in ("nan", "inf", "-inf", "numpy nan", "1e308", "-1e308")
                        else c.expect,
                    )
                    for c in _reals()
                ],
            ),
            "speed": Arg(
                15.0,
                [
                    Case(
                        c.label,
                        c.value,
                        "either"
                        if c.label in ("nan", "inf", "-inf", "numpy nan", "1e308", "-1e308")
                        else c.expect,
                    )
                    for c in _reals()
                ],
            ),
            "steering_angle": Arg(
                0.0,
                [
                    Case(
                        c.label,
                        c.value,
                        "either"
                        if c.label in ("nan", "inf", "-inf", "numpy nan", "1e308", "-1e308")
                        else c.expect,
                    )
                    for c in _reals()
                ],
            ),
        },
        check=_command_safe,
    ),
    Entry(
        "Controller.replace_trajectory",
        lambda: estop.Controller(_plan()).replace_trajectory,
        {"trajectory": Arg(_plan(), _objects("plan", optional=False))},
    ),
    # Estimation.
    Entry(
        "LateralVelocityFilter",
        lambda: estop.LateralVelocityFilter,
        {
            "vehicle": OPT_VEHICLE,
            "lateral_acceleration_noise": Arg(0.5, _reals(positive=True)),
            "yaw_acceleration_noise": Arg(0.2, _reals(positive=True)),
            "yaw_noise": Arg(0.004, _reals(positive=True)),
            "yaw_rate_noise": Arg(0.000192, _reals(positive=True)),
            "min_model_speed": Arg(1.0, _reals(positive=True)),
            "initial_lateral_velocity_std": Arg(0.5, _reals(positive=True)),
        },
    ),
    Entry(
        "LateralVelocityFilter.predict",
        lambda: _filter().predict,
        {
            "dt": Arg(
                0.002,
                [
                    Case(c.label, c.value, "either") if c.label == "zero" else c
                    for c in _reals(positive=True)
                ],
            ),
            "speed": Arg(10.0, _reals()),
            "steering_angle": Arg(0.0, _reals()),
        },
    ),
    Entry(
        "LateralVelocityFilter.update",
        lambda: _filter().update,
        {"yaw": Arg(0.0, _reals(bounded=False)), "yaw_rate": Arg(0.0, _reals())},
        check=_finite,
    ),
    Entry(
        "LateralVelocityFilter.reset",
        lambda: _filter().reset,
        {
            "state": Arg(np.zeros(3), _vector(3)),
            "covariance": Arg(
                np.eye(3),
                [
                    *_matrix(3, 3),
                    Case("not symmetric", [[1, 2, 0], [0, 1, 0], [0, 0, 1]], "reject"),
                    Case("negative", -np.eye(3), "reject"),
                ],
            ),
        },
    ),
    Entry(
        "LateralVelocityFilter.discretize",
        lambda: _filter().discretize,
        {
            "speed": Arg(10.0, _reals()),
            "dt": Arg(
                0.002,
                [
                    Case(c.label, c.value, "either") if c.label == "zero" else c
                    for c in _reals(positive=True)
                ],
            ),
        },
        check=_finite,
    ),
    Entry(
        "LateralVelocityFilter.continuous_model",
        lambda: _filter().continuous_model,
        # The model holds its speed inside [min_model_speed, 100] m/s (documented clamp).
        {
            "speed": Arg(
                10.0,
                [
                    Case(c.label, c.value, "either") if c.label in ("1e308", "-1e308") else c
                    for c in _reals()
                ],
            )
        },
        check=_finite,
    ),
    Entry(
        "FrictionEstimator",
        lambda: estop.FrictionEstimator,
        {
            "vehicle": OPT_VEHICLE,
            "cg_uncertainty": Arg(0.6, _reals()),
            "stiffness_uncertainty": Arg(0.3, _reals()),
            "filter_time_constant": Arg(0.05, _reals(bounded=False, positive=True)),
            "evidence_window": Arg(0.1, _reals(bounded=False)),
            "min_speed": Arg(5.0, _reals(bounded=False, positive=True)),
            "estimate_width": Arg(0.2, _reals(bounded=False, positive=True)),
            "min_lateral_utilization": Arg(0.2, _reals(bounded=False)),
            "ratio_uncertainty": Arg(0.03, _reals(bounded=False)),
            "brake_efficiency_uncertainty": Arg(0.1, _reals()),
            "mass_uncertainty": Arg(300.0, _reals(bounded=False)),
            "lateral_velocity": Arg(0.0, _reals(bounded=False)),
        },
    ),
    Entry(
        "FrictionEstimator.update",
        lambda: _friction_estimator().update,
        {
            "time": Arg(
                1.0,
                [
                    Case(c.label, c.value, "either") if c.label == "1e308" else c
                    for c in _reals(bounded=False)
                ],
            ),
            "speed": Arg(10.0, _reals(positive=False)),
            "yaw_rate": Arg(0.1, _reals()),
            "steering_angle": Arg(0.02, _reals()),
            "longitudinal_acceleration": Arg(-3.0, _reals()),
            "lateral_acceleration": Arg(1.0, _reals()),
            "wheel_torque": Arg(-1000.0, _reals()),
        },
        check=_finite_estimate,
    ),
    Entry(
        "FrictionEstimator.run",
        lambda: _friction_estimator().run,
        {
            "time": Arg(
                1.0 + 0.01 * np.arange(5),
                [
                    *(c for c in _series(5) if c.label != "list"),
                    Case("list", [1.0, 1.01, 1.02, 1.03, 1.04], "accept"),
                    Case("not increasing", [1.0, 1.01, 1.01, 1.03, 1.04], "reject"),
                ],
            ),
            "speed": Arg(np.full(5, 10.0), _series(5)),
            "yaw_rate": Arg(np.zeros(5), _series(5)),
            "steering_angle": Arg(np.zeros(5), _series(5)),
            "longitudinal_acceleration": Arg(np.full(5, -3.0), _series(5)),
            "lateral_acceleration": Arg(np.zeros(5), _series(5)),
            "wheel_torque": Arg(np.full(5, -1000.0), _series(5)),
        },
    ),
    # Plant and sensors.
    Entry("Plant", lambda: estop.Plant, _plant_args(with_state=True)),
    Entry(
        "Plant.step",
        lambda: _plant().step,
        {
            "dt": Arg(0.002, _reals(positive=True)),
            "steering": Arg(0.0, _reals(), aliases=("steering_angle",)),
            "wheel_torque": Arg(0.0, _reals()),
        },
    ),
    Entry(
        "Plant.run",
        lambda: _plant().run,
        {
            "dt": Arg(0.002, _reals(positive=True)),
            "steering": Arg(
                np.zeros(4),
                [*_series(4), Case("10^6 steps", np.zeros(HUGE), "either", isolated=True)],
                aliases=("steering_angle",),
            ),
            "wheel_torque": Arg(np.zeros(4), _series(4)),
        },
    ),
    Entry(
        "Sensors",
        lambda: estop.Sensors,
        {
            "seed": Arg(0, _ints(big=2**64)),
            "trial": Arg(0, _ints(big=2**64)),
            "position_noise": Arg(0.0, _optional_reals()),
            "heading_noise": Arg(0.004, _optional_reals()),
            "yaw_rate_noise": Arg(0.000192, _optional_reals()),
            "speed_noise": Arg(0.0, _optional_reals()),
            "steering_noise": Arg(0.0, _optional_reals()),
            "acceleration_noise": Arg(0.05, _optional_reals()),
        },
    ),
    Entry(
        "Sensors.measure",
        lambda: estop.Sensors(0).measure,
        {"plant": Arg(estop.Plant(speed=5.0), _objects("plant", optional=False))},
    ),
    Entry(
        "Sensors.measure_acceleration",
        lambda: estop.Sensors(0).measure_acceleration,
        {"plant": Arg(estop.Plant(speed=5.0), _objects("plant", optional=False))},
    ),
    Entry(
        "sample_plant_parameters",
        lambda: estop.sample_plant_parameters,
        {"n": Arg(3, _ints(big=10**12)), "seed": Arg(0, _ints(big=2**64)), "vehicle": OPT_VEHICLE},
    ),
    Entry("PlantSettings", lambda: estop.PlantSettings, _plant_args(with_state=False)),
    Entry(
        "PlantSettings.dbw",
        lambda: estop.PlantSettings.dbw,
        {
            "vehicle": OPT_VEHICLE,
            "mu": Arg(None, _optional_reals(positive=True)),
            "brake_efficiency": Arg(None, _optional_reals(positive=True)),
            "tire": Arg("linear", _optional(_choices("linear"))),
        },
    ),
    Entry(
        "RealisticPlant",
        lambda: estop.RealisticPlant,
        {
            "mu_range": Arg((0.8, 1.0), _ranges()),
            "brake_efficiency": Arg(0.85, _optional_reals(positive=True)),
            "brake_efficiency_spread": Arg(0.05, _optional_reals()),
            "steering_time_constant_range": Arg((0.03, 0.08), _ranges(lo=0.03, hi=0.08)),
            "steering_delay_range": Arg((0.01, 0.04), _ranges(lo=0.01, hi=0.04)),
            "steering_rate_range": Arg((0.8, 1.0), _ranges(lo=0.8, hi=1.0)),
            "torque_time_constant_range": Arg((0.06, 0.15), _ranges(lo=0.06, hi=0.15)),
            "torque_delay_range": Arg((0.01, 0.04), _ranges(lo=0.01, hi=0.04)),
            "noise_scale_range": Arg((0.5, 2.0), _ranges(lo=0.5, hi=2.0)),
            "speed_range": Arg(None, _ranges(lo=10.0, hi=15.0)),
            "trigger_range": Arg(None, _ranges(lo=0.0, hi=10.0)),
            "tire": Arg("fiala", _optional(_choices("fiala"))),
        },
    ),
    Entry("RealisticPlant.as_dict", lambda: estop.RealisticPlant().as_dict),
    Entry(
        "ControlCommand.as_dict",
        lambda: estop.Controller(_plan()).step(0.0, (0, 0), 0, 0, 15, 0).as_dict,
    ),
    # Simulation.
    Entry("simulate", lambda: estop.simulate, _scenario_args(monte_carlo=False)),
    Entry("monte_carlo", lambda: estop.monte_carlo, _scenario_args(monte_carlo=True)),
    Entry("simulate(loop=gateway)", lambda: estop.simulate, _gateway_loop_args(monte_carlo=False)),
    Entry(
        "monte_carlo(loop=gateway)", lambda: estop.monte_carlo, _gateway_loop_args(monte_carlo=True)
    ),
    Entry(
        "trial_chunks",
        lambda: estop.trial_chunks,
        # A chunk larger than the campaign is one chunk.
        {
            "trials": Arg(10, _trials()),
            "size": Arg(
                3,
                [
                    Case(c.label, c.value, "either")
                    if c.label in ("2**64", "2**200", "absurd")
                    else c
                    for c in _ints()
                ],
            ),
        },
    ),
    # Rare-event estimation.
    Entry(
        "campaign_inputs",
        lambda: estop.campaign_inputs,
        {
            k: v
            for k, v in _scenario_args(monte_carlo=True).items()
            if k in ("waypoints", "speed", "profile", "mu", "vehicle", "plant", "noise", "law")
        },
    ),
    Entry("run_trial_at", lambda: estop.run_trial_at, _point_args(single=False)),
    Entry("simulate_at", lambda: estop.simulate_at, _point_args(single=True)),
    Entry("failure_probability", lambda: estop.failure_probability, _failure_probability_args()),
    Entry("worst_case", lambda: estop.worst_case, _worst_case_args()),
    Entry("FailureProbability.as_dict", lambda: _fp().as_dict),
    Entry("FailureProbability.exceedance", lambda: _fp().exceedance),
    Entry("WorstCase.as_dict", lambda: _wc().as_dict),
    Entry("SimResult.columns", lambda: _sim().columns),
    Entry(
        "SimResult.save_csv",
        lambda: _sim().save_csv,
        {
            "path": Arg(
                _TMP / "sim.csv",
                [
                    *_objects("/", optional=False)[1:],
                    Case("missing dir", "/nonexistent/dir/x.csv", "reject"),
                ],
            )
        },
    ),
    Entry(
        "SimResult.save_npz",
        lambda: _sim().save_npz,
        {
            "path": Arg(
                _TMP / "sim.npz",
                [
                    *_objects("/", optional=False)[1:],
                    Case("missing dir", "/nonexistent/dir/x.npz", "reject"),
                ],
            )
        },
    ),
    Entry(
        "MonteCarloResult.trace",
        lambda: _mc().trace,
        {"i": Arg(0, [*_ints(), Case("too big", 2, "reject")])},
    ),
    Entry("MonteCarloResult.traces", lambda: _mc().traces),
    Entry("MonteCarloResult.summary", lambda: _mc().summary),
    Entry(
        "MonteCarloResult.quantiles",
        lambda: _mc().quantiles,
        {
            "metrics": Arg(
                ["max_lateral_error"],
                [Case("unknown", ["nope"], "reject"), Case("empty", [], "accept")],
            ),
            "levels": Arg(
                [0.5],
                [
                    Case("zero", [0.0], "reject"),
                    Case("above 1", [1.5], "reject"),
                    Case("nan", [math.nan], "reject"),
                    Case("str", ["a"], "reject"),
                ],
            ),
            "confidence": Arg(0.9, [*_reals(), Case("one", 1.0, "reject")]),
            "resamples": Arg(
                100, [c for c in _ints(big=10**12) if c.label not in ("2**64", "2**200")]
            ),
            "seed": Arg(0, [c for c in _ints(big=2**64) if c.label not in ("absurd",)]),
        },
    ),
    Entry(
        "MonteCarloResult.failure_probability",
        lambda: _mc().failure_probability,
        {
            "confidence": Arg(0.9, [*_reals(), Case("one", 1.0, "reject")]),
            "lateral_limit": Arg(None, _optional_reals(positive=True)),
            "utilization_limit": Arg(None, _optional_reals(positive=True)),
        },
    ),
    Entry(
        "MonteCarloResult.worst",
        lambda: _mc().worst,
        {
            "metric": Arg("max_lateral_error", _choices("max_lateral_error")),
            "count": Arg(1, [c for c in _ints(big=10**12) if c.label != "absurd"]),
        },
    ),
    Entry(
        "MonteCarloResult.concatenate",
        lambda: estop.MonteCarloResult.concatenate,
        {
            "results": Arg(
                [_mc()],
                [
                    Case("empty", [], "reject"),
                    Case("None", None, "reject"),
                    Case("not results", [1, 2], "reject"),
                    Case("str", "abc", "reject"),
                    Case("mixed", [_mc(), None], "reject"),
                ],
            )
        },
    ),
    # Tail statistics.
    Entry(
        "tails.quantile",
        lambda: estop.tails.quantile,
        {"values": Arg(np.arange(5.0), _samples()), "p": Arg(0.5, _reals(positive=True))},
        check=_finite,
    ),
    Entry(
        "tails.quantile_interval",
        lambda: estop.tails.quantile_interval,
        {
            "values": Arg(np.arange(5.0), _samples()),
            "p": Arg(0.5, [*_reals(positive=True), Case("above 1", 1.5, "reject")]),
            "confidence": Arg(0.9, [*_reals(), Case("one", 1.0, "reject")]),
            "resamples": Arg(10, [c for c in _ints(big=10**12) if c.label != "None"]),
            "seed": Arg(0, [c for c in _ints(big=2**64) if c.label != "absurd"]),
        },
        check=_finite,
    ),
    Entry(
        "tails.tail_table",
        lambda: estop.tails.tail_table,
        {
            "values": Arg(np.arange(5.0), _samples()),
            "levels": Arg([0.5], [Case("zero", [0.0], "reject"), Case("str", "0.5", "reject")]),
            "confidence": Arg(0.9, [*_reals(), Case("one", 1.0, "reject")]),
            "resamples": Arg(10, [c for c in _ints(big=10**12) if c.label != "None"]),
            "seed": Arg(0, [c for c in _ints(big=2**64) if c.label != "absurd"]),
        },
    ),
    Entry(
        "tails.wilson_interval",
        lambda: estop.tails.wilson_interval,
        {
            "failures": Arg(1, [*_ints(big=100), Case("too many", 11, "reject")]),
            "trials": Arg(10, [*_ints(big=10**30), Case("zero", 0, "reject")]),
            "confidence": Arg(0.9, [*_reals(), Case("one", 1.0, "reject")]),
        },
        check=_finite,
    ),
    Entry(
        "tails.clopper_pearson_interval",
        lambda: estop.tails.clopper_pearson_interval,
        {
            "failures": Arg(1, [*_ints(big=100), Case("too many", 11, "reject")]),
            "trials": Arg(10, [*_ints(big=10**30), Case("zero", 0, "reject")]),
            "confidence": Arg(0.9, [*_reals(), Case("one", 1.0, "reject")]),
        },
        check=_finite,
    ),
    Entry(
        "tails.regularized_beta",
        lambda: estop.tails.regularized_beta,
        {
            "x": Arg(0.5, [*_reals(), Case("above 1", 1.5, "reject")]),
            "a": Arg(2.0, _reals(positive=True)),
            "b": Arg(3.0, _reals(positive=True)),
        },
        check=_finite,
    ),
    Entry(
        "tails.beta_quantile",
        lambda: estop.tails.beta_quantile,
        {
            "q": Arg(0.5, [*_reals(), Case("above 1", 1.5, "reject")]),
            "a": Arg(2.0, _reals(positive=True)),
            "b": Arg(3.0, _reals(positive=True)),
        },
        check=_finite,
    ),
    Entry(
        "tails.exceedance",
        lambda: estop.tails.exceedance,
        {"values": Arg(np.arange(5.0), _samples())},
    ),
    # Scenarios, input files, the command line.
    Entry(
        "scenarios.lane_change",
        lambda: estop.scenarios.lane_change,
        {
            "offset": Arg(4.0, _optional_reals()),
            "start": Arg(15.0, _optional_reals()),
            "length": Arg(25.0, _optional_reals(positive=True)),
            "end": Arg(70.0, _optional_reals(positive=True)),
            "spacing": Arg(5.0, [*_optional_reals(positive=True), Case("tiny", 1e-9, "reject")]),
        },
    ),
    Entry(
        "scenarios.straight",
        lambda: estop.scenarios.straight,
        {
            "length": Arg(70.0, _optional_reals(positive=True)),
            "spacing": Arg(5.0, [*_optional_reals(positive=True), Case("tiny", 1e-9, "reject")]),
        },
    ),
    Entry(
        "inputs.load_waypoints",
        lambda: estop.inputs.load_waypoints,
        {"path": Arg(None, _paths("csv"))},
    ),
    Entry(
        "inputs.load_scenario",
        lambda: estop.inputs.load_scenario,
        {"path": Arg(None, _paths("toml"))},
    ),
    Entry("cli.main", lambda: _run_cli, {"argv": Arg([], CLI_CASES)}, positional=True),
    # The autonomy-side CAN client (estop.can).
    Entry(
        "can.safe_path_frames",
        lambda: estop.can.safe_path_frames,
        {
            "points": Arg(W, _safe_path_points()),
            "seq": Arg(0, _ints(big=256)),
            "pose_stamp": Arg(0, _ints(big=256)),
        },
    ),
    Entry(
        "can.trigger_frame",
        lambda: estop.can.trigger_frame,
        {"source": Arg("AUTONOMY", _choices("AUTONOMY")), "reason": Arg(0, _ints(big=256))},
    ),
    Entry("can.reset_frame", lambda: estop.can.reset_frame, {"token": Arg(1, _ints(big=2**32))}),
    Entry(
        "can.decode_status", lambda: estop.can.decode_status, {"data": Arg(bytes(8), _payloads())}
    ),
    Entry(
        "can.encode",
        lambda: estop.can.encode,
        {
            "name": Arg("EstopReset", _choices("EstopReset")),
            "values": Arg({"TOKEN": 1}, _signal_values()),
        },
    ),
    Entry(
        "can.frame_id",
        lambda: estop.can.frame_id,
        {"name": Arg("EstopReset", _choices("EstopReset"))},
    ),
    Entry("can.dbc_path", lambda: estop.can.dbc_path, {}),
    Entry(
        "can.decode",
        lambda: estop.can.decode,
        {"name": Arg("EstopStatus", _choices("EstopStatus")), "data": Arg(bytes(8), _payloads())},
    ),
    Entry(
        "can.decode_frame",
        lambda: estop.can.decode_frame,
        {
            "frame_id": Arg(0x058, _ints(big=2**29)),
            "data": Arg(bytes(8), _payloads()),
            "extended": Arg(False, _bools()),
            "remote": Arg(False, _bools()),
        },
    ),
    # The gateway's supervisor (estop.gateway) and the replay of a CAN log (estop.replay).
    Entry("gateway.Supervisor", lambda: estop.gateway.Supervisor, {"config": Arg("", _configs())}),
    Entry(
        "gateway.Supervisor.handle_frame",
        lambda: estop.gateway.Supervisor("").handle_frame,
        {
            "t": Arg(0.5, _times()),
            "bus": Arg("autonomy", _choices("autonomy")),
            "id": Arg(0x123, _ints(big=2**29)),
            "data": Arg(b"\x01", _frame_data()),
            "extended": Arg(False, _bools()),
            "remote": Arg(False, _bools()),
        },
    ),
    Entry(
        "gateway.Supervisor.handle_tick",
        lambda: estop.gateway.Supervisor("").handle_tick,
        {"t": Arg(0.5, _times())},
    ),
    Entry(
        "gateway.Supervisor.handle_local_trigger",
        lambda: estop.gateway.Supervisor("").handle_local_trigger,
        {"t": Arg(0.5, _times()), "trigger": Arg("signal", _choices("signal"))},
    ),
    Entry(
        "gateway.Supervisor.deliver_plan",
        # No planning job is waiting on a new supervisor: every id is refused, by name.
        lambda: estop.gateway.Supervisor("").deliver_plan,
        {
            "t": Arg(0.5, [c for c in _times() if c.label not in ("numpy scalar", "zero")]),
            "id": Arg(0, [*_ints(), Case("no such job", 7, "reject")]),
        },
    ),
    Entry("gateway.Supervisor.poll_output", lambda: estop.gateway.Supervisor("").poll_output, {}),
    Entry("gateway.Supervisor.poll_timeout", lambda: estop.gateway.Supervisor("").poll_timeout, {}),
    Entry(
        "replay.replay",
        lambda: estop.replay.replay,
        {
            "log": Arg(_valid_log(), _logs()),
            "config": Arg("", [c for c in _configs() if c.label != "empty"]),
            "journal": Arg(None, _journals()),
            "bus_map": Arg(None, _bus_maps()),
        },
    ),
    Entry(
        "replay.read_log",
        lambda: estop.replay.read_log,
        {
            "log": Arg(_valid_log(), _logs()),
            "config_text": Arg("", [Case("int", 3, "reject"), Case("bytes", b"", "reject")]),
            "journal": Arg(None, _journals()),
            "bus_map": Arg(None, _bus_maps()),
        },
    ),
    # Paths from ROS bags (estop.ros, estop.inputs.load_path) and time series (estop.timeseries).
    Entry(
        "inputs.load_path",
        lambda: estop.inputs.load_path,
        {
            "path": Arg(
                _valid_csv(),
                [c for c in _paths("csv") if c.label != "duplicates"]
                + [Case("not a bag", "FILE:not a bag", "reject")],
            ),
            "topic": Arg("/planning/scenario_planning/trajectory", [Case("int", 3, "either")]),
            "at": Arg(None, [Case("nan", math.nan, "either"), Case("str", "1", "either")]),
        },
    ),
    Entry(
        "ros.load_bag_path",
        lambda: estop.ros.load_bag_path,
        {
            "path": Arg(
                _valid_bag(),
                [
                    Case("None", None, "reject"),
                    Case("missing", _TMP / "missing.mcap", "reject"),
                    Case("not a bag", "FILE:not a bag", "reject"),
                ],
            ),
            "topic": Arg(
                "/planning/path",
                [
                    Case("int", 3, "reject"),
                    Case("None", None, "reject"),
                    Case("absent", "/nope", "reject"),
                ],
            ),
            "at": Arg(
                None,
                [
                    Case("None", None, "accept"),
                    Case("at the message", 1.5, "accept"),
                    Case("numpy float", np.float64(2.0), "accept"),
                    Case("before the message", 0.5, "reject"),
                    Case("negative", -1.0, "reject"),
                    Case("nan", math.nan, "reject"),
                    Case("inf", math.inf, "reject"),
                    Case("bool", True, "reject"),
                    Case("str", "1", "reject"),
                ],
            ),
        },
    ),
    Entry(
        "timeseries.check_format",
        lambda: estop.timeseries.check_format,
        {"fmt": Arg("mf4", _choices("mf4"))},
    ),
    Entry(
        "timeseries.write",
        lambda: estop.timeseries.write,
        {
            "path": Arg(_TMP / "series.mf4", [Case("directory", "DIRECTORY", "reject")]),
            "columns": Arg(
                {"t": np.arange(3.0), "x": np.ones(3)},
                [
                    Case("no time", {"x": np.ones(3)}, "reject"),
                    Case("ragged", {"t": np.arange(3.0), "x": np.ones(2)}, "reject"),
                    Case("None", None, "reject"),
                ],
            ),
            "units": Arg({"t": "s", "x": "m"}, [Case("None", None, "reject")]),
            "fmt": Arg("mf4", _choices("mf4")),
            "time": Arg("t", [Case("unknown", "time", "reject")]),
            "start": Arg(None, [Case("str", "2024", "reject")]),
            "comment": Arg("estop", [Case("int", 3, "reject")]),
        },
    ),
    Entry(
        "replay.parse_bus_map",
        lambda: estop.replay.parse_bus_map,
        {"bus_map": Arg("1=autonomy,2=vehicle", _bus_map_texts())},
    ),
    Entry(
        "replay.read_journal",
        lambda: estop.replay.read_journal,
        {"journal": Arg(None, _journals(optional=False))},
    ),
]

#: Public classes whose constructor is internal (results built by the package itself) or that
#: carry no input at all; each is checked to be one of these.
RESULT_CLASSES = {
    "AxleForces",
    "ControlCommand",
    "FailureProbability",
    "FrictionAwareDetails",
    "MonteCarloResult",
    "Plan",
    "PlantState",
    "SimResult",
    "TireForces",
    "Trajectory",
    "TrajectorySample",
    "WorstCase",
}


def public_names() -> list[str]:
    """Every public callable that takes input, as ``name`` or ``Class.method``."""
    names: list[str] = []

    def functions(prefix: str, module: ModuleType) -> None:
        for n in getattr(module, "__all__", None) or [
            k for k in vars(module) if not k.startswith("_")
        ]:
            obj = getattr(module, n)
            # A package's names are defined in its submodules (estop.replay.logs, ...).
            if inspect.isfunction(obj) and obj.__module__.startswith(module.__name__):
                names.append(prefix + n)

    for n in estop.__all__:
        obj = getattr(estop, n)
        if isinstance(obj, type) and issubclass(obj, BaseException):
            continue
        if isinstance(obj, type):
            if n not in RESULT_CLASSES:
                names.append(n)
            for m, raw in vars(obj).items():
                if m.startswith("_"):
                    continue
                if isinstance(raw, property) or type(raw).__name__ == "getset_descriptor":
                    continue
                if callable(raw) or isinstance(raw, staticmethod | classmethod):
                    names.append(f"{n}.{m}")
        elif callable(obj):
            names.append(n)
    functions("scenarios.", estop.scenarios)
    functions("tails.", estop.tails)
    functions("inputs.", estop.inputs)
    functions("can.", estop.can)
    functions("replay.", estop.replay)
    functions("ros.", estop.ros)
    functions("timeseries.", estop.timeseries)
    names.append("gateway.Supervisor")
    for m in vars(estop.gateway.Supervisor):
        raw = vars(estop.gateway.Supervisor)[m]
        if not m.startswith("_") and callable(raw) and type(raw).__name__ != "getset_descriptor":
            names.append(f"gateway.Supervisor.{m}")
    names.append("cli.main")
    return sorted(set(names))


# --------------------------------------------------------------------------------------------
# Running cases.

_PANIC = "PanicException"
#: A case id that aborts the worker.
ABORT = "__abort__"


def run_case(entry: Entry, arg: str, case: Case) -> dict[str, Any]:
    """Runs one case and describes what happened (never raises)."""
    start = time.perf_counter()
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            result = entry.call(arg, case)
    except BaseException as e:  # a panic is a BaseException
        names = [c.__name__ for c in type(e).__mro__]
        # pyo3 names a badly typed argument in a note ("while processing 'speed'").
        notes = getattr(e, "__notes__", [])
        return {
            "outcome": "raised",
            "type": type(e).__name__,
            "mro": names,
            "message": " ".join([str(e), *map(str, notes)]),
            "path": str(_LAST_VALUE[0])
            if _LAST_VALUE and isinstance(_LAST_VALUE[0], Path | str)
            else None,
            "seconds": time.perf_counter() - start,
        }
    problem = entry.check(result) if entry.check is not None else None
    out = {
        "outcome": "returned",
        "seconds": time.perf_counter() - start,
        "problem": problem,
        "stderr": stderr.getvalue()[-2000:],
    }
    if entry.name == "cli.main":
        out["exit_code"] = result
    return out


def all_cases() -> list[tuple[str, Entry, str, Case]]:
    out = []
    for entry in ENTRIES:
        for case_id, arg, case in entry.cases():
            out.append((case_id, entry, arg, case))
    return out


def judge(entry_name: str, arg: str, case: Case, result: dict[str, Any]) -> str | None:
    """None if the outcome meets the case's expectation, else why not."""
    entry = next(e for e in ENTRIES if e.name == entry_name)
    if result["outcome"] == "crashed":
        return f"crashed: {result['message']}"
    if entry_name == "cli.main":
        code = result.get("exit_code")
        if result["outcome"] == "raised":
            return f"the CLI raised {result['type']}: {result['message']}"
        if code != 2:
            return f"exit code {code}, expected 2"
        if "Traceback" in result.get("stderr", ""):
            return "printed a traceback"
        if "error" not in result.get("stderr", ""):
            return "no error message on stderr"
        if _CREATED_OUT in result.get("stderr", ""):
            return "created --out before its inputs proved valid"
        return None
    if result["outcome"] == "returned":
        if case.expect == "reject":
            return f"accepted a bad value ({case.label})"
        if result.get("problem"):
            return str(result["problem"])
        return None
    if _PANIC in result["mro"]:
        return f"Rust panic surfaced: {result['message']}"
    if case.expect == "accept":
        return f"rejected a valid spelling: {result['type']}: {result['message']}"
    typed = "EstopError" in result["mro"] or result["type"] == "TypeError"
    # A file that cannot be written is the OS's error, naming the file.
    typed = typed or (arg == "path" and "OSError" in result["mro"])
    if not typed:
        return f"untyped error {result['type']}: {result['message']}"
    if arg == "*":
        return (
            None if result["type"] == "TypeError" else f"expected TypeError, got {result['type']}"
        )
    names = (arg, *entry.args[arg].aliases)
    message = result["message"]
    if arg == "path" and result.get("path") and result["path"] in message:
        return None  # the message names the file itself
    if not any(re.search(rf"[`'\"]{re.escape(n)}[`'\"\[.]", message) for n in names):
        return f"the message does not name `{arg}`: {result['type']}: {message}"
    return None


def worker(ids: list[str]) -> None:
    """Runs the cases `ids` in order, one JSON line when each starts and when it ends."""
    known = {case_id: (entry, arg, case) for case_id, entry, arg, case in all_cases()}
    for case_id in ids:
        print(json.dumps({"start": case_id}), flush=True)
        if case_id == ABORT:
            os.abort()  # the crash path of the driver, tested for real
        if case_id not in known:
            print(json.dumps({"id": case_id, "outcome": "unknown"}), flush=True)
            continue
        entry, arg, case = known[case_id]
        if case.isolated:
            resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
        result = run_case(entry, arg, case)
        result["id"] = case_id
        result["maxrss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(result), flush=True)


if __name__ == "__main__":
    worker(json.loads(sys.stdin.read()))
