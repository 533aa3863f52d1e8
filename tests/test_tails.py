"""Tail statistics (estop.tails) against independent references: scipy's binomial intervals and
Beta quantiles, numpy's inverted-CDF quantile, and a brute-force bootstrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

import estop
from estop import tails


@pytest.mark.parametrize(
    ("k", "n"), [(0, 10), (3, 10), (10, 10), (0, 1000), (7, 1000), (124, 1000), (5, 10**6)]
)
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_binomial_intervals_match_scipy(k: int, n: int, confidence: float) -> None:
    ref = scipy.stats.binomtest(k, n)
    exact = ref.proportion_ci(confidence_level=confidence, method="exact")
    wilson = ref.proportion_ci(confidence_level=confidence, method="wilson")
    lo, hi = tails.clopper_pearson_interval(k, n, confidence)
    # The definition: Beta quantiles (scipy.stats.beta.ppf), relative to the bound (the
    # bounds span 10⁻⁸ to 1). binomtest finds the same bounds by a root search of its own,
    # to about 10⁻⁷ for n = 10⁶.
    alpha = 1 - confidence
    low = 0.0 if k == 0 else scipy.stats.beta.ppf(alpha / 2, k, n - k + 1)
    high = 1.0 if k == n else scipy.stats.beta.ppf(1 - alpha / 2, k + 1, n - k)
    assert lo == pytest.approx(low, rel=1e-9, abs=1e-15)
    assert hi == pytest.approx(high, rel=1e-9, abs=1e-15)
    assert lo == pytest.approx(exact.low, rel=1e-6, abs=1e-15)
    assert hi == pytest.approx(exact.high, rel=1e-6, abs=1e-15)
    wlo, whi = tails.wilson_interval(k, n, confidence)
    assert wlo == pytest.approx(wilson.low, rel=1e-12, abs=1e-15)
    assert whi == pytest.approx(wilson.high, rel=1e-12, abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(
    q=st.floats(0.001, 0.999),
    a=st.floats(0.5, 2000.0),
    b=st.floats(0.5, 2000.0),
)
def test_beta_quantiles_and_cdf_match_scipy(q: float, a: float, b: float) -> None:
    x = tails.beta_quantile(q, a, b)
    assert x == pytest.approx(scipy.stats.beta.ppf(q, a, b), rel=1e-9, abs=1e-14)
    assert tails.regularized_beta(x, a, b) == pytest.approx(q, abs=1e-10)


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=200),
    p=st.floats(0.0001, 1.0),
)
def test_quantiles_are_numpys_inverted_cdf(values: list[float], p: float) -> None:
    assert tails.quantile(values, p) == np.quantile(values, p, method="inverted_cdf")


def test_the_beta_bootstrap_is_the_resampling_bootstrap() -> None:
    """The replicates drawn as sorted[floor(n Beta(k, n+1-k))] have the distribution of the
    k-th smallest of a resample: compare both distributions (20 000 replicates each) by a
    two-sample Kolmogorov-Smirnov test, and the intervals they give."""
    rng = np.random.default_rng(3)
    x = np.sort(rng.lognormal(size=400))
    n, reps = len(x), 20_000
    for p in (0.5, 0.9, 0.99):
        k = math.ceil(p * n)
        brute = np.sort(x[rng.integers(0, n, size=(reps, n))], axis=1)[:, k - 1]
        u = np.random.default_rng(4).beta(k, n + 1 - k, size=reps)
        exact = x[np.minimum((n * u).astype(int), n - 1)]
        assert scipy.stats.ks_2samp(brute, exact).pvalue > 1e-3, p
        value, lo, hi = tails.quantile_interval(x, p, resamples=reps, seed=5)
        assert value == x[k - 1]
        assert lo == pytest.approx(np.quantile(brute, 0.025), rel=0.05)
        assert hi == pytest.approx(np.quantile(brute, 0.975), rel=0.05)


def test_interval_coverage_of_a_known_quantile() -> None:
    """Over 300 samples of 500 exponentials, the 95 % interval of the median covers ln 2 in
    about 95 % of them (binomial 4σ band)."""
    rng = np.random.default_rng(11)
    hits = 0
    runs = 300
    for i in range(runs):
        _, lo, hi = tails.quantile_interval(rng.exponential(size=500), 0.5, seed=i)
        hits += lo <= math.log(2) <= hi
    assert abs(hits / runs - 0.95) < 4 * math.sqrt(0.95 * 0.05 / runs)


def test_tables_exceedance_and_bad_input() -> None:
    x = np.arange(1.0, 1001.0)
    t = tails.tail_table(x)
    assert [t[k]["value"] for k in ("p50", "p90", "p99", "p99.9", "max")] == [
        500.0,
        900.0,
        990.0,
        999.0,
        1000.0,
    ]
    v, p = tails.exceedance(x[::-1])
    assert np.array_equal(v, x)
    assert p[0] == 1.0
    assert p[-1] == 1 / 1000
    with pytest.raises(estop.SimulationError, match="`values`"):
        tails.quantile([], 0.5)
    with pytest.raises(estop.SimulationError, match="`values`"):
        tails.quantile([1.0, math.nan], 0.5)
    with pytest.raises(estop.SimulationError, match="`confidence`"):
        tails.wilson_interval(1, 10, 1.5)
    with pytest.raises(estop.SimulationError, match="`failures`"):
        tails.clopper_pearson_interval(11, 10)
    with pytest.raises(estop.SimulationError, match="`trials`"):
        tails.wilson_interval(0, 0)
    with pytest.raises(TypeError, match="`failures`"):
        tails.wilson_interval(1.5, 10)  # type: ignore[arg-type]
    with pytest.raises(estop.SimulationError, match="`p`"):
        tails.quantile_interval(x, 0.0)
