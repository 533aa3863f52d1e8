"""Closed-loop simulation and Monte Carlo of an e-stop (section 4 of the specification paper).

:func:`simulate` runs one e-stop: triggered at t = 0 at the first waypoint, heading along the
path at ``speed``, planned once (:func:`estop.plan_stop`), tracked by the path controller at
500 Hz on the simulated vehicle (:class:`estop.Plant`) through seeded sensors until the vehicle
stops. :func:`monte_carlo` repeats it on plants drawn from Table 3 (section 4.3), or from the
realistic plant (:class:`estop.RealisticPlant`: Fiala tyres, drive-by-wire actuators, a
range of roads, brakes and sensors), and reports tail statistics
(:meth:`MonteCarloResult.quantiles`, :meth:`MonteCarloResult.failure_probability`).

The plant defaults are the paper's simulation: linear tyres, ideal actuators, the controller's
exact parameters, μ as given (brake efficiency 0.85 in the Monte Carlo). ``plant=`` takes a
:class:`estop.PlantSettings` (or a dict of its keywords) to change the true vehicle, the road's
μ, the brake efficiency, the tyre model (``"fiala"`` saturates) or the actuators
(:meth:`estop.PlantSettings.dbw` gives the documented drive-by-wire estimates).

What a run reports is defined once in the core and exported: the trace columns
(:data:`COLUMNS`, units in :data:`COLUMN_UNITS`), the per-trial fields (:data:`TRIAL_FIELDS`,
:data:`FIELD_UNITS`) and the defaults of every setting (``estop.DEFAULTS``; an argument left at
None takes the core's default).
"""

from __future__ import annotations

import math
import operator
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop import _core, tails
from estop import executor as _executor
from estop._core import (
    EstopError,
    Plan,
    PlantSettings,
    RealisticPlant,
    SimulationError,
    Vehicle,
    plan_stop,
    run_closed_loop,
    run_monte_carlo,
    run_trial,
)

_FloatArray = npt.NDArray[np.float64]

#: Unit of each trace column (SI; "1" for a ratio, "" for a code), in order.
COLUMN_UNITS: dict[str, str] = dict(_core.TRACE_COLUMNS)
#: Columns of :meth:`SimResult.columns` (and of the CSV/NPZ files the CLI writes), in order.
COLUMNS: tuple[str, ...] = tuple(COLUMN_UNITS)
#: Unit of each per-trial field of a :class:`MonteCarloResult`, in order.
FIELD_UNITS: dict[str, str] = {name: unit for name, unit, _, _ in _core.TRIAL_FIELDS}
#: Per-trial arrays of a :class:`MonteCarloResult`, in order.
TRIAL_FIELDS: tuple[str, ...] = tuple(FIELD_UNITS)
#: What each per-trial field says.
FIELD_DESCRIPTIONS: dict[str, str] = {name: text for name, _, _, text in _core.TRIAL_FIELDS}
_KINDS = {"float": np.float64, "uint": np.uint64, "bool": np.bool_}
_FIELD_TYPES = {name: _KINDS[kind] for name, _, kind, _ in _core.TRIAL_FIELDS}
#: The fields that say what a trial drew (its plant, sensors, speed and trigger point): those
#: after the summary's ``steps`` up to the ``sample_key``.
PARAMETERS: tuple[str, ...] = TRIAL_FIELDS[
    TRIAL_FIELDS.index("steps") + 1 : TRIAL_FIELDS.index("sample_key")
]
#: The metrics of a campaign's tail table: peak |e1|, stop error, worst-axle utilisation, time
#: off the path.
TAIL_METRICS = ("max_lateral_error", "stop_error", "max_utilization", "time_off_path")
#: Most trials of one campaign (as the core accepts per call).
MAX_TRIALS: int = int(_core.DEFAULTS["max_trials"])


def header(name: str, unit: str) -> str:
    """A CSV column header with its unit: ``name [unit]`` (the name alone without one)."""
    return f"{name} [{unit}]" if unit else name


def _plant_settings(plant: PlantSettings | Mapping[str, Any] | None) -> PlantSettings | None:
    if plant is None or isinstance(plant, PlantSettings):
        return plant
    if isinstance(plant, Mapping):
        try:
            return PlantSettings(**plant)
        except (TypeError, EstopError) as e:
            raise SimulationError(f"`plant`: {e}") from e
    raise TypeError(
        f"`plant`: expected a PlantSettings, a dict of its keywords or None, "
        f"got {type(plant).__name__}"
    )


#: What a ``plant=`` argument may be.
PlantArgument = str | PlantSettings | RealisticPlant | Mapping[str, Any] | None
#: The ``mu=`` argument: the road's friction coefficient, or the interval ``(mu_min, mu)`` it is
#: known to lie in (plans are judged at ``mu_min``).
Friction = float | tuple[float, float]


def friction_of(plan: Plan) -> Friction:
    """The ``mu=`` that plans ``plan`` again: its μ, or its friction interval."""
    low, high = plan.mu_interval
    return plan.mu if low == high else (low, high)


def _campaign_plant(plant: PlantArgument) -> str | PlantSettings | RealisticPlant | None:
    """A campaign's ``plant=``: "paper", "realistic", a RealisticPlant, or a nominal plant."""
    if isinstance(plant, str | RealisticPlant):
        return plant
    return _plant_settings(plant)


def _noise(noise: bool | Mapping[str, float] | None) -> bool | dict[str, float] | None:
    if noise is None or isinstance(noise, bool):
        return noise
    if isinstance(noise, Mapping):
        return dict(noise)
    raise TypeError(
        f"`noise`: expected a bool or a dict of standard deviations, got {type(noise).__name__}"
    )


#: What a ``gateway_config=`` argument may be: a path to a gateway TOML file, or its text.
GatewayConfig = str | os.PathLike[str] | None


def _gateway_config(config: GatewayConfig) -> tuple[str | None, str | None]:
    """The TOML text of a ``gateway_config=`` argument and the name its errors give: a path
    (an ``os.PathLike``, or a string without a newline or ``=``) is read; other strings are
    the text itself. None: the shipped configuration (the gateway's defaults)."""
    if config is None:
        return None, None
    if isinstance(config, str) and ("\n" in config or "=" in config or not config.strip()):
        return config, "<gateway_config text>"
    if not isinstance(config, str | os.PathLike):
        raise TypeError(
            "`gateway_config`: expected a path to a gateway TOML file, its text or None, "
            f"got {type(config).__name__}"
        )
    path = Path(os.fspath(config))
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except (OSError, UnicodeDecodeError) as e:
        raise SimulationError(f"invalid `gateway_config`: {path}: {e}") from None


def _loop_arguments(
    loop: str | None,
    gateway_config: GatewayConfig,
    fault: str | None,
    fault_duration: float | None,
) -> dict[str, Any]:
    """The core's keywords of the ``loop=`` arguments."""
    text, name = _gateway_config(gateway_config)
    return {
        "loop": loop,
        "gateway_config": text,
        "gateway_config_file": name,
        "fault": fault,
        "fault_duration": fault_duration,
    }


def _path(path: object) -> Path:
    """A file-system path argument: TypeError naming `path` for anything else."""
    try:
        return Path(os.fspath(path))  # type: ignore[call-overload]
    except TypeError as e:
        raise TypeError(f"`path`: {e}") from None


@dataclass(frozen=True)
class AxleTrace:
    """Forces on one axle over a run (N, wheel frame) and its utilisation (eq. 20)."""

    fx: _FloatArray
    fy: _FloatArray
    fz: _FloatArray
    utilization: _FloatArray
    slip_angle: _FloatArray


def _axle(columns: Mapping[str, _FloatArray], axle: str) -> AxleTrace:
    return AxleTrace(**{name: columns[f"{axle}_{name}"] for name in AxleTrace.__dataclass_fields__})


class SimResult:
    """One simulated e-stop: time series (one row per recorded control step, plus the state at
    rest) and a summary.

    Every trace column (:data:`COLUMNS`: ``t``, ``x``, ``heading``, ``lateral_error``,
    ``front_utilization``, …) is an attribute, an array in SI units (:data:`COLUMN_UNITS`),
    and every per-trial field of the summary (:data:`TRIAL_FIELDS`: ``max_lateral_error``,
    ``stop_error``, ``time_off_path``, the plant it ran on, …) is an attribute too. Views:

    Attributes
    ----------
    position, reference_position : ndarray, shape (n, 2)
        True position of the centre of gravity and the closest point on the plan, m.
    speed, lateral_velocity : ndarray
        True v_x and v_y, m/s (the ``vx`` and ``vy`` columns).
    front, rear : AxleTrace
        Per-axle forces and eq. (20) utilisation.
    status : ndarray of str
        Controller status at each step.
    stop_position : ndarray, shape (2,)
        Where the vehicle came to rest, m.
    summary : dict
        The per-trial fields of this run.
    plan : Plan
        The planned stop (the gateway loop's: the plan from the path's start, which the
        gateway re-makes from the car's state every 0.2 s before the fault).
    loop : str
        "core" or "gateway" (which loop ran the stop).
    gateway : dict or None
        The gateway loop's record: ``cause`` (what triggered), ``plan_source`` (the stop the
        supervisor chose), ``trigger_time`` (s after the fault), ``tracker_fault``,
        ``plans_ready``, ``replans_requested``, ``deadline_misses``, ``dbw_faults`` (breaches
        of the DBW modules' rules) and ``state`` at the end; None for the core loop.
    """

    def __init__(self, raw: Mapping[str, Any], *, speed: float, profile: str, mu: float):
        trace: Mapping[str, _FloatArray] = raw["trace"]
        self._columns = {name: np.asarray(trace[name]) for name in COLUMNS}
        c = self._columns
        self.speed_at_trigger = float(speed)
        self.profile = str(profile)
        self.mu = float(mu)
        self.plan: Plan = raw["plan"]
        self.plant: dict[str, Any] = dict(raw["plant"])
        self.noise: dict[str, float] = dict(raw["noise"])
        self.summary: dict[str, Any] = dict(raw["summary"])
        self.end = np.asarray(raw["end"], dtype=float)
        names: list[str] = list(raw["status_names"])
        self.position = np.column_stack([c["x"], c["y"]])
        self.speed = c["vx"]
        self.lateral_velocity = c["vy"]
        self.reference_position = np.column_stack([c["reference_x"], c["reference_y"]])
        self.status = np.array([names[int(k)] for k in c["status"]])
        self.front = _axle(c, "front")
        self.rear = _axle(c, "rear")
        self.stop_position = np.asarray(self.summary["stop_position"], dtype=float)
        self.loop = str(raw.get("loop", "core"))
        gateway = raw.get("gateway")
        self.gateway: dict[str, Any] | None = None if gateway is None else dict(gateway)

    def __getattr__(self, name: str) -> Any:
        if not name.startswith("_"):
            if name in COLUMNS:
                return self._columns[name]
            if name in self.summary:
                return self.summary[name]
        raise AttributeError(f"'SimResult' object has no attribute {name!r}")

    def __dir__(self) -> list[str]:
        return sorted({*super().__dir__(), *COLUMNS, *self.summary})

    def columns(self) -> dict[str, _FloatArray]:
        """Every time series as named 1-D arrays (the names of :data:`COLUMNS`)."""
        return dict(self._columns)

    def save_csv(self, path: str | Path) -> None:
        """Write the time series as CSV with a header line of the column names and their units
        (``t [s]``, ``x [m]``, …)."""
        path = _path(path)
        data = np.column_stack([self._columns[name] for name in COLUMNS])
        names = ",".join(header(n, COLUMN_UNITS[n]) for n in COLUMNS)
        np.savetxt(path, data, delimiter=",", header=names, comments="", fmt="%.9g")

    def save_npz(self, path: str | Path) -> None:
        """Write the time series as a compressed NumPy archive, one array per column."""
        path = _path(path)
        np.savez_compressed(path, allow_pickle=False, **self._columns)

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"SimResult(speed={self.speed_at_trigger:g}, profile={self.profile!r}, "
            f"samples={len(self._columns['t'])}, max_lateral_error="
            f"{s['max_lateral_error']:.4f}, stop_error={s['stop_error']:.3f}, "
            f"max_front_utilization={s['max_front_utilization']:.3f}, violated={s['violated']})"
        )


def simulate(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    plant: PlantArgument = None,
    seed: int = 0,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    record_every: int | None = None,
    path_tolerance: float | None = None,
    trial: int | None = None,
    law: str | None = None,
    loop: str | None = None,
    gateway_config: GatewayConfig = None,
    fault: str | None = None,
    fault_duration: float | None = None,
) -> SimResult:
    """Simulate one e-stop in closed loop.

    Parameters
    ----------
    waypoints : array_like, shape (n, 2)
        The safe path, m. The vehicle starts at the first waypoint heading along the path.
    speed : float
        Speed at the trigger, m/s.
    profile : str, optional
        Braking profile of the plan ("constant", "friction_aware", …, as
        :func:`estop.plan_stop` accepts; None: ``estop.DEFAULTS["profile"]``).
    mu : float, optional
        Road friction for the plan and (unless ``plant`` says otherwise) the plant (None:
        ``estop.DEFAULTS["mu"]``, 1).
    vehicle : Vehicle, optional
        The controller's and planner's vehicle (default MKZ); also the true vehicle unless
        ``plant`` gives one.
    plant : PlantSettings, dict, "paper", "realistic" or RealisticPlant, optional
        The true plant: the paper's (None or "paper": linear tyres, ideal actuators, exact
        parameters), a PlantSettings (or a dict of its keywords), or "realistic" (the nominal
        realistic plant: Fiala tyres and :meth:`PlantSettings.dbw` actuators). With ``trial``
        it is the campaign's plant, as :func:`monte_carlo` takes it.
    seed : int
        Seed of the sensor noise (and, with ``trial``, of the campaign).
    noise : bool or dict, optional
        None or True: the paper's noise (σ_ψ = 0.004 rad, σ_ψ̇ = 0.000192 rad/s); False: exact
        measurements; or a dict of standard deviations (``position``, ``heading``,
        ``yaw_rate``, ``speed``, ``steering_angle``).
    control_rate, timeout, record_every, path_tolerance : optional
        Controller rate (Hz), how long after the plan's end a moving vehicle is a failed run
        (s), record every n-th control step, and the |e1| beyond which the vehicle is off the
        path (m); None takes ``estop.DEFAULTS``.
    trial : int, optional
        Run trial ``trial`` of the campaign :func:`monte_carlo` would run with these arguments
        (its drawn plant, noise, speed and trigger point) alone, with its full trace: the
        summary equals that trial's fields in the campaign. ``estop simulate --trial
        SEED:INDEX`` does this.
    law : {"lqr", "lag_lqr", "mpc"}, optional
        The path-tracking law (see :class:`estop.Controller`); None takes
        ``estop.DEFAULTS["law"]``.
    loop : {"core", "gateway"}, optional
        What runs the stop. "core" (None): the controller at ``control_rate`` measuring the
        plant directly and actuating it directly, the trigger at t = 0 at the path's start.
        "gateway": the gateway's own supervisor, configured as the binary is by
        ``gateway_config``, driving the plant through the frames of both buses (the INS, the
        DBW modules' reports and commands at their rates, the autonomy's commands and SafePath
        until the ``fault``), the fault when the car reaches the path's start. With the gateway
        loop the configuration gives the controller's vehicle, profile, μ and law;
        ``vehicle``, ``profile``, ``mu`` and ``law`` given here override it, and
        ``control_rate`` is the configuration's.
    gateway_config : path or str, optional
        The gateway's TOML (a file, or its text; None: the shipped defaults). Only with
        ``loop="gateway"``.
    fault : str, optional
        What goes wrong (gateway loop): "silence" (None: the autonomy falls silent),
        "trigger_frame", "local_trigger", "stale_path", "no_path" or "nonsense".
    fault_duration : float, optional
        A stale path's age or the nonsense's length before the silence, s.

    Raises
    ------
    PlanningError
        For bad waypoints, speed, profile or μ.
    SimulationError
        For bad plant, noise, loop settings, loop, gateway configuration or fault; the message
        names the argument (and the configuration's file, line and key).
    """
    loop_arguments = _loop_arguments(loop, gateway_config, fault, fault_duration)
    if trial is not None:
        raw = run_trial(
            waypoints,
            speed,
            trial=_integer(trial, "trial"),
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
            **loop_arguments,
        )
        summary = raw["summary"]
        plan: Plan = raw["plan"]
        return SimResult(raw, speed=float(summary["speed"]), profile=plan.profile, mu=plan.mu)
    if isinstance(plant, RealisticPlant):
        raise SimulationError(
            "invalid `plant`: a RealisticPlant describes a campaign's draws; give `trial=` to "
            'run one of its trials, or plant="realistic" for its nominal plant'
        )
    if plant == "realistic":
        settings: PlantSettings | None = PlantSettings.dbw(vehicle, tire="fiala")
    elif plant == "paper":
        settings = None
    elif isinstance(plant, str):
        raise SimulationError(
            f'invalid `plant`: unknown plant {plant!r}; expected "paper", "realistic", a '
            "PlantSettings or a dict of its keywords"
        )
    else:
        settings = _plant_settings(plant)
    raw = run_closed_loop(
        waypoints,
        speed,
        profile=profile,
        mu=mu,
        vehicle=vehicle,
        plant=settings,
        seed=seed,
        noise=_noise(noise),
        control_rate=control_rate,
        timeout=timeout,
        record_every=record_every,
        path_tolerance=path_tolerance,
        law=law,
        **loop_arguments,
    )
    return SimResult(raw, speed=speed, profile=raw["plan"].profile, mu=raw["plan"].mu)


@dataclass(frozen=True, eq=False)
class Campaign:
    """What a Monte Carlo campaign simulates (enough to plan it again and to run any of its
    trials alone), its seed, and which traces it keeps."""

    waypoints: _FloatArray
    speed: float
    profile: str
    mu: Friction
    vehicle: Vehicle
    seed: int
    #: The nominal plant (true vehicle, μ, tyres, actuators) and the sensor noise.
    plant: Mapping[str, Any] = field(default_factory=dict)
    noise: Mapping[str, float] = field(default_factory=dict)
    #: "paper" (Table 3 draws) or "realistic", and the realistic plant's ranges.
    draws: str = "paper"
    realistic: Mapping[str, Any] | None = None
    #: The |e1| beyond which a vehicle is off the path, m.
    path_tolerance: float = 0.3
    #: Loop settings and the traces kept: every trial, or the worst and a sample.
    control_rate: float | None = None
    timeout: float | None = None
    record_every: int | None = None
    all_traces: bool = False
    worst: int = 0
    sample_traces: int = 0
    #: The tracking law asked for (None: the default), and the loop that runs the trials with
    #: the gateway loop's configuration (TOML text), fault and fault duration.
    law: str | None = None
    loop: str = "core"
    gateway_config: str | None = None
    fault: str | None = None
    fault_duration: float | None = None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Campaign):
            return NotImplemented
        same = all(
            getattr(self, k) == getattr(other, k)
            for k in (
                "speed",
                "profile",
                "mu",
                "seed",
                "vehicle",
                "draws",
                "path_tolerance",
                "control_rate",
                "timeout",
                "record_every",
                "all_traces",
                "worst",
                "sample_traces",
                "law",
                "loop",
                "gateway_config",
                "fault",
                "fault_duration",
            )
        )
        return (
            same
            and dict(self.plant) == dict(other.plant)
            and dict(self.noise) == dict(other.noise)
            and (self.realistic is None) == (other.realistic is None)
            and dict(self.realistic or {}) == dict(other.realistic or {})
            and np.array_equal(self.waypoints, other.waypoints)
        )

    __hash__ = None  # type: ignore[assignment]

    def plant_argument(self) -> str | RealisticPlant | PlantSettings | None:
        """The ``plant=`` argument that gives this campaign's draws again."""
        if self.draws == "realistic":
            return RealisticPlant(**dict(self.realistic or {}))
        p = dict(self.plant)
        steering, torque = p["steering"], p["torque"]
        return PlantSettings(
            p["vehicle"],
            mu=p["mu"],
            brake_efficiency=p["brake_efficiency"],
            tire=p["tire"],
            steering_time_constant=steering[0],
            steering_rate_limit=steering[1],
            steering_delay=steering[2],
            torque_time_constant=torque[0],
            torque_rate_limit=torque[1],
            torque_delay=torque[2],
        )

    def rerun(self, trial: int, *, record_every: int | None = None) -> SimResult:
        """Trial ``trial`` of this campaign alone, with its full trace (every control step
        unless ``record_every`` says otherwise)."""
        return simulate(
            self.waypoints,
            self.speed,
            profile=self.profile,
            mu=self.mu,
            vehicle=self.vehicle,
            plant=self.plant_argument(),
            seed=self.seed,
            noise=dict(self.noise),
            control_rate=self.control_rate,
            timeout=self.timeout,
            record_every=record_every,
            path_tolerance=self.path_tolerance,
            trial=trial,
            law=self.law,
            loop=self.loop,
            gateway_config=self.gateway_config,
            fault=self.fault,
            fault_duration=self.fault_duration,
        )


def _kept_positions(
    fields: Mapping[str, npt.NDArray[Any]], candidates: npt.NDArray[np.int64], scenario: Campaign
) -> npt.NDArray[np.int64]:
    """The positions among `candidates` whose traces a campaign keeps: all of them with
    ``all_traces``, else the ``worst`` by peak |e1| (ties: trial, then position) and the
    ``sample_traces`` smallest sample keys (ties likewise), the core's rule."""
    if scenario.all_traces or len(candidates) == 0:
        return candidates
    e1 = fields["max_lateral_error"][candidates]
    trial = fields["trial"][candidates]
    key = fields["sample_key"][candidates]
    worst = candidates[np.lexsort((candidates, trial, -e1))][: scenario.worst]
    sample = candidates[np.lexsort((candidates, trial, key))][: scenario.sample_traces]
    return np.union1d(worst, sample).astype(np.int64)


class _Merge:
    """Joins chunks of one campaign, in any order, into its result: fields by chunk index,
    traces pruned after each chunk to what the whole campaign keeps (so memory stays bounded by
    the kept traces, whatever the number of chunks)."""

    def __init__(self, sizes: Sequence[int]):
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.parts: list[dict[str, npt.NDArray[Any]] | None] = [None] * len(sizes)
        self.scenario: Campaign | None = None
        self.kept: dict[int, dict[str, npt.NDArray[Any]]] = {}
        # Per kept position: (peak |e1|, trial, sample key), the rule's keys.
        self.keys: dict[int, tuple[float, int, int]] = {}

    def add(self, index: int, part: MonteCarloResult) -> None:
        if self.scenario is None:
            self.scenario = part.scenario
        elif part.scenario != self.scenario:
            raise SimulationError("`results`: chunks come from different campaigns")
        self.parts[index] = part._fields
        base = int(self.offsets[index])
        f = part._fields
        for k, local in enumerate(part._traced):
            position = base + int(local)
            self.kept[position] = part._trace_at(k)
            self.keys[position] = (
                float(f["max_lateral_error"][local]),
                int(f["trial"][local]),
                int(f["sample_key"][local]),
            )
        self._prune()

    def _prune(self) -> None:
        assert self.scenario is not None
        positions = np.array(sorted(self.kept), dtype=np.int64)
        if len(positions) == 0:
            return
        keys = [self.keys[int(p)] for p in positions]
        fields = {
            "max_lateral_error": np.array([k[0] for k in keys]),
            "trial": np.array([k[1] for k in keys], dtype=np.uint64),
            "sample_key": np.array([k[2] for k in keys], dtype=np.uint64),
        }
        local = np.arange(len(positions), dtype=np.int64)
        keep = set(positions[_kept_positions(fields, local, self.scenario)].tolist())
        for p in [p for p in self.kept if p not in keep]:
            del self.kept[p]
            del self.keys[p]

    def result(self) -> MonteCarloResult:
        if self.scenario is None or any(p is None for p in self.parts):
            raise SimulationError("`results`: a chunk of the campaign is missing")
        parts = [p for p in self.parts if p is not None]
        fields = {name: np.concatenate([p[name] for p in parts]) for name in TRIAL_FIELDS}
        traced = np.array(sorted(self.kept), dtype=np.int64)
        traces = {
            name: np.concatenate([self.kept[int(p)][name] for p in traced])
            if len(traced)
            else np.zeros(0)
            for name in COLUMNS
        }
        lengths = [len(self.kept[int(p)]["t"]) for p in traced]
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        return MonteCarloResult(fields, self.scenario, traces, offsets, traced)


class MonteCarloResult:
    """A Monte Carlo campaign (section 4.3): per-trial summaries, drawn parameters, the traces
    of the worst trials and of a uniform sample (or of every trial with ``traces=True``), and
    tail statistics.

    Every per-trial field (:data:`TRIAL_FIELDS`) is an attribute, one array entry per trial in
    the order run: ``trial`` (indices: trial i's plant and noise depend only on the seed and
    i), ``max_lateral_error`` (peak |e1|, m), ``max_front_utilization``,
    ``max_rear_utilization``, ``max_utilization`` (eq. 20), ``stop_error`` (m),
    ``time_off_path`` (s), ``failed`` (left the path, reached a friction circle or timed out),
    ``violated`` (a utilisation above 1), what each trial drew (``a`` … ``mu``,
    ``steering_delay``, ``heading_noise``, ``speed``, ``trigger``, …; see
    :data:`FIELD_UNITS`), and ``sample_key`` (what picks the sampled traces).

    Attributes
    ----------
    scenario : Campaign
        What was simulated (:meth:`Campaign.rerun` runs any trial alone).
    parameters : dict of ndarray
        The drawn fields (:data:`PARAMETERS`).
    stop_position : ndarray, shape (n, 2)
        Where each trial came to rest, m.
    traced : ndarray of int
        Positions (in this result) of the trials whose traces were kept.
    """

    def __init__(
        self,
        fields: Mapping[str, npt.NDArray[Any]],
        scenario: Campaign,
        traces: Mapping[str, _FloatArray] | None = None,
        offsets: npt.ArrayLike | None = None,
        traced: npt.ArrayLike | None = None,
    ):
        self._fields: dict[str, npt.NDArray[Any]] = {
            name: np.asarray(fields[name], dtype=_FIELD_TYPES[name]) for name in TRIAL_FIELDS
        }
        self.scenario = scenario
        self._traced = np.asarray([] if traced is None else traced, dtype=np.int64)
        self._traces = {
            k: np.asarray(v) for k, v in (traces or {k: np.zeros(0) for k in COLUMNS}).items()
        }
        self._offsets = np.asarray([0] if offsets is None else offsets, dtype=np.int64)
        self._plan: Plan | None = None
        f = self._fields
        self.stop_position: _FloatArray = np.column_stack([f["stop_x"], f["stop_y"]])
        self.parameters: dict[str, npt.NDArray[Any]] = {k: f[k] for k in PARAMETERS}

    def __getattr__(self, name: str) -> Any:
        if not name.startswith("_") and name in TRIAL_FIELDS:
            return self._fields[name]
        raise AttributeError(f"'MonteCarloResult' object has no attribute {name!r}")

    def __dir__(self) -> list[str]:
        return sorted({*super().__dir__(), *TRIAL_FIELDS})

    @classmethod
    def _from_raw(cls, raw: Mapping[str, Any], scenario: Campaign) -> MonteCarloResult:
        return cls(raw["fields"], scenario, raw["trace"], raw["offsets"], raw["traced"])

    @property
    def violations(self) -> int:
        """Number of trials in which a tyre left its friction circle (utilisation > 1)."""
        return int(np.count_nonzero(self._fields["violated"]))

    @property
    def failures(self) -> int:
        """Number of failed trials (the ``failed`` field)."""
        return int(np.count_nonzero(self._fields["failed"]))

    @property
    def trials(self) -> int:
        """Number of trials."""
        return len(self._fields["trial"])

    @property
    def plan(self) -> Plan:
        """The planned stop of the campaign's speed and path (re-planned on demand;
        deterministic). Trials that draw another speed or trigger point plan their own."""
        if self._plan is None:
            s = self.scenario
            self._plan = plan_stop(
                s.waypoints, s.speed, profile=s.profile, mu=s.mu, vehicle=s.vehicle
            )
        return self._plan

    @property
    def has_traces(self) -> bool:
        """True if any trace was kept."""
        return len(self._traced) > 0

    @property
    def traced(self) -> npt.NDArray[np.int64]:
        """Positions of the trials whose traces were kept, in order."""
        return self._traced.copy()

    def _trace_at(self, k: int) -> dict[str, _FloatArray]:
        lo, hi = int(self._offsets[k]), int(self._offsets[k + 1])
        return {name: v[lo:hi].copy() for name, v in self._traces.items()}

    def trace(self, i: int) -> dict[str, _FloatArray]:
        """The recorded (decimated) time series of the i-th trial of this result, by column
        (a kept trace: every trial's with ``traces=True``, else the worst and the sample's)."""
        i = _integer(i, "i")
        if not 0 <= i < self.trials:
            raise SimulationError(f"`i`: must lie in [0, {self.trials}), got {i}")
        k = int(np.searchsorted(self._traced, i))
        if k >= len(self._traced) or self._traced[k] != i:
            if not self.has_traces:
                raise SimulationError("`traces`: this campaign was run without traces")
            raise SimulationError(
                f"`i`: trial {int(self._fields['trial'][i])} kept no trace (only the worst "
                f"{self.scenario.worst} and a sample of {self.scenario.sample_traces}; "
                "traces=True keeps all, Campaign.rerun runs one alone)"
            )
        return self._trace_at(k)

    def traces(self) -> Iterable[dict[str, _FloatArray]]:
        """Every kept trace, in the order of :attr:`traced`."""
        return (self._trace_at(k) for k in range(len(self._traced)))

    def worst(self, metric: str = "max_lateral_error", count: int = 10) -> npt.NDArray[np.int64]:
        """Positions of the ``count`` trials with the largest ``metric`` (ties: by trial)."""
        values = self._metric(metric)
        order = np.lexsort((self._fields["trial"], -values))
        return order[: tails.count(count, "count")].astype(np.int64)

    def _metric(self, metric: str) -> _FloatArray:
        if not isinstance(metric, str) or metric not in TRIAL_FIELDS:
            raise SimulationError(
                f"invalid `metric`: unknown field {metric!r}; expected one of {TRIAL_FIELDS}"
            )
        return self._fields[metric].astype(float)

    def quantiles(
        self,
        metrics: Sequence[str] = TAIL_METRICS,
        *,
        levels: Sequence[float] = tails.LEVELS,
        confidence: float = tails.CONFIDENCE,
        resamples: int = tails.RESAMPLES,
        seed: int = 0,
    ) -> dict[str, dict[str, Any]]:
        """Each metric's quantiles (p50, p90, p99, p99.9) and maximum, each with its
        percentile-bootstrap interval (:func:`estop.tails.tail_table`):
        ``{metric: {"unit": …, "p50": {"value", "low", "high"}, …, "max": {…}}}``."""
        if isinstance(metrics, str | bytes) or not isinstance(metrics, Sequence):
            raise TypeError("`metrics`: expected a sequence of field names")
        unknown = [m for m in metrics if m not in TRIAL_FIELDS]
        if unknown:
            raise SimulationError(
                f"invalid `metrics`: unknown field {unknown[0]!r}; expected names of TRIAL_FIELDS"
            )
        levels = tails.check_levels(levels)
        tails.wilson_interval(0, 1, confidence)  # checks `confidence`
        out: dict[str, dict[str, Any]] = {}
        for metric in metrics:
            table: dict[str, Any] = {"unit": FIELD_UNITS.get(metric, "")}
            table |= tails.tail_table(
                self._metric(metric),
                levels=levels,
                confidence=confidence,
                resamples=resamples,
                seed=seed,
            )
            out[metric] = table
        return out

    def failure_probability(
        self,
        *,
        confidence: float = tails.CONFIDENCE,
        lateral_limit: float | None = None,
        utilization_limit: float | None = None,
    ) -> dict[str, Any]:
        """The probability that a stop fails, with its Wilson and Clopper-Pearson intervals.

        A trial fails when it leaves the path (peak |e1| above ``lateral_limit``, by default
        the campaign's ``path_tolerance``), an axle comes too near its friction circle
        (peak utilisation at or above ``utilization_limit``, by default ``estop.DEFAULTS
        ["utilization_limit"]``, 1 % inside the circle) or it is still
        moving at the timeout; with both limits at their defaults this is the ``failed`` field.
        """
        default_util = float(_core.DEFAULTS["utilization_limit"])
        lat = (
            self.scenario.path_tolerance
            if lateral_limit is None
            else tails.limit(lateral_limit, "lateral_limit")
        )
        util = (
            default_util
            if utilization_limit is None
            else tails.limit(utilization_limit, "utilization_limit")
        )
        f = self._fields
        if lateral_limit is None and utilization_limit is None:
            failed = f["failed"]
        else:
            failed = (
                (f["max_lateral_error"] > lat) | (f["max_utilization"] >= util) | f["timed_out"]
            )
        k, n = int(np.count_nonzero(failed)), self.trials
        return {
            "failures": k,
            "trials": n,
            "estimate": k / n if n else math.nan,
            "confidence": confidence,
            "wilson": list(tails.wilson_interval(k, n, confidence)),
            "clopper_pearson": list(tails.clopper_pearson_interval(k, n, confidence)),
            "criteria": {
                "lateral_limit_m": lat,
                "utilization_limit": util,
                "timed_out": True,
            },
            "off_path": int(np.count_nonzero(f["max_lateral_error"] > lat)),
            "at_friction_limit": int(np.count_nonzero(f["max_utilization"] >= util)),
            "timed_out": int(np.count_nonzero(f["timed_out"])),
        }

    def summary(self) -> dict[str, float | int]:
        """Campaign-level numbers: worst |e1|, worst utilisations, violations, failures, stop
        errors."""
        f = self._fields
        n = self.trials
        return {
            "trials": n,
            "worst_lateral_error": float(f["max_lateral_error"].max(initial=0.0)),
            "mean_lateral_error": float(f["max_lateral_error"].mean()) if n else math.nan,
            "worst_front_utilization": float(f["max_front_utilization"].max(initial=0.0)),
            "worst_rear_utilization": float(f["max_rear_utilization"].max(initial=0.0)),
            "violations": self.violations,
            "front_violations": int(np.count_nonzero(f["max_front_utilization"] > 1.0)),
            "failures": self.failures,
            "worst_stop_error": float(f["stop_error"].max(initial=0.0)),
            "worst_time_off_path": float(f["time_off_path"].max(initial=0.0)),
            "timeouts": int(np.count_nonzero(f["timed_out"])),
            "fallbacks": int(f["fallbacks"].sum()),
        }

    @classmethod
    def concatenate(cls, results: Sequence[MonteCarloResult]) -> MonteCarloResult:
        """Join chunks of one campaign (same scenario and seed) in the order given; the kept
        traces are those the whole campaign keeps."""
        if isinstance(results, str | bytes) or not isinstance(results, Iterable):
            raise TypeError(
                f"`results`: expected a sequence of MonteCarloResult, got {type(results).__name__}"
            )
        results = list(results)
        if not results:
            raise SimulationError("`results`: need at least one chunk")
        wrong = [type(r).__name__ for r in results if not isinstance(r, MonteCarloResult)]
        if wrong:
            raise TypeError(f"`results`: expected MonteCarloResult chunks, got {wrong[0]}")
        merge = _Merge([r.trials for r in results])
        for i, r in enumerate(results):
            merge.add(i, r)
        return merge.result()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MonteCarloResult):
            return NotImplemented
        same_fields = all(np.array_equal(self._fields[k], other._fields[k]) for k in TRIAL_FIELDS)
        return (
            same_fields
            and self.scenario == other.scenario
            and np.array_equal(self._traced, other._traced)
            and np.array_equal(self._offsets, other._offsets)
            # NaN marks "no value" in a column (the friction bounds): equal as NaN.
            and all(
                np.array_equal(self._traces[k], other._traces[k], equal_nan=True) for k in COLUMNS
            )
        )

    __hash__ = None  # type: ignore[assignment]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_plan"] = None  # the plan is recomputed on demand (not picklable)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def __repr__(self) -> str:
        s = self.summary()
        return (
            f"MonteCarloResult(trials={s['trials']}, speed={self.scenario.speed:g}, "
            f"profile={self.scenario.profile!r}, plant={self.scenario.draws!r}, "
            f"worst_lateral_error={s['worst_lateral_error']:.4f}, failures={s['failures']}, "
            f"violations={s['violations']})"
        )


def _integer(value: object, argument: str) -> int:
    """An int argument (not a bool, a float or a string): TypeError naming the argument."""
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise TypeError(f"`{argument}`: expected an integer, got {type(value).__name__}")
    return operator.index(value)


def _trial_indices(trials: object) -> int | list[int]:
    """`trials` as an int count in [1, MAX_TRIALS] or a non-empty list of indices in
    [0, 2**64), checked and named."""
    if isinstance(trials, str | bytes) or not (
        hasattr(trials, "__index__") or isinstance(trials, Iterable)
    ):
        raise TypeError(
            f"`trials`: expected an int or a sequence of ints, got {type(trials).__name__}"
        )
    if hasattr(trials, "__index__"):
        n = _integer(trials, "trials")
        if not 1 <= n <= MAX_TRIALS:
            raise SimulationError(f"invalid `trials`: must lie in [1, {MAX_TRIALS}], got {n}")
        return n
    assert isinstance(trials, Iterable)
    indices = [_integer(i, "trials") for i in trials]
    if not 1 <= len(indices) <= MAX_TRIALS:
        raise SimulationError(
            f"invalid `trials`: between 1 and {MAX_TRIALS} trials per campaign, got {len(indices)}"
        )
    bad = [i for i in indices if not 0 <= i < 2**64]
    if bad:
        raise SimulationError(f"invalid `trials`: indices must lie in [0, 2**64), got {bad[0]}")
    return indices


def trial_chunks(trials: int | Sequence[int] | None, size: int) -> list[list[int]]:
    """Split trial indices (``n`` for 0..n; None for the default campaign's) into consecutive
    chunks of at most ``size``.

    Running each chunk through :func:`monte_carlo` (anywhere, in any order) and joining the
    results with :meth:`MonteCarloResult.concatenate` gives exactly the single-call result.
    """
    size = _integer(size, "size")
    if size < 1:
        raise SimulationError(f"invalid `size`: must be at least 1, got {size}")
    checked = _trial_indices(trials if trials is not None else int(_core.DEFAULTS["trials"]))
    indices = list(range(checked)) if isinstance(checked, int) else checked
    return [indices[i : i + size] for i in range(0, len(indices), size)]


def _run_chunk(spec: Mapping[str, Any]) -> MonteCarloResult:
    """One chunk of a campaign (what an executor runs): :func:`monte_carlo` of `spec`."""
    return monte_carlo(**spec)


def monte_carlo(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    trials: int | Sequence[int] | None = None,
    seed: int = 0,
    profile: str | None = None,
    mu: Friction | None = None,
    vehicle: Vehicle | None = None,
    plant: PlantArgument = None,
    noise: bool | Mapping[str, float] | None = None,
    traces: bool = False,
    record_every: int | None = None,
    threads: int | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    worst: int | None = None,
    sample_traces: int | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
    executor: Any = None,
    chunk: int | None = None,
    progress: Callable[[int], None] | None = None,
    loop: str | None = None,
    gateway_config: GatewayConfig = None,
    fault: str | None = None,
    fault_duration: float | None = None,
) -> MonteCarloResult:
    """Section 4.3's Monte Carlo: the e-stop of :func:`simulate` on drawn plants.

    With ``plant`` None, "paper" or a :class:`PlantSettings` each trial draws a, b, m, I_z,
    C_αf, C_αr from Table 3's Gaussians around the true vehicle and uses brake efficiency 0.85
    (the paper's campaign); with "realistic" or a :class:`RealisticPlant` it also draws the
    tyre, the road's μ, the brake efficiency, the drive-by-wire actuators' lags, delays and
    rate limits and the sensor noise, and optionally the entry speed and trigger point. The
    controller and the plan keep the nominal ``vehicle``.

    Parameters
    ----------
    trials : int or sequence of int, optional
        ``n`` (1 ≤ n ≤ ``MAX_TRIALS``) runs trials 0..n-1; a sequence runs exactly those
        indices (for chunked or distributed campaigns: see :func:`trial_chunks` and
        :meth:`MonteCarloResult.concatenate`). None: ``estop.DEFAULTS["trials"]``.
    seed : int
        Campaign seed. Trial i's plant and noise depend only on (seed, i).
    traces : bool
        Keep every trial's time series (every ``record_every``-th control step). Otherwise
        only the ``worst`` trials by peak |e1| and a uniform sample of ``sample_traces`` keep
        theirs (memory bounded whatever the number of trials).
    executor : dask.distributed.Client or concurrent.futures.Executor, optional
        Run the campaign in chunks of ``chunk`` trials on it (one thread per chunk unless
        ``threads`` says otherwise); the result is identical to the single-process run.
    chunk : int, optional
        Trials per call (with ``executor``, per task; default: the trials over 4 tasks per
        worker, at most 1000). Without an executor, chunks run one after another, calling
        ``progress(done)`` after each.

    loop, gateway_config, fault, fault_duration
        As :func:`simulate`: ``loop="gateway"`` runs every trial through the gateway's own
        supervisor (with its configuration), the fault when the car reaches the path's start
        (or the drawn trigger point).

    The other arguments are those of :func:`simulate` (the profile by default section 4.3's,
    ``estop.DEFAULTS["profile"]``, friction-aware); None takes ``estop.DEFAULTS``.
    Results are identical for a seed whatever ``threads``, ``chunk`` or ``executor`` is.
    """
    indices = _trial_indices(trials if trials is not None else int(_core.DEFAULTS["trials"]))
    loop_arguments = _loop_arguments(loop, gateway_config, fault, fault_duration)
    v = vehicle if vehicle is not None else Vehicle.mkz()
    campaign_plant = _campaign_plant(plant)
    spec: dict[str, Any] = {
        "seed": seed,
        "profile": profile,
        "mu": mu,
        "vehicle": v,
        "plant": campaign_plant,
        "noise": _noise(noise),
        "traces": traces,
        "record_every": record_every,
        "threads": threads,
        "control_rate": control_rate,
        "timeout": timeout,
        "worst": worst,
        "sample_traces": sample_traces,
        "path_tolerance": path_tolerance,
        "law": law,
        "loop": loop,
        # The text travels to the chunks (and a cluster's workers), not the path.
        "gateway_config": loop_arguments["gateway_config"],
        "fault": fault,
        "fault_duration": fault_duration,
    }
    if executor is not None or chunk is not None:
        return _chunked(waypoints, speed, indices, spec, executor, chunk, progress)
    raw = run_monte_carlo(waypoints, speed, trials=indices, **{**spec, **loop_arguments})
    d = _core.DEFAULTS
    plan: Plan = raw["plan"]
    scenario = Campaign(
        waypoints=np.asarray(waypoints, dtype=float),
        speed=float(speed),
        profile=plan.profile,
        mu=friction_of(plan),
        vehicle=v,
        seed=int(seed),
        plant=dict(raw["nominal_plant"]),
        noise=dict(raw["noise"]),
        draws=str(raw["draws"]),
        realistic=None if raw["realistic"] is None else dict(raw["realistic"]),
        path_tolerance=float(raw["path_tolerance"]),
        control_rate=control_rate,
        timeout=timeout,
        record_every=record_every,
        all_traces=bool(traces),
        worst=int(d["worst"] if worst is None else worst),
        sample_traces=int(d["sample_traces"] if sample_traces is None else sample_traces),
        law=law,
        loop=str(loop or "core"),
        gateway_config=loop_arguments["gateway_config"],
        fault=fault,
        fault_duration=fault_duration,
    )
    result = MonteCarloResult._from_raw(raw, scenario)
    if progress is not None:
        progress(result.trials)
    return result


def _chunked(
    waypoints: npt.ArrayLike,
    speed: float,
    indices: int | list[int],
    spec: dict[str, Any],
    executor: Any,
    chunk: int | None,
    progress: Callable[[int], None] | None,
) -> MonteCarloResult:
    """A campaign in chunks, one after another or on `executor`, merged as they complete."""
    if executor is not None:
        _executor.check(executor)
    n = indices if isinstance(indices, int) else len(indices)
    if chunk is None:
        workers = _workers(executor)
        chunk = max(1, min(1000, math.ceil(n / (4 * workers))))
    size = _integer(chunk, "chunk")
    if size < 1:
        raise SimulationError(f"invalid `chunk`: must be at least 1, got {size}")
    chunks = trial_chunks(indices, size)
    w = np.asarray(waypoints, dtype=float)
    specs = [{"waypoints": w, "speed": speed, "trials": c, **spec} for c in chunks]
    merge = _Merge([len(c) for c in chunks])
    done = 0
    if executor is None:
        pairs: Iterable[tuple[int, MonteCarloResult]] = (
            (i, _run_chunk(s)) for i, s in enumerate(specs)
        )
    else:
        if spec["threads"] is None:
            for s in specs:
                s["threads"] = 1
        pairs = _executor.completed(
            executor, _run_chunk, specs, name=f"estop-mc-{spec['seed']}-{os.getpid()}"
        )
    for i, part in pairs:
        merge.add(i, part)
        done += part.trials
        if progress is not None:
            progress(done)
    return merge.result()


def _workers(executor: Any) -> int:
    """Worker threads behind `executor` (1 without one)."""
    if executor is None:
        return 1
    if _executor.is_dask(executor):
        try:
            return max(1, int(sum(executor.nthreads().values())))
        except (AttributeError, TypeError, OSError):
            return 1
    return max(1, int(getattr(executor, "_max_workers", 1) or 1))


__all__ = [
    "COLUMNS",
    "COLUMN_UNITS",
    "FIELD_UNITS",
    "PARAMETERS",
    "TAIL_METRICS",
    "TRIAL_FIELDS",
    "Campaign",
    "MonteCarloResult",
    "SimResult",
    "header",
    "monte_carlo",
    "simulate",
    "trial_chunks",
]
