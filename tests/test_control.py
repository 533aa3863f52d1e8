"""Control: path model (Table 2), LQR against scipy and python-control, the gain schedule,
the feed-forward of eq. 18-19 and the step-at-a-time controller."""

from __future__ import annotations

import math

import control
import numpy as np
import numpy.typing as npt
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

import estop

MKZ = estop.Vehicle.mkz()
SPEEDS = np.linspace(1.0, 40.0, 14)

_rng = np.random.default_rng(7)
_m = _rng.normal(size=(4, 4))
WEIGHTS: list[tuple[npt.NDArray[np.float64], float]] = [
    (estop.default_lqr_weights()[0], estop.default_lqr_weights()[1]),
    (np.eye(4), 1.0),
    (np.diag([1.0, 0.0, 1.0, 0.0]), 10.0),
    (np.diag([100.0, 0.0, 10.0, 0.0]), 0.5),
    (_m @ _m.T + 0.1 * np.eye(4), 0.1),  # dense positive definite
]


def table_2(v: estop.Vehicle, speed: float) -> tuple[npt.NDArray[np.float64], ...]:
    """A and B of eq. (9)-(10) with the Table 2 coefficients, written out."""
    cf, cr, m, iz, a, b, vx = v.c_af, v.c_ar, v.m, v.iz, v.a, v.b, speed
    a22 = -(cf + cr) / (m * vx)
    a23 = (cf + cr) / m
    a24 = -(a * cf - b * cr) / (m * vx)
    a42 = -(a * cf - b * cr) / (iz * vx)
    a43 = (a * cf - b * cr) / iz
    a44 = -(a * a * cf + b * b * cr) / (iz * vx)
    b21 = cf / m
    b22 = a24 - vx
    b41 = a * cf / iz
    b42 = a44
    big_a = np.array(
        [[0, 1, 0, 0], [0, a22, a23, a24], [0, 0, 0, 1], [0, a42, a43, a44]], dtype=float
    )
    big_b = np.array([[0, 0], [b21, b22], [0, 0], [b41, b42]], dtype=float)
    return big_a, big_b


def scipy_gain(
    speed: float, q: npt.NDArray[np.float64], r: float, v: estop.Vehicle = MKZ
) -> npt.NDArray[np.float64]:
    a, b = table_2(v, speed)
    b1 = b[:, :1]
    p = scipy.linalg.solve_continuous_are(a, b1, q, np.array([[r]]))
    return np.asarray(b1.T @ p / r)


@pytest.mark.parametrize("speed", [0.5, 1.0, 7.3, 15.0, 40.0])
def test_path_model_equals_table_2_entry_by_entry(speed: float) -> None:
    a, b = estop.path_model(MKZ, speed)
    ea, eb = table_2(MKZ, speed)
    assert a.shape == (4, 4)
    assert b.shape == (4, 2)
    for i in range(4):
        for j in range(4):
            assert a[i, j] == pytest.approx(ea[i, j], rel=1e-14, abs=0.0), (i, j)
        for j in range(2):
            assert b[i, j] == pytest.approx(eb[i, j], rel=1e-14, abs=0.0), (i, j)
    other = estop.Vehicle(a=1.1, b=1.7, m=1500.0, iz=3000.0, c_af=90000.0, c_ar=110000.0)
    np.testing.assert_allclose(estop.path_model(other, speed)[0], table_2(other, speed)[0])


@pytest.mark.parametrize("weights", range(len(WEIGHTS)))
def test_lqr_gain_matches_scipy_and_python_control(weights: int) -> None:
    q, r = WEIGHTS[weights]
    for speed in SPEEDS:
        k = estop.lqr_gain(MKZ, speed, q, r)
        assert k.shape == (1, 4)
        ref = scipy_gain(speed, q, r)
        assert np.linalg.norm(k - ref) <= 1e-6 * np.linalg.norm(ref), (speed, k, ref)
        np.testing.assert_allclose(k, ref, rtol=1e-6, atol=1e-9 * float(np.linalg.norm(ref)))
        a, b = table_2(MKZ, speed)
        k_ctrl, _, _ = control.lqr(a, b[:, :1], q, np.array([[r]]))
        assert np.linalg.norm(k - k_ctrl) <= 1e-6 * np.linalg.norm(k_ctrl), (speed, k_ctrl)


def test_default_weights_are_used_when_omitted() -> None:
    q, r = estop.default_lqr_weights()
    np.testing.assert_array_equal(estop.lqr_gain(MKZ, 12.0), estop.lqr_gain(MKZ, 12.0, q, r))
    # r may be a scalar or a (1, 1) array.
    np.testing.assert_array_equal(
        estop.lqr_gain(MKZ, 12.0, q, [[r]]), estop.lqr_gain(MKZ, 12.0, q, r)
    )


def test_closed_loop_is_hurwitz_at_every_grid_speed() -> None:
    schedule = estop.GainSchedule(MKZ)
    speeds = schedule.speeds
    assert speeds[0] == 0.5
    assert speeds[-1] == 40.0
    assert np.all(np.diff(speeds) > 0)
    # Denser where K changes fast (low speed).
    assert np.diff(speeds)[0] < np.diff(speeds)[-1]
    mids = np.sqrt(speeds[1:] * speeds[:-1])
    for speed in np.concatenate([speeds, mids]):
        a, b = estop.path_model(MKZ, speed)
        k = schedule.gain(speed)
        poles = np.linalg.eigvals(a - b[:, :1] @ k)
        assert np.all(poles.real < 0), (speed, poles)
    np.testing.assert_allclose(schedule.gains, np.vstack([schedule.gain(s) for s in speeds]))


@given(st.floats(0.5, 40.0))
def test_schedule_interpolates_within_one_percent(speed: float) -> None:
    schedule = _SCHEDULE
    k = schedule.gain(speed)
    exact = estop.lqr_gain(MKZ, speed)
    np.testing.assert_allclose(k, exact, rtol=1e-2)
    assert np.linalg.norm(k - exact) <= 1e-3 * np.linalg.norm(exact)


_SCHEDULE = estop.GainSchedule(MKZ)


def test_schedule_clamps_and_custom_grid() -> None:
    s = estop.GainSchedule(MKZ, speeds=[2.0, 5.0, 10.0, 20.0], q=np.eye(4), r=2.0)
    np.testing.assert_array_equal(s.gain(0.1), s.gain(2.0))
    np.testing.assert_array_equal(s.gain(50.0), s.gain(20.0))
    np.testing.assert_allclose(s.gain(10.0), scipy_gain(10.0, np.eye(4), 2.0), rtol=1e-9)
    assert s.r == 2.0
    assert s.min_speed == 2.0
    assert s.max_speed == 20.0
    np.testing.assert_array_equal(s.q, np.eye(4))


@given(
    st.floats(0.0, 40.0),
    st.floats(-0.2, 0.2).filter(lambda k: abs(k) > 1e-6),
    st.floats(0.0, 10.0),
)
def test_steering_feedforward_equals_eq_18_19(speed: float, curvature: float, k3: float) -> None:
    v = MKZ
    radius = 1.0 / curvature
    big_l = v.a + v.b
    eta = v.b / v.c_af - v.a / v.c_ar + v.a / v.c_ar * k3  # eq. (18)
    expected = v.m * speed**2 / (big_l * radius) * eta + big_l / radius - v.b / radius * k3
    got = estop.steering_feedforward(v, speed, curvature, k3)
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_steering_feedforward_is_exactly_zero_on_a_straight() -> None:
    for speed in [0.0, 1.0, 30.0]:
        assert estop.steering_feedforward(MKZ, speed, 0.0, 3.0) == 0.0


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf])
def test_bad_speed_names_the_argument(speed: float) -> None:
    with pytest.raises(estop.ControlError, match="speed") as info:
        estop.path_model(MKZ, speed)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, estop.EstopError)
    with pytest.raises(estop.ControlError, match="speed"):
        estop.lqr_gain(MKZ, speed)


def test_bad_weights_name_the_argument() -> None:
    with pytest.raises(estop.ControlError, match=r"`q`.*shape"):
        estop.lqr_gain(MKZ, 10.0, np.eye(3))
    with pytest.raises(estop.ControlError, match=r"`q`.*semidefinite"):
        estop.lqr_gain(MKZ, 10.0, np.diag([1.0, -1.0, 1.0, 0.0]))
    with pytest.raises(estop.ControlError, match=r"`q`.*symmetric"):
        estop.lqr_gain(MKZ, 10.0, np.triu(np.ones((4, 4))))
    for r in [0.0, -1.0, math.nan]:
        with pytest.raises(estop.ControlError, match="`r`"):
            estop.lqr_gain(MKZ, 10.0, None, r)
    with pytest.raises(estop.ControlError, match=r"`r`.*shape"):
        estop.lqr_gain(MKZ, 10.0, None, [1.0, 2.0])
    with pytest.raises(TypeError, match="`q`"):
        estop.lqr_gain(MKZ, 10.0, "identity")
    with pytest.raises(TypeError):
        estop.lqr_gain("mkz", 10.0)  # type: ignore[arg-type]
    # Q that does not see the integrators: no stabilising solution, a SolverError.
    with pytest.raises(estop.SolverError):
        estop.lqr_gain(MKZ, 10.0, np.diag([0.0, 1.0, 0.0, 1.0]))
    with pytest.raises(estop.ControlError, match="speeds"):
        estop.GainSchedule(MKZ, speeds=[3.0, 2.0])
    with pytest.raises(estop.ControlError, match="curvature"):
        estop.steering_feedforward(MKZ, 1.0, math.nan, 1.0)
    with pytest.raises(estop.VehicleError, match="iz"):
        estop.Vehicle(iz=-1.0)


@pytest.fixture(scope="module")
def plan(lane_change: npt.NDArray[np.float64]) -> estop.Plan:
    return estop.plan_stop(lane_change, 15.0)


def test_controller_steps_and_falls_back(plan: estop.Plan) -> None:
    c = estop.Controller(plan, schedule=_SCHEDULE)
    cmd = c.step(0.0, (0.0, 0.0), 0.0, 0.0, 15.0, 0.01)
    assert cmd.status == "tracking"
    assert cmd.fault is None
    assert cmd.steering_angle == 0.01  # seeded by the measured angle, dt = 0
    assert cmd.throttle == 0.0
    assert cmd.steering_wheel_angle == pytest.approx(0.01 * 14.8)
    # 0.5 m left of the path: steer right.
    cmd = c.step(0.1, (1.5, 0.5), 0.0, 0.0, 15.0, 0.01)
    assert cmd.e1 == pytest.approx(0.5, abs=1e-3)
    assert cmd.steering_angle < 0.01
    bad = c.step(0.2, (1.5, 0.5), math.nan, 0.0, 15.0, 0.0)
    assert bad.status == "fallback"
    assert bad.fault == "heading"
    assert bad.steering_angle == cmd.steering_angle
    assert bad.brake_torque >= MKZ.m * MKZ.wheel_radius * 2.5 - 1e-9
    assert dict(bad.as_dict())["throttle"] == 0.0
    # A trajectory works as well as a plan, and can be replaced.
    c2 = estop.Controller(plan.trajectory, MKZ, _SCHEDULE)
    c2.replace_trajectory(estop.plan_stop(estop.scenarios.straight(), 10.0))
    assert c2.trajectory.length == pytest.approx(70.0, rel=1e-9)
    with pytest.raises(TypeError, match="trajectory"):
        estop.Controller([[0, 0], [1, 1]])  # type: ignore[arg-type]
    with pytest.raises(estop.ControlError, match="fallback_deceleration"):
        estop.Controller(plan, fallback_deceleration=-1.0)
    with pytest.raises(estop.ControlError, match="position"):
        c.step(0.3, (1.0, 2.0, 3.0), 0.0, 0.0, 1.0, 0.0)


_finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 0.2),
            _finite,
            _finite,
            _finite,
            st.floats(-10.0, 10.0),
            st.floats(-5.0, 120.0),
            st.floats(-2.0, 2.0),
        ),
        min_size=1,
        max_size=30,
    )
)
def test_controller_step_never_returns_nan_or_inf(
    steps: list[tuple[float, float, float, float, float, float, float]],
) -> None:
    c = estop.Controller(_PLAN, schedule=_SCHEDULE)
    t = 0.0
    for dt, x, y, heading, yaw_rate, speed, delta in steps:
        t += dt
        cmd = c.step(t, (x, y), heading, yaw_rate, speed, delta)
        values = dict(cmd.as_dict())
        assert all(math.isfinite(v) for v in values.values()), values
        assert abs(cmd.steering_angle) <= MKZ.max_steering_angle + 1e-12
        assert 0.0 <= cmd.brake_torque <= 3250.0
        assert cmd.throttle == 0.0


_PLAN = estop.plan_stop(estop.scenarios.lane_change(), 15.0)
