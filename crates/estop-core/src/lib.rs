//! # estop-core
//!
//! The pure core of estop, an intelligent emergency stop for autonomous ground vehicles: vehicle
//! models, the minimum-jerk stopping trajectory, friction-aware velocity planning, path-tracking
//! control, state estimation and closed-loop simulation.
//!
//! Nothing in this crate reads a clock or touches a socket: time is always an argument, so the
//! same code runs in the simulator, in the CAN gateway and under property tests. The only
//! parallelism is the Monte Carlo's ([`sim::monte_carlo`]), on rayon's pool, with results that do
//! not depend on it. Equation numbers in the documentation refer to the specification paper,
//! "Design and testing of a low-cost intelligent emergency stop system for autonomous ground
//! vehicles".
//!
//! Conventions: SI units; world frame x, y in metres; heading counter-clockwise from +x;
//! steering angle is the road-wheel angle, positive to the left.

pub mod angle;
pub mod control;
pub mod error;
pub mod estimation;
pub mod planning;
pub mod scenario;
pub mod sim;
pub mod vehicle;

pub use error::{Domain, Error, Result};
pub use vehicle::{SingleTrack, Vehicle};

/// Standard gravity (m/s²).
pub const GRAVITY: f64 = 9.806_65;
