"""The path-tracking laws in closed loop: every stop ends at standstill, the model-predictive law
survives the actuators' limits where the LQR diverges, and no input makes a law's command
non-finite.

Each case is one closed-loop run of the canonical lane change (about 0.1 s with the release
extension); the robustness grid is a coarse corner set of the one in the closing note
(``cargo run --release -p estop-core --example control_laws -- grid mpc`` runs all 600).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given
from hypothesis import strategies as st

import estop

W = estop.scenarios.lane_change()
MKZ = estop.Vehicle.mkz()
LAWS = ("lqr", "lag_lqr", "mpc")


def _fiala(
    lag: float = 0.05,
    delay: float = 0.02,
    *,
    c_af: float = 0.0,
    c_ar: float = 0.0,
    mu: float | None = None,
) -> estop.PlantSettings:
    """The drive-by-wire plant with Fiala tyres, a steering lag and delay, and the cornering
    stiffnesses moved by `c_af`, `c_ar` standard deviations of Table 3."""
    params = dict(MKZ.as_dict()) | {
        "c_af": MKZ.c_af + 12_000.0 * c_af,
        "c_ar": MKZ.c_ar + 18_500.0 * c_ar,
    }
    vehicle = estop.Vehicle(**params)
    return estop.PlantSettings(
        vehicle,
        mu=mu,
        tire="fiala",
        steering_time_constant=lag,
        steering_rate_limit=MKZ.max_steering_rate,
        steering_delay=delay,
        torque_time_constant=0.1,
        torque_delay=0.02,
    )


def test_a_diverging_lqr_still_stops_at_standstill() -> None:
    """The LQR leaves the path with a 0.15 s steering lag on Fiala tyres; the lost-tracking stop
    brakes it to rest instead of letting it drive on."""
    plant = estop.PlantSettings(tire="fiala", steering_time_constant=0.15)
    r = estop.simulate(W, 15.0, noise=False, plant=plant, profile="constant", law="lqr")
    assert r.summary["max_lateral_error"] > 2.0  # it did diverge
    assert not r.summary["timed_out"]
    assert "tracking_lost" in set(r.status)
    lost = np.flatnonzero(r.status == "tracking_lost")
    # Latched: once lost, lost to the end, and braking hard enough to stop.
    assert np.all(r.status[lost[0] :] == "tracking_lost")
    assert r.summary["stop_time"] < 15.0


@pytest.mark.parametrize("law", LAWS)
def test_every_monte_carlo_trial_stops(law: str) -> None:
    """A short campaign on the drive-by-wire plant at 15 m/s, where the LQR leaves the path on
    a fifth of the Table 3 vehicles: no trial times out, whatever the law."""
    r = estop.monte_carlo(W, 15.0, trials=24, seed=1, plant=estop.PlantSettings.dbw(), law=law)
    assert not np.any(r.timed_out)


def test_mpc_tracks_the_slow_steering_case_the_lqr_loses() -> None:
    """The issue's case: 15 m/s, Fiala tyres, a 0.15 s steering lag, a plan at 0.70 of the worse
    axle's circle. The LQR leaves the path by metres; the MPC identifies the lag and tracks."""
    plant = estop.PlantSettings(tire="fiala", steering_time_constant=0.15)
    r = estop.simulate(W, 15.0, noise=False, plant=plant, law="mpc")
    s = r.summary
    assert s["max_lateral_error"] <= 0.15, s
    assert s["stop_error"] <= 0.5, s
    assert not s["timed_out"]
    assert set(r.status) <= {"tracking", "standstill"}


@pytest.mark.parametrize("speed", [18.0, 20.0])
@pytest.mark.parametrize("profile", ["constant", "friction_aware"])
@pytest.mark.parametrize("tire", ["linear", "fiala"])
def test_mpc_is_graceful_where_the_plan_is_too_hard(speed: float, profile: str, tire: str) -> None:
    """Drive-by-wire actuators at 18 and 20 m/s (plans up to 1.33 of a circle): the MPC stays
    within 0.5 m of the path and stops."""
    r = estop.simulate(
        W, speed, profile=profile, noise=False, plant=estop.PlantSettings.dbw(tire=tire), law="mpc"
    )
    s = r.summary
    assert s["max_lateral_error"] <= 0.5, s
    assert not s["timed_out"]
    assert "tracking_lost" not in set(r.status)


@pytest.mark.parametrize("speed", [13.4, 15.0])
@pytest.mark.parametrize("profile", ["constant", "friction_aware"])
@pytest.mark.parametrize("tire", ["linear", "fiala"])
def test_mpc_on_feasible_plans_stays_centimetric(speed: float, profile: str, tire: str) -> None:
    """Where the LQR is good (drive-by-wire actuators, 13.4 and 15 m/s): the MPC within 5 cm,
    and within 1.5 x the LQR's peak on linear tyres. (On Fiala tyres its linear-tyre model
    under-predicts the steering a saturating tyre needs and it reaches 1.1-5x the LQR's few
    millimetres: see the closing note.)"""
    plant = estop.PlantSettings.dbw(tire=tire)
    peak = {
        law: estop.simulate(W, speed, profile=profile, noise=False, plant=plant, law=law).summary[
            "max_lateral_error"
        ]
        for law in ("lqr", "mpc")
    }
    assert peak["mpc"] <= 0.05, peak
    if tire == "linear":
        assert peak["mpc"] <= max(1.5 * peak["lqr"], 0.003), peak


# The coarse robustness grid: Fiala tyres, plans whose worse-axle peak is at most 0.8, the
# steering from ideal to 0.2 s lag + 0.05 s delay, Table 3's +/-2 sigma cornering stiffness
# corners, mu 1 and 0.8.
GRID_PLANS = [
    (13.4, "constant", 1.0),
    (15.0, "constant", 1.0),
    (18.0, "friction_aware", 1.0),
    (13.4, "constant", 0.8),
]
GRID_ACTUATORS = [(0.0, 0.0), (0.05, 0.02), (0.2, 0.05)]
GRID_STIFFNESS = [(0.0, 0.0), (2.0, -2.0), (-2.0, 2.0)]


@pytest.mark.parametrize(("speed", "profile", "mu"), GRID_PLANS)
@pytest.mark.parametrize(("lag", "delay"), GRID_ACTUATORS)
@pytest.mark.parametrize(("c_af", "c_ar"), GRID_STIFFNESS)
def test_mpc_robustness_grid(
    speed: float, profile: str, mu: float, lag: float, delay: float, c_af: float, c_ar: float
) -> None:
    """Every plan at most 0.8 of a circle is tracked within the paper's 15 cm, and stops. The
    exception is the understeering corner (front stiffness -2 sigma) with the slowest
    steering (0.25 s of lag and delay), which reaches 0.22-0.25 m (the worst case of the full
    grid, named in the closing note): the MPC's model over-estimates the front axle by 25 %
    and the slow actuator leaves the feedback too little bandwidth to make up for it. It is
    held to 0.3 m here, not hidden."""
    plan = estop.plan_stop(W, speed, profile=profile, mu=mu)
    assert max(plan.peak_loaded_front_utilization, plan.peak_loaded_rear_utilization) <= 0.8
    r = estop.simulate(
        W, speed, profile=profile, mu=mu, plant=_fiala(lag, delay, c_af=c_af, c_ar=c_ar), law="mpc"
    )
    s = r.summary
    bound = 0.3 if (c_af < 0 and lag + delay >= 0.2) else 0.15
    assert s["max_lateral_error"] <= bound, s
    assert not s["timed_out"]
    assert s["stop_error"] <= 1.0, s


def test_lag_lqr_gain_is_the_lqr_of_the_augmented_model() -> None:
    """The lag-augmented gain is a discrete design held over 2 ms with Q h and R h: against
    python-control's dlqr on scipy's zero-order hold of the same 6-state model (the same
    problem, within 1e-6), and against the continuous LQR it stands for (within 3 %: the
    design period's O(h) difference, h |eig| = 0.04 for the fastest closed-loop pole)."""
    h = 0.002
    for speed in (5.0, 15.0, 30.0):
        a, b = estop.path_model(MKZ, speed)
        lag = 0.05 + 0.02
        big_a = np.zeros((6, 6))
        big_a[:4, :4] = a
        big_a[:4, 4] = b[:, 0]
        big_a[4, 4] = -1.0 / lag
        big_a[4, 5] = 1.0 / lag
        big_b = np.zeros((6, 1))
        big_b[5, 0] = 1.0
        q = np.diag([30.0, 0.0, 1.0, 1.0, 0.0, 1.0])
        r = np.array([[0.01]])
        ad, bd, *_ = scipy.signal.cont2discrete((big_a, big_b, np.eye(6), np.zeros((6, 1))), h)
        k_discrete, _, _ = control.dlqr(ad, bd, q * h, r * h)
        k_continuous, _, _ = control.lqr(big_a, big_b, q, r)
        k = estop.lag_lqr_gain(MKZ, speed, q=np.diag(q), r=0.01)
        assert k.shape == (1, 6)
        np.testing.assert_allclose(k, k_discrete, rtol=1e-6, atol=1e-6 * np.abs(k_discrete).max())
        np.testing.assert_allclose(
            k, k_continuous, rtol=3e-2, atol=3e-2 * np.abs(k_continuous).max()
        )


def test_bad_law_and_settings_are_named() -> None:
    plan = estop.plan_stop(W, 15.0)
    with pytest.raises(estop.ControlError, match="`law`"):
        estop.Controller(plan, law="pid")
    with pytest.raises(estop.ControlError, match="`mu`"):
        estop.Controller(plan, law="mpc", mu=-1.0)
    with pytest.raises(estop.ControlError, match="`law`"):
        estop.simulate(W, 15.0, law="")
    assert estop.Controller(plan, law="MPC").law == "mpc"


_finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
_PLAN = estop.plan_stop(W, 15.0)


@pytest.mark.parametrize("law", ["lag_lqr", "mpc"])
@given(
    steps=st.lists(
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
        max_size=20,
    )
)
def test_lag_aware_laws_never_return_nan_or_inf(
    law: str, steps: list[tuple[float, float, float, float, float, float, float]]
) -> None:
    """Any measurements, even absurd or invalid ones: finite commands within the actuators'
    limits (a rejected measurement is a fallback, a failed solve the LQR's command)."""
    c = estop.Controller(_PLAN, law=law)
    t = 0.0
    for dt, x, y, heading, yaw_rate, speed, delta in steps:
        t += dt
        cmd = c.step(t, (x, y), heading, yaw_rate, speed, delta)
        values = dict(cmd.as_dict())
        assert all(math.isfinite(v) for v in values.values()), values
        assert abs(cmd.steering_angle) <= MKZ.max_steering_angle + 1e-12
        assert 0.0 <= cmd.brake_torque <= 3250.0
        assert cmd.throttle == 0.0
