"""plan_stop: the canonical lane change (the paper's claims) and properties of both profiles."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop
from tests.strategies import paths, speeds

G = 9.80665


def test_lane_change_scenario_matches_the_issue() -> None:
    w = estop.scenarios.lane_change()
    assert w.shape == (15, 2)
    np.testing.assert_allclose(w[:, 0], np.arange(0, 71, 5))
    assert w[0].tolist() == [0.0, 0.0]
    assert w[-1, 1] == pytest.approx(4.0)
    assert np.all(w[w[:, 0] <= 15, 1] == 0)


@pytest.mark.parametrize("profile", ["constant", "friction_aware"])
def test_at_15_m_s_both_profiles_stay_inside_the_friction_circle(
    lane_change: npt.NDArray[np.float64], profile: str
) -> None:
    plan = estop.plan_stop(lane_change, 15.0, profile=profile)
    assert not plan.exceeds_friction
    assert plan.peak_friction_utilization < 1.0


def test_at_20_m_s_only_the_optimal_plan_keeps_both_axles_inside(
    lane_change: npt.NDArray[np.float64],
) -> None:
    constant = estop.plan_stop(lane_change, 20.0)
    aware = estop.plan_stop(lane_change, 20.0, profile="friction_aware")
    optimal = estop.plan_stop(lane_change, 20.0, profile="optimal")
    assert constant.exceeds_friction
    assert constant.peak_acceleration > G
    # The friction-aware plan keeps |a| below mu g, but with brake efficiency 0.85 its rear
    # axle, unloaded by the braking, is beyond its circle.
    assert aware.peak_acceleration < G
    assert aware.peak_worse_axle_utilization > 1.0
    assert aware.exceeds_friction
    assert aware.verdict == "infeasible"
    assert not optimal.exceeds_friction
    assert optimal.peak_worse_axle_utilization < aware.peak_worse_axle_utilization
    assert optimal.peak_worse_axle_utilization == max(
        optimal.peak_loaded_front_utilization, optimal.peak_loaded_rear_utilization
    )
    details = aware.friction_aware
    assert details is not None
    assert details.outcome == "split"
    # The vehicle brakes harder before the turn and more gently after it.
    assert details.first_acceleration < constant.constant_acceleration < details.second_acceleration
    assert aware.phases[0][1] == details.first_acceleration


@pytest.mark.parametrize("speed", [13.4, 15.0, 20.0])
def test_min_jerk_peak_lateral_is_below_the_cubic_spline(
    lane_change: npt.NDArray[np.float64], speed: float
) -> None:
    plan = estop.plan_stop(lane_change, speed)
    spline = estop.cubic_spline(lane_change, plan.knot_times)
    t = np.linspace(0, spline.duration, 20_001)
    assert plan.peak_lateral_acceleration < np.abs(spline.lateral_acceleration(t)).max()


def test_balance_condition_of_the_split(lane_change: npt.NDArray[np.float64]) -> None:
    # At 15 m/s the brakes can give the paper's balance, and the split is its closed form.
    aware = estop.plan_stop(lane_change, 15.0, profile="friction_aware")
    d = aware.friction_aware
    assert d is not None
    assert d.outcome == "split"
    length = aware.phases[-1][0]
    u = d.transition_speed**2
    d1, d2 = d.critical_distance, length - d.critical_distance
    assert d.first_acceleration == pytest.approx((u - 225.0) / (2 * d1), rel=1e-12)
    assert d.second_acceleration == pytest.approx(-u / (2 * d2), rel=1e-12)
    lateral = u * d.critical_curvature
    assert abs(d.first_acceleration) == pytest.approx(np.hypot(d.second_acceleration, lateral))


def test_phases_stay_within_the_brakes(lane_change: npt.NDArray[np.float64]) -> None:
    # At 20 m/s the balance would need more than the brake torque limit gives.
    vehicle = estop.Vehicle.mkz()
    aware = estop.plan_stop(lane_change, 20.0, profile="friction_aware")
    assert aware.friction_aware is not None
    assert aware.friction_aware.first_acceleration == pytest.approx(-vehicle.max_deceleration)
    assert not aware.exceeds_brake_limit
    assert min(a for _, a in aware.phases) >= -vehicle.max_deceleration * (1 + 1e-9)
    stronger = estop.Vehicle(max_brake_torque=6000.0)
    free = estop.plan_stop(lane_change, 20.0, profile="friction_aware", vehicle=stronger)
    assert free.friction_aware is not None
    assert free.friction_aware.first_acceleration < -vehicle.max_deceleration


def test_reported_peaks_match_dense_sampling(lane_change: npt.NDArray[np.float64]) -> None:
    plan = estop.plan_stop(lane_change, 20.0, profile="friction_aware")
    t = np.linspace(0, plan.trajectory.duration, 50_001)
    acc = np.linalg.norm(plan.trajectory.sample(t).acceleration, axis=1)
    assert plan.peak_acceleration == pytest.approx(acc.max(), rel=1e-6)
    assert plan.peak_acceleration >= acc.max() - 1e-12
    assert plan.peak_friction_utilization == pytest.approx(acc.max() / (G * plan.mu), rel=1e-6)
    # The whole vehicle's eq. (20) along the plan is the peak's own formula, sample by sample.
    assert np.array_equal(plan.friction_utilization(t), acc / (G * plan.mu))
    assert plan.peak_friction_utilization >= plan.friction_utilization(t).max() - 1e-12
    front, rear = plan.axle_utilization(t)
    assert plan.peak_front_utilization == pytest.approx(front.max(), rel=1e-6)
    assert plan.peak_rear_utilization == pytest.approx(rear.max(), rel=1e-6)


def test_straight_path_falls_back_and_says_why() -> None:
    plan = estop.plan_stop(estop.scenarios.straight(), 15.0, profile="friction_aware")
    d = plan.friction_aware
    assert d is not None
    assert d.outcome == "constant_fallback"
    assert d.reason is not None
    assert "lateral" in d.reason


def test_curve_at_the_start_never_gets_worse() -> None:
    # A turn that starts at the trigger point: the paper's split cannot help there.
    theta = np.linspace(0, np.pi / 3, 12)
    w = 40.0 * np.column_stack([np.sin(theta), 1 - np.cos(theta)])
    constant = estop.plan_stop(w, 15.0)
    aware = estop.plan_stop(w, 15.0, profile="friction_aware")
    assert aware.peak_acceleration <= constant.peak_acceleration
    assert aware.friction_aware is not None
    assert aware.friction_aware.outcome in {"split", "refined", "constant_fallback"}


def test_short_path_is_planned_and_flagged() -> None:
    w = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    plan = estop.plan_stop(w, 20.0)
    assert plan.exceeds_friction
    assert plan.exceeds_brake_limit
    assert plan.constant_acceleration == pytest.approx(-20.0)


@given(paths(min_points=3, max_points=20), speeds)
def test_friction_aware_never_above_constant(w: npt.NDArray[np.float64], speed: float) -> None:
    constant = estop.plan_stop(w, speed)
    aware = estop.plan_stop(w, speed, profile="friction_aware")
    assert aware.peak_acceleration <= constant.peak_acceleration * (1 + 1e-12)
    end = aware.trajectory.sample([aware.trajectory.end_time])
    assert np.abs(end.velocity).max() < 1e-8 * speed
    np.testing.assert_allclose(aware.trajectory.sample(aware.knot_times).position, w, atol=1e-8)


@given(paths(), speeds, st.floats(-np.pi, np.pi), st.floats(-3.0, 1.0))
def test_heading_and_start_acceleration_are_honoured(
    w: npt.NDArray[np.float64], speed: float, heading: float, acceleration: float
) -> None:
    plan = estop.plan_stop(w, speed, heading=heading, acceleration=acceleration)
    start = plan.trajectory.sample([0.0])
    direction = np.array([np.cos(heading), np.sin(heading)])
    np.testing.assert_allclose(start.velocity[0], speed * direction, atol=1e-8 * speed)
    np.testing.assert_allclose(start.acceleration[0], acceleration * direction, atol=1e-7)
    assert plan.heading == heading


def test_default_heading_is_the_first_segment() -> None:
    w = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]])
    plan = estop.plan_stop(w, 10.0)
    assert plan.heading == pytest.approx(np.arctan2(4, 3))


@pytest.mark.parametrize("speed", [13.4, 15.0, 18.0, 20.0])
def test_the_optimal_plan_is_within_5_percent_of_the_bound(
    lane_change: npt.NDArray[np.float64], speed: float
) -> None:
    # The paper's vehicle (brake efficiency 1): the bound by bisection on a forward
    # max-braking pass, computed independently of the optimal profile's programs.
    vehicle = estop.Vehicle.paper()
    axle, point_mass = estop.utilization_bound(lane_change, speed, vehicle=vehicle)
    plan = estop.plan_stop(lane_change, speed, profile="optimal", vehicle=vehicle)
    aware = estop.plan_stop(lane_change, speed, profile="friction_aware", vehicle=vehicle)
    assert 0.98 * axle <= plan.peak_worse_axle_utilization <= 1.05 * axle
    assert plan.peak_friction_utilization >= 0.98 * point_mass
    assert plan.peak_worse_axle_utilization <= aware.peak_worse_axle_utilization
    assert plan.verdict == ("feasible" if plan.peak_worse_axle_utilization <= 0.9 else "marginal")
    # The bound's entry speed: the bound reaches the circle there.
    top = estop.max_entry_speed(lane_change, vehicle=vehicle)
    at_top, _ = estop.utilization_bound(lane_change, top, vehicle=vehicle)
    assert at_top == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize("speed", [18.0, 20.0])
def test_the_optimal_plan_keeps_the_steering_rate_with_the_mkz_brakes(
    lane_change: npt.NDArray[np.float64], speed: float
) -> None:
    # Brake efficiency 0.85 moves the braking into the turns; the fitted trajectory once asked
    # 0.71 and 0.64 rad/s there of the 0.59 rad/s actuator.
    vehicle = estop.Vehicle.mkz()
    plan = estop.plan_stop(lane_change, speed, profile="optimal", vehicle=vehicle)
    axle, _ = estop.utilization_bound(lane_change, speed, vehicle=vehicle)
    assert plan.peak_steering_rate <= vehicle.max_steering_rate
    assert plan.peak_steering_angle <= vehicle.max_steering_angle
    assert plan.verdict != "infeasible"
    assert plan.peak_worse_axle_utilization <= 1.05 * axle


@pytest.mark.parametrize(
    "vehicle", [estop.Vehicle.paper(), estop.Vehicle.mkz()], ids=["paper", "mkz"]
)
def test_the_optimal_max_entry_speed_at_half_friction(
    lane_change: npt.NDArray[np.float64], vehicle: estop.Vehicle
) -> None:
    # The bisection probes 17.06 m/s with the paper's vehicle, where a profile program ends
    # AlmostSolved: its point is checked against every constraint and the plan measured.
    top = estop.max_entry_speed(lane_change, mu=0.5, vehicle=vehicle, profile="optimal")
    bound_top = estop.max_entry_speed(lane_change, mu=0.5, vehicle=vehicle)
    # No profile stays inside beyond the bound's speed (to the bisection's 1 mm/s and the
    # plan's own path, see `utilization_bound`), and optimal comes within 5 % of it.
    assert 0.95 * bound_top <= top <= 1.01 * bound_top
    plan = estop.plan_stop(lane_change, top, mu=0.5, profile="optimal", vehicle=vehicle)
    assert plan.peak_worse_axle_utilization <= 1.0
