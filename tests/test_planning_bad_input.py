"""Every bad planning input is a typed error that names the argument, never a crash."""

from __future__ import annotations

import math
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

import estop

W = estop.scenarios.lane_change()


@pytest.mark.parametrize(
    ("waypoints", "fragment"),
    [
        ([[0.0, 0.0]], "at least 2"),
        (np.zeros((0, 2)), "at least 2"),
        ([[0.0, 0.0], [math.nan, 1.0]], "not finite"),
        ([[0.0, 0.0], [math.inf, 1.0]], "not finite"),
        ([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]], "duplicates"),
        (np.zeros((4, 3)), "shape"),
        (np.zeros(6), "shape"),
        ([1.0, 2.0], "shape"),
        (np.zeros((2, 2, 2)), "shape"),
        ([[0.0, 0.0], [1e300, 0.0]], "beyond"),
    ],
)
def test_bad_waypoints(waypoints: Any, fragment: str) -> None:
    with pytest.raises(estop.PlanningError, match="`waypoints`") as info:
        estop.plan_stop(waypoints, 10.0)
    assert fragment in str(info.value)


@pytest.mark.parametrize("waypoints", ["abc", None, [["a", "b"], ["c", "d"]], [[1, 2], [3]]])
def test_waypoints_of_the_wrong_type(waypoints: Any) -> None:
    with pytest.raises((TypeError, estop.PlanningError), match="waypoints"):
        estop.plan_stop(waypoints, 10.0)


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"speed": 0.0}, "speed"),
        ({"speed": -1.0}, "speed"),
        ({"speed": math.nan}, "speed"),
        ({"speed": math.inf}, "speed"),
        ({"speed": 1e5}, "speed"),
        ({"mu": 0.0}, "mu"),
        ({"mu": -0.5}, "mu"),
        ({"mu": math.nan}, "mu"),
        ({"mu": 5.0}, "mu"),
        ({"heading": math.nan}, "heading"),
        ({"acceleration": math.inf}, "acceleration"),
        ({"acceleration": 1e4}, "acceleration"),
        ({"profile": "fastest"}, "profile"),
    ],
)
def test_bad_plan_stop_arguments(kwargs: dict[str, Any], argument: str) -> None:
    args: dict[str, Any] = {"speed": 15.0, **kwargs}
    speed = args.pop("speed")
    with pytest.raises(estop.PlanningError, match=f"`{argument}`"):
        estop.plan_stop(W, speed, **args)


def test_bad_knot_times() -> None:
    t = np.linspace(0, 9, len(W))
    v0 = (15.0, 0.0)
    for bad, fragment in [
        (t[:-1], "one knot time per waypoint"),
        (t[::-1], "increase"),
        (np.where(np.arange(len(t)) == 3, math.nan, t), "not finite"),
        (np.zeros(len(t)), "increase"),
    ]:
        with pytest.raises(estop.PlanningError, match="`knot_times`") as info:
            estop.min_jerk(W, bad, start_velocity=v0)
        assert fragment in str(info.value)
        with pytest.raises(estop.PlanningError, match="`knot_times`"):
            estop.cubic_spline(W, bad)
    with pytest.raises(estop.PlanningError, match="`knot_times`"):
        estop.min_jerk(W, t.reshape(3, 5), start_velocity=v0)
    with pytest.raises(estop.PlanningError, match="`start_velocity`"):
        estop.min_jerk(W, t, start_velocity=(1.0, 2.0, 3.0))
    with pytest.raises(estop.PlanningError, match="`end_acceleration`"):
        estop.min_jerk(W, t, start_velocity=v0, end_acceleration=(math.nan, 0.0))


def test_bad_sample_times() -> None:
    traj = estop.plan_stop(W, 15.0).trajectory
    with pytest.raises(estop.PlanningError, match="`t`"):
        traj.sample([0.0, math.nan])
    with pytest.raises(estop.PlanningError, match="`t`"):
        traj.sample(np.zeros((2, 2)))
    # Times outside the span are clamped: the stop state holds after the end.
    end = traj.sample([traj.end_time + 100.0])
    np.testing.assert_allclose(end.position[0], W[-1], atol=1e-9)


def test_vehicle_of_the_wrong_type() -> None:
    with pytest.raises(TypeError):
        estop.plan_stop(W, 15.0, vehicle="mkz")  # type: ignore[arg-type]


def test_too_many_waypoints_is_a_clear_error_within_seconds() -> None:
    code = (
        "import numpy as np, estop\n"
        "w = np.column_stack([np.arange(1_000_000) * 0.1, np.zeros(1_000_000)])\n"
        "try:\n    estop.plan_stop(w, 10.0)\n"
        "except estop.PlanningError as e:\n    print('rejected:', e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert "rejected:" in out.stdout
    assert "waypoints" in out.stdout


@pytest.mark.parametrize(
    "call",
    [
        lambda v: estop.plan_stop(W, v),
        lambda v: estop.simulate(W, v),
        lambda v: estop.monte_carlo(W, v, trials=1),
    ],
    ids=["plan_stop", "simulate", "monte_carlo"],
)
@pytest.mark.parametrize("value", ["15", b"15", [15.0], None, 1 + 0j, True])
def test_a_badly_typed_speed_is_a_type_error_whose_message_names_it(call: Any, value: Any) -> None:
    # The message itself names the argument (not only a note, which str(error) leaves out).
    with pytest.raises(TypeError) as info:
        call(value)
    assert str(info.value).startswith("`speed`: expected a real number, got "), str(info.value)


def test_a_speed_of_any_real_type_is_accepted() -> None:
    for value in (15, 15.0, np.float64(15.0), np.int32(15), np.float32(15.0)):
        assert estop.plan_stop(W, value).speed == 15.0  # type: ignore[arg-type]
