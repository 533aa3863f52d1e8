"""Closed-loop simulation and Monte Carlo of an e-stop (section 4 of the specification paper).

:func:`simulate` runs one e-stop: triggered at t = 0 at the first waypoint, heading along the
path at ``speed``, planned once (:func:`estop.plan_stop`), tracked by the LQR path controller at
500 Hz on the simulated vehicle (:class:`estop.Plant`) through seeded sensors until the vehicle
stops. :func:`monte_carlo` repeats it on plants drawn from Table 3 (section 4.3).

The plant defaults are the paper's simulation: linear tyres, ideal actuators, the controller's
exact parameters, brake efficiency 1 (0.85 in the Monte Carlo), μ as given. ``plant=`` takes a
:class:`estop.PlantSettings` (or a dict of its keywords) to change the true vehicle, the road's μ,
the brake efficiency, the tyre model (``"fiala"`` saturates) or the actuators
(:meth:`estop.PlantSettings.dbw` gives the documented drive-by-wire estimates).
"""

from __future__ import annotations

import math
import operator
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from estop._core import (
    EstopError,
    Plan,
    PlantSettings,
    SimulationError,
    Vehicle,
    plan_stop,
    run_closed_loop,
    run_monte_carlo,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

_FloatArray = npt.NDArray[np.float64]

#: Columns of :meth:`SimResult.columns` (and of the CSV/NPZ files the CLI writes), in order.
COLUMNS = (
    "t",
    "x",
    "y",
    "heading",
    "vx",
    "vy",
    "yaw_rate",
    "steering",
    "steering_rate",
    "wheel_torque",
    "lateral_error",
    "heading_error",
    "reference_time",
    "reference_x",
    "reference_y",
    "reference_heading",
    "reference_curvature",
    "reference_speed",
    "e1",
    "e1_rate",
    "e2",
    "e2_rate",
    "feedforward",
    "lateral_velocity_estimate",
    "steering_command",
    "steering_wheel_angle",
    "wheel_torque_command",
    "brake_torque",
    "status",
    "front_fx",
    "front_fy",
    "front_fz",
    "front_utilization",
    "front_slip_angle",
    "rear_fx",
    "rear_fy",
    "rear_fz",
    "rear_utilization",
    "rear_slip_angle",
)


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


def _noise(noise: bool | Mapping[str, float]) -> bool | dict[str, float]:
    if isinstance(noise, bool):
        return noise
    if isinstance(noise, Mapping):
        return dict(noise)
    raise TypeError(
        f"`noise`: expected a bool or a dict of standard deviations, got {type(noise).__name__}"
    )


def _path(path: object) -> Path:
    """A file-system path argument: TypeError naming `path` for anything else."""
    try:
        return Path(os.fspath(path))  # type: ignore[call-overload]
    except TypeError as e:
        raise TypeError(f"`path`: {e}") from None


def _axes(ax: object) -> Axes:
    """A new Axes for None, else `ax` if it is a matplotlib Axes (TypeError naming `ax`)."""
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    if ax is None:
        return Figure(figsize=(8, 3.5), layout="constrained").add_subplot()
    if not isinstance(ax, Axes):
        raise TypeError(f"`ax`: expected a matplotlib Axes or None, got {type(ax).__name__}")
    return ax


@dataclass(frozen=True)
class AxleTrace:
    """Forces on one axle over a run (N, wheel frame) and its utilisation (eq. 20)."""

    fx: _FloatArray
    fy: _FloatArray
    fz: _FloatArray
    utilization: _FloatArray
    slip_angle: _FloatArray


class SimResult:
    """One simulated e-stop: time series (one row per recorded control step, plus the state at
    rest) and a summary.

    Attributes
    ----------
    t : ndarray
        Time since the trigger, s.
    position : ndarray, shape (n, 2)
        True position of the centre of gravity, m.
    heading, speed, lateral_velocity, yaw_rate : ndarray
        True ψ (rad), v_x (m/s), v_y (m/s), ψ̇ (rad/s).
    lateral_error, heading_error : ndarray
        True e1 (m, positive left of the path) and e2 = ψ - ψ_des (rad) about the controller's
        reference point.
    steering, steering_command : ndarray
        Actual and commanded road-wheel angle, rad.
    wheel_torque, wheel_torque_command, brake_torque : ndarray
        Actual and commanded total wheel torque (N·m, negative braking), commanded brake torque.
    reference_position, reference_heading, reference_curvature, reference_speed : ndarray
        The closest point on the plan, ψ_des, κ and the planned speed there.
    e1, e1_rate, e2, e2_rate : ndarray
        The controller's own error states (from its measurements and estimates).
    front, rear : AxleTrace
        Per-axle forces; ``front_utilization`` and ``rear_utilization`` are their eq. (20).
    status : ndarray of str
        Controller status at each step.
    plan : Plan
        The planned stop.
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
        self.t = c["t"]
        self.position = np.column_stack([c["x"], c["y"]])
        self.heading = c["heading"]
        self.speed = c["vx"]
        self.lateral_velocity = c["vy"]
        self.yaw_rate = c["yaw_rate"]
        self.steering = c["steering"]
        self.steering_rate = c["steering_rate"]
        self.steering_command = c["steering_command"]
        self.steering_wheel_angle = c["steering_wheel_angle"]
        self.wheel_torque = c["wheel_torque"]
        self.wheel_torque_command = c["wheel_torque_command"]
        self.brake_torque = c["brake_torque"]
        self.lateral_error = c["lateral_error"]
        self.heading_error = c["heading_error"]
        self.reference_time = c["reference_time"]
        self.reference_position = np.column_stack([c["reference_x"], c["reference_y"]])
        self.reference_heading = c["reference_heading"]
        self.reference_curvature = c["reference_curvature"]
        self.reference_speed = c["reference_speed"]
        self.e1 = c["e1"]
        self.e1_rate = c["e1_rate"]
        self.e2 = c["e2"]
        self.e2_rate = c["e2_rate"]
        self.feedforward = c["feedforward"]
        self.lateral_velocity_estimate = c["lateral_velocity_estimate"]
        self.status = np.array([names[int(k)] for k in c["status"]])
        self.front = AxleTrace(
            c["front_fx"],
            c["front_fy"],
            c["front_fz"],
            c["front_utilization"],
            c["front_slip_angle"],
        )
        self.rear = AxleTrace(
            c["rear_fx"], c["rear_fy"], c["rear_fz"], c["rear_utilization"], c["rear_slip_angle"]
        )
        self.front_utilization = self.front.utilization
        self.rear_utilization = self.rear.utilization

    @property
    def stop_position(self) -> _FloatArray:
        """Where the vehicle came to rest, m."""
        return np.asarray(self.summary["stop_position"], dtype=float)

    @property
    def stop_error(self) -> float:
        """Distance from the stop position to the path's last waypoint, m."""
        return float(self.summary["stop_error"])

    @property
    def stop_time(self) -> float:
        """When the vehicle came to rest, s."""
        return float(self.summary["stop_time"])

    @property
    def max_lateral_error(self) -> float:
        """Peak |true lateral error| over every control step, m."""
        return float(self.summary["max_lateral_error"])

    @property
    def max_front_utilization(self) -> float:
        """Peak front-axle utilisation over every control step."""
        return float(self.summary["max_front_utilization"])

    @property
    def max_rear_utilization(self) -> float:
        """Peak rear-axle utilisation over every control step."""
        return float(self.summary["max_rear_utilization"])

    @property
    def violated(self) -> bool:
        """True if either axle's utilisation exceeded 1 at some control step."""
        return bool(self.summary["violated"])

    @property
    def timed_out(self) -> bool:
        """True if the vehicle had not stopped by the timeout (a failed run)."""
        return bool(self.summary["timed_out"])

    @property
    def fallbacks(self) -> int:
        """Control steps that returned the controller's safe fallback command."""
        return int(self.summary["fallbacks"])

    def columns(self) -> dict[str, _FloatArray]:
        """Every time series as named 1-D arrays (the names of :data:`COLUMNS`)."""
        return dict(self._columns)

    def save_csv(self, path: str | Path) -> None:
        """Write the time series as CSV with a header line of the column names."""
        path = _path(path)
        data = np.column_stack([self._columns[name] for name in COLUMNS])
        np.savetxt(path, data, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")

    def save_npz(self, path: str | Path) -> None:
        """Write the time series as a compressed NumPy archive, one array per column."""
        path = _path(path)
        np.savez_compressed(path, allow_pickle=False, **self._columns)

    def plot(self, ax: Axes | None = None) -> Axes:
        """Plot the driven path over the planned one (Figure 7's top view); returns the Axes."""
        ax = _axes(ax)
        from estop.figures import draw_path

        draw_path(ax, self)
        return ax

    def __repr__(self) -> str:
        return (
            f"SimResult(speed={self.speed_at_trigger:g}, profile={self.profile!r}, "
            f"samples={len(self.t)}, max_lateral_error={self.max_lateral_error:.4f}, "
            f"stop_error={self.stop_error:.3f}, max_front_utilization="
            f"{self.max_front_utilization:.3f}, violated={self.violated})"
        )


def simulate(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    profile: str = "constant",
    mu: float = 1.0,
    vehicle: Vehicle | None = None,
    plant: PlantSettings | Mapping[str, Any] | None = None,
    seed: int = 0,
    noise: bool | Mapping[str, float] = True,
    control_rate: float = 500.0,
    timeout: float = 10.0,
    record_every: int = 1,
    law: str = "lqr",
) -> SimResult:
    """Simulate one e-stop in closed loop.

    Parameters
    ----------
    waypoints : array_like, shape (n, 2)
        The safe path, m. The vehicle starts at the first waypoint heading along the path.
    speed : float
        Speed at the trigger, m/s.
    profile : {"constant", "friction_aware"}
        Braking profile of the plan.
    mu : float
        Road friction for the plan and (unless ``plant`` says otherwise) the plant.
    vehicle : Vehicle, optional
        The controller's and planner's vehicle (default MKZ); also the true vehicle unless
        ``plant`` gives one.
    plant : PlantSettings or dict, optional
        The true plant (default: the paper's: linear tyres, ideal actuators, exact parameters).
    seed : int
        Seed of the sensor noise.
    noise : bool or dict
        True: the paper's noise (σ_ψ = 0.004 rad, σ_ψ̇ = 0.000192 rad/s); False: exact
        measurements; or a dict of standard deviations (``position``, ``heading``,
        ``yaw_rate``, ``speed``, ``steering_angle``).
    control_rate : float
        Controller rate, Hz.
    timeout : float
        A vehicle still moving this long after the plan's end is a failed run, s.
    record_every : int
        Record every n-th control step (the summary always uses every step).
    law : {"lqr", "lag_lqr", "mpc"}
        The path-tracking law (see :class:`estop.Controller`).

    Raises
    ------
    PlanningError
        For bad waypoints, speed, profile or μ.
    SimulationError
        For bad plant, noise or loop settings; the message names the argument.
    """
    raw = run_closed_loop(
        waypoints,
        speed,
        profile=profile,
        mu=mu,
        vehicle=vehicle,
        plant=_plant_settings(plant),
        seed=seed,
        noise=_noise(noise),
        control_rate=control_rate,
        timeout=timeout,
        record_every=record_every,
        law=law,
    )
    return SimResult(raw, speed=speed, profile=profile.replace("-", "_"), mu=mu)


#: Per-trial arrays of a :class:`MonteCarloResult`.
TRIAL_FIELDS = (
    "trial",
    "max_lateral_error",
    "max_heading_error",
    "max_front_utilization",
    "max_rear_utilization",
    "max_steering_angle",
    "stop_error",
    "stop_time",
    "stop_x",
    "stop_y",
    "violated",
    "timed_out",
    "fallbacks",
    "steps",
    "a",
    "b",
    "m",
    "iz",
    "c_af",
    "c_ar",
    "brake_efficiency",
    "mu",
)


@dataclass(frozen=True, eq=False)
class Campaign:
    """What a Monte Carlo campaign simulates (enough to plan it again), and its seed."""

    waypoints: _FloatArray
    speed: float
    profile: str
    mu: float
    vehicle: Vehicle
    seed: int
    #: The nominal plant (true vehicle, μ, tyres, actuators) and the sensor noise.
    plant: Mapping[str, Any] = field(default_factory=dict)
    noise: Mapping[str, float] = field(default_factory=dict)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Campaign):
            return NotImplemented
        return (
            self.speed == other.speed
            and self.profile == other.profile
            and self.mu == other.mu
            and self.seed == other.seed
            and self.vehicle == other.vehicle
            and dict(self.plant) == dict(other.plant)
            and dict(self.noise) == dict(other.noise)
            and np.array_equal(self.waypoints, other.waypoints)
        )

    __hash__ = None  # type: ignore[assignment]


class MonteCarloResult:
    """A Monte Carlo campaign (section 4.3): per-trial summaries, drawn parameters and optional
    decimated traces.

    Attributes
    ----------
    trial : ndarray of int
        Trial indices (trial i's plant and noise depend only on the seed and i).
    max_lateral_error, max_front_utilization, max_rear_utilization, stop_error : ndarray
        Per-trial peak |e1| (m), peak axle utilisations, distance of the stop from the path end.
    violated : ndarray of bool
        Trials in which a utilisation exceeded 1; :attr:`violations` counts them.
    parameters : dict of ndarray
        Each trial's drawn a, b, m, iz, c_af, c_ar and its brake efficiency and μ.
    """

    def __init__(
        self,
        fields: Mapping[str, npt.NDArray[Any]],
        scenario: Campaign,
        traces: Mapping[str, _FloatArray] | None = None,
        offsets: npt.NDArray[np.uint64] | None = None,
    ):
        self._fields = {name: np.asarray(fields[name]) for name in TRIAL_FIELDS}
        self.scenario = scenario
        self._traces = None if traces is None else {k: np.asarray(v) for k, v in traces.items()}
        self._offsets = None if offsets is None else np.asarray(offsets, dtype=np.int64)
        self._plan: Plan | None = None
        f = self._fields
        self.trial: npt.NDArray[np.uint64] = f["trial"]
        self.max_lateral_error: _FloatArray = f["max_lateral_error"]
        self.max_heading_error: _FloatArray = f["max_heading_error"]
        self.max_front_utilization: _FloatArray = f["max_front_utilization"]
        self.max_rear_utilization: _FloatArray = f["max_rear_utilization"]
        self.max_steering_angle: _FloatArray = f["max_steering_angle"]
        self.stop_error: _FloatArray = f["stop_error"]
        self.stop_time: _FloatArray = f["stop_time"]
        self.stop_position: _FloatArray = np.column_stack([f["stop_x"], f["stop_y"]])
        self.violated: npt.NDArray[np.bool_] = f["violated"]
        self.timed_out: npt.NDArray[np.bool_] = f["timed_out"]
        self.fallbacks: npt.NDArray[np.uint64] = f["fallbacks"]
        self.steps: npt.NDArray[np.uint64] = f["steps"]
        self.parameters: dict[str, _FloatArray] = {
            k: f[k] for k in ("a", "b", "m", "iz", "c_af", "c_ar", "brake_efficiency", "mu")
        }

    @classmethod
    def _from_raw(cls, raw: Mapping[str, Any], scenario: Campaign) -> MonteCarloResult:
        return cls(raw, scenario, raw.get("trace"), raw.get("offsets"))

    @property
    def violations(self) -> int:
        """Number of trials in which a tyre left its friction circle (utilisation > 1)."""
        return int(np.count_nonzero(self.violated))

    @property
    def trials(self) -> int:
        """Number of trials."""
        return len(self.trial)

    @property
    def plan(self) -> Plan:
        """The planned stop every trial tracks (re-planned on demand; deterministic)."""
        if self._plan is None:
            s = self.scenario
            self._plan = plan_stop(
                s.waypoints, s.speed, profile=s.profile, mu=s.mu, vehicle=s.vehicle
            )
        return self._plan

    @property
    def has_traces(self) -> bool:
        """True if the campaign recorded traces."""
        return self._traces is not None

    def trace(self, i: int) -> dict[str, _FloatArray]:
        """The recorded (decimated) time series of the i-th trial of this result, by column."""
        i = _integer(i, "i")
        if self._traces is None or self._offsets is None:
            raise SimulationError("`traces`: this campaign was run without traces=True")
        if not 0 <= i < self.trials:
            raise SimulationError(f"`i`: must lie in [0, {self.trials}), got {i}")
        lo, hi = int(self._offsets[i]), int(self._offsets[i + 1])
        return {k: v[lo:hi] for k, v in self._traces.items()}

    def traces(self) -> Iterable[dict[str, _FloatArray]]:
        """Every trial's trace, in order."""
        return (self.trace(i) for i in range(self.trials))

    def summary(self) -> dict[str, float | int]:
        """Campaign-level numbers: worst |e1|, worst utilisations, violations, stop errors."""
        n = self.trials
        return {
            "trials": n,
            "worst_lateral_error": float(self.max_lateral_error.max(initial=0.0)),
            "mean_lateral_error": float(self.max_lateral_error.mean()) if n else math.nan,
            "worst_front_utilization": float(self.max_front_utilization.max(initial=0.0)),
            "worst_rear_utilization": float(self.max_rear_utilization.max(initial=0.0)),
            "violations": self.violations,
            "front_violations": int(np.count_nonzero(self.max_front_utilization > 1.0)),
            "worst_stop_error": float(self.stop_error.max(initial=0.0)),
            "timeouts": int(np.count_nonzero(self.timed_out)),
            "fallbacks": int(self.fallbacks.sum()),
        }

    @classmethod
    def concatenate(cls, results: Sequence[MonteCarloResult]) -> MonteCarloResult:
        """Join chunks of one campaign (same scenario and seed) in the order given."""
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
        first = results[0].scenario
        for r in results[1:]:
            if r.scenario != first:
                raise SimulationError("`results`: chunks come from different campaigns")
        fields = {name: np.concatenate([r._fields[name] for r in results]) for name in TRIAL_FIELDS}
        if all(r._traces is not None and r._offsets is not None for r in results):
            traces = {
                k: np.concatenate([r._traces[k] for r in results if r._traces is not None])
                for k in COLUMNS
            }
            parts = [np.zeros(1, dtype=np.int64)]
            base = 0
            for r in results:
                assert r._offsets is not None
                parts.append(r._offsets[1:] + base)
                base += int(r._offsets[-1])
            return cls(fields, first, traces, np.concatenate(parts).astype(np.uint64))
        return cls(fields, first)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MonteCarloResult):
            return NotImplemented
        same_fields = all(np.array_equal(self._fields[k], other._fields[k]) for k in TRIAL_FIELDS)
        return same_fields and self.scenario == other.scenario

    __hash__ = None  # type: ignore[assignment]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_plan"] = None  # the plan is recomputed on demand (not picklable)
        return state

    def plot(self, ax: Axes | None = None) -> Axes:
        """Plot every traced trial's path over the plan (Figure 12); returns the Axes."""
        ax = _axes(ax)
        from estop.figures import draw_monte_carlo_paths

        draw_monte_carlo_paths(ax, self)
        return ax

    def __repr__(self) -> str:
        s = self.summary()
        return (
            f"MonteCarloResult(trials={s['trials']}, speed={self.scenario.speed:g}, "
            f"profile={self.scenario.profile!r}, worst_lateral_error="
            f"{s['worst_lateral_error']:.4f}, violations={s['violations']})"
        )


#: Most trials of one campaign (as the extension accepts per call).
MAX_TRIALS = 10_000_000


def _integer(value: object, argument: str) -> int:
    """An int argument (not a bool, a float or a string): TypeError naming the argument."""
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise TypeError(f"`{argument}`: expected an integer, got {type(value).__name__}")
    return operator.index(value)


def _trial_indices(trials: object) -> int | list[int]:
    """`trials` as an int count or a list of indices in [0, 2**64), checked and named."""
    if isinstance(trials, str | bytes) or not (
        hasattr(trials, "__index__") or isinstance(trials, Iterable)
    ):
        raise TypeError(
            f"`trials`: expected an int or a sequence of ints, got {type(trials).__name__}"
        )
    if hasattr(trials, "__index__"):
        n = _integer(trials, "trials")
        if not 0 <= n <= MAX_TRIALS:
            raise SimulationError(f"`trials`: must lie in [0, {MAX_TRIALS}], got {n}")
        return n
    assert isinstance(trials, Iterable)
    indices = [_integer(i, "trials") for i in trials]
    if len(indices) > MAX_TRIALS:
        raise SimulationError(f"`trials`: at most {MAX_TRIALS} trials per campaign")
    bad = [i for i in indices if not 0 <= i < 2**64]
    if bad:
        raise SimulationError(f"`trials`: indices must lie in [0, 2**64), got {bad[0]}")
    return indices


def trial_chunks(trials: int | Sequence[int], size: int) -> list[list[int]]:
    """Split trial indices (``n`` for 0..n) into consecutive chunks of at most ``size``.

    Running each chunk through :func:`monte_carlo` (anywhere, in any order) and joining the
    results with :meth:`MonteCarloResult.concatenate` gives exactly the single-call result.
    """
    size = _integer(size, "size")
    if size < 1:
        raise SimulationError(f"`size`: must be at least 1, got {size}")
    checked = _trial_indices(trials)
    indices = list(range(checked)) if isinstance(checked, int) else checked
    return [indices[i : i + size] for i in range(0, len(indices), size)]


def monte_carlo(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    trials: int | Sequence[int] = 1000,
    seed: int = 0,
    profile: str = "friction_aware",
    mu: float = 1.0,
    vehicle: Vehicle | None = None,
    plant: PlantSettings | Mapping[str, Any] | None = None,
    noise: bool | Mapping[str, float] = True,
    traces: bool = False,
    record_every: int = 20,
    threads: int | None = None,
    control_rate: float = 500.0,
    timeout: float = 10.0,
    law: str = "lqr",
) -> MonteCarloResult:
    """Section 4.3's Monte Carlo: the e-stop of :func:`simulate` on plants drawn from Table 3.

    Each trial draws a, b, m, I_z, C_αf, C_αr from Table 3's Gaussians around the true vehicle
    and uses brake efficiency 0.85; the controller and the plan keep the nominal ``vehicle``.
    Trials run in parallel (``threads``, default all cores) with the GIL released.

    Parameters
    ----------
    trials : int or sequence of int
        ``n`` runs trials 0..n-1; a sequence runs exactly those indices (for chunked or
        distributed campaigns: see :func:`trial_chunks` and
        :meth:`MonteCarloResult.concatenate`).
    seed : int
        Campaign seed. Trial i's plant and noise depend only on (seed, i).
    traces : bool
        Also record each trial's time series, every ``record_every``-th control step.

    The other arguments are those of :func:`simulate`. Results are identical for a seed whatever
    ``threads`` is.
    """
    indices = _trial_indices(trials)
    v = vehicle if vehicle is not None else Vehicle.mkz()
    raw = run_monte_carlo(
        waypoints,
        speed,
        trials=indices,
        seed=seed,
        profile=profile,
        mu=mu,
        vehicle=v,
        plant=_plant_settings(plant),
        noise=_noise(noise),
        control_rate=control_rate,
        timeout=timeout,
        traces=traces,
        record_every=record_every,
        threads=threads,
        law=law,
    )
    scenario = Campaign(
        waypoints=np.asarray(waypoints, dtype=float),
        speed=float(speed),
        profile=profile.replace("-", "_"),
        mu=float(mu),
        vehicle=v,
        seed=int(seed),
        plant=dict(raw["nominal_plant"]),
        noise=dict(raw["noise"]),
    )
    return MonteCarloResult._from_raw(raw, scenario)
