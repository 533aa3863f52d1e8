//! Path-tracking and longitudinal control (sections 2.2, 3.1 and 3.3).
//!
//! This module defines the controller's inputs and outputs, shared by the simulator, the gateway
//! and the Python bindings: a [`Measurement`] goes in at each step, a [`Command`] comes out of
//! [`Controller::step`]. One submodule per concept:
//!
//! * [`path_model`]: the error model of eq. (5)-(10) and Table 2;
//! * [`riccati`]: the continuous algebraic Riccati equation (matrix sign function + Newton);
//! * [`lqr`]: the LQR of eq. (15) on the steering input, with the default weights;
//! * [`discrete_riccati`]: the discrete Riccati equation (doubling) for the larger models;
//! * [`lag_model`]: eq. (5)-(10) augmented with the steering actuator, its steady state;
//! * [`lag_lqr`]: the LQR on the lag-augmented model, commanding the steering rate;
//! * [`law`]: which law the controller runs;
//! * `tracking_law` (private): the laws as the controller runs them, each with its own state;
//! * [`mpc`]: the unified model-predictive law (its QP solver, prediction model and tables);
//! * [`steering_identification`]: the steering actuator's lag identified during the stop;
//! * [`gain_schedule`]: K over a speed grid, cubic Hermite interpolation with exact slopes;
//! * [`reference`]: closest point, heading and curvature on the spline (eq. 16-17), error states;
//! * [`feedforward`]: the steady-state steering of eq. (18)-(19) in curvature;
//! * [`steering`]: angle and rate limits, steering-wheel angle;
//! * [`longitudinal`]: eq. (12) feed-forward + PID to brake torque;
//! * [`straight_stop`]: the jerk-limited straight stop of every fallback;
//! * [`tracking_loss`]: when tracking counts as lost, and the stop then ends straight;
//! * [`status`]: what the controller did at a step, and why a measurement was rejected;
//! * [`controller`]: the per-step controller, a pipeline of the above.

pub mod controller;
pub mod discrete_riccati;
pub mod feedforward;
pub mod gain_schedule;
pub mod lag_lqr;
pub mod lag_model;
pub mod law;
pub mod longitudinal;
pub mod lqr;
pub mod mpc;
pub mod path_model;
pub mod reference;
pub mod riccati;
pub mod status;
pub mod steering;
pub mod steering_identification;
pub mod straight_stop;
mod tracking_law;
pub mod tracking_loss;

#[cfg(test)]
mod closed_loop_check;

pub use controller::{Controller, ControllerConfig};
pub use feedforward::{steering_feedforward, steering_feedforward_checked};
pub use gain_schedule::{GainSchedule, default_speeds};
pub use lag_lqr::{LagLqrSchedule, LagLqrWeights, lag_lqr_gain};
pub use lag_model::{LagModel, SteeringActuatorModel};
pub use law::Law;
pub use longitudinal::{
    LongitudinalCommand, LongitudinalConfig, LongitudinalController, SpeedPidGains,
};
pub use lqr::{Gain, LqrDesign, LqrWeights, lqr_design, lqr_gain};
pub use mpc::{MpcSettings, MpcTables, MpcWeights, SolveFailure};
pub use path_model::{PathModel, path_model};
pub use reference::{
    ErrorStates, PathPoint, ReferenceConfig, ReferenceTracker, error_states, path_point,
};
pub use riccati::{CareSolution, solve_care};
pub use status::{Fault, Status};
pub use steering::{SteeringLimiter, SteeringLimits, steering_wheel_angle};
pub use straight_stop::{StraightStop, StraightStopSettings};
pub use tracking_loss::{LossCause, TrackingLossMonitor, TrackingLossSettings};

use crate::planning::Point;

/// What the controller is told at each step (world frame, SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Position of the centre of gravity, m (from the INS).
    pub position: Point,
    /// Heading ψ, rad, counter-clockwise from +x.
    pub heading: f64,
    /// Yaw rate ψ̇, rad/s, positive counter-clockwise.
    pub yaw_rate: f64,
    /// Longitudinal speed v_x, m/s (≥ 0 during a stop).
    pub speed: f64,
    /// Measured road-wheel steering angle δ, rad, positive left.
    pub steering_angle: f64,
}

/// Tracking state behind a command: the reference on the trajectory and the error states of
/// the path-tracking model (eq. 5-6 and their rates).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tracking {
    /// Trajectory time of the closest point, s.
    pub reference_time: f64,
    /// Closest point on the trajectory, m.
    pub reference_position: Point,
    /// Reference heading ψ_des, rad (eq. 16 as atan2).
    pub reference_heading: f64,
    /// Signed path curvature κ at the closest point, 1/m (eq. 17 as 1/R).
    pub reference_curvature: f64,
    /// Planned speed at the closest point, m/s.
    pub reference_speed: f64,
    /// Lateral error e₁, m, positive when the vehicle is left of the path.
    pub e1: f64,
    /// ė₁, m/s.
    pub e1_rate: f64,
    /// Heading error e₂ = ψ − ψ_des wrapped to (−π, π], rad.
    pub e2: f64,
    /// ė₂, rad/s.
    pub e2_rate: f64,
    /// Feed-forward steering δ_ff of eq. (18-19), rad.
    pub feedforward: f64,
    /// Estimated lateral velocity v_y, m/s.
    pub lateral_velocity: f64,
}

/// What the controller asks of the actuators.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Road-wheel steering angle δ, rad, positive left, after angle and rate limits.
    pub steering_angle: f64,
    /// Steering-wheel angle δ · steering ratio, rad (what the DBW steering module takes).
    pub steering_wheel_angle: f64,
    /// Total wheel torque of eq. (12), N·m; negative when braking.
    pub wheel_torque: f64,
    /// Brake torque, N·m, ≥ 0 (the braking part of the wheel torque).
    pub brake_torque: f64,
    /// Throttle, 0 to 1; zero during a stop.
    pub throttle: f64,
    /// The tracking state the command was computed from.
    pub tracking: Tracking,
    /// What the controller did: normal tracking, standstill, or a safe fallback and why.
    pub status: Status,
}
