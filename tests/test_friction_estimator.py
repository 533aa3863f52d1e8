"""The online friction estimator (estop.FrictionEstimator): its interval holds the road's μ of
a simulated Fiala vehicle, it finds μ at the limit (the whole vehicle sliding transmits μ m g:
|a| = μ g), it says nothing far from the limit, the closed loop records it without changing
the stop, and bad input is named."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import estop

MKZ = estop.Vehicle.mkz()
DT = 0.01  # the DBW Accel report's 100 Hz
EXACT = {
    "cg_uncertainty": 0.0,
    "stiffness_uncertainty": 0.0,
    "brake_efficiency_uncertainty": 0.0,
    "mass_uncertainty": 0.0,
}


def drive(
    mu: float, steer: float, torque: float, speed: float = 15.0, **config: float
) -> tuple[list[dict[str, float | None]], float]:
    """A steering ramp to ``steer`` over 2 s at constant ``torque`` on a Fiala road of ``mu``
    with the drive-by-wire actuators; exact readings each 10 ms. Returns the estimates and the
    largest true utilisation."""
    plant = estop.Plant(
        MKZ, speed=speed, mu=mu, tire="fiala", steering_time_constant=0.05, steering_delay=0.02
    )
    estimator = estop.FrictionEstimator(MKZ, **config)
    estimates, peak = [], 0.0
    for k in range(250):
        s = plant.state
        if s.vx < 6.0:
            break
        f = plant.forces
        peak = max(peak, f.front.utilization, f.rear.utilization)
        ax, ay = plant.specific_force
        estimates.append(
            estimator.update(k * DT, s.vx, s.yaw_rate, s.steering_angle, ax, ay, s.wheel_torque)
        )
        plant.step(DT, steer * min(k * DT / 2.0, 1.0), torque)
    return estimates, peak


@settings(max_examples=25, deadline=None)
@given(
    mu=st.floats(0.3, 1.0),
    steer=st.floats(0.01, 0.25),
    torque=st.floats(-3000.0, 0.0),
)
def test_the_interval_holds_the_road(mu: float, steer: float, torque: float) -> None:
    # Exact vehicle knowledge: within 2 % (a locked axle transmits μ F_z, not its brake share).
    estimates, _ = drive(mu, steer, torque, **EXACT)
    for e in estimates:
        lower, upper = e["lower"], e["upper"]
        assert lower is not None
        assert lower <= 1.02 * mu
        assert upper is None or upper >= mu - 0.01


@pytest.mark.parametrize("mu", [0.3, 0.6, 0.9])
def test_at_the_limit_it_finds_mu(mu: float) -> None:
    estimates, peak = drive(mu, 0.3, 0.0, **EXACT)
    assert peak > 0.99
    last = estimates[-1]
    estimate = last["estimate"]
    assert estimate is not None, last
    assert abs(estimate - mu) < 0.03, last


def test_far_from_the_limit_it_says_nothing() -> None:
    estimates, peak = drive(1.0, 0.02, -800.0)
    assert peak < 0.3
    assert all(e["upper"] is None and e["estimate"] is None for e in estimates)
    lower = estimates[-1]["lower"]
    assert lower is not None
    assert 0.0 < lower < 0.3


def test_run_over_arrays_matches_update() -> None:
    plant = estop.Plant(MKZ, speed=15.0, mu=0.4, tire="fiala")
    rows = []
    for k in range(150):
        s = plant.state
        ax, ay = plant.specific_force
        rows.append((k * DT, s.vx, s.yaw_rate, s.steering_angle, ax, ay, s.wheel_torque))
        plant.step(DT, min(0.002 * k, 0.2), -1500.0)
    columns = [np.array(c) for c in zip(*rows, strict=True)]
    batch = estop.FrictionEstimator(MKZ).run(*columns)
    one = estop.FrictionEstimator(MKZ)
    for k, row in enumerate(rows):
        e = one.update(*row)
        assert batch["lower"][k] == e["lower"]
        assert (math.isnan(batch["upper"][k]) and e["upper"] is None) or batch["upper"][k] == e[
            "upper"
        ]
    assert one.estimate == e


def test_the_loop_records_the_interval_and_the_paper_plant_shows_nothing() -> None:
    w = estop.scenarios.lane_change()
    wet = estop.simulate(w, 13.4, plant=estop.RealisticPlant(mu_range=(0.3, 0.3)), trial=2)
    c = wet.columns()
    assert {"mu_lower", "mu_upper", "mu_estimate"} <= set(c)
    bounded = np.isfinite(c["mu_upper"])
    assert bounded.any()
    assert np.all(c["mu_upper"][bounded] >= 0.3 - 0.01)
    assert np.all(c["mu_lower"] <= 0.3 * 1.02)
    # The paper's linear tyre has no limit: never an upper bound, and the stop is unchanged by
    # the estimator, which only observes (the paper's figures' fingerprints are checked elsewhere).
    paper = estop.simulate(w, 15.0).columns()
    assert np.all(np.isnan(paper["mu_upper"]))
    assert np.all(np.isnan(paper["mu_estimate"]))


def test_the_gateway_learns_the_road_from_its_reports() -> None:
    # The gateway loop: the supervisor reads the DBW's Accel and BrakeInfo reports.
    w = estop.scenarios.lane_change()
    wet = estop.simulate(
        w, 15.0, plant=estop.RealisticPlant(mu_range=(0.3, 0.3)), trial=1, loop="gateway"
    )
    upper = wet.columns()["mu_upper"]
    bounded = np.isfinite(upper)
    assert bounded.any()
    assert np.all(upper[bounded] >= 0.3 - 0.01)


def test_the_accelerometer_has_its_own_noise_stream() -> None:
    plant = estop.Plant(MKZ, speed=10.0)
    quiet = estop.Sensors(3, acceleration_noise=0.0)
    noisy = estop.Sensors(3)
    assert quiet.measure_acceleration(plant) == plant.specific_force
    a = np.array([noisy.measure_acceleration(plant) for _ in range(4000)])
    assert abs(a.std() / 0.05 - 1.0) < 0.05
    # Reading it leaves the other measurements as they were.
    first, second = estop.Sensors(3), estop.Sensors(3)
    second.measure_acceleration(plant)
    assert first.measure(plant) == second.measure(plant)


@pytest.mark.parametrize(
    ("config", "name"),
    [
        ({"cg_uncertainty": 5.0}, "cg_uncertainty"),
        ({"stiffness_uncertainty": 1.0}, "stiffness_uncertainty"),
        ({"filter_time_constant": 0.0}, "filter_time_constant"),
        ({"evidence_window": math.nan}, "evidence_window"),
        ({"min_speed": -1.0}, "min_speed"),
        ({"estimate_width": 0.0}, "estimate_width"),
        ({"ratio_uncertainty": -0.1}, "ratio_uncertainty"),
        ({"brake_efficiency_uncertainty": 0.9}, "brake_efficiency_uncertainty"),
        ({"mass_uncertainty": -1.0}, "mass_uncertainty"),
        ({"lateral_velocity": math.inf}, "lateral_velocity"),
    ],
)
def test_bad_settings_are_named(config: dict[str, float], name: str) -> None:
    with pytest.raises(estop.EstimationError, match=name):
        estop.FrictionEstimator(MKZ, **config)


def test_bad_readings_are_named() -> None:
    e = estop.FrictionEstimator()
    e.update(0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(estop.EstimationError, match="speed"):
        e.update(0.01, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(estop.EstimationError, match="time"):
        e.update(0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(estop.EstimationError, match="wheel_torque"):
        e.update(0.02, 10.0, 0.0, 0.0, 0.0, 0.0, math.inf)
    with pytest.raises(estop.EstimationError, match="speed"):
        e.run([0.1, 0.2], [10.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
