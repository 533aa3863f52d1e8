"""Hypothesis at the Python boundary: arbitrary arrays, dtypes, shapes and scalars into
`plan_stop` and `simulate`.

For any input the call returns a finite result or raises a typed error: an `estop.EstopError`
subclass whose message names an argument, or a `TypeError`. Anything else (a Rust panic
surfacing as `pyo3_runtime.PanicException`, a `ValueError` from numpy, an `OverflowError`) fails.
`HYPOTHESIS_PROFILE=thorough` (as `make fuzz` runs it) draws many more examples.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import estop
from tests.strategies import paths

PLAN_ARGUMENTS = ("waypoints", "speed", "heading", "acceleration", "profile", "mu", "solver")
SIM_ARGUMENTS = (*PLAN_ARGUMENTS, "control_rate", "timeout", "seed", "noise", "record_every")

#: Garbage and edge values for a float argument.
weird_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, math.nan, math.inf, -math.inf]),
)

#: Waypoint inputs: good paths, arrays of any float (NaN/inf included) and shape, other dtypes,
#: lists, scalars and None.
waypoint_inputs = st.one_of(
    paths(),
    hnp.arrays(
        np.float64, hnp.array_shapes(min_dims=1, max_dims=3, max_side=6), elements=weird_floats
    ),
    hnp.arrays(
        st.sampled_from([np.int64, np.float32, np.complex128, np.bool_, np.uint8]),
        st.tuples(st.integers(0, 8), st.just(2)),
    ),
    st.lists(st.lists(weird_floats, min_size=0, max_size=3), max_size=6),
    weird_floats,
    st.none(),
    st.text(max_size=5),
)


def _judge(call: Any, arguments: tuple[str, ...]) -> Any:
    try:
        return call()
    except TypeError:
        return None
    except estop.EstopError as e:
        message = str(e)
        assert any(f"`{a}`" in message for a in arguments), f"names no argument: {message}"
        return None
    except Exception as e:  # pragma: no cover - the failure being tested for
        raise AssertionError(f"untyped error {type(e).__name__}: {e}") from e
    except BaseException as e:  # a PanicException derives from BaseException
        if type(e).__name__ == "PanicException":
            raise AssertionError(f"Rust panic: {e}") from e
        raise


@given(
    waypoints=waypoint_inputs,
    speed=st.one_of(st.floats(0.5, 40.0), weird_floats),
    heading=st.one_of(st.none(), weird_floats),
    acceleration=st.one_of(st.just(0.0), weird_floats),
    profile=st.sampled_from(["constant", "friction_aware", "", "CONSTANT", "wild"]),
    mu=st.one_of(st.just(1.0), weird_floats),
)
# Found by this test: a tiny positive speed made the planner name the internal `knot_times`.
@example(
    waypoints=np.array([[0.0, 0.0], [1.0, 0.0]]),
    speed=3.7285040072816443e-112,
    heading=None,
    acceleration=0.0,
    profile="constant",
    mu=1.0,
)
def test_plan_stop_any_input_plans_or_names_the_argument(
    waypoints: Any, speed: Any, heading: Any, acceleration: Any, profile: str, mu: Any
) -> None:
    plan = _judge(
        lambda: estop.plan_stop(
            waypoints, speed, heading=heading, acceleration=acceleration, profile=profile, mu=mu
        ),
        PLAN_ARGUMENTS,
    )
    if plan is not None:
        t = np.linspace(plan.trajectory.start_time, plan.trajectory.end_time, 32)
        sample = plan.trajectory.sample(t)
        for a in (sample.position, sample.velocity, sample.acceleration):
            assert np.isfinite(a).all()
        assert math.isfinite(plan.peak_acceleration)


@given(
    waypoints=st.one_of(paths(max_points=8), waypoint_inputs),
    speed=st.one_of(st.floats(0.5, 8.0), weird_floats),
    mu=st.one_of(st.just(1.0), weird_floats),
    control_rate=st.one_of(st.just(200.0), weird_floats),
    timeout=st.one_of(st.floats(0.05, 2.0), weird_floats),
    seed=st.one_of(st.integers(0, 2**64 - 1), st.integers(-(2**70), 2**70)),
    record_every=st.one_of(st.just(10), st.integers(-5, 10**7)),
)
def test_simulate_any_input_runs_or_names_the_argument(
    waypoints: Any,
    speed: Any,
    mu: Any,
    control_rate: Any,
    timeout: Any,
    seed: int,
    record_every: int,
) -> None:
    # A long run is not a bad input; keep each example short.
    if isinstance(timeout, float) and math.isfinite(timeout) and timeout > 2.0:
        timeout = 2.0
    if isinstance(control_rate, float) and math.isfinite(control_rate) and control_rate > 2e3:
        control_rate = 2e3
    result = _judge(
        lambda: estop.simulate(
            waypoints,
            speed,
            mu=mu,
            control_rate=control_rate,
            timeout=timeout,
            seed=seed,
            record_every=record_every,
        ),
        SIM_ARGUMENTS,
    )
    if result is not None:
        assert np.isfinite(result.columns()["x"]).all()
        assert np.isfinite(result.columns()["y"]).all()
