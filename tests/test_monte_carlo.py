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
        assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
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
    plain = estop.monte_carlo(lane, 15.0, trials=2, seed=2, worst=0, sample_traces=0)
    assert not plain.has_traces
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
        ({"trials": 0}, estop.SimulationError, "trials"),
        ({"trials": []}, estop.SimulationError, "trials"),
        ({"trials": 10_000_001}, estop.SimulationError, "trials"),
        ({"trials": [0, -2]}, estop.SimulationError, "trials"),
        ({"plant": "wet"}, estop.SimulationError, "plant"),
        ({"worst": -1}, estop.SimulationError, "worst"),
        ({"sample_traces": 10**6}, estop.SimulationError, "sample_traces"),
        ({"path_tolerance": 0.0}, estop.SimulationError, "path_tolerance"),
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


# --- The realistic plant, kept traces, tail statistics and executors -----------------------------


@pytest.fixture(scope="module")
def realistic(lane: npt.NDArray[np.float64]) -> estop.MonteCarloResult:
    """A small realistic campaign at 13.4 m/s keeping 3 worst and 4 sampled traces."""
    return estop.monte_carlo(
        lane, 13.4, trials=24, seed=4, plant="realistic", worst=3, sample_traces=4, threads=2
    )


def test_the_realistic_plant_draws_its_documented_ranges(
    realistic: estop.MonteCarloResult,
) -> None:
    mc = realistic
    d = estop.DEFAULTS
    assert mc.scenario.draws == "realistic"
    assert (mc.tire == 1).all()  # Fiala
    lo, hi = d["mu_range"]
    assert ((mc.mu >= lo) & (mc.mu <= hi)).all()
    eta, spread = d["brake_efficiency"], d["brake_efficiency_spread"]
    assert (np.abs(mc.brake_efficiency - eta) <= spread + 1e-12).all()
    assert ((mc.steering_delay >= 0.01) & (mc.steering_delay <= 0.03)).all()
    # The vehicle is Table 3's draw of the same trial (the paper campaign's).
    paper = estop.sample_plant_parameters(24, 4)
    for k in ("a", "b", "m", "iz", "c_af", "c_ar"):
        assert np.array_equal(mc.parameters[k], paper[k])
    # The drawn sensor noise scales the paper's.
    assert ((mc.heading_noise >= 0.002 - 1e-15) & (mc.heading_noise <= 0.008 + 1e-15)).all()
    assert (mc.position_noise == 0.0).all()


def test_kept_traces_are_the_worst_and_a_sample_whatever_the_chunks(
    realistic: estop.MonteCarloResult, lane: npt.NDArray[np.float64]
) -> None:
    mc = realistic
    worst = set(np.argsort(-mc.max_lateral_error, kind="stable")[:3].tolist())
    sample = set(np.argsort(mc.sample_key, kind="stable")[:4].tolist())
    assert set(mc.traced.tolist()) == worst | sample
    for i in mc.traced:
        tr = mc.trace(int(i))
        assert np.abs(tr["lateral_error"]).max() <= mc.max_lateral_error[i]
    untraced = next(i for i in range(mc.trials) if i not in set(mc.traced.tolist()))
    with pytest.raises(estop.SimulationError, match="kept no trace"):
        mc.trace(untraced)
    # One thread, chunks of 5 in sequence, and a reversed join: the same result, bit for bit.
    kwargs = {"trials": 24, "seed": 4, "plant": "realistic", "worst": 3, "sample_traces": 4}
    assert estop.monte_carlo(lane, 13.4, threads=1, **kwargs) == mc  # type: ignore[arg-type]
    assert estop.monte_carlo(lane, 13.4, chunk=5, **kwargs) == mc  # type: ignore[arg-type]
    parts = [
        estop.monte_carlo(lane, 13.4, **{**kwargs, "trials": c})  # type: ignore[arg-type]
        for c in estop.trial_chunks(24, 7)
    ]
    assert estop.MonteCarloResult.concatenate(parts) == mc


def test_tail_statistics_and_the_failure_probability(realistic: estop.MonteCarloResult) -> None:
    mc = realistic
    q = mc.quantiles()
    assert set(q) == {"max_lateral_error", "stop_error", "max_utilization", "time_off_path"}
    e1 = q["max_lateral_error"]
    assert e1["unit"] == "m"
    for level, p in (("p50", 0.5), ("p90", 0.9)):
        # The inverted empirical CDF, and its interval brackets it.
        assert e1[level]["value"] == np.quantile(mc.max_lateral_error, p, method="inverted_cdf")
        assert e1[level]["low"] <= e1[level]["value"] <= e1[level]["high"]
    assert e1["max"]["value"] == mc.max_lateral_error.max()
    f = mc.failure_probability()
    expected = (
        (mc.max_lateral_error > 0.3)
        | (mc.max_utilization >= estop.DEFAULTS["utilization_limit"])
        | mc.timed_out
    )
    assert f["failures"] == int(np.count_nonzero(expected)) == mc.failures
    assert np.array_equal(mc.failed, expected)
    lo, hi = f["clopper_pearson"]
    assert lo <= f["estimate"] <= hi
    # A looser limit fails fewer stops.
    assert mc.failure_probability(lateral_limit=100.0)["failures"] <= f["failures"]
    with pytest.raises(estop.SimulationError, match="`metric`"):
        mc.worst("nope")


def test_a_trial_re_runs_alone_with_its_full_trace(
    realistic: estop.MonteCarloResult, lane: npt.NDArray[np.float64]
) -> None:
    mc = realistic
    i = int(mc.worst()[0])
    alone = mc.scenario.rerun(int(mc.trial[i]))
    for k in ("max_lateral_error", "stop_error", "max_utilization", "time_off_path", "mu"):
        assert alone.summary[k] == getattr(mc, k)[i], k
    assert len(alone.t) > 5 * len(mc.trace(i)["t"])
    # The same through simulate(trial=...).
    again = estop.simulate(
        lane, 13.4, trial=int(mc.trial[i]), seed=4, plant="realistic", profile="friction_aware"
    )
    assert again.max_lateral_error == mc.max_lateral_error[i]


def test_a_drawn_entry_speed_and_trigger_point(lane: npt.NDArray[np.float64]) -> None:
    plant = estop.RealisticPlant(speed_range=(10.0, 14.0), trigger_range=(0.0, 10.0))
    mc = estop.monte_carlo(lane, 12.0, trials=4, seed=2, plant=plant, sample_traces=0)
    assert ((mc.speed >= 10.0) & (mc.speed <= 14.0)).all()
    assert ((mc.trigger >= 0.0) & (mc.trigger <= 10.0)).all()
    # A stop triggered later along the path starts there (its first trace row).
    i = int(np.argmax(mc.trigger))
    alone = mc.scenario.rerun(int(mc.trial[i]))
    assert alone.speed_at_trigger == mc.speed[i]
    assert alone.position[0, 0] == pytest.approx(mc.trigger[i], abs=0.5)
    assert alone.stop_error == mc.stop_error[i]


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"mu_range": (0.0, 1.0)}, "mu_range"),
        ({"mu_range": (0.5, 2.5)}, "mu_range"),
        ({"mu_range": (1.0, 0.5)}, "mu_range"),
        ({"brake_efficiency_spread": -0.1}, "brake_efficiency_spread"),
        ({"brake_efficiency_spread": 0.3}, "brake_efficiency_spread"),
        ({"steering_delay_range": (0.0, 0.9)}, "steering_delay_range"),
        ({"speed_range": (-1.0, 5.0)}, "speed_range"),
        ({"trigger_range": (-1.0, 5.0)}, "trigger_range"),
    ],
)
def test_bad_realistic_ranges_name_the_argument(kwargs: dict[str, object], argument: str) -> None:
    with pytest.raises(estop.SimulationError, match=f"`{argument}`"):
        estop.RealisticPlant(**kwargs)  # type: ignore[arg-type]


def test_realistic_plants_pickle_and_compare() -> None:
    p = estop.RealisticPlant(mu_range=(0.5, 0.9), speed_range=(10.0, 12.0))
    assert pickle.loads(pickle.dumps(p)) == p
    assert p != estop.RealisticPlant()
    assert p.as_dict()["mu_range"] == (0.5, 0.9)
    s = estop.PlantSettings.dbw(tire="fiala")
    back = pickle.loads(pickle.dumps(s))
    assert (back.tire, back.steering, back.torque) == (s.tire, s.steering, s.torque)


def test_a_futures_executor_gives_the_single_process_result(
    realistic: estop.MonteCarloResult, lane: npt.NDArray[np.float64]
) -> None:
    from concurrent.futures import ThreadPoolExecutor

    kwargs = {"trials": 24, "seed": 4, "plant": "realistic", "worst": 3, "sample_traces": 4}
    with ThreadPoolExecutor(2) as pool:
        mc = estop.monte_carlo(lane, 13.4, executor=pool, chunk=5, **kwargs)  # type: ignore[arg-type]
    assert mc == realistic
    with pytest.raises(TypeError, match="`executor`"):
        estop.monte_carlo(lane, 13.4, trials=2, executor=object())


def test_dask_local_cluster_gives_the_single_process_result(
    realistic: estop.MonteCarloResult, lane: npt.NDArray[np.float64]
) -> None:
    """examples/dask_monte_carlo.py (monte_carlo(executor=client)) on a LocalCluster of two
    worker processes: the single-process result, bit for bit."""
    distributed = pytest.importorskip("distributed")
    spec = importlib.util.spec_from_file_location(
        "dask_monte_carlo", ROOT / "examples" / "dask_monte_carlo.py"
    )
    assert spec is not None
    assert spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    sys.modules["dask_monte_carlo"] = example
    spec.loader.exec_module(example)
    kwargs = {"plant": "realistic", "worst": 3, "sample_traces": 4}
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, dashboard_address=None, processes=True
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        mc = example.run_on(client, lane, 13.4, trials=24, seed=4, chunk=5, **kwargs)
        paper = example.run_on(client, lane, 12.0, trials=6, seed=2, chunk=4)
    assert mc == realistic
    assert paper == estop.monte_carlo(lane, 12.0, trials=6, seed=2)
