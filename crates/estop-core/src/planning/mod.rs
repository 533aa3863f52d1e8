//! Planning: the stopping trajectory and its velocity profile.
//!
//! * [`waypoints`]: validated waypoint chains and their chord distances;
//! * [`timing`]: eq. (11) constant acceleration, eq. (14) arrival times, and piecewise-constant
//!   braking profiles in distance;
//! * [`polynomial`]: the quintic segment basis and its jerk Hessian;
//! * [`trajectory`]: the piecewise-polynomial 2-D trajectory and everything evaluated on it;
//! * [`min_jerk`]: the minimum-jerk QP of eq. (13), solved directly or with clarabel;
//! * [`cubic`]: the natural cubic spline the paper compares against;
//! * [`friction`]: the friction circle of eq. (20) applied to a plan;
//! * [`stop`]: `plan_stop`, the constant and friction-aware stop plans of section 4.2;
//! * [`friction_replan`]: when and how a stop plans again for a slipperier road.

pub mod bound;
pub mod cubic;
pub mod friction;
pub mod friction_replan;
pub mod min_jerk;
pub mod optimal;
pub mod path_curve;
pub mod polynomial;
pub mod stop;
pub mod timing;
pub mod trajectory;
pub mod verdict;
pub mod waypoints;

pub use bound::{UtilizationBound, max_entry_speed, utilization_bound, utilization_bound_on};
pub use cubic::cubic_spline;
pub use friction::{AxleUtilization, DEFAULT_MU, FrictionInterval, FrictionReport};
pub use friction_replan::{FrictionReplan, replan_for_friction};
pub use min_jerk::{BoundaryConditions, Solver, min_jerk, min_jerk_with};
pub use optimal::{OptimalDetails, OptimalSettings};
pub use path_curve::{CurvePoint, PathCurve};
pub use stop::{
    FallbackReason, FrictionAwareDetails, FrictionAwareOutcome, Profile, StopOptions, StopPlan,
    plan_stop,
};
pub use timing::{BrakingPhase, SpeedProfile, arrival_times, constant_acceleration};
pub use trajectory::{Segment, Trajectory, TrajectoryState};
pub use verdict::{DEFAULT_MARGIN, SteeringDemand, Verdict};
pub use waypoints::{Point, Waypoints, path_ahead};

/// Largest speed any planner accepts, m/s (360 km/h): anything above is a units error.
pub const MAX_SPEED: f64 = 100.0;
