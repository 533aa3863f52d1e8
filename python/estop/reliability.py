r"""How likely is a stop to fail? Rare-event estimation of a campaign's failure probability, and
the search for its worst case.

A campaign's trial is a deterministic function of a point :math:`u \in \mathbb{R}^d` of
independent standard normals: every random input (Table 3's vehicle, the realistic plant's
road, brakes, actuators and sensor scales, the entry speed and trigger point where drawn, and
the sensor-noise stream) is a documented transform of one coordinate
(:func:`campaign_inputs`; the transforms are the core's, ``estop_core::sim::inputs``). The
*limit state* is the run's margin

.. math:: g(u) = \min\left(\frac{\tau - e}{\tau},\ L - U,\ \frac{T - t}{T_\mathrm{out}}\right)

with e the peak |e1|, τ the path tolerance, U the worse axle's peak utilisation, L the
utilisation limit, t the stop time, T the run's timeout instant and T_out the timeout: failure
⇔ g ≤ 0, exactly the campaign's ``failed``. A run the core cannot complete (a solver or the
integrator fails) is not a pass: it counts as a failure with margin
``NUMERICAL_FAILURE_MARGIN`` (−1) and is counted in ``numerical_failures``.

:func:`failure_probability` estimates :math:`p_f = P(g(U) \le 0)`, U ~ N(0, I), by

* ``"crude"``: independent points, :math:`\hat p = k/N`, CoV :math:`\sqrt{(1-\hat p)/(N \hat
  p)}`, the exact (Clopper-Pearson) interval; sampling stops at the target CoV or the budget.
* ``"subset"``: subset simulation (Au & Beck, *Prob. Eng. Mech.* 16(4), 2001): levels
  :math:`b_1 > b_2 > \dots > b_m = 0` at the p0-quantiles of g (p0 = 0.1), each level's
  samples grown from the previous level's best p0 N by Markov chains that keep
  :math:`N(0, I)` conditioned on :math:`g \le b_j` (adaptive conditional sampling,
  Papaioannou et al., *Prob. Eng. Mech.* 41, 2015; or Au & Beck's component-wise modified
  Metropolis), :math:`\hat p = p_0^{m-1} \hat P_m`. Its CoV is Au & Beck's
  :math:`\delta^2 = \sum_j \frac{1-p_j}{p_j N}(1 + \gamma_j)`, with :math:`\gamma_j =
  2\sum_{k=1}^{N_s-1}(1-k/N_s)\rho_j(k)` from the chains' indicator correlation. The formula
  takes the levels as independent, as Au & Beck do; they are not (each level's chains start
  from the last level's samples), and it underestimates: at 10⁻⁷ in 10 dimensions (7
  levels, 200 seeds) it says 0.39 where the estimates spread by 0.58. So at least three
  independent runs are averaged (until the formula's CoV of their mean reaches the target,
  or the budget), and the interval is the union of the formula's and the runs' own (the runs
  as replicates: Student's t on the log scale with their spread, ``cov_runs``).
* ``"cross_entropy"``: importance sampling with a Gaussian-mixture proposal (identity
  covariance per component) adapted by the cross-entropy method (Rubinstein & Kroese 2004;
  Kurtz & Song, *Struct. Saf.* 42, 2013): stages at the ρ-quantile of g (ρ = 0.1) until it
  reaches 0, then sampling from the last proposal until the target CoV or the budget;
  :math:`\hat p = \frac1N\sum I(g \le 0)\,\varphi(u)/q(u)`, CoV from the sample variance.

Every interval is at 95 %: Clopper-Pearson for crude sampling, log-normal
:math:`\hat p\,e^{\pm 1.96 s}`, :math:`s^2 = \ln(1 + \delta^2)`, for the other two. Where no
failure was reached within the budget the result is not ``converged`` and ``probability`` is
the upper bound the method supports (the last level's probability, or the rule of three).

:func:`worst_case` searches the u of smallest margin within a ball of ``radius`` (CMA-ES,
the ``cma`` package: ``pip install 'estop[falsify]'``).

Every evaluation of a campaign runs in the Rust core on all cores (``threads``), or in chunks
on an ``executor`` (a Dask client or a futures executor); a point's run depends on the point
only, so the result for a seed is the same on any executor.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from estop import _core, tails
from estop import executor as _executor
from estop._core import SimulationError, Vehicle
from estop.simulation import (
    FIELD_UNITS,
    Friction,
    PlantArgument,
    SimResult,
    _campaign_plant,
    _noise,
)

_FloatArray = npt.NDArray[np.float64]

#: The methods of :func:`failure_probability`.
METHODS = ("subset", "cross_entropy", "crude")
#: Subset simulation's chains.
CHAINS = ("acs", "mma")
#: The plant a reliability study runs on unless told otherwise.
PLANT = "realistic"
#: CoV a study aims at unless told otherwise.
TARGET_COV = 0.2
#: Limit-state evaluations a study may spend unless told otherwise.
MAX_SIMULATIONS = 50_000
#: Subset simulation's conditional probability per level.
P0 = 0.1
#: Samples per subset level unless told otherwise.
SAMPLES_PER_LEVEL = 1000
#: Fewest independent subset runs, whose spread checks the formula's CoV (200 seeds at 10⁻⁷
#: in 10 dimensions: one run's 95 % interval from the formula covers the exact answer 86 % of
#: the time).
MIN_RUNS = 3
#: Samples per cross-entropy stage unless told otherwise, at least 30 per dimension: the
#: proposal's mean is a weighted average of the stage's elite tenth, whose noise grows with
#: the dimension (100 seeds of a linear state at 10⁻⁷ in 100 dimensions: 500 samples per
#: stage cover it 83 times with 2000 samples, 96 times with 3000); and its
#: elite fraction.
SAMPLES_PER_STAGE = 500
SAMPLES_PER_STAGE_PER_DIMENSION = 30
RHO = 0.1
#: Components of the cross-entropy proposal unless told otherwise: two up to
#: `MIXTURE_DIMENSIONS` (a failure domain with two design points, as a series system or a
#: limit state bending towards the origin has, needs both: one Gaussian covers a series
#: system's exact answer for 25 seeds of 100), one beyond (each component's mean from half
#: the elite is too noisy there: 77 of 100 at 10⁻⁷ in 100 dimensions).
COMPONENTS = 2
MIXTURE_DIMENSIONS = 50
#: Most cross-entropy stages before the sampling stage.
MAX_STAGES = 50
#: Confidence of every interval.
CONFIDENCE = 0.95
#: The margin of a run the core could not complete (a failure).
NUMERICAL_FAILURE_MARGIN: float = float(_core.NUMERICAL_FAILURE_MARGIN)
#: Radius of the falsification's search ball in u-space unless told otherwise.
RADIUS = 4.0
#: Simulations of a falsification unless told otherwise.
BUDGET = 2000
#: Most points of one Dask task.
CHUNK = 200

_Z = NormalDist().inv_cdf(0.5 + CONFIDENCE / 2)


# --------------------------------------------------------------------------------------------
# Arguments.


def _real(value: object, argument: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"`{argument}`: expected a number, got {type(value).__name__}")
    x = float(value)
    if not math.isfinite(x):
        raise SimulationError(f"invalid `{argument}`: must be finite, got {x}")
    return x


def _positive(value: object, argument: str, *, maximum: float = math.inf) -> float:
    x = _real(value, argument)
    if not 0.0 < x <= maximum:
        raise SimulationError(f"invalid `{argument}`: must lie in (0, {maximum:g}], got {x}")
    return x


def _count(value: object, argument: str, *, minimum: int = 1, maximum: int = 10**9) -> int:
    return tails.count(value, argument, minimum=minimum, maximum=maximum)


def _method(method: object) -> str:
    if not isinstance(method, str):
        raise TypeError(f"`method`: expected a str, got {type(method).__name__}")
    m = method.strip().lower().replace("-", "_")
    if m not in METHODS:
        raise SimulationError(
            f"invalid `method`: unknown method {method!r}; expected one of {', '.join(METHODS)}"
        )
    return m


def _chain(chain: object) -> str:
    if not isinstance(chain, str) or chain not in CHAINS:
        raise SimulationError(
            f"invalid `chain`: unknown chain {chain!r}; expected one of {', '.join(CHAINS)}"
        )
    return chain


# --------------------------------------------------------------------------------------------
# The campaign's input space.


@dataclass(frozen=True)
class InputDimension:
    """One coordinate of a campaign's input space: its name, unit and transform
    ("normal": a truncated Gaussian with ``mean``, ``std_dev``, ``floor``; "uniform": on
    [``lo``, ``hi``] through Φ; "stream": the sensor-noise stream ⌊Φ(u)·2^53⌋)."""

    name: str
    unit: str
    transform: str
    parameters: Mapping[str, float]

    def describe(self) -> str:
        """The transform as one line."""
        p = self.parameters
        unit = "" if self.unit in ("", "1") else f" {self.unit}"  # "1": dimensionless
        if self.transform == "normal":
            return (
                f"{self.name} = N({p['mean']:g}, {p['std_dev']:g}) truncated at {p['floor']:g}"
                f"{unit}"
            )
        if self.transform == "uniform":
            return f"{self.name} = {p['lo']:g} + ({p['hi']:g} − {p['lo']:g}) Φ(u){unit}"
        return f"{self.name} = ⌊Φ(u) · 2^53⌋ (the sensor-noise stream)"


#: The campaign arguments a study passes through to the core.
_CAMPAIGN_KEYS = (
    "seed",
    "profile",
    "mu",
    "vehicle",
    "plant",
    "noise",
    "control_rate",
    "timeout",
    "path_tolerance",
    "law",
)


@dataclass(frozen=True, eq=False)
class Campaign:
    """The campaign of a study: what :func:`run_trial_at` needs (picklable, for executors)."""

    waypoints: _FloatArray
    speed: float
    settings: Mapping[str, Any]

    def run(self, u: npt.ArrayLike, threads: int | None = None) -> dict[str, Any]:
        raw: dict[str, Any] = _core.run_trials_at(
            self.waypoints, self.speed, u, threads=threads, **self.settings
        )
        return raw

    def inputs(self) -> tuple[InputDimension, ...]:
        s = self.settings
        raw = _core.campaign_inputs(
            self.waypoints,
            self.speed,
            **{k: s[k] for k in ("profile", "mu", "vehicle", "plant", "noise", "law")},
        )
        return tuple(_dimension(d) for d in raw)


def _dimension(d: Mapping[str, Any]) -> InputDimension:
    rest = {k: float(v) for k, v in d.items() if k not in ("name", "unit", "transform")}
    return InputDimension(str(d["name"]), str(d["unit"]), str(d["transform"]), rest)


def _campaign(
    waypoints: npt.ArrayLike,
    speed: object,
    *,
    seed: int = 0,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    plant: PlantArgument = PLANT,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
) -> Campaign:
    settings = {
        "seed": seed,
        "profile": profile,
        "mu": mu,
        "vehicle": vehicle,
        "plant": _campaign_plant(plant),
        "noise": _noise(noise),
        "control_rate": control_rate,
        "timeout": timeout,
        "path_tolerance": path_tolerance,
        "law": law,
    }
    # The core checks every argument (and names it) as it plans the campaign; then the
    # waypoints and speed are numbers.
    Campaign(waypoints, speed, settings).inputs()  # type: ignore[arg-type]
    return Campaign(np.asarray(waypoints, dtype=float), float(speed), settings)  # type: ignore[arg-type]


def campaign_inputs(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    plant: PlantArgument = PLANT,
    noise: bool | Mapping[str, float] | None = None,
    law: str | None = None,
) -> tuple[InputDimension, ...]:
    """The coordinates of the campaign's standard-normal input space, in order: each input's
    name, unit and transform (see the module documentation). The arguments are
    :func:`estop.monte_carlo`'s (``plant`` by default "realistic")."""
    raw = _core.campaign_inputs(
        waypoints,
        speed,
        profile=profile,
        mu=mu,
        vehicle=vehicle,
        plant=_campaign_plant(plant),
        noise=_noise(noise),
        law=law,
    )
    return tuple(_dimension(d) for d in raw)


@dataclass(frozen=True, eq=False)
class TrialsAt:
    """Runs at points of a campaign's input space (:func:`run_trial_at`)."""

    #: The points, shape (n, d).
    u: _FloatArray
    #: The limit state: failure ⇔ margin ≤ 0.
    margin: _FloatArray
    #: Whether the core completed each run (a run it could not is a failure).
    completed: npt.NDArray[np.bool_]
    #: The message of each run not completed, in row order.
    errors: tuple[str, ...]
    #: The per-trial fields (:data:`estop.simulation.TRIAL_FIELDS`) of each run, NaN (or 0)
    #: where not completed; ``trial`` is the sensor-noise stream.
    fields: Mapping[str, npt.NDArray[Any]]

    @property
    def failed(self) -> npt.NDArray[np.bool_]:
        """Failure of each run (margin ≤ 0)."""
        return np.asarray(self.margin <= 0.0)


def _fields(raw: Mapping[str, Any], completed: npt.NDArray[np.bool_]) -> dict[str, Any]:
    """The per-trial arrays of every row: the completed rows' values, NaN (floats) or 0."""
    out: dict[str, Any] = {}
    for name, values in raw["fields"].items():
        v = np.asarray(values)
        full = np.zeros(len(completed), dtype=v.dtype)
        if v.dtype.kind == "f":
            full[:] = np.nan
        full[completed] = v
        out[name] = full
    return out


def _trials_at(u: _FloatArray, raw: Mapping[str, Any]) -> TrialsAt:
    completed = np.asarray(raw["completed"], dtype=bool)
    return TrialsAt(
        u=u,
        margin=np.asarray(raw["margin"], dtype=float),
        completed=completed,
        errors=tuple(raw["errors"]),
        fields=_fields(raw, completed),
    )


def run_trial_at(
    waypoints: npt.ArrayLike,
    speed: float,
    u: npt.ArrayLike,
    *,
    seed: int = 0,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    plant: PlantArgument = PLANT,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
    threads: int | None = None,
) -> TrialsAt:
    """The campaign's trial at each row of ``u`` (shape (n, d), or one point of d), in
    parallel on ``threads`` threads (None: all cores), the GIL released: margins, failures and
    the per-trial fields. Deterministic: a point gives the same run on any thread or machine.
    ``seed`` keys the sensor-noise streams; the other arguments are :func:`estop.monte_carlo`'s
    (``plant`` by default "realistic")."""
    raw = _core.run_trials_at(
        waypoints,
        speed,
        u,
        seed=seed,
        profile=profile,
        mu=mu,
        vehicle=vehicle,
        plant=_campaign_plant(plant),
        noise=_noise(noise),
        control_rate=control_rate,
        timeout=timeout,
        path_tolerance=path_tolerance,
        law=law,
        threads=threads,
    )
    points = np.atleast_2d(np.asarray(u, dtype=float))
    return _trials_at(points, raw)


def simulate_at(
    waypoints: npt.ArrayLike,
    speed: float,
    u: npt.ArrayLike,
    *,
    seed: int = 0,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    plant: PlantArgument = PLANT,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    record_every: int | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
) -> SimResult:
    """The run at one point ``u`` of the campaign's input space alone, with its full trace
    (``estop simulate --u FILE`` does this); its ``summary`` has the run's ``margin``. A run
    the core cannot complete raises its error."""
    raw = _core.run_point(
        waypoints,
        speed,
        u,
        seed=seed,
        profile=profile,
        mu=mu,
        vehicle=vehicle,
        plant=_campaign_plant(plant),
        noise=_noise(noise),
        control_rate=control_rate,
        timeout=timeout,
        record_every=record_every,
        path_tolerance=path_tolerance,
        law=law,
    )
    summary = raw["summary"]
    summary["margin"] = float(raw["margin"])
    plan = raw["plan"]
    return SimResult(raw, speed=float(summary["speed"]), profile=plan.profile, mu=plan.mu)


# --------------------------------------------------------------------------------------------
# Limit states.


#: What a chunk sends back from an executor (picklable: the run's plan is not).
_CHUNK_KEYS = ("margin", "completed", "errors", "fields")


def _run_chunk(spec: tuple[Campaign, _FloatArray]) -> dict[str, Any]:
    """One chunk of points (what an executor runs)."""
    campaign, u = spec
    raw = campaign.run(u, threads=1)
    return {k: raw[k] for k in _CHUNK_KEYS}


@dataclass
class _Evaluator:
    """Counts a study's evaluations, checks the margins, and keeps the most likely failure
    (the failing point nearest the origin: the highest standard-normal density)."""

    limit_state: Callable[[_FloatArray], npt.ArrayLike] | None
    dimension: int
    campaign: Campaign | None = None
    executor: Any = None
    threads: int | None = None
    chunk: int | None = None
    simulations: int = 0
    numerical_failures: int = 0
    errors: list[str] = field(default_factory=list)
    best_u: _FloatArray | None = None
    best_margin: float = math.nan
    best_fields: dict[str, Any] | None = None
    best_completed: bool = True
    batches: int = 0

    def __call__(self, u: _FloatArray) -> _FloatArray:
        n = len(u)
        if self.campaign is not None:
            margin, completed, fields = self._campaign(u)
        else:
            assert self.limit_state is not None
            margin = _check_margins(self.limit_state(u), n)
            completed, fields = np.ones(n, dtype=bool), None
        self.simulations += n
        self._keep(u, margin, completed, fields)
        return margin

    def _campaign(
        self, u: _FloatArray
    ) -> tuple[_FloatArray, npt.NDArray[np.bool_], dict[str, Any]]:
        assert self.campaign is not None
        if self.executor is None:
            runs = [self.campaign.run(u, threads=self.threads)]
        else:
            size = self.chunk or CHUNK
            specs = [(self.campaign, u[i : i + size]) for i in range(0, len(u), size)]
            parts: list[dict[str, Any] | None] = [None] * len(specs)
            # Keys unique to this batch: a Dask key seen before would give its old result.
            self.batches += 1
            name = f"estop-u-{os.getpid()}-{id(self)}-{self.batches}"
            for i, part in _executor.completed(self.executor, _run_chunk, specs, name=name):
                parts[i] = part
            runs = [p for p in parts if p is not None]
        margin = np.concatenate([np.asarray(r["margin"], dtype=float) for r in runs])
        completed = np.concatenate([np.asarray(r["completed"], dtype=bool) for r in runs])
        fields = [_fields(r, np.asarray(r["completed"], dtype=bool)) for r in runs]
        merged = {k: np.concatenate([f[k] for f in fields]) for k in fields[0]}
        for r in runs:
            self.errors.extend(r["errors"])
        self.numerical_failures += int(np.count_nonzero(~completed))
        return _check_margins(margin, len(u)), completed, merged

    def _keep(
        self,
        u: _FloatArray,
        margin: _FloatArray,
        completed: npt.NDArray[np.bool_],
        fields: Mapping[str, npt.NDArray[Any]] | None,
    ) -> None:
        failing = np.flatnonzero(margin <= 0.0)
        if failing.size == 0:
            return
        norms = np.einsum("ij,ij->i", u[failing], u[failing])
        i = int(failing[int(np.argmin(norms))])
        if self.best_u is None or float(u[i] @ u[i]) < float(self.best_u @ self.best_u):
            self.best_u = u[i].copy()
            self.best_margin = float(margin[i])
            self.best_completed = bool(completed[i])
            self.best_fields = (
                None if fields is None else {k: v[i].item() for k, v in fields.items()}
            )


def _check_margins(values: npt.ArrayLike, n: int) -> _FloatArray:
    try:
        g = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as e:
        raise SimulationError(f"invalid `limit_state`: its margins are not numbers ({e})") from e
    if g.shape != (n,):
        raise SimulationError(
            f"invalid `limit_state`: must return {n} margins for {n} points, got shape {g.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(g))
    if bad.size:
        raise SimulationError(
            f"invalid `limit_state`: margin {g[bad[0]]} at point {int(bad[0])} is not finite "
            "(a margin must say how far from failure the point is)"
        )
    return g


# --------------------------------------------------------------------------------------------
# Results.


@dataclass(frozen=True)
class Level:
    """One subset level: its threshold b (the event g ≤ b), its conditional probability, the
    chains' correlation factor γ and its CoV."""

    threshold: float
    probability: float
    gamma: float
    cov: float


@dataclass(frozen=True)
class Proposal:
    """The cross-entropy proposal: a mixture of N(mean_k, I) with weights."""

    means: _FloatArray
    weights: _FloatArray
    stages: int
    thresholds: tuple[float, ...]


@dataclass(frozen=True)
class FailurePoint:
    """A failing point of the input space: u, its margin and distance ‖u‖ from the origin
    (the most likely failure is the nearest), what it drew in physical units (for a campaign)
    and the command line that re-runs it."""

    u: _FloatArray
    margin: float
    completed: bool = True
    inputs: Mapping[str, float] | None = None
    command: str | None = None
    campaign: Campaign | None = None

    @property
    def norm(self) -> float:
        """‖u‖: how many standard deviations from the nominal trial."""
        return float(np.linalg.norm(self.u))

    def rerun(self, *, record_every: int | None = None) -> SimResult:
        """The run at this point alone, with its full trace (a campaign's point only)."""
        if self.campaign is None:
            raise SimulationError(
                "invalid `self`: only a campaign's point can be re-run (a limit_state is not)"
            )
        c = self.campaign
        return simulate_at(c.waypoints, c.speed, self.u, record_every=record_every, **c.settings)

    def as_dict(self) -> dict[str, Any]:
        return {
            "u": [float(x) for x in self.u],
            "norm": self.norm,
            "margin": self.margin,
            "completed": self.completed,
            "inputs": None if self.inputs is None else dict(self.inputs),
            "command": self.command,
        }


@dataclass(frozen=True)
class FailureProbability:
    """What :func:`failure_probability` estimated.

    ``probability`` is p̂ (an upper bound where not ``converged``), ``cov`` its coefficient of
    variation, ``interval`` its 95 % interval, ``simulations`` the limit-state evaluations it
    took; ``levels`` (subset) or ``proposal`` (cross-entropy) say how; ``most_likely_failure``
    is the failing point of highest density seen."""

    method: str
    probability: float
    cov: float
    interval: tuple[float, float]
    simulations: int
    converged: bool
    runs: int
    levels: tuple[Level, ...] = ()
    proposal: Proposal | None = None
    #: Subset's CoV from the spread of its independent runs (NaN with fewer than three).
    cov_runs: float = math.nan
    most_likely_failure: FailurePoint | None = None
    numerical_failures: int = 0
    failures: int = 0
    dimension: int = 0
    wall_time: float = 0.0
    target_cov: float = TARGET_COV
    seed: int = 0
    inputs: tuple[InputDimension, ...] = ()
    errors: tuple[str, ...] = ()

    def exceedance(self) -> tuple[_FloatArray, _FloatArray]:
        """The exceedance curve of the margin from subset levels: thresholds b_j and
        P(g ≤ b_j) (empty for the other methods)."""
        if not self.levels:
            return np.zeros(0), np.zeros(0)
        b = np.array([lv.threshold for lv in self.levels], dtype=float)
        p = np.cumprod(np.array([lv.probability for lv in self.levels], dtype=float))
        return b, np.asarray(p, dtype=float)

    def as_dict(self) -> dict[str, Any]:
        """Every number, as strict-JSON-ready types."""
        return {
            "method": self.method,
            "probability": self.probability,
            "cov": self.cov if math.isfinite(self.cov) else None,
            "interval": list(self.interval),
            "confidence": CONFIDENCE,
            "simulations": self.simulations,
            "converged": self.converged,
            "runs": self.runs,
            "cov_runs": self.cov_runs if math.isfinite(self.cov_runs) else None,
            "target_cov": self.target_cov,
            "seed": self.seed,
            "dimension": self.dimension,
            "failures": self.failures,
            "numerical_failures": self.numerical_failures,
            "wall_time_s": self.wall_time,
            "levels": [
                {"threshold": lv.threshold, "probability": lv.probability, "gamma": lv.gamma}
                for lv in self.levels
            ],
            "proposal": None
            if self.proposal is None
            else {
                "means": self.proposal.means.tolist(),
                "weights": self.proposal.weights.tolist(),
                "stages": self.proposal.stages,
                "thresholds": list(self.proposal.thresholds),
            },
            "most_likely_failure": None
            if self.most_likely_failure is None
            else self.most_likely_failure.as_dict(),
            "inputs": [d.name for d in self.inputs],
        }

    def __repr__(self) -> str:
        low, high = self.interval
        bound = "" if self.converged else " (upper bound: no failure reached)"
        return (
            f"FailureProbability(method={self.method!r}, probability={self.probability:.3g}"
            f"{bound}, cov={self.cov:.3g}, interval=({low:.3g}, {high:.3g}), "
            f"simulations={self.simulations})"
        )


def _lognormal_interval(p: float, cov: float, z: float = _Z) -> tuple[float, float]:
    """p e^{±z s}, s² = ln(1 + cov²): the interval of a log-normal estimate."""
    if not (p > 0 and math.isfinite(cov)):
        return 0.0, 1.0 if p <= 0 else p
    s = math.sqrt(math.log1p(cov * cov))
    return p * math.exp(-z * s), min(1.0, p * math.exp(z * s))


def _student_t(df: int) -> float:
    """The two-sided 95 % quantile of Student's t with `df` degrees of freedom (from the
    incomplete beta function: t² = df (1 − x)/x, x = I⁻¹(0.05; df/2, 1/2))."""
    x = tails.beta_quantile(1.0 - CONFIDENCE, df / 2, 0.5)
    return math.sqrt(df * (1.0 - x) / x)


# --------------------------------------------------------------------------------------------
# Estimators. Each returns (probability, cov, converged, runs, failures, levels, proposal,
# interval) and spends at most `budget` evaluations of `g`.


@dataclass
class _Estimate:
    probability: float
    cov: float
    converged: bool
    interval: tuple[float, float]
    runs: int = 1
    failures: int = 0
    levels: tuple[Level, ...] = ()
    proposal: Proposal | None = None
    cov_runs: float = math.nan


def _crude(
    g: _Evaluator, d: int, rng: np.random.Generator, target: float, budget: int, batch: int
) -> _Estimate:
    """Independent points in batches until k failures give the target CoV, or the budget."""
    k = n = 0
    while n < budget:
        m = min(batch, budget - n)
        k += int(np.count_nonzero(g(rng.standard_normal((m, d))) <= 0.0))
        n += m
        if k > 0 and (1 - k / n) / k <= target * target:
            break
    p = k / n
    cov = math.sqrt((1 - p) / (n * p)) if k else math.inf
    low, high = tails.clopper_pearson_interval(k, n, CONFIDENCE)
    if k == 0:
        # The rule of three's bound (the exact one-sided 95 % bound at zero failures).
        return _Estimate(high, cov, False, (0.0, high), failures=0)
    return _Estimate(p, cov, True, (low, high), failures=k)


def _gamma(indicator: npt.NDArray[np.bool_], p: float) -> float:
    """Au & Beck's γ = 2 Σ_k (1 − k/Ns) ρ(k) of a level from its chains' indicators (shape
    (chains, Ns)): ρ(k) the indicator correlation at lag k along the chains."""
    _nc, ns = indicator.shape
    if ns < 2 or p <= 0.0 or p >= 1.0:
        return 0.0
    x = indicator.astype(float)
    r0 = p * (1 - p)
    gamma = 0.0
    for k in range(1, ns):
        rk = float(np.mean(x[:, : ns - k] * x[:, k:])) - p * p
        gamma += 2 * (1 - k / ns) * rk / r0
    return max(0.0, gamma)


def _chains(
    g: _Evaluator,
    seeds: _FloatArray,
    seed_g: _FloatArray,
    threshold: float,
    steps: int,
    rng: np.random.Generator,
    chain: str,
    scale: float,
) -> tuple[_FloatArray, _FloatArray, float]:
    """Grows one chain of `steps` samples from each seed, each sample distributed as N(0, I)
    given g ≤ threshold: adaptive conditional sampling (Papaioannou et al. 2015, the scale λ
    adapted towards an acceptance of 0.44 after each step) or modified Metropolis (Au & Beck
    2001, component-wise N(θ, 1) proposals). Returns the samples (chains, steps, d), their
    margins and the final scale."""
    nc, d = seeds.shape
    u = np.empty((nc, steps, d))
    gu = np.empty((nc, steps))
    u[:, 0], gu[:, 0] = seeds, seed_g
    sigma0 = np.std(seeds, axis=0) if nc > 1 else np.ones(d)
    sigma0 = np.where(sigma0 > 0, sigma0, 1.0)
    lam = scale
    for j in range(1, steps):
        current = u[:, j - 1]
        if chain == "acs":
            s = np.minimum(1.0, lam * sigma0)
            rho = np.sqrt(1.0 - s * s)
            candidate = rho * current + s * rng.standard_normal((nc, d))
        else:
            xi = current + rng.standard_normal((nc, d))
            ratio = np.exp(-0.5 * (xi * xi - current * current))
            keep = rng.random((nc, d)) < np.minimum(1.0, ratio)
            candidate = np.where(keep, xi, current)
        gc = g(candidate)
        accept = gc <= threshold
        u[:, j] = np.where(accept[:, None], candidate, current)
        gu[:, j] = np.where(accept, gc, gu[:, j - 1])
        if chain == "acs":
            lam = float(np.clip(lam * math.exp((accept.mean() - 0.44) / math.sqrt(j)), 1e-3, 1e3))
    return u, gu, lam


def _subset_run(
    g: _Evaluator,
    d: int,
    rng: np.random.Generator,
    n: int,
    p0: float,
    budget: int,
    chain: str,
) -> tuple[_Estimate, int]:
    """One subset simulation and its cost; where the budget ends before the failure level,
    the estimate is the bound it reached (not converged)."""
    start = g.simulations
    nc = max(1, round(n * p0))
    ns = n // nc
    u = rng.standard_normal((n, d))
    gu = g(u)
    levels: list[Level] = []
    # (chains, samples per chain) of the current samples; None for the first, independent ones.
    shape: tuple[int, int] | None = None
    scale = 0.6
    while True:
        order = np.argsort(gu, kind="stable")
        b = 0.5 * (gu[order[nc - 1]] + gu[order[nc]]) if len(gu) > nc else gu[order[-1]]
        final = b <= 0.0
        threshold = 0.0 if final else float(b)
        hit = gu <= threshold
        p = float(np.mean(hit)) if final else nc / len(gu)
        gamma = 0.0 if shape is None else _gamma(hit.reshape(shape), p)
        cov = math.sqrt((1 - p) / (p * len(gu)) * (1 + gamma)) if p > 0 else math.inf
        levels.append(Level(threshold, p, gamma, cov))
        if final:
            break
        spent = g.simulations - start
        if g.simulations + nc * (ns - 1) > budget or len(levels) > 1000:
            bound = math.prod(lv.probability for lv in levels)
            total = math.sqrt(sum(lv.cov**2 for lv in levels))
            return _Estimate(bound, total, False, (0.0, bound), levels=tuple(levels)), spent
        seeds = u[order[:nc]]
        chains, gc, scale = _chains(g, seeds, gu[order[:nc]], threshold, ns, rng, chain, scale)
        u, gu = chains.reshape(nc * ns, d), gc.reshape(nc * ns)
        shape = (nc, ns)
    probability = math.prod(lv.probability for lv in levels)
    cov = math.sqrt(sum(lv.cov**2 for lv in levels))
    failures = int(np.count_nonzero(gu <= 0.0))
    est = _Estimate(
        probability,
        cov,
        probability > 0,
        _lognormal_interval(probability, cov),
        failures=failures,
        levels=tuple(levels),
    )
    return est, g.simulations - start


def _subset(
    g: _Evaluator,
    d: int,
    rng: np.random.Generator,
    target: float,
    budget: int,
    n: int,
    p0: float,
    chain: str,
) -> _Estimate:
    """Independent subset runs, at least `MIN_RUNS`, averaged until Au & Beck's CoV of the
    average reaches the target (a run starts only while the budget left covers the costliest
    run so far). The interval takes the larger of that CoV and the runs' own spread: the
    formula treats the levels as independent and so underestimates (see the module
    documentation)."""
    done: list[_Estimate] = []
    largest = 0
    while True:
        est, cost = _subset_run(g, d, rng, n, p0, budget, chain)
        largest = max(largest, cost)
        if not est.converged:
            if done:
                break  # a run cut short by the budget: the completed runs stand
            return est
        done.append(est)
        p, cov, _ = _average(done)
        enough = len(done) >= MIN_RUNS and cov <= target
        if enough or budget - g.simulations < largest:
            break
    p, cov, spread = _average(done)
    interval = _lognormal_interval(p, cov)
    if len(done) >= 2 and math.isfinite(spread):
        # The runs as replicates: Student's t on the log scale, with the runs' spread.
        t = _student_t(len(done) - 1)
        low, high = _lognormal_interval(p, spread, z=t)
        interval = (min(interval[0], low), max(interval[1], high))
    return _Estimate(
        p,
        cov,
        p > 0,
        interval,
        runs=len(done),
        failures=sum(e.failures for e in done),
        levels=done[0].levels,
        cov_runs=spread if len(done) >= MIN_RUNS else math.nan,
    )


def _average(runs: Sequence[_Estimate]) -> tuple[float, float, float]:
    """The mean of independent runs' estimates, its CoV from their formulas, and its CoV from
    their spread (0 for one run)."""
    ps = np.array([e.probability for e in runs])
    p = float(ps.mean())
    if p <= 0:
        return p, math.inf, math.inf
    var = sum((e.cov * e.probability) ** 2 for e in runs) / len(runs) ** 2
    spread = float(ps.std(ddof=1) / math.sqrt(len(ps)) / p) if len(ps) > 1 else 0.0
    return p, math.sqrt(var) / p, spread


def _log_phi(u: _FloatArray) -> _FloatArray:
    d = u.shape[1]
    return np.asarray(-0.5 * np.einsum("ij,ij->i", u, u) - 0.5 * d * math.log(2 * math.pi))


def _log_mixture(u: _FloatArray, means: _FloatArray, weights: _FloatArray) -> _FloatArray:
    """log q(u) of the mixture Σ_k w_k N(μ_k, I), per component first (shape (n, K))."""
    d = u.shape[1]
    sq = (
        np.einsum("ij,ij->i", u, u)[:, None]
        - 2 * u @ means.T
        + np.einsum("kj,kj->k", means, means)[None, :]
    )
    return np.asarray(np.log(weights)[None, :] - 0.5 * sq - 0.5 * d * math.log(2 * math.pi))


def _logsumexp(a: _FloatArray) -> _FloatArray:
    m = np.max(a, axis=1, keepdims=True)
    return np.asarray((m + np.log(np.sum(np.exp(a - m), axis=1, keepdims=True)))[:, 0])


def _fit_mixture(
    u: _FloatArray, w: _FloatArray, means: _FloatArray, weights: _FloatArray, iterations: int = 20
) -> tuple[_FloatArray, _FloatArray]:
    """Weighted EM of a mixture of N(μ_k, I) on points `u` with weights `w`, started from the
    current components."""
    w = w / np.sum(w)
    for _ in range(iterations):
        comp = _log_mixture(u, means, weights)
        resp = np.exp(comp - _logsumexp(comp)[:, None]) * w[:, None]
        mass = resp.sum(axis=0)
        alive = mass > 1e-12
        means = np.where(alive[:, None], (resp.T @ u) / np.maximum(mass, 1e-300)[:, None], means)
        weights = np.where(alive, mass, 0.0)
        weights = np.maximum(weights, 1e-12)
        weights = weights / weights.sum()
    return means, weights


def _draw(
    rng: np.random.Generator, means: _FloatArray, weights: _FloatArray, m: int
) -> tuple[_FloatArray, _FloatArray]:
    """m points from the mixture Σ w_k N(μ_k, I) and their log-likelihood ratios ln φ/q."""
    which = rng.choice(len(weights), size=m, p=weights)
    u = means[which] + rng.standard_normal((m, means.shape[1]))
    return u, _log_phi(u) - _logsumexp(_log_mixture(u, means, weights))


def _cross_entropy(
    g: _Evaluator,
    d: int,
    rng: np.random.Generator,
    target: float,
    budget: int,
    n: int,
    rho: float,
    components: int,
) -> _Estimate:
    """Cross-entropy importance sampling with a mixture of N(μ_k, I): stages until the
    ρ-quantile of g reaches 0, the proposal fitted once more to that stage's failures, then
    sampling from it until the target CoV."""
    means = np.zeros((components, d))
    if components > 1:
        means = 0.1 * rng.standard_normal((components, d))
    weights = np.full(components, 1.0 / components)
    thresholds: list[float] = []
    while True:
        u, log_w = _draw(rng, means, weights, min(n, budget - g.simulations))
        gu = g(u)
        gamma = max(0.0, float(np.quantile(gu, rho)))
        thresholds.append(gamma)
        last = np.where(gu <= 0.0, np.exp(log_w), 0.0)
        elite = gu <= gamma
        if elite.any():
            we = np.exp(log_w[elite] - np.max(log_w[elite]))
            means, weights = _fit_mixture(u[elite], we, means, weights)
        if gamma <= 0.0 or g.simulations >= budget or len(thresholds) >= MAX_STAGES:
            break
    converged = gamma <= 0.0
    # Sampling from the fitted proposal (the last stage's own points where the budget is out).
    terms = [] if converged and g.simulations < budget else [last]
    while True:
        if terms:
            x = np.concatenate(terms)
            p = float(np.mean(x))
            cov = float(np.std(x, ddof=1) / math.sqrt(len(x)) / p) if p > 0 else math.inf
            if cov <= target or g.simulations >= budget:
                break
        u, log_w = _draw(rng, means, weights, min(n, budget - g.simulations))
        terms.append(np.where(g(u) <= 0.0, np.exp(log_w), 0.0))
    failures = int(np.count_nonzero(x > 0))
    proposal = Proposal(means, weights, len(thresholds), tuple(thresholds))
    if p <= 0.0:
        return _Estimate(math.nan, math.inf, False, (0.0, 1.0), proposal=proposal)
    return _Estimate(
        p,
        cov,
        converged,
        _lognormal_interval(p, cov),
        failures=failures,
        proposal=proposal,
    )


# --------------------------------------------------------------------------------------------
# The public entry points.


def _study(
    waypoints: npt.ArrayLike | None,
    speed: object,
    limit_state: Callable[[_FloatArray], npt.ArrayLike] | None,
    dimension: object,
    campaign_args: dict[str, Any],
    executor: Any,
    threads: int | None,
    chunk: int | None,
) -> tuple[_Evaluator, int, Campaign | None]:
    """The evaluator of a campaign (waypoints and speed) or of a plain limit state."""
    if limit_state is not None:
        if waypoints is not None or speed is not None:
            raise SimulationError(
                "invalid `limit_state`: give either a limit_state (with its dimension) or a "
                "campaign's waypoints and speed, not both"
            )
        if not callable(limit_state):
            raise TypeError(f"`limit_state`: expected a callable, got {type(limit_state).__name__}")
        if dimension is None:
            raise SimulationError("invalid `dimension`: a limit_state needs its dimension")
        d = _count(dimension, "dimension", maximum=100_000)
        return _Evaluator(limit_state, d), d, None
    if waypoints is None or speed is None:
        raise SimulationError(
            "invalid `waypoints`: give a campaign's `waypoints` and `speed`, or a `limit_state` "
            "with its `dimension`"
        )
    if dimension is not None:
        raise SimulationError(
            "invalid `dimension`: a campaign's dimension is its inputs' (estop.campaign_inputs)"
        )
    if executor is not None:
        _executor.check(executor)
    if chunk is not None:
        _count(chunk, "chunk")
    campaign = _campaign(waypoints, speed, **campaign_args)
    d = len(campaign.inputs())
    ev = _Evaluator(None, d, campaign=campaign, executor=executor, threads=threads, chunk=chunk)
    return ev, d, campaign


def _point(ev: _Evaluator, campaign: Campaign | None, command: str | None) -> FailurePoint | None:
    if ev.best_u is None:
        return None
    inputs = None
    if campaign is not None and ev.best_fields is not None:
        inputs = {k: v for k, v in ev.best_fields.items() if k in FIELD_UNITS and k != "trial"}
        inputs["sensor_stream"] = ev.best_fields.get("trial", math.nan)
    return FailurePoint(
        u=ev.best_u,
        margin=ev.best_margin,
        completed=ev.best_completed,
        inputs=inputs,
        command=command,
        campaign=campaign,
    )


def failure_probability(
    waypoints: npt.ArrayLike | None = None,
    speed: float | None = None,
    *,
    method: str = "subset",
    target_cov: float = TARGET_COV,
    max_simulations: int = MAX_SIMULATIONS,
    limit_state: Callable[[_FloatArray], npt.ArrayLike] | None = None,
    dimension: int | None = None,
    seed: int = 0,
    plant: PlantArgument = PLANT,
    law: str | None = None,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    path_tolerance: float | None = None,
    executor: Any = None,
    threads: int | None = None,
    chunk: int | None = None,
    samples_per_level: int | None = None,
    p0: float = P0,
    chain: str = "acs",
    components: int | None = None,
) -> FailureProbability:
    """The probability that a stop fails, by rare-event estimation in the campaign's
    standard-normal input space (see the module documentation for the methods).

    Parameters
    ----------
    waypoints, speed
        The campaign (with the other arguments of :func:`estop.monte_carlo`: ``plant`` by
        default "realistic", ``law`` and ``profile`` by default ``estop.DEFAULTS``'). Or:
    limit_state, dimension
        A plain limit state: ``limit_state(u)`` maps an (n, ``dimension``) array of
        standard-normal points to n margins, failure ⇔ margin ≤ 0.
    method : {"subset", "cross_entropy", "crude"}
    target_cov : float
        Stop when the estimate's coefficient of variation is at most this (> 0).
    max_simulations : int
        Most limit-state evaluations (at least one level: ``samples_per_level``).
    seed : int
        Seed of the sampling (and of the campaign's sensor streams): the same seed gives the
        same estimate on any executor.
    executor, threads, chunk
        Where a campaign's runs go: all cores of this process (``threads``), or a Dask client
        (or futures executor) in chunks of ``chunk`` points.
    samples_per_level : int, optional
        Samples per subset level (default 1000), per cross-entropy stage (500, at least 30
        per dimension) or per crude batch (1000).
    p0, chain, components
        Subset's conditional probability per level and its chains ("acs" or "mma"); the
        cross-entropy proposal's mixture components (None: 2 up to 50 dimensions, else 1).

    Raises
    ------
    SimulationError
        A bad argument (named), an unknown method, a target CoV ≤ 0, a budget too small for
        one level, or a limit state whose margin is not finite.
    """
    start = time.perf_counter()
    m = _method(method)
    target = _positive(target_cov, "target_cov", maximum=10.0)
    budget = _count(max_simulations, "max_simulations", maximum=10**8)
    s = _count(seed, "seed", minimum=0, maximum=2**64 - 1)
    p0 = _positive(p0, "p0", maximum=0.5)
    chain = _chain(chain)
    if components is not None:
        _count(components, "components", maximum=20)
    if samples_per_level is not None:
        _count(samples_per_level, "samples_per_level")
    campaign_args = {
        "seed": s,
        "profile": profile,
        "mu": mu,
        "vehicle": vehicle,
        "plant": plant,
        "noise": noise,
        "control_rate": control_rate,
        "timeout": timeout,
        "path_tolerance": path_tolerance,
        "law": law,
    }
    ev, d, campaign = _study(
        waypoints, speed, limit_state, dimension, campaign_args, executor, threads, chunk
    )
    default_n = {
        "subset": SAMPLES_PER_LEVEL,
        "cross_entropy": max(SAMPLES_PER_STAGE, SAMPLES_PER_STAGE_PER_DIMENSION * d),
    }.get(m, 1000)
    n = default_n if samples_per_level is None else int(samples_per_level)
    if m == "crude" and samples_per_level is None:
        n = min(n, budget)  # crude sampling has no levels: its batches fit the budget
    if m == "subset" and n * p0 < 2:
        raise SimulationError(
            f"invalid `samples_per_level`: {n} samples at p0 = {p0:g} leave fewer than two "
            "chain seeds"
        )
    if budget < n:
        raise SimulationError(
            f"invalid `max_simulations`: {budget} is too small for one level of {n} samples"
        )
    k = (COMPONENTS if d <= MIXTURE_DIMENSIONS else 1) if components is None else int(components)
    rng = np.random.default_rng(s)
    if m == "crude":
        est = _crude(ev, d, rng, target, budget, n)
    elif m == "subset":
        est = _subset(ev, d, rng, target, budget, n, p0, chain)
    else:
        est = _cross_entropy(ev, d, rng, target, budget, n, RHO, k)
    return FailureProbability(
        method=m,
        probability=est.probability,
        cov=est.cov,
        interval=est.interval,
        simulations=ev.simulations,
        converged=est.converged,
        runs=est.runs,
        levels=est.levels,
        cov_runs=est.cov_runs,
        proposal=est.proposal,
        most_likely_failure=_point(ev, campaign, None),
        numerical_failures=ev.numerical_failures,
        failures=est.failures,
        dimension=d,
        wall_time=time.perf_counter() - start,
        target_cov=target,
        seed=s,
        inputs=() if campaign is None else campaign.inputs(),
        errors=tuple(ev.errors[:10]),
    )


@dataclass(frozen=True)
class WorstCase:
    """The point of smallest margin a search found within ``radius`` of the origin."""

    point: FailurePoint
    radius: float
    simulations: int
    history: _FloatArray
    wall_time: float

    @property
    def margin(self) -> float:
        return self.point.margin

    @property
    def u(self) -> _FloatArray:
        return self.point.u

    def as_dict(self) -> dict[str, Any]:
        return {
            **self.point.as_dict(),
            "radius": self.radius,
            "simulations": self.simulations,
            "failed": self.point.margin <= 0.0,
            "wall_time_s": self.wall_time,
        }


def _project(u: _FloatArray, radius: float) -> tuple[_FloatArray, _FloatArray]:
    """The points pulled into the ball of `radius`, and how far outside each was."""
    norms = np.linalg.norm(u, axis=1)
    factor = np.minimum(1.0, radius / np.maximum(norms, 1e-300))
    return u * factor[:, None], np.maximum(0.0, norms - radius)


def worst_case(
    waypoints: npt.ArrayLike | None = None,
    speed: float | None = None,
    *,
    radius: float = RADIUS,
    budget: int = BUDGET,
    limit_state: Callable[[_FloatArray], npt.ArrayLike] | None = None,
    dimension: int | None = None,
    seed: int = 0,
    population: int | None = None,
    plant: PlantArgument = PLANT,
    law: str | None = None,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    path_tolerance: float | None = None,
    executor: Any = None,
    threads: int | None = None,
    chunk: int | None = None,
) -> WorstCase:
    """Falsification: the u with ‖u‖ ≤ ``radius`` of smallest margin, by CMA-ES (the ``cma``
    package) within ``budget`` simulations; each generation's population runs in parallel.

    Candidates outside the ball are evaluated at their projection onto it, with their
    distance outside added to the margin, so the search stays inside. The arguments are
    :func:`failure_probability`'s; ``population`` is CMA-ES's λ (default 4 + 3 ln d, at
    least the threads)."""
    start = time.perf_counter()
    # A ball within ±MAX_COORDINATE in every coordinate: every input it holds is finite.
    r = _positive(radius, "radius", maximum=float(_core.MAX_COORDINATE))
    b = _count(budget, "budget", minimum=2, maximum=10**7)
    s = _count(seed, "seed", minimum=0, maximum=2**32 - 1)
    campaign_args = {
        "seed": s,
        "profile": profile,
        "mu": mu,
        "vehicle": vehicle,
        "plant": plant,
        "noise": noise,
        "control_rate": control_rate,
        "timeout": timeout,
        "path_tolerance": path_tolerance,
        "law": law,
    }
    ev, d, campaign = _study(
        waypoints, speed, limit_state, dimension, campaign_args, executor, threads, chunk
    )
    lam = 4 + int(3 * math.log(d)) if population is None else _count(population, "population")
    try:
        import cma
    except ImportError as e:
        raise SimulationError(
            "invalid `method`: the worst-case search needs the cma package "
            "(pip install 'estop[falsify]')"
        ) from e
    es = cma.CMAEvolutionStrategy(
        np.zeros(d),
        r / 4,
        {"popsize": max(2, lam), "seed": s + 1, "verbose": -9, "maxfevals": b},
    )
    best_u, best_g = np.zeros(d), math.inf
    history: list[float] = []
    while ev.simulations < b:
        m = min(es.popsize, b - ev.simulations)
        if m < 2:
            break
        raw = np.asarray(es.ask(m), dtype=float)
        inside, outside = _project(raw, r)
        g = ev(inside)
        i = int(np.argmin(g))
        if g[i] < best_g:
            best_g, best_u = float(g[i]), inside[i].copy()
        history.append(best_g)
        if m == es.popsize:
            es.tell(list(raw), list(g + outside))
        if es.stop() and "maxfevals" not in es.stop():
            break
    inputs = None
    fields = _fields_at(ev, best_u)
    if fields is not None:
        inputs = {k: v for k, v in fields.items() if k in FIELD_UNITS and k != "trial"}
        inputs["sensor_stream"] = fields.get("trial", math.nan)
    point = FailurePoint(u=best_u, margin=best_g, inputs=inputs, campaign=campaign)
    return WorstCase(point, r, ev.simulations, np.asarray(history), time.perf_counter() - start)


def _fields_at(ev: _Evaluator, u: _FloatArray) -> dict[str, Any] | None:
    """The per-trial fields of the run at `u` (one more run, not counted in the budget)."""
    if ev.campaign is None:
        return None
    raw = ev.campaign.run(u[None, :], threads=ev.threads)
    completed = np.asarray(raw["completed"], dtype=bool)
    fields = _fields(raw, completed)
    return {k: v[0].item() for k, v in fields.items()}


class Exceedance(Protocol):
    """What :func:`exceedance_figure` draws: an estimate of P(g ≤ 0), its interval and the
    curve P(g ≤ b) (a :class:`FailureProbability`, or one read back from a record)."""

    @property
    def probability(self) -> float: ...

    @property
    def interval(self) -> tuple[float, float]: ...

    def exceedance(self) -> tuple[_FloatArray, _FloatArray]: ...


def exceedance_figure(results: Sequence[tuple[str, Exceedance]]) -> Any:
    """The margin's exceedance curves P(g ≤ b) of subset results (a matplotlib Figure),
    with each estimate of P(g ≤ 0) and its interval."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot()
    for name, r in results:
        b, p = r.exceedance()
        if b.size:
            ax.semilogy(b, p, "o-", label=f"{name}: p̂ = {r.probability:.2g}")
        low, high = r.interval
        if r.probability > 0:
            ax.errorbar(
                [0.0],
                [r.probability],
                yerr=[[r.probability - low], [high - r.probability]],
                fmt="k_",
                capsize=4,
            )
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("margin b (failure at b ≤ 0)")
    ax.set_ylabel("P(g ≤ b)")
    ax.invert_xaxis()
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


__all__ = [
    "METHODS",
    "Campaign",
    "Exceedance",
    "FailurePoint",
    "FailureProbability",
    "InputDimension",
    "Level",
    "Proposal",
    "TrialsAt",
    "WorstCase",
    "campaign_inputs",
    "exceedance_figure",
    "failure_probability",
    "run_trial_at",
    "simulate_at",
    "worst_case",
]
