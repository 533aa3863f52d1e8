r"""Tail statistics of a campaign: quantiles with bootstrap intervals, the failure probability
with binomial intervals, and exceedance curves.

Quantiles are the inverted empirical CDF: the p-quantile of n values is the k-th smallest with
:math:`k = \lceil p n \rceil` (the maximum for p = 1). Their confidence intervals are the
percentile bootstrap, computed without resampling the data: the k-th smallest of n indices
drawn uniformly with replacement is :math:`\lfloor n U_{(k)} \rfloor` where :math:`U_{(k)}`,
the k-th smallest of n uniforms, is Beta(k, n + 1 - k) distributed. One Beta draw per resample
gives exactly the bootstrap distribution of the quantile at O(resamples) cost, so 10^6 trials
cost no more than 10^3. (The bootstrap cannot reach above the largest value seen: the interval
of the maximum, and of a quantile whose k is near n, is bounded by the sample maximum. Read it
as the spread of the estimate, not as a bound on what more trials would find.)

The failure probability of k failures in n trials has the Wilson score interval and the exact
(Clopper-Pearson) interval: the Beta quantiles
:math:`[B^{-1}(\alpha/2; k, n-k+1),\ B^{-1}(1-\alpha/2; k+1, n-k)]`, computed here from the
regularised incomplete beta function (a continued fraction) by bisection.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist

import numpy as np
import numpy.typing as npt

from estop._core import SimulationError

_FloatArray = npt.NDArray[np.float64]

#: The quantile levels a campaign reports.
LEVELS = (0.5, 0.9, 0.99, 0.999)

#: Bootstrap resamples of a quantile interval.
RESAMPLES = 2000

#: Confidence level of every interval.
CONFIDENCE = 0.95


def _confidence(confidence: float) -> float:
    if isinstance(confidence, bool) or not isinstance(confidence, int | float | np.floating):
        raise TypeError(f"`confidence`: expected a number, got {type(confidence).__name__}")
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise SimulationError(f"invalid `confidence`: must lie in (0, 1), got {confidence}")
    return c


def count(value: object, argument: str, *, minimum: int = 0, maximum: int = 2**63 - 1) -> int:
    """An integer argument in [minimum, maximum]: TypeError or SimulationError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"`{argument}`: expected an integer, got {type(value).__name__}")
    v = int(value)
    if not minimum <= v <= maximum:
        raise SimulationError(f"invalid `{argument}`: must lie in [{minimum}, {maximum}], got {v}")
    return v


def limit(value: object, argument: str) -> float:
    """A finite positive real argument: TypeError or SimulationError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise TypeError(f"`{argument}`: expected a number, got {type(value).__name__}")
    v = float(value)
    if not (math.isfinite(v) and 0.0 < v <= 1e12):
        raise SimulationError(f"invalid `{argument}`: must be finite and > 0, got {value}")
    return v


#: Most trials of a binomial interval.
MAX_TRIALS = 2**53

#: Most bootstrap resamples of one interval.
MAX_RESAMPLES = 10**7


def _values(values: npt.ArrayLike) -> _FloatArray:
    if isinstance(values, str | bytes):
        raise TypeError("`values`: expected numbers, got a string")
    try:
        x = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as e:
        raise TypeError(f"`values`: expected numbers ({e})") from None
    if x.ndim != 1 or x.size == 0:
        raise SimulationError(f"invalid `values`: need a non-empty 1-D array, got {x.shape}")
    if not np.isfinite(x).all():
        raise SimulationError("invalid `values`: must be finite")
    return x


def _rank(p: float, n: int) -> int:
    """k = ⌈p n⌉ clamped to [1, n]."""
    return min(n, max(1, math.ceil(p * n)))


def _level(p: object, argument: str = "p") -> float:
    if isinstance(p, bool) or not isinstance(p, int | float | np.floating):
        raise TypeError(f"`{argument}`: expected a number, got {type(p).__name__}")
    if not 0.0 < p <= 1.0:
        raise SimulationError(f"invalid `{argument}`: must lie in (0, 1], got {p}")
    return float(p)


def check_levels(values: object, argument: str = "levels") -> list[float]:
    """Quantile levels in (0, 1): TypeError or SimulationError naming `argument`."""
    if isinstance(values, str | bytes) or not isinstance(values, Sequence):
        raise TypeError(f"`{argument}`: expected a sequence of levels")
    out = [_level(v, argument) for v in values]
    if any(v >= 1.0 for v in out):
        raise SimulationError(f"invalid `{argument}`: levels must lie in (0, 1), got {out}")
    return out


def quantile(values: npt.ArrayLike, p: float) -> float:
    """The p-quantile of the inverted empirical CDF (the maximum for p = 1)."""
    x = np.sort(_values(values))
    return float(x[_rank(_level(p), len(x)) - 1])


def quantile_interval(
    values: npt.ArrayLike,
    p: float,
    *,
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> tuple[float, float, float]:
    """The p-quantile and its percentile-bootstrap interval: (estimate, low, high).

    Each of ``resamples`` bootstrap replicates is the k-th smallest value of a resample, drawn
    exactly as ``sorted[floor(n Beta(k, n + 1 - k))]`` (see the module documentation); the
    interval is the replicates' (1 ± confidence)/2 quantiles. Deterministic for a seed.
    """
    x = np.sort(_values(values))
    c = _confidence(confidence)
    p = _level(p)
    resamples = count(resamples, "resamples", minimum=1, maximum=MAX_RESAMPLES)
    seed = count(seed, "seed", maximum=2**64 - 1)
    n = len(x)
    k = _rank(p, n)
    rng = np.random.default_rng(seed)
    u = rng.beta(k, n + 1 - k, size=resamples)
    index = np.minimum((n * u).astype(np.int64), n - 1)
    replicates = x[index]
    alpha = 1.0 - c
    low = float(np.quantile(replicates, alpha / 2, method="inverted_cdf"))
    high = float(np.quantile(replicates, 1 - alpha / 2, method="inverted_cdf"))
    return float(x[k - 1]), low, high


def wilson_interval(
    failures: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    r"""Wilson's score interval of a binomial proportion:
    :math:`(\hat p + z^2/2n \pm z \sqrt{\hat p(1-\hat p)/n + z^2/4n^2}) / (1 + z^2/n)`."""
    k, n = _counts(failures, trials)
    z = NormalDist().inv_cdf(0.5 + _confidence(confidence) / 2)
    p = k / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def clopper_pearson_interval(
    failures: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial proportion."""
    k, n = _counts(failures, trials)
    alpha = 1.0 - _confidence(confidence)
    low = 0.0 if k == 0 else _beta_quantile(alpha / 2, k, n - k + 1)
    high = 1.0 if k == n else _beta_quantile(1 - alpha / 2, k + 1, n - k)
    return low, high


def _counts(failures: int, trials: int) -> tuple[int, int]:
    for name, v in (("failures", failures), ("trials", trials)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise TypeError(f"`{name}`: expected an integer, got {type(v).__name__}")
    k, n = int(failures), int(trials)
    if not 1 <= n <= MAX_TRIALS:
        raise SimulationError(f"invalid `trials`: must lie in [1, {MAX_TRIALS}], got {n}")
    if not 0 <= k <= n:
        raise SimulationError(f"invalid `failures`: must lie in [0, {n}], got {k}")
    return k, n


def _beta_fraction(x: float, a: float, b: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 100_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            return h
    return h


def _stirling_correction(x: float) -> float:
    """log Γ(x) − [(x − ½) log x − x + ½ log 2π] for x ≥ 10 (its asymptotic series)."""
    x2 = 1.0 / (x * x)
    return (1 / 12 - x2 * (1 / 360 - x2 * (1 / 1260 - x2 * (1 / 1680 - x2 / 1188)))) / x


def _log_beta(a: float, b: float) -> float:
    """log B(a, b) without the cancellation of lgamma(a) + lgamma(b) − lgamma(a + b) when an
    argument is large (as R's lbeta: Stirling's series with its correction terms)."""
    p, q = min(a, b), max(a, b)
    c = _stirling_correction
    if p >= 10.0:
        corr = c(p) + c(q) - c(p + q)
        return (
            -0.5 * math.log(q)
            + 0.5 * math.log(2 * math.pi)
            + corr
            + (p - 0.5) * math.log(p / (p + q))
            + q * math.log1p(-p / (p + q))
        )
    if q >= 10.0:
        corr = c(q) - c(p + q)
        return (
            math.lgamma(p) + corr + p - p * math.log(p + q) + (q - 0.5) * math.log1p(-p / (p + q))
        )
    return math.lgamma(p) + math.lgamma(q) - math.lgamma(p + q)


def _unit(value: object, argument: str) -> float:
    """A real argument in [0, 1]."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise TypeError(f"`{argument}`: expected a number, got {type(value).__name__}")
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise SimulationError(f"invalid `{argument}`: must lie in [0, 1], got {value}")
    return v


def regularized_beta(x: float, a: float, b: float) -> float:
    """The regularised incomplete beta function I_x(a, b) (the Beta(a, b) CDF at x), for
    x in [0, 1] and a, b > 0 (at most 10¹²)."""
    return _regularized_beta(_unit(x, "x"), limit(a, "a"), limit(b, "b"))


def _regularized_beta(x: float, a: float, b: float) -> float:
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = a * math.log(x) + b * math.log1p(-x) - _log_beta(a, b)
    front = math.exp(log_front)
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _beta_fraction(x, a, b) / a
    return 1.0 - front * _beta_fraction(1.0 - x, b, a) / b


def beta_quantile(q: float, a: float, b: float) -> float:
    """The q-quantile of Beta(a, b), by bisection on :func:`regularized_beta` (to 1e-15 of
    the quantile, relative)."""
    return _beta_quantile(_unit(q, "q"), limit(a, "a"), limit(b, "b"))


def _beta_quantile(q: float, a: float, b: float) -> float:
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _regularized_beta(mid, a, b) < q:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)


def exceedance(values: npt.ArrayLike) -> tuple[_FloatArray, _FloatArray]:
    """The empirical exceedance curve: sorted values x_(i) and P(X ≥ x_(i)) = (n − i)/n
    (i from 0), which ends at 1/n and suits a logarithmic axis."""
    x = np.sort(_values(values))
    n = len(x)
    return x, (n - np.arange(n)) / n


def tail_table(
    values: npt.ArrayLike,
    *,
    levels: Sequence[float] = LEVELS,
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> dict[str, dict[str, float]]:
    """Every level's quantile with its interval and the maximum with its:
    ``{"p50": {"value", "low", "high"}, …, "max": {…}}``. A level reported as p99.9 needs at
    least 1000 values to differ from the maximum."""
    out: dict[str, dict[str, float]] = {}
    seed = count(seed, "seed", maximum=2**64 - 1 - 100)
    for i, p in enumerate([*check_levels(levels), 1.0]):
        name = "max" if p == 1.0 else f"p{100 * p:g}"
        v, lo, hi = quantile_interval(
            values, p, confidence=confidence, resamples=resamples, seed=seed + i
        )
        out[name] = {"value": v, "low": lo, "high": hi}
    return out


__all__ = [
    "CONFIDENCE",
    "LEVELS",
    "RESAMPLES",
    "beta_quantile",
    "clopper_pearson_interval",
    "exceedance",
    "quantile",
    "quantile_interval",
    "regularized_beta",
    "tail_table",
    "wilson_interval",
]
