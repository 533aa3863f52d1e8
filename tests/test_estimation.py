"""The lateral-velocity Kalman filter: exact discretisation against scipy's expm, and
consistency (NEES within its chi-square bounds) on a simulated noisy linear system."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
import scipy.integrate
import scipy.linalg
import scipy.stats

import estop

MKZ = estop.Vehicle.mkz()


def bicycle(v: estop.Vehicle, speed: float) -> tuple[npt.NDArray[np.float64], ...]:
    """State [v_y, r, psi] of the single-track model (eq. 1-4), written out."""
    cf, cr, m, iz, a, b, u = v.c_af, v.c_ar, v.m, v.iz, v.a, v.b, max(speed, 1.0)
    big_a = np.array(
        [
            [-(cf + cr) / (m * u), -u - (a * cf - b * cr) / (m * u), 0.0],
            [-(a * cf - b * cr) / (iz * u), -(a * a * cf + b * b * cr) / (iz * u), 0.0],
            [0.0, 1.0, 0.0],
        ]
    )
    return big_a, np.array([cf / m, a * cf / iz, 0.0])


def scipy_discretization(
    speed: float, dt: float, qc: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], ...]:
    a, b = bicycle(MKZ, speed)
    aug = np.zeros((4, 4))
    aug[:3, :3] = a * dt
    aug[:3, 3] = b * dt
    e = scipy.linalg.expm(aug)
    phi = e[:3, :3]
    # Q_d = ∫₀^Δt e^{As} Q_c e^{Aᵀs} ds by adaptive quadrature (independent of the filter's
    # Van Loan + doubling; Van Loan alone cancels catastrophically for stiff A Δt).
    qd, _ = scipy.integrate.quad_vec(
        lambda s: scipy.linalg.expm(a * s) @ qc @ scipy.linalg.expm(a.T * s),
        0.0,
        dt,
        epsabs=0.0,
        epsrel=1e-12,
        limit=500,
    )
    return phi, e[:3, 3], np.asarray(qd)


QC = np.diag([0.5**2, 0.2**2, 0.0])


def van_loan(speed: float, dt: float) -> tuple[npt.NDArray[np.float64], ...]:
    """Phi, Gamma and Q_d by scipy's expm and Van Loan's block form (accurate for the small
    steps of the NEES simulation, where e^{-A dt} stays moderate)."""
    a, b = bicycle(MKZ, speed)
    aug = np.zeros((4, 4))
    aug[:3, :3] = a * dt
    aug[:3, 3] = b * dt
    e = scipy.linalg.expm(aug)
    van = np.zeros((6, 6))
    van[:3, :3] = -a * dt
    van[:3, 3:] = QC * dt
    van[3:, 3:] = a.T * dt
    ev = scipy.linalg.expm(van)
    phi = e[:3, :3]
    qd = phi @ ev[:3, 3:]
    return phi, e[:3, 3], 0.5 * (qd + qd.T)


@pytest.mark.parametrize("speed", [0.0, 0.5, 1.0, 5.0, 15.0, 40.0])
@pytest.mark.parametrize("dt", [0.001, 0.01, 0.1, 1.0])
def test_discretization_matches_scipy_expm(speed: float, dt: float) -> None:
    f = estop.LateralVelocityFilter(MKZ)
    a, b = f.continuous_model(speed)
    ea, eb = bicycle(MKZ, speed)
    np.testing.assert_allclose(a, ea, rtol=1e-14)
    np.testing.assert_allclose(b.ravel(), eb, rtol=1e-14)
    phi, gamma, qd = f.discretize(speed, dt)
    rphi, rgamma, rqd = scipy_discretization(speed, dt, QC)
    np.testing.assert_allclose(phi, rphi, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(gamma, rgamma, rtol=1e-12, atol=1e-14 * np.abs(rgamma).max())
    np.testing.assert_allclose(qd, rqd, rtol=1e-9, atol=1e-12 * np.abs(rqd).max())


def test_nees_is_consistent_with_the_covariance() -> None:
    """Monte Carlo NEES on the filter's own model (exactly discretised with scipy): the average
    over runs at each step must lie in its two-sided 95 % chi-square interval at ~95 % of the
    steps, and the grand average inside the same interval (errors are correlated in time, so
    the grand average has fewer effective degrees of freedom than runs x steps)."""
    runs, steps, dt, n = 40, 250, 0.01, 3
    rng = np.random.default_rng(2024)
    sigma = np.array([0.004, 0.000192])
    nees = np.zeros((runs, steps))
    x0 = np.array([0.0, 0.0, 0.1])
    p0 = np.diag([0.3**2, 0.01**2, 0.01**2])
    for run in range(runs):
        f = estop.LateralVelocityFilter(MKZ)
        f.reset(x0, p0)
        x = rng.multivariate_normal(x0, p0)
        for k in range(steps):
            t = k * dt
            speed = 15.0 - 20.0 * t  # brakes down to 1 m/s and below: the clamp is exercised
            delta = 0.03 * math.sin(2.0 * t)
            phi, gamma, qd = van_loan(speed, dt)
            w = rng.multivariate_normal(np.zeros(n), qd, method="eigh")
            x = phi @ x + gamma * delta + w
            z = x[[2, 1]] + sigma * rng.normal(size=2)
            f.predict(dt, max(speed, 0.0), delta)
            f.update(z[0], z[1])
            err = x - f.state
            err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
            nees[run, k] = err @ np.linalg.solve(f.covariance, err)
    average = nees.mean(axis=0)
    lo = scipy.stats.chi2.ppf(0.025, n * runs) / runs
    hi = scipy.stats.chi2.ppf(0.975, n * runs) / runs
    inside = np.mean((average >= lo) & (average <= hi))
    assert inside >= 0.9, (inside, lo, hi, average.min(), average.max())
    assert lo <= nees.mean() <= hi, nees.mean()


def test_filter_bad_input_names_the_argument() -> None:
    f = estop.LateralVelocityFilter()
    with pytest.raises(estop.EstimationError, match="dt") as info:
        f.predict(-0.1, 10.0, 0.0)
    assert isinstance(info.value, ValueError)
    with pytest.raises(estop.EstimationError, match="speed"):
        f.predict(0.01, math.nan, 0.0)
    with pytest.raises(estop.EstimationError, match="steering_angle"):
        f.predict(0.01, 10.0, math.inf)
    with pytest.raises(estop.EstimationError, match="yaw"):
        f.update(math.nan, 0.0)
    with pytest.raises(estop.EstimationError, match="yaw_noise"):
        estop.LateralVelocityFilter(yaw_noise=0.0)
    with pytest.raises(estop.EstimationError, match="covariance"):
        f.reset([0.0, 0.0, 0.0], -np.eye(3))
    with pytest.raises(estop.EstimationError, match="state"):
        f.reset([0.0, 0.0], np.eye(3))
    with pytest.raises(TypeError):
        f.update("north", 0.0)  # type: ignore[arg-type]
    # The first update initialises from the measurement.
    assert not f.is_initialized
    assert f.update(0.2, 0.01) == 0.0
    np.testing.assert_allclose(f.state, [0.0, 0.01, 0.2])
    assert f.lateral_velocity == 0.0
