"""The Monte Carlo of section 4.3 (estop.monte_carlo): the issue's 1000-trial result,
determinism across threads and chunks, the Table 3 draws, and distribution over Dask."""

from __future__ import annotations

import importlib.util
import pickle
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import estop

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lane() -> npt.NDArray[np.float64]:
    return estop.scenarios.lane_change()


@pytest.fixture(scope="module")
def campaign(lane: npt.NDArray[np.float64]) -> estop.MonteCarloResult:
    """The paper's campaign: 1000 trials at 15 m/s, friction-aware, on two threads."""
    return estop.monte_carlo(lane, 15.0, trials=1000, seed=1, threads=2)


def test_thousand_trials_stay_within_five_centimetres_and_inside_the_circles(
    campaign: estop.MonteCarloResult,
) -> None:
    mc = campaign
    assert mc.trials == 1000
    assert np.array_equal(mc.trial, np.arange(1000))
    assert mc.max_lateral_error.max() <= 0.05
    assert mc.violations == 0
    assert (mc.max_front_utilization < 1.0).all()
    assert (mc.max_rear_utilization < 1.0).all()
    assert not mc.timed_out.any()
    assert mc.fallbacks.sum() == 0
    assert mc.stop_error.max() <= 0.5
    s = mc.summary()
    assert s["worst_lateral_error"] == mc.max_lateral_error.max()
    assert s["violations"] == 0
    assert s["trials"] == 1000


def test_the_campaign_is_identical_on_one_thread(
    campaign: estop.MonteCarloResult, lane: npt.NDArray[np.float64]
) -> None:
    single = estop.monte_carlo(lane, 15.0, trials=1000, seed=1, threads=1)
    assert single == campaign
    for name in ("max_lateral_error", "max_front_utilization", "stop_error", "stop_time"):
        assert np.array_equal(getattr(single, name), getattr(campaign, name))


def test_parameters_are_table_3_draws(campaign: estop.MonteCarloResult) -> None:
    p = campaign.parameters
    # The same draws as estop.sample_plant_parameters (the same streams).
    draws = estop.sample_plant_parameters(1000, 1)
    for k in ("a", "b", "m", "iz", "c_af", "c_ar", "brake_efficiency"):
        assert np.array_equal(p[k], draws[k])
    assert (p["brake_efficiency"] == 0.85).all()
    assert (p["mu"] == 1.0).all()
    # Table 3's means and spreads (4 standard errors).
    n = 1000
    for k, mean, sd in (("a", 1.257, 0.2), ("m", 1857.0, 100.0), ("c_af", 120e3, 12e3)):
        assert abs(p[k].mean() - mean) < 4 * sd / np.sqrt(n)
        assert abs(p[k].std() / sd - 1) < 4 / np.sqrt(2 * n)


def test_chunks_in_any_order_equal_one_run(lane: npt.NDArray[np.float64]) -> None:
    whole = estop.monte_carlo(lane, 12.0, trials=12, seed=5, traces=True, record_every=50)
    chunks = [
        estop.monte_carlo(lane, 12.0, trials=c, seed=5, traces=True, record_every=50, threads=1)
        for c in estop.trial_chunks(12, 5)
    ]
    joined = estop.MonteCarloResult.concatenate(chunks)
    assert joined == whole
    for i in (0, 6, 11):
        a, b = joined.trace(i), whole.trace(i)
        assert a.keys() == b.keys()
        assert all(np.array_equal(a[k], b[k]) for k in a)
    # A trial's result does not depend on the other trials of the call.
    alone = estop.monte_carlo(lane, 12.0, trials=[7], seed=5)
    assert alone.max_lateral_error[0] == whole.max_lateral_error[7]
    # Another seed, other plants.
    other = estop.monte_carlo(lane, 12.0, trials=2, seed=6)
    assert other.parameters["m"][0] != whole.parameters["m"][0]
    # Chunks of different campaigns are refused.
    with pytest.raises(estop.SimulationError, match="different campaigns"):
        estop.MonteCarloResult.concatenate([whole, other])


def test_traces_match_the_summaries(lane: npt.NDArray[np.float64]) -> None:
    mc = estop.monte_carlo(lane, 15.0, trials=4, seed=2, traces=True, record_every=20)
    for i in range(mc.trials):
        tr = mc.trace(i)
        assert np.abs(tr["lateral_error"]).max() <= mc.max_lateral_error[i]
        assert tr["front_utilization"].max() <= mc.max_front_utilization[i]
        assert np.array_equal([tr["x"][-1], tr["y"][-1]], mc.stop_position[i])
        assert tr["vx"][-1] == 0.0
    # Each trace is its trial's own run: the single-trial call gives the same trace.
    again = estop.monte_carlo(lane, 15.0, trials=[2], seed=2, traces=True, record_every=20)
    assert np.array_equal(again.trace(0)["front_fy"], mc.trace(2)["front_fy"])
    with pytest.raises(estop.SimulationError, match="`i`"):
        mc.trace(4)
    plain = estop.monte_carlo(lane, 15.0, trials=2, seed=2)
    with pytest.raises(estop.SimulationError, match="traces"):
        plain.trace(0)


def test_results_pickle_and_plan_is_recomputed(lane: npt.NDArray[np.float64]) -> None:
    mc = estop.monte_carlo(lane, 10.0, trials=3, seed=0)
    assert mc.plan.profile == "friction_aware"
    back = pickle.loads(pickle.dumps(mc))
    assert back == mc
    assert back.plan.trajectory.duration == mc.plan.trajectory.duration


@pytest.mark.parametrize(
    ("kwargs", "error", "argument"),
    [
        ({"trials": -1}, estop.SimulationError, "trials"),
        ({"trials": [0, -2]}, estop.SimulationError, "trials"),
        ({"threads": 0}, estop.SimulationError, "threads"),
        ({"seed": -3}, estop.SimulationError, "seed"),
        ({"record_every": 0}, estop.SimulationError, "record_every"),
        ({"profile": "nope"}, estop.PlanningError, "profile"),
        ({"plant": {"steering_delay": 2.0}}, estop.SimulationError, "steering_delay"),
    ],
)
def test_bad_input_names_the_argument(
    lane: npt.NDArray[np.float64],
    kwargs: dict[str, object],
    error: type[Exception],
    argument: str,
) -> None:
    with pytest.raises(error, match=f"`{argument}`"):
        estop.monte_carlo(lane, 10.0, **kwargs)  # type: ignore[arg-type]
    with pytest.raises(estop.SimulationError, match="`size`"):
        estop.trial_chunks(10, 0)


def test_dask_example_equals_the_single_process_run(lane: npt.NDArray[np.float64]) -> None:
    """examples/dask_monte_carlo.py on a local cluster of two worker processes."""
    distributed = pytest.importorskip("distributed")
    spec = importlib.util.spec_from_file_location(
        "dask_monte_carlo", ROOT / "examples" / "dask_monte_carlo.py"
    )
    assert spec is not None
    assert spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    sys.modules["dask_monte_carlo"] = example
    spec.loader.exec_module(example)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, dashboard_address=None, processes=True
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        mc = example.run_on(client, lane, 15.0, trials=24, seed=3, chunk=5)
    assert mc == estop.monte_carlo(lane, 15.0, trials=24, seed=3)


@pytest.fixture(scope="module")
def sixteen(lane: npt.NDArray[np.float64]) -> estop.MonteCarloResult:
    return estop.monte_carlo(lane, 14.0, trials=16, seed=9)


@settings(max_examples=15)
@given(indices=st.lists(st.integers(0, 15), min_size=1, max_size=5))
def test_any_subset_of_trials_equals_those_trials_of_the_full_run(
    sixteen: estop.MonteCarloResult, indices: list[int]
) -> None:
    lane = estop.scenarios.lane_change()
    part = estop.monte_carlo(lane, 14.0, trials=indices, seed=9, threads=1)
    assert np.array_equal(part.trial, indices)
    for name in ("max_lateral_error", "max_rear_utilization", "stop_error", "stop_time"):
        assert np.array_equal(getattr(part, name), getattr(sixteen, name)[indices])
    assert np.array_equal(part.parameters["c_ar"], sixteen.parameters["c_ar"][indices])
