"""Eq. (13) against an independent dense KKT solve, and its properties."""

from __future__ import annotations

import itertools
from math import factorial

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop
from tests.strategies import paths, speeds


def falling(k: int, r: int) -> float:
    """k! / (k - r)!, zero when r > k."""
    return factorial(k) / factorial(k - r) if k >= r else 0.0


def kkt_min_jerk(
    w: npt.NDArray[np.float64],
    t: npt.NDArray[np.float64],
    v0: npt.NDArray[np.float64],
    a0: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """Coefficients (segments, 2, 6) of the min-jerk trajectory by a dense KKT solve.

    Written from the problem statement, in raw local time τ (not the normalised time the library
    uses): cost Σ ∫ (p‴)² dτ, interpolation, C¹/C² continuity, boundary velocity and acceleration.
    """
    durations = np.diff(t)
    ns = len(durations)
    n = 6 * ns

    def row(seg: int, tau: float, order: int) -> npt.NDArray[np.float64]:
        r = np.zeros(n)
        for k in range(order, 6):
            r[6 * seg + k] = falling(k, order) * tau ** (k - order)
        return r

    hess = np.zeros((n, n))
    for s, T in enumerate(durations):
        for k in range(3, 6):
            for j in range(3, 6):
                p = k + j - 5
                hess[6 * s + k, 6 * s + j] = falling(k, 3) * falling(j, 3) * T**p / p
    out = np.zeros((ns, 2, 6))
    for axis in range(2):
        rows, rhs = [], []
        for s, T in enumerate(durations):
            rows += [row(s, 0.0, 0), row(s, T, 0)]
            rhs += [w[s, axis], w[s + 1, axis]]
        for s in range(ns - 1):
            for order in (1, 2):
                rows.append(row(s, durations[s], order) - row(s + 1, 0.0, order))
                rhs.append(0.0)
        rows += [row(0, 0.0, 1), row(0, 0.0, 2), row(ns - 1, durations[-1], 1)]
        rows.append(row(ns - 1, durations[-1], 2))
        rhs += [v0[axis], a0[axis], 0.0, 0.0]
        a = np.array(rows)
        m = a.shape[0]
        kkt = np.block([[2 * hess, a.T], [a, np.zeros((m, m))]])
        sol = np.linalg.solve(kkt, np.concatenate([np.zeros(n), rhs]))
        out[:, axis, :] = sol[:n].reshape(ns, 6)
    return out


def stop_times(w: npt.NDArray[np.float64], v0: float) -> npt.NDArray[np.float64]:
    d = np.sum(np.linalg.norm(np.diff(w, axis=0), axis=1))
    return estop.arrival_times(w, v0, estop.constant_acceleration(v0, d))


@pytest.mark.parametrize("solver", ["banded", "clarabel"])
@pytest.mark.parametrize("speed", [13.4, 15.0, 20.0])
def test_matches_dense_kkt_on_the_lane_change(
    lane_change: npt.NDArray[np.float64], speed: float, solver: str
) -> None:
    t = stop_times(lane_change, speed)
    v0 = np.array([speed, 0.0])
    traj = estop.min_jerk(lane_change, t, start_velocity=v0, solver=solver)
    ref = kkt_min_jerk(lane_change, t, v0, np.zeros(2))
    err = np.max(np.abs(traj.coefficients - ref)) / np.max(np.abs(ref))
    assert err < 1e-8


@given(paths(max_points=15), speeds)
def test_matches_dense_kkt_on_random_paths(w: npt.NDArray[np.float64], speed: float) -> None:
    t = stop_times(w, speed)
    heading = np.arctan2(w[1, 1] - w[0, 1], w[1, 0] - w[0, 0])
    v0 = speed * np.array([np.cos(heading), np.sin(heading)])
    a0 = np.array([-0.5, 0.3])
    traj = estop.min_jerk(w, t, start_velocity=v0, start_acceleration=a0)
    ref = kkt_min_jerk(w, t, v0, a0)
    err = np.max(np.abs(traj.coefficients - ref)) / np.max(np.abs(ref))
    assert err < 1e-8


@given(paths(), speeds)
def test_interpolates_is_continuous_and_stops(w: npt.NDArray[np.float64], speed: float) -> None:
    t = stop_times(w, speed)
    heading = np.arctan2(w[1, 1] - w[0, 1], w[1, 0] - w[0, 0])
    v0 = speed * np.array([np.cos(heading), np.sin(heading)])
    traj = estop.min_jerk(w, t, start_velocity=v0)
    s = traj.sample(t)
    scale = max(1.0, float(np.abs(w).max()))
    np.testing.assert_allclose(s.position, w, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(s.velocity[0], v0, atol=1e-8 * max(1.0, speed))
    assert np.abs(s.velocity[-1]).max() < 1e-8 * max(1.0, speed)
    assert np.abs(s.acceleration[-1]).max() < 1e-7
    # C² at interior knots, from the coefficients: the left segment's end vs the right's start.
    c = traj.coefficients
    durations = np.diff(t)
    for order in (0, 1, 2):
        powers = np.array([falling(k, order) for k in range(6)])
        end = np.array(
            [
                [
                    np.sum(powers[order:] * c[i, ax, order:] * T ** np.arange(6 - order))
                    for ax in (0, 1)
                ]
                for i, T in enumerate(durations[:-1])
            ]
        ).reshape(-1, 2)
        start = (falling(order, order) * c[1:, :, order]).reshape(-1, 2)
        tol = 1e-9 * scale / np.min(durations) ** order
        assert np.abs(end - start).max(initial=0.0) <= tol, order


def test_jerk_cost_is_the_integral(lane_change: npt.NDArray[np.float64]) -> None:
    t = stop_times(lane_change, 15.0)
    traj = estop.min_jerk(lane_change, t, start_velocity=(15.0, 0.0))
    from scipy.integrate import quad

    def jerk_squared(x: float) -> float:
        return float(np.sum(traj.sample([x]).jerk[0] ** 2))

    total = sum(quad(jerk_squared, a, b, epsabs=0)[0] for a, b in itertools.pairwise(t))
    assert traj.jerk_cost == pytest.approx(total, rel=1e-8)


def test_min_jerk_has_less_jerk_than_the_cubic(lane_change: npt.NDArray[np.float64]) -> None:
    t = stop_times(lane_change, 15.0)
    mj = estop.min_jerk(lane_change, t, start_velocity=(15.0, 0.0))
    assert mj.jerk_cost < estop.cubic_spline(lane_change, t).jerk_cost


@given(st.integers(2, 6))
def test_defaults_are_a_stop(n: int) -> None:
    w = np.column_stack([np.arange(n) * 4.0, np.zeros(n)])
    t = np.arange(n, dtype=float)
    end = estop.min_jerk(w, t, start_velocity=(4.0, 0.0)).sample([t[-1]])
    assert np.abs(end.velocity).max() < 1e-9
    assert np.abs(end.acceleration).max() < 1e-9


def test_unknown_solver_is_rejected(lane_change: npt.NDArray[np.float64]) -> None:
    t = stop_times(lane_change, 15.0)
    with pytest.raises(estop.PlanningError, match="`solver`"):
        estop.min_jerk(lane_change, t, start_velocity=(15.0, 0.0), solver="cvx")
    with pytest.raises(estop.PlanningError, match="`solver`"):
        estop.plan_stop(lane_change, 15.0, solver="cvx")


@given(paths(max_points=12), st.floats(5.0, 30.0))
def test_clarabel_agrees_with_the_direct_solve_when_it_solves(
    w: npt.NDArray[np.float64], speed: float
) -> None:
    t = stop_times(w, speed)
    v0 = (speed, 0.0)
    banded = estop.min_jerk(w, t, start_velocity=v0)
    try:
        qp = estop.min_jerk(w, t, start_velocity=v0, solver="clarabel")
    except estop.SolverError as e:
        # The only acceptable refusal is a reported non-solved status.
        message = str(e)
        assert "status" in message
        return
    assert banded.jerk_cost == pytest.approx(qp.jerk_cost, rel=1e-7)
