"""estop: an intelligent emergency stop for autonomous ground vehicles.

When the autonomy computer fails, estop brings the vehicle to a smooth, controlled stop along a
known-safe path: a minimum-jerk trajectory (eq. 13 of the specification paper) with a constant or
friction-aware braking profile, tracked by an LQR path controller.

Quick start::

    import estop

    waypoints = estop.scenarios.lane_change()
    plan = estop.plan_stop(waypoints, 15.0, profile="friction_aware")
    print(plan.peak_friction_utilization)

    result = estop.simulate(waypoints, 15.0, noise=False)   # closed loop, section 4.1
    print(result.max_lateral_error, result.stop_error)
    mc = estop.monte_carlo(waypoints, 15.0, trials=1000, seed=1)   # section 4.3
    print(mc.max_lateral_error.max(), mc.violations)
    real = estop.monte_carlo(waypoints, 15.0, trials=10_000, plant="realistic")
    print(real.failure_probability(), real.quantiles()["max_lateral_error"]["p99"])
    rare = estop.failure_probability(waypoints, 15.0, method="subset")   # rare events
    print(rare.probability, rare.cov, rare.simulations)

Units are SI throughout; angles are radians, counter-clockwise positive.
"""

from estop import scenarios, tails
from estop._core import (
    DEFAULTS,
    GRAVITY,
    AxleForces,
    ControlCommand,
    ControlError,
    Controller,
    EstimationError,
    EstopError,
    FrictionAwareDetails,
    FrictionEstimator,
    GainSchedule,
    LateralVelocityFilter,
    Plan,
    PlanningError,
    Plant,
    PlantSettings,
    PlantState,
    RealisticPlant,
    Sensors,
    SimulationError,
    SolverError,
    TireForces,
    Trajectory,
    TrajectorySample,
    Vehicle,
    VehicleError,
    __version__,
    arrival_times,
    axle_utilization,
    constant_acceleration,
    cubic_spline,
    default_lqr_weights,
    lag_lqr_gain,
    loaded_axle_utilization,
    lqr_gain,
    max_entry_speed,
    min_jerk,
    path_model,
    plan_stop,
    sample_plant_parameters,
    static_axle_utilization,
    steering_feedforward,
    utilization_bound,
)
from estop.reliability import (
    FailureProbability,
    WorstCase,
    campaign_inputs,
    failure_probability,
    run_trial_at,
    simulate_at,
    worst_case,
)
from estop.simulation import (
    MonteCarloResult,
    SimResult,
    monte_carlo,
    simulate,
    trial_chunks,
)

__all__ = [
    "DEFAULTS",
    "GRAVITY",
    "AxleForces",
    "ControlCommand",
    "ControlError",
    "Controller",
    "EstimationError",
    "EstopError",
    "FailureProbability",
    "FrictionAwareDetails",
    "FrictionEstimator",
    "GainSchedule",
    "LateralVelocityFilter",
    "MonteCarloResult",
    "Plan",
    "PlanningError",
    "Plant",
    "PlantSettings",
    "PlantState",
    "RealisticPlant",
    "Sensors",
    "SimResult",
    "SimulationError",
    "SolverError",
    "TireForces",
    "Trajectory",
    "TrajectorySample",
    "Vehicle",
    "VehicleError",
    "WorstCase",
    "__version__",
    "arrival_times",
    "axle_utilization",
    "campaign_inputs",
    "constant_acceleration",
    "cubic_spline",
    "default_lqr_weights",
    "failure_probability",
    "lag_lqr_gain",
    "loaded_axle_utilization",
    "lqr_gain",
    "max_entry_speed",
    "min_jerk",
    "monte_carlo",
    "path_model",
    "plan_stop",
    "run_trial_at",
    "sample_plant_parameters",
    "scenarios",
    "simulate",
    "simulate_at",
    "static_axle_utilization",
    "steering_feedforward",
    "tails",
    "trial_chunks",
    "utilization_bound",
    "worst_case",
]
