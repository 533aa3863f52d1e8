"""Closed-loop simulation (estop.simulate): the issue's must-show results, the time series
against independent computations, and bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop

Waypoints = npt.NDArray[np.float64]


@pytest.fixture(scope="module")
def lane() -> Waypoints:
    return estop.scenarios.lane_change()


@pytest.fixture(scope="module")
def baseline(lane: Waypoints) -> estop.SimResult:
    """15 m/s, constant profile, exact parameters, no noise (section 4.1)."""
    return estop.simulate(lane, 15.0, noise=False)


def test_baseline_tracks_within_two_centimetres_and_stops_at_the_end(
    baseline: estop.SimResult, lane: Waypoints
) -> None:
    r = baseline
    assert r.max_lateral_error <= 0.02
    assert r.stop_error <= 0.5
    assert not r.timed_out
    assert r.fallbacks == 0
    # The stop position is the last sample, at rest, and its distance to the path end.
    assert np.array_equal(r.position[-1], r.stop_position)
    assert r.speed[-1] == 0.0
    assert r.stop_error == pytest.approx(float(np.hypot(*(r.stop_position - lane[-1]))), abs=1e-12)
    # The peak is the maximum over the recorded samples (every step is recorded by default).
    assert r.max_lateral_error == pytest.approx(float(np.abs(r.lateral_error).max()), abs=0)


def test_time_series_are_consistent(baseline: estop.SimResult) -> None:
    r = baseline
    n = len(r.t)
    for name in ("speed", "heading", "steering", "lateral_error", "front_utilization"):
        assert getattr(r, name).shape == (n,)
    assert r.position.shape == (n, 2)
    assert r.reference_position.shape == (n, 2)
    # 500 Hz, starting at the trigger at the first waypoint at 15 m/s heading along the path.
    assert np.allclose(np.diff(r.t[:-1]), 0.002, atol=1e-12)
    assert r.t[0] == 0.0
    assert r.speed[0] == 15.0
    assert np.array_equal(r.position[0], [0.0, 0.0])
    # Utilisation is eq. (20) of the recorded forces (estop.axle_utilization as reference).
    for i in range(0, n - 1, 211):
        for axle, u in ((r.front, r.front_utilization), (r.rear, r.rear_utilization)):
            ref = estop.axle_utilization(axle.fx[i], axle.fy[i], axle.fz[i], 1.0)
            assert u[i] == pytest.approx(ref, rel=1e-12)
    # True lateral error = projection of (p - p_ref) on the reference normal; with exact
    # sensors it equals the controller's e1.
    normal = np.column_stack([-np.sin(r.reference_heading), np.cos(r.reference_heading)])
    e1 = np.einsum("ij,ij->i", r.position - r.reference_position, normal)
    assert np.allclose(e1[:-1], r.lateral_error[:-1], atol=1e-12)
    assert np.allclose(r.e1[:-1], r.lateral_error[:-1], atol=1e-12)
    # Planned speed at the closest point: the plan's speed at the reference time.
    k = slice(0, n - 1, 97)
    assert np.allclose(
        r.reference_speed[k], r.plan.trajectory.speed(r.reference_time[k]), atol=1e-9
    )
    # The braking command is the negative part of the wheel torque (at standstill the
    # controller's brake-torque field also carries its hold torque).
    moving = r.status != "standstill"
    assert np.allclose(r.brake_torque[moving], np.maximum(-r.wheel_torque_command[moving], 0.0))
    assert (r.brake_torque[~moving] >= np.maximum(-r.wheel_torque_command[~moving], 0.0)).all()
    assert set(r.status) <= {"tracking", "standstill"}


def test_position_integrates_the_body_velocities(baseline: estop.SimResult) -> None:
    """Tangent-frame mechanization: trapezoidal integration of the world-frame velocity
    reproduces the path (an independent check of x, y against v_x, v_y, ψ)."""
    r = baseline
    m = slice(0, len(r.t) - 1)
    c, s = np.cos(r.heading[m]), np.sin(r.heading[m])
    vx, vy = r.speed[m], r.lateral_velocity[m]
    vel = np.column_stack([vx * c - vy * s, vx * s + vy * c])
    dt = np.diff(r.t[m])[:, None]
    p = r.position[0] + np.vstack([[0, 0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
    assert np.abs(p - r.position[m]).max() < 2e-3


def test_friction_aware_keeps_the_front_inside_at_20_m_s(lane: Waypoints) -> None:
    # The paper's Figures 10-11, on its design vehicle (brake efficiency 1.0).
    paper = estop.Vehicle.paper()
    constant = estop.simulate(lane, 20.0, noise=False, vehicle=paper, profile="constant", law="lqr")
    aware = estop.simulate(
        lane, 20.0, profile="friction_aware", noise=False, vehicle=paper, law="lqr"
    )
    assert constant.max_front_utilization > 1.0
    assert aware.max_front_utilization < 1.0
    assert (constant.front_utilization > 1.0).any()
    assert not (aware.front_utilization > 1.0).any()
    assert not (aware.rear_utilization > 1.0).any()
    assert aware.stop_error <= 0.5
    assert aware.fallbacks == 0
    assert aware.plan.friction_aware is not None


def test_noise_is_seeded(lane: Waypoints) -> None:
    a = estop.simulate(lane, 12.0, seed=3)
    b = estop.simulate(lane, 12.0, seed=3)
    c = estop.simulate(lane, 12.0, seed=4)
    assert np.array_equal(a.lateral_error, b.lateral_error)
    assert not np.array_equal(a.lateral_error, c.lateral_error)
    # Noise on the heading only: the position measurements stay exact.
    assert np.allclose(a.e1[:-1], a.lateral_error[:-1], atol=1e-12)
    assert a.noise == {
        "position": 0.0,
        "heading": 0.004,
        "yaw_rate": 0.000192,
        "speed": 0.0,
        "steering_angle": 0.0,
        "acceleration": 0.05,
    }
    d = estop.simulate(lane, 12.0, noise={"position": 0.01})
    assert not np.allclose(d.e1[:-1], d.lateral_error[:-1], atol=1e-6)


def test_plant_settings_change_the_plant(lane: Waypoints) -> None:
    dbw = estop.PlantSettings.dbw()
    assert dbw.steering[0] == 0.05
    assert dbw.steering[2] == 0.02
    r = estop.simulate(lane, 15.0, noise=False, plant=dbw)
    # The road wheels lag the command: the gap is visible, the run still stops.
    assert np.abs(r.steering[1:] - r.steering_command[:-1]).max() > 1e-3
    assert r.stop_error <= 0.5
    # A dict of PlantSettings keywords; the plant's own mu and a saturating tyre.
    wet = estop.simulate(
        lane, 15.0, noise=False, plant={"mu": 0.5, "tire": "fiala", "brake_efficiency": 0.9}
    )
    assert wet.plant["mu"] == 0.5
    assert wet.plant["tire"] == "fiala"
    assert wet.max_front_utilization <= 1.0 + 1e-9
    heavy = estop.Vehicle(**{**dict(estop.Vehicle.mkz().as_dict()), "m": 2100.0})
    h = estop.simulate(lane, 15.0, noise=False, plant=estop.PlantSettings(heavy))
    assert h.plant["vehicle"] == heavy
    assert h.max_lateral_error != pytest.approx(0.0)


def test_decimation_and_files(lane: Waypoints, tmp_path: Path) -> None:
    full = estop.simulate(lane, 10.0, noise=False)
    sparse = estop.simulate(lane, 10.0, noise=False, record_every=10)
    assert len(sparse.t) == math.ceil((len(full.t) - 1) / 10) + 1
    assert np.array_equal(sparse.t[:-1], full.t[:-1:10])
    assert sparse.max_lateral_error == full.max_lateral_error
    sparse.save_csv(tmp_path / "s.csv")
    lines = (tmp_path / "s.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header == [f"{n} [{u}]" if u else n for n, u in estop._core.TRACE_COLUMNS]
    data = np.loadtxt(tmp_path / "s.csv", delimiter=",", skiprows=1)
    column = header.index("lateral_error [m]")
    assert np.allclose(data[:, column], sparse.lateral_error, rtol=1e-8, atol=1e-12)
    sparse.save_npz(tmp_path / "s.npz")
    with np.load(tmp_path / "s.npz") as z:
        assert np.array_equal(z["front_fy"], sparse.front.fy)


def test_timeout_is_flagged(lane: Waypoints) -> None:
    r = estop.simulate(lane, 15.0, noise=False, plant={"brake_efficiency": 0.05}, timeout=1.0)
    assert r.timed_out
    assert r.stop_error > 1.0


@pytest.mark.parametrize(
    ("kwargs", "error", "argument"),
    [
        ({"speed": -1.0}, estop.PlanningError, "speed"),
        ({"speed": math.nan}, estop.PlanningError, "speed"),
        ({"profile": "fast"}, estop.PlanningError, "profile"),
        ({"mu": 0.0}, estop.PlanningError, "mu"),
        ({"seed": -1}, estop.SimulationError, "seed"),
        ({"control_rate": 0.0}, estop.SimulationError, "control_rate"),
        ({"timeout": math.inf}, estop.SimulationError, "timeout"),
        ({"record_every": 0}, estop.SimulationError, "record_every"),
        ({"noise": {"heading": -1.0}}, estop.SimulationError, "heading_noise"),
        ({"noise": {"compass": 1.0}}, estop.SimulationError, "noise"),
        ({"plant": {"brake_efficiency": 1.5}}, estop.SimulationError, "brake_efficiency"),
        ({"plant": {"mu": -1.0}}, estop.SimulationError, "mu"),
        ({"plant": {"tire": "slick"}}, estop.SimulationError, "tire"),
        ({"plant": {"wings": 2}}, estop.SimulationError, "plant"),
    ],
)
def test_bad_input_names_the_argument(
    lane: Waypoints, kwargs: dict[str, object], error: type[Exception], argument: str
) -> None:
    speed = kwargs.pop("speed", 10.0)
    with pytest.raises(error, match=f"`{argument}`"):
        estop.simulate(lane, speed, **kwargs)  # type: ignore[arg-type]


def test_bad_waypoints_and_types(lane: Waypoints) -> None:
    with pytest.raises(estop.PlanningError, match="`waypoints`"):
        estop.simulate(lane[:, :1], 10.0)
    with pytest.raises(estop.PlanningError, match="`waypoints`"):
        estop.simulate([[0.0, 0.0], [math.nan, 1.0]], 10.0)
    with pytest.raises(TypeError, match="`noise`"):
        estop.simulate(lane, 10.0, noise="loud")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="`plant`"):
        estop.simulate(lane, 10.0, plant=3)  # type: ignore[arg-type]


@given(speed=st.floats(4.0, 20.0), seed=st.integers(0, 2**32))
def test_any_speed_stops_near_the_end(speed: float, seed: int) -> None:
    # The paper's speed range on its design vehicle (brake efficiency 1.0; with 0.85 the
    # friction-aware plan reaches the turn too fast above about 19.5 m/s).
    lane = estop.scenarios.lane_change()
    r = estop.simulate(
        lane,
        speed,
        profile="friction_aware",
        seed=seed,
        record_every=50,
        vehicle=estop.Vehicle.paper(),
    )
    assert not r.timed_out
    assert r.fallbacks == 0
    assert r.stop_error <= 0.5
    assert r.max_lateral_error <= 0.05
    assert r.max_front_utilization < 1.0
    # The vehicle never reverses and the recorded speed never exceeds the trigger speed.
    assert (r.speed >= 0.0).all()
    assert r.speed.max() <= speed + 1e-9
