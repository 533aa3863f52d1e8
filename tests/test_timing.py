"""Eq. (11) and eq. (14) against their closed forms."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop
from tests.strategies import paths


def test_eq_11() -> None:
    assert estop.constant_acceleration(15.0, 70.0) == pytest.approx(-225.0 / 140.0, rel=1e-15)
    assert estop.constant_acceleration(10.0, 50.0, final_speed=5.0) == pytest.approx(-0.75)
    assert estop.constant_acceleration(5.0, 10.0, final_speed=10.0) > 0


def _chord(w: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))])


@given(paths(), st.floats(0.5, 60.0), st.floats(0.0, 1.0))
def test_eq_14_solves_the_quadratic(w: npt.NDArray[np.float64], v0: float, frac: float) -> None:
    d = _chord(w)
    a = frac * estop.constant_acceleration(v0, d[-1])
    t = estop.arrival_times(w, v0, a)
    assert t.shape == (len(w),)
    np.testing.assert_allclose(0.5 * a * t**2 + v0 * t, d, rtol=0, atol=1e-9 * max(1.0, d[-1]))
    assert np.all(np.diff(t) > 0)


def test_eq_14_at_zero_acceleration_and_at_the_stop(lane_change: npt.NDArray[np.float64]) -> None:
    d = _chord(lane_change)
    np.testing.assert_allclose(estop.arrival_times(lane_change, 10.0, 0.0), d / 10.0, rtol=1e-15)
    a = estop.constant_acceleration(15.0, d[-1])
    t = estop.arrival_times(lane_change, 15.0, a)
    # Where the discriminant is zero the arrival time is -v0 / a = 2 L / v0.
    assert t[-1] == pytest.approx(-15.0 / a, rel=1e-12)
    # The closed form with the + root agrees everywhere before the stop.
    closed = (-15.0 + np.sqrt(np.maximum(15.0**2 + 2 * a * d, 0.0))) / a
    np.testing.assert_allclose(t[:-1], closed[:-1], rtol=1e-9)


@pytest.mark.parametrize(
    ("speed", "distance", "final_speed", "argument"),
    [
        (0.0, 10.0, 0.0, "speed"),
        (-3.0, 10.0, 0.0, "speed"),
        (math.nan, 10.0, 0.0, "speed"),
        (math.inf, 10.0, 0.0, "speed"),
        (1e6, 10.0, 0.0, "speed"),
        (10.0, 0.0, 0.0, "distance"),
        (10.0, math.nan, 0.0, "distance"),
        (10.0, 10.0, -1.0, "final_speed"),
    ],
)
def test_eq_11_rejects(speed: float, distance: float, final_speed: float, argument: str) -> None:
    with pytest.raises(estop.PlanningError, match=f"`{argument}`"):
        estop.constant_acceleration(speed, distance, final_speed)


def test_braking_too_hard_stops_before_the_last_waypoint(
    lane_change: npt.NDArray[np.float64],
) -> None:
    with pytest.raises(estop.PlanningError, match=r"`acceleration`.*short of"):
        estop.arrival_times(lane_change, 15.0, -5.0)
