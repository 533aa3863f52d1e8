"""Plant, sensors and Monte Carlo draws: bad input, determinism, the Table 3 distributions."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.stats
from hypothesis import given
from hypothesis import strategies as st

import estop

DT = 0.002
TABLE_3 = {
    "a": (1.257, 0.2),
    "b": (1.593, 0.2),
    "m": (1857.0, 100.0),
    "iz": (4292.0, 200.0),
    "c_af": (120_000.0, 12_000.0),
    "c_ar": (184_600.0, 18_500.0),
}


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"mu": 0.0}, "mu"),
        ({"mu": math.nan}, "mu"),
        ({"mu": 3.0}, "mu"),
        ({"brake_efficiency": 1.2}, "brake_efficiency"),
        ({"brake_efficiency": 0.0}, "brake_efficiency"),
        ({"tire": "pacejka"}, "tire"),
        ({"speed": -1.0}, "speed"),
        ({"speed": math.inf}, "speed"),
        ({"heading": math.nan}, "heading"),
        ({"position": (0.0, math.nan)}, "position"),
        ({"position": (1.0, 2.0, 3.0)}, "position"),
        ({"steering_time_constant": -0.1}, "steering_time_constant"),
        ({"steering_rate_limit": 0.0}, "steering_rate_limit"),
        ({"steering_delay": 0.6}, "steering_delay"),
        ({"torque_delay": math.nan}, "torque_delay"),
        ({"max_substep": 0.0}, "max_substep"),
        ({"dynamic_speed": 0.2}, "dynamic_speed"),
    ],
)
def test_bad_plant_arguments_are_named(kwargs: dict[str, Any], argument: str) -> None:
    with pytest.raises(estop.SimulationError, match=f"`{argument}`") as info:
        estop.Plant(**kwargs)
    assert isinstance(info.value, ValueError)


def test_bad_vehicle_is_a_vehicle_error() -> None:
    with pytest.raises(estop.VehicleError, match="`m`"):
        estop.Vehicle(m=-1.0)


@pytest.mark.parametrize(
    ("args", "argument"),
    [
        ((0.0, 0.0, 0.0), "dt"),
        ((-DT, 0.0, 0.0), "dt"),
        ((math.nan, 0.0, 0.0), "dt"),
        ((2.0, 0.0, 0.0), "dt"),
        ((DT, math.nan, 0.0), "steering_angle"),
        ((DT, 0.0, math.inf), "wheel_torque"),
    ],
)
def test_bad_steps_are_named_and_change_nothing(
    args: tuple[float, float, float], argument: str
) -> None:
    plant = estop.Plant(speed=10.0)
    with pytest.raises(estop.SimulationError, match=f"`{argument}`"):
        plant.step(*args)
    assert plant.state.time == 0.0
    assert plant.state.position == (0.0, 0.0)


def test_run_checks_its_arrays() -> None:
    plant = estop.Plant(speed=10.0)
    with pytest.raises(estop.SimulationError, match="`wheel_torque`"):
        plant.run(DT, np.zeros(3), np.zeros(4))
    with pytest.raises(estop.SimulationError, match="`steering`"):
        plant.run(DT, np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(TypeError, match="`steering`"):
        plant.run(DT, "left", np.zeros(3))
    with pytest.raises(estop.SimulationError, match="`steering_angle`"):
        plant.run(DT, [0.0, math.nan], [0.0, 0.0])


def test_run_equals_repeated_steps() -> None:
    steering = 0.02 * np.sin(np.linspace(0.0, 6.0, 800))
    torque = np.linspace(0.0, -3000.0, 800)
    a, b = estop.Plant(speed=12.0), estop.Plant(speed=12.0)
    trace = a.run(DT, steering, torque)
    for k, (s, q) in enumerate(zip(steering, torque, strict=True)):
        state = b.step(DT, float(s), float(q))
        assert (trace["x"][k], trace["y"][k]) == state.position
        assert trace["yaw_rate"][k] == state.yaw_rate
    f = b.forces
    assert trace["front_fy"][-1] == f.front.fy
    assert trace["rear_utilization"][-1] == f.rear.utilization
    assert set(trace) >= {"t", "x", "y", "heading", "vx", "vy", "stopped", "front_fz"}


def test_plant_reports_its_parameters() -> None:
    v = estop.Vehicle(m=1700.0)
    plant = estop.Plant(v, mu=0.8, brake_efficiency=0.85, tire="fiala")
    assert (plant.vehicle, plant.mu, plant.brake_efficiency, plant.tire) == (v, 0.8, 0.85, "fiala")
    assert plant.stopped, "a plant at rest starts stopped"
    assert plant.stop_time == 0.0
    assert "fiala" in repr(plant)


def test_sensors_are_deterministic_per_seed_and_trial() -> None:
    plant = estop.Plant(speed=10.0, heading=3.0)
    plant.step(DT, 0.01, 0.0)

    def readings(seed: int, trial: int) -> list[dict[str, float]]:
        sensors = estop.Sensors(seed, trial=trial, position_noise=0.02, speed_noise=0.05)
        return [sensors.measure(plant) for _ in range(50)]

    assert readings(3, 0) == readings(3, 0)
    assert readings(3, 0) != readings(3, 1)
    assert readings(3, 0) != readings(4, 0)
    exact = estop.Sensors(0, heading_noise=0.0, yaw_rate_noise=0.0).measure(plant)
    s = plant.state
    assert (exact["x"], exact["y"], exact["yaw_rate"], exact["speed"]) == (
        s.position[0],
        s.position[1],
        s.yaw_rate,
        s.vx,
    )
    assert exact["heading"] == pytest.approx(math.remainder(s.heading, 2 * math.pi), abs=1e-15)


def test_sensor_noise_has_the_paper_spread() -> None:
    plant = estop.Plant(speed=10.0)
    plant.step(DT, 0.0, 0.0)
    sensors = estop.Sensors(11)
    samples = [sensors.measure(plant) for _ in range(20_000)]
    heading = np.array([m["heading"] for m in samples])
    yaw_rate = np.array([m["yaw_rate"] for m in samples]) - plant.state.yaw_rate
    for values, sigma in [(heading, 0.004), (yaw_rate, 0.000192)]:
        # Kolmogorov-Smirnov against N(0, σ): a correct sampler fails at 1e-4 once in 10 000.
        assert scipy.stats.kstest(values, "norm", args=(0.0, sigma)).pvalue > 1e-4


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"heading_noise": -1.0}, "heading_noise"),
        ({"yaw_rate_noise": math.nan}, "yaw_rate_noise"),
        ({"position_noise": math.inf}, "position_noise"),
        ({"seed": -1}, "seed"),
        ({"trial": 2**64}, "trial"),
    ],
)
def test_bad_sensor_arguments_are_named(kwargs: dict[str, Any], argument: str) -> None:
    with pytest.raises(estop.SimulationError, match=f"`{argument}`"):
        estop.Sensors(**kwargs)


def test_table_3_draws() -> None:
    n = 20_000
    draws = estop.sample_plant_parameters(n, seed=5)
    assert set(draws) == {*TABLE_3, "brake_efficiency"}
    for name, (mean, sigma) in TABLE_3.items():
        x = draws[name]
        assert x.shape == (n,)
        # Kolmogorov-Smirnov against Table 3's Gaussian (the truncation at 25 % of the mean is
        # 4.7 σ or more away and invisible here).
        assert scipy.stats.kstest(x, "norm", args=(mean, sigma)).pvalue > 1e-4, name
        assert np.all(x >= 0.25 * mean)
    assert np.all(draws["brake_efficiency"] == 0.85)
    # Every draw is a valid vehicle.
    for i in range(0, n, 997):
        estop.Vehicle(**{name: float(draws[name][i]) for name in TABLE_3})


@given(seed=st.integers(0, 2**64 - 1), n=st.integers(0, 40), k=st.integers(0, 40))
def test_draws_depend_only_on_seed_and_trial(seed: int, n: int, k: int) -> None:
    a = estop.sample_plant_parameters(n, seed)
    b = estop.sample_plant_parameters(k, seed)
    m = min(n, k)
    for name in a:
        np.testing.assert_array_equal(a[name][:m], b[name][:m])


def test_draws_differ_between_seeds_and_follow_the_vehicle() -> None:
    a = estop.sample_plant_parameters(10, 1)
    b = estop.sample_plant_parameters(10, 2)
    assert not np.array_equal(a["m"], b["m"])
    heavy = estop.sample_plant_parameters(10, 1, vehicle=estop.Vehicle(m=2857.0))
    np.testing.assert_allclose(heavy["m"] - a["m"], 1000.0, rtol=1e-12)


@pytest.mark.parametrize(
    ("args", "argument"),
    [((-1,), "n"), ((10**8,), "n"), ((10, -5), "seed"), ((10, 2**64), "seed")],
)
def test_bad_sample_arguments_are_named(args: tuple[int, ...], argument: str) -> None:
    with pytest.raises(estop.SimulationError, match=f"`{argument}`"):
        estop.sample_plant_parameters(*args)
