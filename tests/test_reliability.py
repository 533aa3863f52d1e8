"""Rare-event estimation (estop.failure_probability, estop.worst_case) against problems with an
exact answer, against OpenTURNS' SubsetSampling and cross-entropy importance sampling on the
same problems, and on estop's own campaign (small, fixed seeds: the long agreement runs with
crude Monte Carlo are bench/reliability.py's)."""

from __future__ import annotations

import concurrent.futures
import math
from collections.abc import Callable
from dataclasses import dataclass
from statistics import NormalDist

import cma  # noqa: F401  (the falsification's optimizer: a pinned test dependency)
import numpy as np
import numpy.typing as npt
import openturns as ot
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import integrate, stats

import estop
from estop import reliability

Array = npt.NDArray[np.float64]
PHI = NormalDist()


@dataclass(frozen=True)
class Problem:
    """A limit state in u-space with its exact failure probability."""

    name: str
    dimension: int
    exact: float
    g: Callable[[Array], Array]


def linear(d: int, p: float) -> Problem:
    """g = β − Σ u_i / √d: P(g ≤ 0) = Φ(−β)."""
    beta = -PHI.inv_cdf(p)
    return Problem(f"linear d={d} p={p:g}", d, p, lambda u: beta - u.sum(axis=1) / math.sqrt(d))


def series(d: int, beta: float) -> Problem:
    """Two orthogonal linear states in series (failure if either fails): 1 − Φ(β)²."""
    exact = 1.0 - PHI.cdf(beta) ** 2
    return Problem(
        f"series d={d} β={beta:g}",
        d,
        exact,
        lambda u: np.minimum(beta - u[:, 0], beta - u[:, 1]),
    )


def parabolic(beta: float, kappa: float) -> Problem:
    """g = β − u₂ − κ u₁²/2 (2-D, failure domain bending towards the origin):
    P = ∫ φ(x) Φ(κ x²/2 − β) dx."""
    exact, _ = integrate.quad(
        lambda x: stats.norm.pdf(x) * stats.norm.cdf(kappa * x * x / 2 - beta),
        -np.inf,
        np.inf,
        epsabs=0,
        epsrel=1e-10,
    )
    return Problem(
        f"parabolic β={beta:g} κ={kappa:g}",
        2,
        exact,
        lambda u: beta - u[:, 1] - kappa * u[:, 0] ** 2 / 2,
    )


PROBLEMS = [
    *(linear(d, p) for d in (10, 100) for p in (1e-3, 1e-5, 1e-7)),
    series(10, 3.5),
    parabolic(3.5, 0.3),
]


def estimate(
    problem: Problem, method: str, seed: int, **kwargs: object
) -> estop.FailureProbability:
    return estop.failure_probability(
        limit_state=problem.g,
        dimension=problem.dimension,
        method=method,
        seed=seed,
        **kwargs,  # type: ignore[arg-type]
    )


#: Problems where an identity-covariance proposal cannot adapt (the cross-entropy's 100-D
#: states at 1e-7 need more stages than a quick test) keep out of its coverage test.
@pytest.mark.parametrize("problem", PROBLEMS, ids=lambda p: p.name)
@pytest.mark.parametrize("method", ["subset", "cross_entropy"])
def test_the_exact_answer_lies_in_the_stated_interval_for_18_of_20_seeds(
    problem: Problem, method: str
) -> None:
    covered = 0
    for seed in range(20):
        r = estimate(problem, method, seed, target_cov=0.3, max_simulations=200_000)
        assert r.converged
        low, high = r.interval
        covered += low <= problem.exact <= high
        assert r.simulations <= 200_000
    assert covered >= 18, f"{covered} of 20"


def test_crude_sampling_covers_the_exact_answer_and_stops_at_the_target() -> None:
    problem = linear(10, 1e-2)
    covered = 0
    for seed in range(20):
        r = estimate(problem, "crude", seed, target_cov=0.2, max_simulations=100_000)
        low, high = r.interval
        covered += low <= problem.exact <= high
        # k failures give CoV √((1 − p̂)/k): about 25 for 0.2, where sampling stops.
        assert r.cov <= 0.2
        assert r.failures < 40
    assert covered >= 18


def test_the_targets_at_one_in_a_million_in_20_dimensions() -> None:
    """Subset simulation reaches CoV 0.2 within 3·10⁴ evaluations and cross-entropy within
    5·10³, for every one of five seeds."""
    problem = linear(20, 1e-6)
    for seed in range(5):
        s = estimate(problem, "subset", seed, target_cov=0.2, max_simulations=30_000)
        c = estimate(problem, "cross_entropy", seed, target_cov=0.2, max_simulations=5_000)
        for r, most in ((s, 30_000), (c, 5_000)):
            assert r.converged, r
            assert r.cov <= 0.2, r
            assert r.simulations <= most, r
            assert (
                r.interval[0] <= problem.exact <= r.interval[1]
                or abs(math.log(r.probability / problem.exact)) < 3 * r.cov
            )


def test_the_most_likely_failure_is_near_the_design_point() -> None:
    problem = linear(10, 1e-5)
    beta = -PHI.inv_cdf(1e-5)
    r = estimate(problem, "cross_entropy", 3, target_cov=0.1)
    point = r.most_likely_failure
    assert point is not None
    assert point.margin <= 0.0
    # On the failure side, within a fraction of a standard deviation of β along the normal.
    assert beta <= point.norm < beta + 0.5
    direction = np.full(10, 1 / math.sqrt(10))
    assert point.u @ direction / point.norm > 0.9
    with pytest.raises(estop.SimulationError, match="`self`"):
        point.rerun()


def test_subset_levels_are_the_exceedance_curve() -> None:
    problem = linear(10, 1e-5)
    beta = -PHI.inv_cdf(1e-5)
    r = estimate(problem, "subset", 1, target_cov=1.0)
    b, p = r.exceedance()
    assert b[-1] == 0.0
    assert (np.diff(b) < 0).all()
    # The levels are the first run's; its estimate is their product.
    assert p[-1] == pytest.approx(math.prod(lv.probability for lv in r.levels))
    assert r.runs >= 3
    # Each intermediate level is P(g ≤ b) = Φ(b − β) to the level's own CoV.
    for threshold, prob, level in zip(b[:-1], p[:-1], r.levels[:-1], strict=True):
        exact = PHI.cdf(threshold - beta)
        assert abs(math.log(prob / exact)) < 4 * math.sqrt(
            sum(lv.cov**2 for lv in r.levels[: list(b).index(threshold) + 1])
        ), (threshold, prob, exact, level)


def test_the_exceedance_figure_draws_the_levels_and_the_interval() -> None:
    problem = linear(10, 1e-5)
    s = estimate(problem, "subset", 1, target_cov=1.0)
    c = estimate(problem, "cross_entropy", 1, target_cov=0.3)
    fig = reliability.exceedance_figure([("subset", s), ("cross-entropy", c)])
    (ax,) = fig.axes
    b, p = s.exceedance()
    # One curve (the subset levels; cross-entropy has none) and an error bar per estimate.
    (curve,) = [line for line in ax.get_lines() if str(line.get_label()).startswith("subset")]
    assert "cross-entropy" not in " ".join(str(line.get_label()) for line in ax.get_lines())
    np.testing.assert_array_equal(curve.get_xdata(), b)
    np.testing.assert_array_equal(curve.get_ydata(), p)
    assert len(ax.containers) == 2
    assert ax.get_yscale() == "log"


def test_modified_metropolis_chains_agree() -> None:
    problem = linear(10, 1e-5)
    covered = sum(
        (lambda r: r.interval[0] <= problem.exact <= r.interval[1])(
            estimate(problem, "subset", seed, chain="mma", target_cov=0.3)
        )
        for seed in range(10)
    )
    assert covered >= 8


def test_a_mixture_proposal_finds_both_branches_of_a_series_system() -> None:
    problem = series(10, 3.5)
    r = estimate(problem, "cross_entropy", 2, components=2, target_cov=0.1)
    assert r.proposal is not None
    means = r.proposal.means
    # One component near each design point (β on the first or on the second axis).
    hits = sorted(int(np.argmax(np.abs(m[:2]))) for m in means)
    assert hits == [0, 1]
    assert r.interval[0] <= problem.exact <= r.interval[1]


def test_the_same_seed_gives_the_same_estimate() -> None:
    problem = linear(10, 1e-4)
    for method in ("subset", "cross_entropy", "crude"):
        a = estimate(problem, method, 7, max_simulations=20_000)
        b = estimate(problem, method, 7, max_simulations=20_000)
        assert (a.probability, a.cov, a.simulations) == (b.probability, b.cov, b.simulations)


# --------------------------------------------------------------------------------------------
# OpenTURNS on the same problems.


def openturns(problem: Problem, method: str, seed: int) -> tuple[float, float, int]:
    """OpenTURNS' estimate of the problem (SubsetSampling at 100 samples per block, 10 blocks,
    p0 = 0.1; or standard-space cross-entropy importance sampling, quantile level 0.1): p̂,
    its CoV and the limit-state evaluations it took."""
    d = problem.dimension

    def g(x: object) -> list[float]:
        return [float(problem.g(np.asarray(x, dtype=float)[None, :])[0])]

    def gs(x: object) -> list[list[float]]:
        return [[float(v)] for v in problem.g(np.asarray(x, dtype=float))]

    ot.RandomGenerator.SetSeed(seed)
    f = ot.PythonFunction(d, 1, func=g, func_sample=gs)
    output = ot.CompositeRandomVector(f, ot.RandomVector(ot.Normal(d)))
    event = ot.ThresholdEvent(output, ot.LessOrEqual(), 0.0)
    if method == "subset":
        algo = ot.SubsetSampling(event)
        algo.setMaximumOuterSampling(10)
        algo.setBlockSize(100)
        algo.setConditionalProbability(0.1)
    else:
        algo = ot.StandardSpaceCrossEntropyImportanceSampling(event, 0.1)
        algo.setMaximumOuterSampling(1000)
    algo.run()
    result = algo.getResult()
    calls = int(f.getEvaluationCallsNumber())
    return result.getProbabilityEstimate(), result.getCoefficientOfVariation(), calls


@pytest.mark.parametrize(
    "problem",
    [linear(10, 1e-5), linear(100, 1e-5), series(10, 3.5), parabolic(3.5, 0.3)],
    ids=lambda p: p.name,
)
@pytest.mark.parametrize("method", ["subset", "cross_entropy"])
def test_openturns_agrees_on_the_same_problem(problem: Problem, method: str) -> None:
    """Ours and OpenTURNS' (same method, 1000 samples per level or stage) agree within three
    combined standard deviations of the log-estimates, and both cover the exact answer."""
    ours = estimate(problem, method, 11, target_cov=0.1, max_simulations=100_000)
    p, cov, _ = openturns(problem, method, 11)
    assert p > 0
    spread = math.sqrt(math.log1p(ours.cov**2) + math.log1p(cov**2))
    assert abs(math.log(ours.probability / p)) < 3 * spread, (ours, p, cov)
    assert abs(math.log(p / problem.exact)) < 3 * math.sqrt(math.log1p(cov**2)) + 0.05


# --------------------------------------------------------------------------------------------
# Falsification.


def test_the_worst_case_of_a_linear_state_is_on_the_ball() -> None:
    problem = linear(10, 1e-3)
    beta = -PHI.inv_cdf(1e-3)
    w = estop.worst_case(limit_state=problem.g, dimension=10, radius=4.0, budget=3000, seed=1)
    # min over ‖u‖ ≤ r of β − a·u is β − r, at r a.
    assert w.margin == pytest.approx(beta - 4.0, abs=0.02)
    assert np.linalg.norm(w.u) <= 4.0 + 1e-9
    assert w.simulations <= 3000
    assert (np.diff(w.history) <= 0).all()
    assert w.as_dict()["failed"]


# --------------------------------------------------------------------------------------------
# Bad input.


def test_bad_arguments_are_named() -> None:
    g = linear(4, 1e-3).g
    cases: list[tuple[dict[str, object], str]] = [
        ({"method": "importance"}, "method"),
        ({"target_cov": 0.0}, "target_cov"),
        ({"target_cov": -0.1}, "target_cov"),
        ({"target_cov": math.nan}, "target_cov"),
        ({"max_simulations": 999}, "max_simulations"),
        ({"max_simulations": 0}, "max_simulations"),
        ({"method": "cross_entropy", "max_simulations": 100}, "max_simulations"),
        ({"samples_per_level": 5}, "samples_per_level"),
        ({"p0": 0.9}, "p0"),
        ({"chain": "gibbs"}, "chain"),
        ({"dimension": None}, "dimension"),
        ({"dimension": 0}, "dimension"),
        ({"seed": -1}, "seed"),
    ]
    for extra, name in cases:
        kwargs: dict[str, object] = {"limit_state": g, "dimension": 4, **extra}
        with pytest.raises(estop.SimulationError, match=f"`{name}`"):
            estop.failure_probability(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="`method`"):
        estop.failure_probability(limit_state=g, dimension=4, method=3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="`limit_state`"):
        estop.failure_probability(limit_state=3, dimension=4)  # type: ignore[arg-type]
    with pytest.raises(estop.SimulationError, match="`waypoints`"):
        estop.failure_probability()
    with pytest.raises(estop.SimulationError, match="`limit_state`"):
        estop.failure_probability(estop.scenarios.lane_change(), 10.0, limit_state=g, dimension=4)


@pytest.mark.parametrize(
    "bad",
    [
        lambda u: np.full(len(u), np.nan),
        lambda u: np.where(np.arange(len(u)) == 3, np.inf, 1.0),
        lambda u: np.ones(len(u) + 1),
        lambda u: np.ones((len(u), 2)),
        lambda u: ["a"] * len(u),
    ],
)
def test_a_margin_that_is_not_a_finite_number_per_point_is_an_error(
    bad: Callable[[Array], object],
) -> None:
    for method in reliability.METHODS:
        with pytest.raises(estop.SimulationError, match="`limit_state`"):
            estop.failure_probability(limit_state=bad, dimension=3, method=method)  # type: ignore[arg-type]


def test_no_failure_within_the_budget_is_a_bound_not_an_estimate() -> None:
    problem = linear(5, 1e-12)
    s = estimate(problem, "subset", 0, max_simulations=3000)
    assert not s.converged
    assert s.simulations <= 3000
    # The levels it reached (1000 + 900 + 900 samples): the bound is p0 per level.
    assert len(s.levels) == 3
    assert s.probability == pytest.approx(0.1**3)
    assert s.interval == (0.0, s.probability)
    c = estimate(problem, "crude", 0, max_simulations=3000)
    assert not c.converged
    assert c.failures == 0
    assert c.probability == pytest.approx(-math.log(0.025) / 3000, rel=0.01)


# --------------------------------------------------------------------------------------------
# Properties.


@given(
    p=st.floats(0.01, 0.99),
    chains=st.integers(5, 40),
    steps=st.integers(2, 12),
    seed=st.integers(0, 2**32 - 1),
)
def test_independent_chains_have_no_correlation_and_repeats_have_full(
    p: float, chains: int, steps: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    x = rng.random((chains, steps)) < p
    phat = float(x.mean())
    if 0 < phat < 1:
        # Independent indicators: γ near 0 (a few standard errors of the lag sums).
        assert reliability._gamma(x, phat) < 2 * steps * 4 / math.sqrt(chains * steps * phat)
    # A chain that never moves: ρ(k) = 1 for every k, γ = Ns − 1.
    frozen = np.repeat(rng.random((chains, 1)) < p, steps, axis=1)
    q = float(frozen.mean())
    if 0 < q < 1:
        assert reliability._gamma(frozen, q) == pytest.approx(steps - 1, rel=1e-9)


@given(
    d=st.integers(1, 6),
    k=st.integers(1, 3),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_mixture_density_is_scipys(d: int, k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(k, d)) * 3
    weights = rng.dirichlet(np.ones(k))
    u = rng.normal(size=(7, d)) * 2
    ours = reliability._logsumexp(reliability._log_mixture(u, means, weights))
    densities = [stats.multivariate_normal(m, np.eye(d)).pdf(u) for m in means]
    ref = np.log(sum(w * f for f, w in zip(densities, weights, strict=True)))
    np.testing.assert_allclose(ours, np.atleast_1d(ref), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(
        reliability._log_phi(u), stats.multivariate_normal(np.zeros(d), np.eye(d)).logpdf(u)
    )


# --------------------------------------------------------------------------------------------
# estop's campaign.


@pytest.fixture(scope="module")
def lane() -> Array:
    return estop.scenarios.lane_change()


def test_the_campaign_inputs_are_documented(lane: Array) -> None:
    dims = estop.campaign_inputs(lane, 13.4)
    assert len(dims) == 19
    names = [d.name for d in dims]
    assert names[:6] == ["a", "b", "m", "iz", "c_af", "c_ar"]
    assert names[-1] == "sensor_stream"
    mu = dims[names.index("mu")]
    assert mu.transform == "uniform"
    assert dict(mu.parameters) == {"lo": 0.8, "hi": 1.0}
    assert mu.describe() == "mu = 0.8 + (1 − 0.8) Φ(u)"  # dimensionless: no unit
    assert dims[0].describe() == "a = N(1.257, 0.2) truncated at 0.31425 m"
    m = dims[2]
    assert (m.unit, m.transform, m.parameters["std_dev"]) == ("kg", "normal", 100.0)
    paper = estop.campaign_inputs(lane, 13.4, plant="paper")
    assert [d.name for d in paper] == [*names[:6], "sensor_stream"]
    moving = estop.campaign_inputs(lane, 13.4, plant=estop.RealisticPlant(speed_range=(12.0, 14.0)))
    assert [d.name for d in moving][-2:] == ["speed", "sensor_stream"]


def test_a_point_is_one_run_on_any_thread_and_the_margin_is_failed(lane: Array) -> None:
    rng = np.random.default_rng(5)
    u = rng.normal(size=(6, 19)) * 1.5
    one = estop.run_trial_at(lane, 13.4, u, law="lqr", threads=1)
    two = estop.run_trial_at(lane, 13.4, u, law="lqr", threads=2)
    assert np.array_equal(one.margin, two.margin)
    assert one.completed.all()
    assert one.errors == ()
    assert np.array_equal(one.failed, one.fields["failed"])
    alone = estop.run_trial_at(lane, 13.4, u[2], law="lqr")
    assert alone.margin[0] == one.margin[2]
    assert alone.fields["max_lateral_error"][0] == one.fields["max_lateral_error"][2]
    # The margin's terms: path, friction, time.
    f = one.fields
    path = (0.3 - f["max_lateral_error"]) / 0.3
    friction = float(estop.DEFAULTS["utilization_limit"]) - f["max_utilization"]
    expected = np.minimum(path, friction)
    ok = ~one.failed
    np.testing.assert_allclose(one.margin[ok], np.minimum(expected[ok], one.margin[ok]))
    assert (one.margin <= expected + 1e-12).all()
    # The re-run of a point is the same run with its trace.
    sim = estop.simulate_at(lane, 13.4, u[2], law="lqr", record_every=50)
    assert sim.summary["margin"] == one.margin[2]
    assert sim.max_lateral_error == one.fields["max_lateral_error"][2]
    for bad, match in [(u[:, :5], "`u`"), (np.full(19, np.nan), "`u`"), (np.zeros((0, 19)), "`u`")]:
        with pytest.raises(estop.SimulationError, match=match):
            estop.run_trial_at(lane, 13.4, bad)


def test_a_campaign_estimate_is_the_same_on_an_executor(lane: Array) -> None:
    """A campaign's crude estimate in u-space, in this process, on a thread pool and on a
    process pool (which pickles each chunk and its result, as Dask does) in chunks: the same
    numbers (every point's run depends on the point only)."""
    kwargs: dict[str, object] = {
        "method": "crude",
        "max_simulations": 60,
        "samples_per_level": 30,
        "target_cov": 0.01,
        "seed": 4,
        "law": "lqr",
    }
    here = estop.failure_probability(lane, 13.4, **kwargs)  # type: ignore[arg-type]
    pools = (concurrent.futures.ThreadPoolExecutor, concurrent.futures.ProcessPoolExecutor)
    for pool_type in pools:
        with pool_type(2) as pool:
            there = estop.failure_probability(lane, 13.4, executor=pool, chunk=7, **kwargs)  # type: ignore[arg-type]
        assert (here.probability, here.failures, here.simulations) == (
            there.probability,
            there.failures,
            there.simulations,
        ), pool_type
    assert here.simulations == 60
    assert here.dimension == 19
    # The LQR at 13.4 m/s leaves the path often (P ≈ 0.27): some of the 60 fail.
    assert 0 < here.failures < 60
    point = here.most_likely_failure
    assert point is not None
    assert point.inputs is not None
    assert set(point.inputs) >= {"mu", "steering_delay", "brake_efficiency", "sensor_stream"}
    rerun = point.rerun(record_every=50)
    assert rerun.summary["margin"] == point.margin <= 0.0
