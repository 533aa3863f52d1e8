"""Type stubs of the compiled extension ``estop._core`` (checked with ``mypy.stubtest``)."""

from collections.abc import Mapping, Sequence
from typing import Any, TypeAlias, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "CAN_MESSAGES",
    "DEFAULTS",
    "GRAVITY",
    "MAX_COORDINATE",
    "NUMERICAL_FAILURE_MARGIN",
    "PLANT_COLUMNS",
    "STATUS_NAMES",
    "TRACE_COLUMNS",
    "TRIAL_FIELDS",
    "AxleForces",
    "CanCodecError",
    "ControlCommand",
    "ControlError",
    "Controller",
    "EstimationError",
    "EstopError",
    "FrictionAwareDetails",
    "FrictionEstimator",
    "GainSchedule",
    "GatewayError",
    "LateralVelocityFilter",
    "Plan",
    "PlanningError",
    "Plant",
    "PlantSettings",
    "PlantState",
    "RealisticPlant",
    "SafePathAssembler",
    "Sensors",
    "SimulationError",
    "SolverError",
    "Supervisor",
    "TireForces",
    "Trajectory",
    "TrajectorySample",
    "Vehicle",
    "VehicleError",
    "__version__",
    "arrival_times",
    "axle_utilization",
    "campaign_inputs",
    "constant_acceleration",
    "cubic_spline",
    "decode_frame",
    "decode_message",
    "default_lqr_weights",
    "encode_message",
    "lag_lqr_gain",
    "lane_change",
    "loaded_axle_utilization",
    "lqr_gain",
    "max_entry_speed",
    "min_jerk",
    "path_model",
    "plan_stop",
    "run_closed_loop",
    "run_monte_carlo",
    "run_point",
    "run_trial",
    "run_trials_at",
    "safe_path_to_world",
    "sample_plant_parameters",
    "static_axle_utilization",
    "steering_feedforward",
    "straight",
    "utilization_bound",
]
__version__: str

#: (name, unit) of every trace column, in order.
TRACE_COLUMNS: tuple[tuple[str, str], ...]
#: (name, unit) of every column of ``Plant.run``, in order.
PLANT_COLUMNS: tuple[tuple[str, str], ...]
#: (name, unit, kind, description) of every per-trial field of a campaign, in order; kind is
#: "float", "uint" or "bool".
TRIAL_FIELDS: tuple[tuple[str, str, str, str], ...]
#: Controller statuses in the order of their codes (the ``status`` column).
STATUS_NAMES: tuple[str, ...]
#: Standard gravity, m/s².
GRAVITY: float
#: The core's default of every simulation setting (an argument left at None takes it).
DEFAULTS: dict[str, Any]

_FloatArray: TypeAlias = npt.NDArray[np.float64]

class EstopError(Exception): ...
class VehicleError(EstopError, ValueError): ...
class PlanningError(EstopError, ValueError): ...
class ControlError(EstopError, ValueError): ...
class EstimationError(EstopError, ValueError): ...
class SimulationError(EstopError, ValueError): ...
class SolverError(EstopError, RuntimeError): ...
class GatewayError(EstopError, ValueError): ...
class CanCodecError(EstopError, ValueError): ...

@final
class Vehicle:
    def __new__(
        cls,
        a: float = 1.257,
        b: float = 1.593,
        m: float = 1857.0,
        iz: float = 4292.0,
        c_af: float = 120000.0,
        c_ar: float = 184600.0,
        wheel_radius: float = 0.334,
        steering_ratio: float = 14.8,
        cg_height: float = 0.55,
        max_steering_angle: float = 0.5542599651603614,
        max_steering_rate: float = 0.5896382608088951,
        front_brake_share: float = 0.7,
        max_brake_torque: float = 3250.0,
        brake_efficiency: float = 0.85,
    ) -> Vehicle: ...
    @staticmethod
    def mkz() -> Vehicle: ...
    @staticmethod
    def paper() -> Vehicle: ...
    @property
    def a(self) -> float: ...
    @property
    def b(self) -> float: ...
    @property
    def m(self) -> float: ...
    @property
    def iz(self) -> float: ...
    @property
    def c_af(self) -> float: ...
    @property
    def c_ar(self) -> float: ...
    @property
    def wheel_radius(self) -> float: ...
    @property
    def steering_ratio(self) -> float: ...
    @property
    def cg_height(self) -> float: ...
    @property
    def max_steering_angle(self) -> float: ...
    @property
    def max_steering_rate(self) -> float: ...
    @property
    def front_brake_share(self) -> float: ...
    @property
    def max_brake_torque(self) -> float: ...
    @property
    def brake_efficiency(self) -> float: ...
    @property
    def max_deceleration(self) -> float: ...
    @property
    def wheelbase(self) -> float: ...
    @property
    def understeer_gradient(self) -> float: ...
    @property
    def static_axle_loads(self) -> tuple[float, float]: ...
    def as_dict(self) -> list[tuple[str, float]]: ...
    def __reduce__(self) -> tuple[type[Vehicle], tuple[float, ...]]: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

@final
class TrajectorySample:
    @property
    def t(self) -> _FloatArray: ...
    @property
    def position(self) -> _FloatArray: ...
    @property
    def velocity(self) -> _FloatArray: ...
    @property
    def acceleration(self) -> _FloatArray: ...
    @property
    def jerk(self) -> _FloatArray: ...

@final
class Trajectory:
    @property
    def knot_times(self) -> _FloatArray: ...
    @property
    def duration(self) -> float: ...
    @property
    def start_time(self) -> float: ...
    @property
    def end_time(self) -> float: ...
    @property
    def jerk_cost(self) -> float: ...
    @property
    def length(self) -> float: ...
    @property
    def coefficients(self) -> _FloatArray: ...
    def sample(self, t: npt.ArrayLike) -> TrajectorySample: ...
    def lateral_acceleration(self, t: npt.ArrayLike) -> _FloatArray: ...
    def tangential_acceleration(self, t: npt.ArrayLike) -> _FloatArray: ...
    def curvature(self, t: npt.ArrayLike) -> _FloatArray: ...
    def speed(self, t: npt.ArrayLike) -> _FloatArray: ...
    def arc_length(self, t: npt.ArrayLike) -> _FloatArray: ...

@final
class FrictionAwareDetails:
    @property
    def outcome(self) -> str: ...
    @property
    def reason(self) -> str | None: ...
    @property
    def critical_time(self) -> float: ...
    @property
    def critical_point(self) -> tuple[float, float]: ...
    @property
    def critical_distance(self) -> float: ...
    @property
    def critical_curvature(self) -> float: ...
    @property
    def transition_speed(self) -> float: ...
    @property
    def first_acceleration(self) -> float: ...
    @property
    def second_acceleration(self) -> float: ...
    @property
    def constant_peak_acceleration(self) -> float: ...
    @property
    def balanced_peak_acceleration(self) -> float | None: ...

@final
class Plan:
    @property
    def trajectory(self) -> Trajectory: ...
    @property
    def profile(self) -> str: ...
    @property
    def speed(self) -> float: ...
    @property
    def heading(self) -> float: ...
    @property
    def knot_times(self) -> _FloatArray: ...
    @property
    def constant_acceleration(self) -> float: ...
    @property
    def phases(self) -> list[tuple[float, float]]: ...
    @property
    def mu(self) -> float: ...
    @property
    def mu_interval(self) -> tuple[float, float]: ...
    @property
    def worse_axle_at_nominal(self) -> float: ...
    @property
    def feasible_down_to(self) -> float: ...
    @property
    def verdict_statement(self) -> str: ...
    @property
    def peak_friction_utilization(self) -> float: ...
    @property
    def peak_acceleration(self) -> float: ...
    @property
    def peak_lateral_acceleration(self) -> float: ...
    @property
    def peak_longitudinal_acceleration(self) -> float: ...
    @property
    def peak_front_utilization(self) -> float: ...
    @property
    def peak_rear_utilization(self) -> float: ...
    @property
    def exceeds_friction(self) -> bool: ...
    @property
    def exceeds_brake_limit(self) -> bool: ...
    @property
    def peak_loaded_front_utilization(self) -> float: ...
    @property
    def peak_loaded_rear_utilization(self) -> float: ...
    @property
    def peak_worse_axle_utilization(self) -> float: ...
    @property
    def peak_steering_angle(self) -> float: ...
    @property
    def peak_steering_rate(self) -> float: ...
    @property
    def verdict(self) -> str: ...
    @property
    def friction_aware(self) -> FrictionAwareDetails | None: ...
    def friction_utilization(self, t: npt.ArrayLike) -> _FloatArray: ...
    def axle_utilization(
        self, t: npt.ArrayLike, *, load_transfer: bool = False
    ) -> tuple[_FloatArray, _FloatArray]: ...

def constant_acceleration(speed: float, distance: float, final_speed: float = 0.0) -> float: ...
def arrival_times(waypoints: npt.ArrayLike, speed: float, acceleration: float) -> _FloatArray: ...
def min_jerk(
    waypoints: npt.ArrayLike,
    knot_times: npt.ArrayLike,
    start_velocity: npt.ArrayLike,
    start_acceleration: npt.ArrayLike | None = None,
    end_velocity: npt.ArrayLike | None = None,
    end_acceleration: npt.ArrayLike | None = None,
    *,
    solver: str = "banded",
) -> Trajectory: ...
def cubic_spline(waypoints: npt.ArrayLike, knot_times: npt.ArrayLike) -> Trajectory: ...
def plan_stop(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    heading: float | None = None,
    acceleration: float = 0.0,
    profile: str = "constant",
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    solver: str = "banded",
    margin: float = 0.9,
) -> Plan: ...
def utilization_bound(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
) -> tuple[float, float]: ...
def max_entry_speed(
    waypoints: npt.ArrayLike,
    *,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    profile: str | None = None,
) -> float: ...
def axle_utilization(fx: float, fy: float, fz: float, mu: float) -> float: ...
def loaded_axle_utilization(
    vehicle: Vehicle, longitudinal: float, lateral: float, mu: float = 1.0
) -> tuple[float, float]: ...
def static_axle_utilization(
    vehicle: Vehicle, longitudinal: float, lateral: float, mu: float = 1.0
) -> tuple[float, float]: ...

@final
class PlantState:
    @property
    def time(self) -> float: ...
    @property
    def position(self) -> tuple[float, float]: ...
    @property
    def heading(self) -> float: ...
    @property
    def vx(self) -> float: ...
    @property
    def vy(self) -> float: ...
    @property
    def yaw_rate(self) -> float: ...
    @property
    def steering_angle(self) -> float: ...
    @property
    def steering_rate(self) -> float: ...
    @property
    def wheel_torque(self) -> float: ...
    @property
    def stopped(self) -> bool: ...

@final
class AxleForces:
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def fz(self) -> float: ...
    @property
    def slip_angle(self) -> float: ...
    @property
    def utilization(self) -> float: ...

@final
class TireForces:
    @property
    def front(self) -> AxleForces: ...
    @property
    def rear(self) -> AxleForces: ...

@final
class Plant:
    def __new__(
        cls,
        vehicle: Vehicle | None = None,
        *,
        speed: float = 0.0,
        position: npt.ArrayLike | None = None,
        heading: float = 0.0,
        lateral_velocity: float = 0.0,
        yaw_rate: float = 0.0,
        mu: float | None = None,
        brake_efficiency: float | None = None,
        tire: str | None = None,
        steering_time_constant: float | None = None,
        steering_rate_limit: float | None = None,
        steering_delay: float | None = None,
        torque_time_constant: float | None = None,
        torque_rate_limit: float | None = None,
        torque_delay: float | None = None,
        max_substep: float | None = None,
        kinematic_speed: float | None = None,
        dynamic_speed: float | None = None,
    ) -> Plant: ...
    def step(self, dt: float, steering: float, wheel_torque: float) -> PlantState: ...
    def run(
        self, dt: float, steering: npt.ArrayLike, wheel_torque: npt.ArrayLike
    ) -> dict[str, _FloatArray]: ...
    @property
    def state(self) -> PlantState: ...
    @property
    def forces(self) -> TireForces: ...
    @property
    def specific_force(self) -> tuple[float, float]: ...
    @property
    def stopped(self) -> bool: ...
    @property
    def stop_time(self) -> float | None: ...
    @property
    def vehicle(self) -> Vehicle: ...
    @property
    def mu(self) -> float: ...
    @property
    def brake_efficiency(self) -> float: ...
    @property
    def tire(self) -> str: ...

@final
class Sensors:
    def __new__(
        cls,
        seed: int = 0,
        *,
        trial: int = 0,
        position_noise: float | None = None,
        heading_noise: float | None = None,
        yaw_rate_noise: float | None = None,
        speed_noise: float | None = None,
        steering_noise: float | None = None,
        acceleration_noise: float | None = None,
    ) -> Sensors: ...
    def measure(self, plant: Plant) -> dict[str, float]: ...
    def measure_acceleration(self, plant: Plant) -> tuple[float, float]: ...

def sample_plant_parameters(
    n: int, seed: int = 0, *, vehicle: Vehicle | None = None
) -> dict[str, _FloatArray]: ...
def path_model(vehicle: Vehicle, speed: float) -> tuple[_FloatArray, _FloatArray]: ...
def lqr_gain(
    vehicle: Vehicle,
    speed: float,
    q: npt.ArrayLike | None = None,
    r: npt.ArrayLike | None = None,
) -> _FloatArray: ...
def lag_lqr_gain(
    vehicle: Vehicle,
    speed: float,
    *,
    steering_time_constant: float = 0.05,
    steering_delay: float = 0.02,
    q: npt.ArrayLike | None = None,
    r: float | None = None,
) -> _FloatArray: ...
def steering_feedforward(vehicle: Vehicle, speed: float, curvature: float, k3: float) -> float: ...
def default_lqr_weights() -> tuple[_FloatArray, float]: ...

@final
class GainSchedule:
    def __new__(
        cls,
        vehicle: Vehicle | None = None,
        speeds: npt.ArrayLike | None = None,
        q: npt.ArrayLike | None = None,
        r: npt.ArrayLike | None = None,
    ) -> GainSchedule: ...
    def gain(self, speed: float) -> _FloatArray: ...
    @property
    def speeds(self) -> _FloatArray: ...
    @property
    def gains(self) -> _FloatArray: ...
    @property
    def q(self) -> _FloatArray: ...
    @property
    def r(self) -> float: ...
    @property
    def min_speed(self) -> float: ...
    @property
    def max_speed(self) -> float: ...

@final
class ControlCommand:
    @property
    def steering_angle(self) -> float: ...
    @property
    def steering_wheel_angle(self) -> float: ...
    @property
    def wheel_torque(self) -> float: ...
    @property
    def brake_torque(self) -> float: ...
    @property
    def throttle(self) -> float: ...
    @property
    def status(self) -> str: ...
    @property
    def fault(self) -> str | None: ...
    @property
    def reference_time(self) -> float: ...
    @property
    def reference_position(self) -> tuple[float, float]: ...
    @property
    def reference_heading(self) -> float: ...
    @property
    def reference_curvature(self) -> float: ...
    @property
    def reference_speed(self) -> float: ...
    @property
    def e1(self) -> float: ...
    @property
    def e1_rate(self) -> float: ...
    @property
    def e2(self) -> float: ...
    @property
    def e2_rate(self) -> float: ...
    @property
    def feedforward(self) -> float: ...
    @property
    def lateral_velocity(self) -> float: ...
    def as_dict(self) -> list[tuple[str, float]]: ...

@final
class Controller:
    def __new__(
        cls,
        trajectory: Plan | Trajectory,
        vehicle: Vehicle | None = None,
        schedule: GainSchedule | None = None,
        *,
        kp: float | None = None,
        ki: float | None = None,
        kd: float | None = None,
        fallback_deceleration: float | None = None,
        steering_hold_speed: float | None = None,
        use_filtered_heading: bool = True,
        law: str = "lqr",
        mu: float = 1.0,
    ) -> Controller: ...
    def step(
        self,
        t: float,
        position: npt.ArrayLike,
        heading: float,
        yaw_rate: float,
        speed: float,
        steering_angle: float,
    ) -> ControlCommand: ...
    def replace_trajectory(self, trajectory: Plan | Trajectory) -> None: ...
    @property
    def trajectory(self) -> Trajectory: ...
    @property
    def schedule(self) -> GainSchedule: ...
    @property
    def law(self) -> str: ...
    @property
    def vehicle(self) -> Vehicle: ...

@final
class LateralVelocityFilter:
    def __new__(
        cls,
        vehicle: Vehicle | None = None,
        *,
        lateral_acceleration_noise: float = 0.5,
        yaw_acceleration_noise: float = 0.2,
        yaw_noise: float = 0.004,
        yaw_rate_noise: float = 0.000192,
        min_model_speed: float = 1.0,
        initial_lateral_velocity_std: float = 0.5,
    ) -> LateralVelocityFilter: ...
    def predict(self, dt: float, speed: float, steering_angle: float) -> None: ...
    def update(self, yaw: float, yaw_rate: float) -> float: ...
    def reset(self, state: npt.ArrayLike, covariance: npt.ArrayLike) -> None: ...
    def discretize(
        self, speed: float, dt: float
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]: ...
    def continuous_model(self, speed: float) -> tuple[_FloatArray, _FloatArray]: ...
    @property
    def state(self) -> _FloatArray: ...
    @property
    def covariance(self) -> _FloatArray: ...
    @property
    def lateral_velocity(self) -> float: ...
    @property
    def is_initialized(self) -> bool: ...

@final
class FrictionEstimator:
    def __new__(
        cls,
        vehicle: Vehicle | None = None,
        *,
        cg_uncertainty: float = 0.6,
        stiffness_uncertainty: float = 0.3,
        filter_time_constant: float = 0.05,
        evidence_window: float = 0.1,
        min_speed: float = 5.0,
        estimate_width: float = 0.2,
        min_lateral_utilization: float = 0.2,
        ratio_uncertainty: float = 0.03,
        brake_efficiency_uncertainty: float = 0.1,
        mass_uncertainty: float = 300.0,
        lateral_velocity: float = 0.0,
    ) -> FrictionEstimator: ...
    def update(
        self,
        time: float,
        speed: float,
        yaw_rate: float,
        steering_angle: float,
        longitudinal_acceleration: float,
        lateral_acceleration: float,
        wheel_torque: float,
    ) -> dict[str, float | None]: ...
    def run(
        self,
        time: npt.ArrayLike,
        speed: npt.ArrayLike,
        yaw_rate: npt.ArrayLike,
        steering_angle: npt.ArrayLike,
        longitudinal_acceleration: npt.ArrayLike,
        lateral_acceleration: npt.ArrayLike,
        wheel_torque: npt.ArrayLike,
    ) -> dict[str, _FloatArray]: ...
    @property
    def estimate(self) -> dict[str, float | None]: ...

@final
class PlantSettings:
    def __new__(
        cls,
        vehicle: Vehicle | None = None,
        *,
        mu: float | None = None,
        brake_efficiency: float | None = None,
        tire: str | None = None,
        steering_time_constant: float | None = None,
        steering_rate_limit: float | None = None,
        steering_delay: float | None = None,
        torque_time_constant: float | None = None,
        torque_rate_limit: float | None = None,
        torque_delay: float | None = None,
        max_substep: float | None = None,
    ) -> PlantSettings: ...
    @staticmethod
    def dbw(
        vehicle: Vehicle | None = None,
        *,
        mu: float | None = None,
        brake_efficiency: float | None = None,
        tire: str | None = None,
    ) -> PlantSettings: ...
    @property
    def vehicle(self) -> Vehicle | None: ...
    @property
    def mu(self) -> float | None: ...
    @property
    def brake_efficiency(self) -> float | None: ...
    @property
    def tire(self) -> str: ...
    @property
    def steering(self) -> tuple[float, float, float]: ...
    @property
    def torque(self) -> tuple[float, float, float]: ...
    @property
    def max_substep(self) -> float: ...
    def __getnewargs_ex__(self) -> tuple[tuple[Vehicle | None], dict[str, Any]]: ...

_Pair: TypeAlias = Sequence[float]

@final
class RealisticPlant:
    def __new__(
        cls,
        *,
        mu_range: _Pair | None = None,
        brake_efficiency: float | None = None,
        brake_efficiency_spread: float | None = None,
        steering_time_constant_range: _Pair | None = None,
        steering_delay_range: _Pair | None = None,
        steering_rate_range: _Pair | None = None,
        torque_time_constant_range: _Pair | None = None,
        torque_delay_range: _Pair | None = None,
        noise_scale_range: _Pair | None = None,
        speed_range: _Pair | None = None,
        trigger_range: _Pair | None = None,
        tire: str | None = None,
    ) -> RealisticPlant: ...
    def as_dict(self) -> dict[str, Any]: ...
    def __getnewargs_ex__(self) -> tuple[tuple[()], dict[str, Any]]: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...

_CampaignPlant: TypeAlias = str | PlantSettings | RealisticPlant | None

def run_closed_loop(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    profile: str | None = None,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    plant: PlantSettings | None = None,
    seed: int = 0,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    record_every: int | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
    loop: str | None = None,
    gateway_config: str | None = None,
    gateway_config_file: str | None = None,
    fault: str | None = None,
    fault_duration: float | None = None,
) -> dict[str, Any]: ...
def run_monte_carlo(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    trials: int | Sequence[int] | None = None,
    seed: int = 0,
    profile: str | None = None,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    plant: _CampaignPlant = None,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    traces: bool = False,
    record_every: int | None = None,
    threads: int | None = None,
    worst: int | None = None,
    sample_traces: int | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
    loop: str | None = None,
    gateway_config: str | None = None,
    gateway_config_file: str | None = None,
    fault: str | None = None,
    fault_duration: float | None = None,
) -> dict[str, Any]: ...
def run_trial(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    trial: int,
    seed: int = 0,
    profile: str | None = None,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    plant: _CampaignPlant = None,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    record_every: int | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
    loop: str | None = None,
    gateway_config: str | None = None,
    gateway_config_file: str | None = None,
    fault: str | None = None,
    fault_duration: float | None = None,
) -> dict[str, Any]: ...
def campaign_inputs(
    waypoints: npt.ArrayLike,
    speed: float,
    *,
    profile: str | None = None,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    plant: _CampaignPlant = None,
    noise: bool | Mapping[str, float] | None = None,
    law: str | None = None,
) -> list[dict[str, Any]]: ...
def run_trials_at(
    waypoints: npt.ArrayLike,
    speed: float,
    u: npt.ArrayLike,
    *,
    seed: int = 0,
    profile: str | None = None,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    plant: _CampaignPlant = None,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
    threads: int | None = None,
) -> dict[str, Any]: ...
def run_point(
    waypoints: npt.ArrayLike,
    speed: float,
    u: npt.ArrayLike,
    *,
    seed: int = 0,
    profile: str | None = None,
    mu: float | tuple[float, float] | None = None,
    vehicle: Vehicle | None = None,
    plant: _CampaignPlant = None,
    noise: bool | Mapping[str, float] | None = None,
    control_rate: float | None = None,
    timeout: float | None = None,
    record_every: int | None = None,
    path_tolerance: float | None = None,
    law: str | None = None,
) -> dict[str, Any]: ...

NUMERICAL_FAILURE_MARGIN: float
MAX_COORDINATE: float

def lane_change(
    offset: float | None = None,
    start: float | None = None,
    length: float | None = None,
    end: float | None = None,
    spacing: float | None = None,
) -> _FloatArray: ...
def straight(length: float | None = None, spacing: float | None = None) -> _FloatArray: ...

# The gateway's supervisor (estop.gateway).

@final
class Supervisor:
    def __new__(cls, config: str) -> Supervisor: ...
    def handle_frame(
        self,
        t: float,
        bus: str,
        id: int,
        data: bytes,
        extended: bool = False,
        remote: bool = False,
    ) -> None: ...
    def handle_tick(self, t: float) -> None: ...
    def handle_local_trigger(self, t: float, trigger: str) -> None: ...
    def deliver_plan(self, t: float, id: int) -> _FloatArray | None: ...
    def poll_output(self) -> tuple[Any, ...] | None: ...
    def poll_timeout(self) -> float: ...
    @property
    def control_period(self) -> float: ...
    @property
    def command_timeout(self) -> float: ...
    @property
    def state(self) -> str: ...
    @property
    def cause(self) -> str: ...
    @property
    def armed(self) -> bool: ...
    @property
    def plan_source(self) -> str: ...
    @property
    def speed(self) -> float | None: ...
    @property
    def safe_path(self) -> _FloatArray | None: ...
    @property
    def command(self) -> dict[str, float]: ...

# The gateway's CAN codec (estop_supervisor::codec).
CAN_MESSAGES: tuple[dict[str, Any], ...]

def encode_message(
    name: str, values: Mapping[str, float | None], *, argument: str = "values"
) -> bytes: ...
def decode_message(name: str, data: bytes) -> dict[str, Any]: ...
def decode_frame(
    id: int, data: bytes, extended: bool = False, remote: bool = False
) -> tuple[str, dict[str, Any]] | None: ...
def safe_path_to_world(
    points: npt.ArrayLike, x: float, y: float, heading: float
) -> _FloatArray: ...

@final
class SafePathAssembler:
    def __new__(cls) -> SafePathAssembler: ...
    def feed(
        self, id: int, data: bytes, extended: bool = False, remote: bool = False
    ) -> tuple[int, int, _FloatArray] | None: ...
