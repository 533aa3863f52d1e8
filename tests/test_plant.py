"""The plant against independent references: the linear bicycle model's matrix exponential
(scipy), steady-state closed forms, braking distances (scipy root finding for the lagged brake),
and properties for bounded inputs (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
from hypothesis import given
from hypothesis import strategies as st

import estop

DT = 0.002
MKZ = estop.Vehicle.mkz()


def bicycle_matrices(v: estop.Vehicle, vx: float) -> tuple[npt.NDArray[np.float64], ...]:
    """Eq. (1-4) at constant v_x as ẋ = A x + B δ with x = (v_y, ψ̇, ψ)."""
    cf, cr, a, b, m, iz = v.c_af, v.c_ar, v.a, v.b, v.m, v.iz
    big_a = np.array(
        [
            [-(cf + cr) / (m * vx), -vx - (a * cf - b * cr) / (m * vx), 0.0],
            [-(a * cf - b * cr) / (iz * vx), -(a * a * cf + b * b * cr) / (iz * vx), 0.0],
            [0.0, 1.0, 0.0],
        ]
    )
    big_b = np.array([cf / m, a * cf / iz, 0.0])
    return big_a, big_b


def hold_speed(plant: estop.Plant, speed: float) -> float:
    """Wheel torque that keeps v_x at `speed` (cancels v_y ψ̇, corrects errors in 0.2 s)."""
    s, v = plant.state, plant.vehicle
    return v.m * v.wheel_radius * (-s.vy * s.yaw_rate + (speed - s.vx) / 0.2)


@pytest.mark.parametrize("speed", [8.0, 15.0, 25.0])
def test_step_response_matches_the_matrix_exponential(speed: float) -> None:
    # A small steering step at constant speed: the plant's (v_y, ψ̇, ψ) follow
    # x(t) = A⁻¹ (e^{At} − I) B δ, evaluated with scipy's expm on the augmented system.
    delta = 0.001
    plant = estop.Plant(speed=speed)
    big_a, big_b = bicycle_matrices(MKZ, speed)
    aug = np.zeros((4, 4))
    aug[:3, :3] = big_a
    aug[:3, 3] = big_b * delta
    worst = 0.0
    for k in range(1, 751):
        plant.step(DT, delta, hold_speed(plant, speed))
        if k % 50 == 0:
            x = scipy.linalg.expm(aug * k * DT)[:3, 3]
            s = plant.state
            got = np.array([s.vy, s.yaw_rate, s.heading])
            worst = max(worst, float(np.max(np.abs(got - x) / np.max(np.abs(x)))))
    # The plant rotates the front forces by δ (O(δ²) = 1e-6) and holds speed by feedback.
    assert worst < 2e-5


@given(speed=st.floats(3.0, 35.0), delta=st.floats(-0.002, 0.002).filter(lambda d: abs(d) > 1e-4))
def test_steady_state_yaw_rate_gain_and_understeer_gradient(speed: float, delta: float) -> None:
    plant = estop.Plant(speed=speed)
    for _ in range(int(3.0 / DT)):
        plant.step(DT, delta, hold_speed(plant, speed))
    s = plant.state
    length, k_us = MKZ.wheelbase, MKZ.understeer_gradient
    # The closed forms are the paper's small-angle model; the plant takes the front slip and
    # forces in the wheel frame, which differs at O(δ²): ≤ 1.1e-5 at δ = 0.002, 35 m/s.
    assert s.yaw_rate / delta == pytest.approx(s.vx / (length + k_us * s.vx**2), rel=3e-5)
    # δ = L/R + K_us a_y with R = v/ψ̇ and a_y = v ψ̇.
    measured = (delta - length * s.yaw_rate / s.vx) / (s.vx * s.yaw_rate)
    assert measured == pytest.approx(k_us, rel=2e-3)


def stop(
    plant: estop.Plant, torque: float, steering: float = 0.0
) -> dict[str, npt.NDArray[np.float64]]:
    """Runs `plant` under constant commands until it stops."""
    out: dict[str, npt.NDArray[np.float64]] = {}
    while not plant.stopped:
        chunk = plant.run(DT, np.full(2000, steering), np.full(2000, torque))
        out = chunk if not out else {k: np.concatenate([out[k], chunk[k]]) for k in out}
        assert plant.state.time < 200.0
    return out


@given(
    speed=st.floats(1.0, 40.0),
    torque=st.floats(300.0, 6000.0),
    efficiency=st.floats(0.5, 1.0),
    tire=st.sampled_from(["linear", "fiala"]),
)
def test_braking_distance_is_v_squared_over_2a(
    speed: float, torque: float, efficiency: float, tire: str
) -> None:
    # μ = 2: no axle locks, so the Fiala tyre transmits the demand too.
    plant = estop.Plant(speed=speed, brake_efficiency=efficiency, tire=tire, mu=2.0)
    trace = stop(plant, -torque)
    a = efficiency * torque / (MKZ.wheel_radius * MKZ.m)
    assert plant.state.position[0] == pytest.approx(speed**2 / (2 * a), rel=1e-9)
    assert plant.stop_time == pytest.approx(speed / a, rel=1e-9)
    assert np.all(trace["vx"] >= 0.0)
    assert np.all(np.diff(trace["x"]) >= 0.0), "the vehicle never reverses"


def test_braking_distance_with_a_lagging_brake() -> None:
    # Deceleration a (1 − e^{−t/T}); the stop time solves v0 = a (t − T (1 − e^{−t/T})).
    speed, torque, tc = 20.0, 3000.0, 0.2
    plant = estop.Plant(speed=speed, torque_time_constant=tc)
    stop(plant, -torque)
    # The plant's brake efficiency defaults to its vehicle's (0.85 for the MKZ).
    assert plant.brake_efficiency == MKZ.brake_efficiency == 0.85
    a = MKZ.brake_efficiency * torque / (MKZ.wheel_radius * MKZ.m)

    def speed_at(t: float) -> float:
        return speed - a * (t - tc * (1.0 - math.exp(-t / tc)))

    t_stop = scipy.optimize.brentq(speed_at, 0.0, 10.0 * speed / a, xtol=1e-14)
    distance, _ = scipy.integrate.quad(speed_at, 0.0, t_stop, epsabs=1e-12)
    assert plant.stop_time == pytest.approx(t_stop, rel=1e-9)
    assert plant.state.position[0] == pytest.approx(distance, rel=1e-9)


def test_friction_limited_braking_on_fiala_tyres() -> None:
    # Both axles locked: the tyres transmit μ F_zf + μ F_zr = μ m g whatever the load transfer.
    mu = 0.3
    plant = estop.Plant(speed=15.0, tire="fiala", mu=mu)
    trace = stop(plant, -10_000.0)
    assert plant.state.position[0] == pytest.approx(15.0**2 / (2 * mu * 9.80665), rel=1e-9)
    moving = trace["vx"] > 0
    assert np.allclose(trace["front_utilization"][moving], 1.0, atol=1e-9)


def test_load_transfer_and_brake_split() -> None:
    plant = estop.Plant(speed=20.0, brake_efficiency=0.85)
    torque = -4000.0
    plant.step(DT, 0.0, torque)
    f = plant.forces
    fx = 0.85 * torque / MKZ.wheel_radius
    moved = MKZ.cg_height * fx / MKZ.wheelbase
    front, rear = MKZ.static_axle_loads
    assert f.front.fz == pytest.approx(front - moved, rel=1e-12)
    assert f.rear.fz == pytest.approx(rear + moved, rel=1e-12)
    assert f.front.fx == pytest.approx(MKZ.front_brake_share * fx, rel=1e-12)
    assert f.rear.fx == pytest.approx((1 - MKZ.front_brake_share) * fx, rel=1e-12)
    assert f.front.utilization == pytest.approx(abs(f.front.fx) / f.front.fz, rel=1e-12)
    assert estop.axle_utilization(f.rear.fx, f.rear.fy, f.rear.fz, 1.0) == pytest.approx(
        f.rear.utilization, rel=1e-12
    )


def test_fiala_agrees_with_linear_at_small_slip_and_saturates_at_large() -> None:
    def turn(tire: str, delta: float) -> estop.Plant:
        plant = estop.Plant(speed=20.0, tire=tire)
        for _ in range(1500):
            plant.step(DT, delta, hold_speed(plant, 20.0))
        return plant

    # Small slip: the Fiala force is the linear one to C|α| / (3 μ F_z) ≈ 0.6 % at α ≈ 0.6 mrad.
    lin, fia = turn("linear", 0.002), turn("fiala", 0.002)
    assert fia.state.yaw_rate == pytest.approx(lin.state.yaw_rate, rel=5e-3)
    # Large steering: the linear tyre leaves the friction circle, the Fiala one cannot, and the
    # car turns less (saturated front: it runs wide).
    lin, fia = turn("linear", 0.12), turn("fiala", 0.12)
    assert lin.forces.front.utilization > 1.0
    assert fia.forces.front.utilization <= 1.0 + 1e-9
    assert fia.state.yaw_rate < 0.9 * lin.state.yaw_rate


def test_steering_actuator_delay_lag_and_rate_limit() -> None:
    plant = estop.Plant(speed=10.0, steering_time_constant=0.05, steering_delay=0.02)
    angles = [plant.step(DT, 0.05, 0.0).steering_angle for _ in range(100)]
    t = DT * np.arange(1, 101)
    expected = np.where(t > 0.02 + 1e-9, 0.05 * (1 - np.exp(-(t - 0.02) / 0.05)), 0.0)
    np.testing.assert_allclose(angles, expected, rtol=1e-9, atol=1e-15)
    # A pure rate limiter ramps at its limit.
    plant = estop.Plant(speed=10.0, steering_rate_limit=0.5)
    ramp = [plant.step(DT, 0.1, 0.0).steering_angle for _ in range(150)]
    np.testing.assert_allclose(ramp[:99], 0.5 * t[:99], rtol=1e-12)
    assert ramp[-1] == 0.1
    # The road-wheel angle never exceeds the vehicle's lock.
    plant = estop.Plant(speed=10.0)
    assert plant.step(DT, 2.0, 0.0).steering_angle == MKZ.max_steering_angle


def test_kinematic_regime_at_walking_pace() -> None:
    plant = estop.Plant(speed=0.3)
    delta = 0.25
    for _ in range(1000):
        plant.step(DT, delta, 0.0)
    s = plant.state
    r = s.vx * math.tan(delta) / MKZ.wheelbase
    assert s.yaw_rate == pytest.approx(r, rel=1e-3)
    assert s.vy == pytest.approx(MKZ.b * r, rel=1e-3)


@given(
    speed=st.floats(0.0, 40.0),
    vy=st.floats(-1.0, 1.0),
    yaw_rate=st.floats(-0.5, 0.5),
    torque=st.floats(200.0, 8000.0),
    tire=st.sampled_from(["linear", "fiala"]),
    mu=st.floats(0.2, 1.2),
)
def test_energy_only_decreases_and_the_stop_is_final(
    speed: float, vy: float, yaw_rate: float, torque: float, tire: str, mu: float
) -> None:
    # With δ = 0 tyres and brakes only dissipate kinetic energy, through the kinematic hand-over
    # to the stop; once stopped, no braking or zero torque moves the vehicle.
    plant = estop.Plant(speed=speed, lateral_velocity=vy, yaw_rate=yaw_rate, tire=tire, mu=mu)
    trace = stop(plant, -torque)
    if speed == 0.0:
        assert plant.stopped
        return
    energy = (
        0.5 * MKZ.m * (trace["vx"] ** 2 + trace["vy"] ** 2) + 0.5 * MKZ.iz * trace["yaw_rate"] ** 2
    )
    assert np.all(np.diff(energy) <= 1e-9 * energy[0])
    assert np.all(np.isfinite(np.column_stack(list(trace.values()))))
    rest = plant.state.position
    after = plant.run(DT, np.full(500, 0.3), np.concatenate([np.zeros(250), np.full(250, -torque)]))
    assert np.all(after["x"] == rest[0])
    assert np.all(after["y"] == rest[1])
    assert np.all(after["vx"] == 0.0)


@given(
    speed=st.floats(0.0, 40.0),
    steering=st.lists(st.floats(-0.6, 0.6), min_size=4, max_size=4),
    torque=st.floats(500.0, 6000.0),
    tire=st.sampled_from(["linear", "fiala"]),
    mu=st.floats(0.2, 1.5),
    time_constant=st.floats(0.0, 0.2),
    delay=st.floats(0.0, 0.05),
    dt=st.sampled_from([0.001, 0.002, 0.005, 0.01]),
)
def test_bounded_inputs_stay_finite_down_to_standstill(
    speed: float,
    steering: list[float],
    torque: float,
    tire: str,
    mu: float,
    time_constant: float,
    delay: float,
    dt: float,
) -> None:
    plant = estop.Plant(
        speed=speed,
        tire=tire,
        mu=mu,
        steering_time_constant=time_constant,
        steering_rate_limit=MKZ.max_steering_rate,
        steering_delay=delay,
    )
    n = int(1.0 / dt)
    commands = np.repeat(np.asarray(steering), n)
    while not plant.stopped:
        trace = plant.run(dt, commands, np.full(commands.size, -torque))
        values = np.column_stack(list(trace.values()))
        assert np.all(np.isfinite(values))
        assert np.all(trace["vx"] >= 0.0)
        assert plant.state.time < 200.0
