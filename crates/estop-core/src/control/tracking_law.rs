//! The path-tracking law the [`super::Controller`] runs (`ControllerConfig::law`), each law a
//! variant carrying its own state, so that a law's state cannot exist without its law:
//!
//! * [`TrackingLaw::Lqr`]: δ = −K(v) x + δ_ff(v, κ, k₃) (eq. 15, 18-19) with K from the
//!   controller's gain schedule; braking by eq. (12). Its gains are the schedule the controller
//!   was given, so the variant has no state of its own;
//! * [`TrackingLaw::LagLqr`]: the lag-augmented gains ([`super::lag_lqr`]) and the last
//!   steady-state command; the command's rate, integrated; braking by eq. (12);
//! * [`TrackingLaw::Mpc`]: the model-predictive law ([`super::mpc`]: its tables, workspace and
//!   plan in force) with the feedback law it falls back to, that law's state included: one
//!   solve every `mpc.period`, the plan in force in between, steering rate and deceleration
//!   from one problem. A step whose solve failed takes the fallback law's steering and
//!   eq. (12)'s braking; below `mpc.min_speed` the fallback law and eq. (12) finish the stop.
//!
//! A law maps a step's observation ([`LawInput`]) to the steering it asks for before the
//! limits and to how the stop brakes ([`Steer`]); the controller applies eq. (12) and the
//! limits. Below `steering_hold_speed` the feedback laws hold the steering.

use nalgebra::Vector4;

use super::Measurement;
use super::feedforward::steering_feedforward;
use super::gain_schedule::GainSchedule;
use super::lag_lqr::{LagLqrSchedule, LagLqrWeights};
use super::lag_model::{SteeringActuatorModel, Vector6, steady_state_vector};
use super::law::Law;
use super::mpc::{Mpc, MpcInput, MpcPlan, MpcSettings, MpcTables, SolveFailure};
use super::reference::{ErrorStates, PathPoint, path_point};
use crate::error::Result;
use crate::planning::{Point, Trajectory};
use crate::vehicle::Vehicle;

/// What building a law takes (the controller's settings for it).
#[derive(Debug, Clone, Copy)]
pub(super) struct LawDesign<'a> {
    /// The law.
    pub law: Law,
    /// The vehicle the law is designed for.
    pub vehicle: &'a Vehicle,
    /// Road friction the MPC plans with.
    pub mu: f64,
    /// The steering actuator the lag-aware laws assume.
    pub actuator: &'a SteeringActuatorModel,
    /// Weights of the lag-augmented LQR.
    pub lag_lqr: &'a LagLqrWeights,
    /// Settings of the MPC (its fallback law among them).
    pub mpc: MpcSettings,
}

/// What a law is told at a step: the observation and what the controller knows.
#[derive(Debug, Clone, Copy)]
pub(super) struct LawInput<'a> {
    /// Time of the step, s.
    pub now: f64,
    /// Step length (clamped to `max_step`), s.
    pub dt: f64,
    pub vehicle: &'a Vehicle,
    /// The LQR's gains K(v).
    pub schedule: &'a GainSchedule,
    pub trajectory: &'a Trajectory,
    /// Curvature limit of the closest-point search, 1/m.
    pub max_curvature: f64,
    /// Measured speed, ≥ 0, m/s.
    pub speed: f64,
    /// The closest point.
    pub point: &'a PathPoint,
    /// The error states there.
    pub errors: &'a ErrorStates,
    /// Measured road-wheel angle δ, rad.
    pub measured_steering: f64,
    /// The command last sent (the measured angle before the first), rad.
    pub held: f64,
    /// Below `steering_hold_speed`: the feedback laws hold `held`.
    pub hold: bool,
}

/// What a law asks for at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Steer {
    /// Road-wheel angle before the angle and rate limits, rad.
    pub desired: f64,
    /// Its feed-forward part (reported in [`super::Tracking::feedforward`]), rad.
    pub feedforward: f64,
    /// How the stop brakes.
    pub braking: Braking,
}

/// How a step brakes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Braking {
    /// Eq. (12) on the planned speed and acceleration at the closest point.
    Plan,
    /// The model-predictive law brakes (eq. (12)'s integral held at zero, so that it takes
    /// over cleanly): at its deceleration, m/s², or, its solve having failed, by eq. (12).
    Predictive(std::result::Result<f64, SolveFailure>),
}

/// The path-tracking law with its state (see the module documentation).
#[derive(Debug, Clone)]
pub(super) enum TrackingLaw {
    Lqr,
    /// Boxed, as the MPC: its 32 gains would make every law as large.
    LagLqr(Box<LagLqrLaw>),
    /// Boxed: its tables and workspace.
    Mpc(Box<MpcLaw>),
}

/// The law an MPC falls back to: a feedback law with its own state.
#[derive(Debug, Clone)]
pub(super) enum Feedback {
    Lqr,
    LagLqr(Box<LagLqrLaw>),
}

/// The lag-augmented LQR on the steering rate.
#[derive(Debug, Clone)]
pub(super) struct LagLqrLaw {
    gains: LagLqrSchedule,
    /// The steady-state command of the last step (None after a replan).
    steady: Option<f64>,
}

/// The model-predictive law and the feedback law it falls back to.
#[derive(Debug, Clone)]
pub(super) struct MpcLaw {
    mpc: Mpc,
    fallback: Feedback,
}

impl TrackingLaw {
    /// Builds `design.law`; the MPC uses `tables` when given (else builds its own), the other
    /// laws ignore them.
    pub(super) fn new(design: &LawDesign<'_>, tables: Option<MpcTables>) -> Result<Self> {
        Ok(match design.law {
            Law::Lqr => TrackingLaw::Lqr,
            Law::LagLqr => TrackingLaw::LagLqr(Box::new(LagLqrLaw::new(design)?)),
            Law::Mpc => {
                let fallback = match design.mpc.fallback {
                    Law::LagLqr => Feedback::LagLqr(Box::new(LagLqrLaw::new(design)?)),
                    _ => Feedback::Lqr,
                };
                let (vehicle, mu, actuator) = (design.vehicle, design.mu, design.actuator);
                let mpc = match tables {
                    Some(t) => Mpc::with_tables(design.mpc, vehicle, mu, actuator, t)?,
                    None => Mpc::new(design.mpc, vehicle, mu, actuator)?,
                };
                TrackingLaw::Mpc(Box::new(MpcLaw { mpc, fallback }))
            }
        })
    }

    /// The steering and braking the law asks for at this step.
    pub(super) fn step(&mut self, input: &LawInput<'_>) -> Steer {
        match self {
            TrackingLaw::Lqr => lqr(input),
            TrackingLaw::LagLqr(law) => law.steer(input),
            TrackingLaw::Mpc(law) => law.step(input),
        }
    }

    /// Tells the law what was commanded at `now` after the limits: the road-wheel angle
    /// (`measured_steering` measured then) and the deceleration, m/s².
    pub(super) fn record(
        &mut self,
        now: f64,
        steering: f64,
        measured_steering: f64,
        deceleration: f64,
    ) {
        if let TrackingLaw::Mpc(law) = self {
            law.mpc
                .record(now, steering, measured_steering, deceleration);
        }
    }

    /// A new plan is followed from now on.
    pub(super) fn replan(&mut self) {
        match self {
            TrackingLaw::Lqr => {}
            TrackingLaw::LagLqr(law) => law.replan(),
            TrackingLaw::Mpc(law) => {
                law.mpc.replan();
                law.fallback.replan();
            }
        }
    }

    /// The model-predictive law and its fallback ([`TrackingLaw::Mpc`] only).
    pub(super) fn mpc(&self) -> Option<&MpcLaw> {
        match self {
            TrackingLaw::Mpc(law) => Some(law),
            _ => None,
        }
    }

    /// As [`TrackingLaw::mpc`], mutable.
    pub(super) fn mpc_mut(&mut self) -> Option<&mut MpcLaw> {
        match self {
            TrackingLaw::Mpc(law) => Some(law),
            _ => None,
        }
    }
}

impl Feedback {
    fn steer(&mut self, input: &LawInput<'_>) -> Steer {
        match self {
            Feedback::Lqr => lqr(input),
            Feedback::LagLqr(law) => law.steer(input),
        }
    }

    fn replan(&mut self) {
        if let Feedback::LagLqr(law) = self {
            law.replan();
        }
    }
}

/// Eq. (15) feedback plus eq. (18-19) feed-forward; braking by eq. (12).
fn lqr(i: &LawInput<'_>) -> Steer {
    let e = i.errors;
    let x = Vector4::new(e.e1, e.e1_rate, e.e2, e.e2_rate);
    let gain = i.schedule.gain(i.speed);
    let feedforward = steering_feedforward(i.vehicle, i.speed, i.point.curvature, gain.z);
    let desired = if i.hold {
        i.held
    } else {
        -(gain * x).x + feedforward
    };
    Steer {
        desired,
        feedforward,
        braking: Braking::Plan,
    }
}

impl LagLqrLaw {
    fn new(design: &LawDesign<'_>) -> Result<Self> {
        let gains = LagLqrSchedule::new(design.vehicle, design.actuator, design.lag_lqr)?;
        Ok(LagLqrLaw {
            gains,
            steady: None,
        })
    }

    /// Eq. (15) on the lag-augmented model: the command's rate, integrated, with the motion
    /// of the steady-state command fed forward; braking by eq. (12).
    fn steer(&mut self, i: &LawInput<'_>) -> Steer {
        let e = i.errors;
        let x = Vector6::from_column_slice(&[
            e.e1,
            e.e1_rate,
            e.e2,
            e.e2_rate,
            i.measured_steering,
            i.held,
        ]);
        // The command leads the actual angle by the actuator's lag: its steady state is the
        // curvature's one lag ahead.
        let lead = self.gains.actuator().lumped_lag();
        let ahead = path_point(
            i.trajectory,
            i.point.time + lead,
            i.max_curvature,
            i.point.tangent,
        );
        let steady = steady_state_vector(i.vehicle, i.speed, i.point.curvature, ahead.curvature);
        // The steady-state command's own motion is fed forward.
        let command = steady.get(5).copied().unwrap_or(0.0);
        let moved = self.steady.map_or(0.0, |previous| command - previous);
        self.steady = Some(command);
        let desired = if i.hold {
            i.held
        } else {
            i.held + moved + self.gains.rate(i.speed, &x, &steady) * i.dt
        };
        Steer {
            desired,
            feedforward: command,
            braking: Braking::Plan,
        }
    }

    fn replan(&mut self) {
        self.steady = None;
    }
}

impl MpcLaw {
    /// The model-predictive law's state.
    pub(super) fn mpc(&self) -> &Mpc {
        &self.mpc
    }

    /// The MPC's steering and deceleration at or above `mpc.min_speed` (the fallback law's
    /// steering when the solve failed), the fallback law below.
    fn step(&mut self, i: &LawInput<'_>) -> Steer {
        if i.speed < self.mpc.settings().min_speed {
            return self.fallback.steer(i);
        }
        match self.plan(i) {
            Ok(plan) => Steer {
                desired: plan.command_at(i.now),
                feedforward: 0.0,
                braking: Braking::Predictive(Ok(plan.deceleration)),
            },
            Err(failure) => Steer {
                braking: Braking::Predictive(Err(failure)),
                ..self.fallback.steer(i)
            },
        }
    }

    /// The plan for this step: a new solve when one is due, else the plan in force.
    fn plan(&mut self, i: &LawInput<'_>) -> std::result::Result<MpcPlan, SolveFailure> {
        if !self.mpc.due(i.now)
            && let Some(plan) = self.mpc.plan()
        {
            return Ok(*plan);
        }
        let e = i.errors;
        let input = MpcInput {
            now: i.now,
            errors: [e.e1, e.e1_rate, e.e2, e.e2_rate],
            steering: i.measured_steering,
            command: i.held,
            speed: i.speed,
            reference_time: i.point.time,
        };
        let mut plan = self
            .mpc
            .solve(&input, i.trajectory, i.max_curvature, i.point.tangent)?;
        // The command sent now already moves by the rate over the step just ended, as the
        // rate limiter counts it (the other laws do the same).
        plan.command = i.held + plan.rate * i.dt;
        self.mpc.set_plan(plan);
        Ok(plan)
    }

    /// One solve at the start of `trajectory` from `measurement` taken as on the plan (zero
    /// path errors, its speed and road-wheel angle), kept as the first step's warm start (see
    /// [`Mpc::prepare`]). False for a measurement that is not finite or below `mpc.min_speed`,
    /// and for a solve that failed.
    pub(super) fn prepare(
        &mut self,
        trajectory: &Trajectory,
        max_curvature: f64,
        measurement: &Measurement,
    ) -> bool {
        let finite = measurement.speed.is_finite() && measurement.steering_angle.is_finite();
        if !finite || measurement.speed < self.mpc.settings().min_speed {
            return false;
        }
        let start = trajectory.start_time();
        let point = path_point(trajectory, start, max_curvature, Point::new(1.0, 0.0));
        let input = MpcInput {
            now: start,
            errors: [0.0; 4],
            steering: measurement.steering_angle,
            command: measurement.steering_angle,
            speed: measurement.speed,
            reference_time: start,
        };
        self.mpc
            .prepare(&input, trajectory, max_curvature, point.tangent)
    }
}
