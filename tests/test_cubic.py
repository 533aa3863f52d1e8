"""The natural cubic spline against scipy."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

import estop
from tests.strategies import paths


@given(paths(), st.lists(st.floats(0.05, 3.0), min_size=30, max_size=30))
def test_matches_scipy_natural_cubic(w: npt.NDArray[np.float64], gaps: list[float]) -> None:
    t = np.concatenate([[0.0], np.cumsum(gaps[: len(w) - 1])])
    ours = estop.cubic_spline(w, t)
    ref = CubicSpline(t, w, bc_type="natural")
    ts = np.linspace(t[0], t[-1], 400)
    s = ours.sample(ts)
    scale = max(1.0, float(np.abs(w).max()))
    for order, got in enumerate((s.position, s.velocity, s.acceleration, s.jerk)):
        want = ref(ts, order)
        # Jerk is piecewise constant: compare away from the knots, where it jumps.
        mask = np.ones(len(ts), dtype=bool)
        if order == 3:
            mask = np.min(np.abs(ts[:, None] - t[None, :]), axis=1) > 1e-9
        bound = 1e-9 * scale * max(1.0, float(np.abs(want).max()))
        assert np.abs(got[mask] - want[mask]).max() <= bound, order


def test_lane_change_knots(lane_change: npt.NDArray[np.float64]) -> None:
    t = np.linspace(0.0, 9.0, len(lane_change))
    ours = estop.cubic_spline(lane_change, t)
    np.testing.assert_allclose(ours.sample(t).position, lane_change, atol=1e-12)
    np.testing.assert_allclose(ours.coefficients[:, :, 4:], 0.0)
