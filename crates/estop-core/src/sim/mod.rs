//! Closed-loop simulation of an e-stop (section 4): the vehicle plant, its actuators and sensors,
//! and the Monte Carlo parameter draws of Table 3.
//!
//! * [`tire`]: slip angles (eq. 1-2), the linear tyre and the saturating Fiala tyre (eq. 20).
//! * [`plant`]: the dynamic bicycle model (eq. 1-4), tangent-frame mechanization, brakes, load
//!   transfer, the low-speed hand-over and the stop condition.
//! * [`actuator`]: delayed, rate-limited first-order lags for steering and wheel torque.
//! * [`sensors`]: seeded measurement noise (section 4.3).
//! * [`parameters`]: the true plant's parameters and the Table 3 draws.
//! * [`draws`]: what else a trial draws: the realistic plant (tyre, road, brakes, actuators,
//!   sensors, entry speed, trigger point).
//! * [`inputs`]: a trial as a function of independent standard normals (the input space of
//!   rare-event estimation) and the limit-state margin of a run.
//! * [`closed_loop`]: one e-stop, planned and tracked by the controller until the plant stops.
//! * [`monte_carlo`]: section 4.3's campaign over Table 3 plants, parallel and deterministic,
//!   keeping the worst and a uniform sample of the traces.
//! * [`schema`]: the trace columns, per-trial fields and status codes, with units.

pub mod actuator;
pub mod closed_loop;
pub mod draws;
pub mod inputs;
pub mod monte_carlo;
pub mod parameters;
pub mod plant;
pub mod schema;
pub mod sensors;
pub mod tire;

pub use actuator::ActuatorSettings;
pub use closed_loop::{ClosedLoop, LoopSettings, Sample, StopKind, StopLoop, Summary, Trace};
pub use draws::{Draws, Interval, Realistic, TrialDraw};
pub use inputs::{Input, InputSpace, PointResult, Transform, margin};
pub use monte_carlo::{MonteCarlo, Selection, TrialResult};
pub use parameters::{Gaussian, Integration, PlantParameters, Stream, Table3, trial_rng};
pub use plant::{AxleForces, Plant, PlantInput, PlantState, TireForces};
pub use sensors::{SensorNoise, Sensors};
pub use tire::TireModel;
