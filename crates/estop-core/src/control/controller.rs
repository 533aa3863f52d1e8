//! The path-tracking controller: one step maps a [`Measurement`] at time `now` to a
//! [`Command`] (sections 2.2, 3.1 and 3.3). [`Controller::step`] is a pipeline:
//!
//! 1. **admission**: the time and the measurement are checked (see *Safe behaviour* below);
//! 2. **reference**: the lateral-velocity Kalman filter ([`crate::estimation`]) predicts over
//!    the step with the measured road-wheel angle and speed and updates with the yaw and yaw
//!    rate; the closest point on the trajectory ([`super::reference`]) and the error states
//!    x = [e₁, ė₁, e₂, ė₂] follow from the filtered yaw, yaw rate and v_y;
//! 3. **tracking-loss guard** ([`super::tracking_loss`]): once tracking is lost, the rest of
//!    the stop is the lost-tracking stop (below) and steps 4 to 6 no longer run;
//! 4. **law** (`ControllerConfig::law`, each law with its own state in the private
//!    `tracking_law` module): the LQR (eq. 15, 18-19), the lag-augmented LQR or the
//!    model-predictive law asks for a steering angle and says how the stop brakes (after a
//!    failed solve the MPC's fallback law steers, with [`Status::SolverFallback`]);
//! 5. **longitudinal**: eq. (12) on the planned speed and acceleration at the closest point
//!    ([`super::longitudinal`]), or the model-predictive law's deceleration; at the end of the
//!    plan, the brake held at standstill;
//! 6. **limits**: the steering limited in angle and rate ([`super::steering`]) and converted
//!    to the steering-wheel angle (below `steering_hold_speed` the feedback laws hold it: at
//!    standstill it moves nothing but the tyres); zero throttle; a non-finite value falls
//!    back (below).
//!
//! `step` reads no clock (time is the argument, seconds since the trigger — the trajectory's
//! t = 0), works on fixed-size matrices only, never allocates and never panics.
//!
//! # Safe behaviour
//!
//! A measurement with a non-finite or absurd field (position beyond 10⁷ m, |yaw rate| above
//! `max_yaw_rate`, speed below −1 m/s or above 100 m/s, |steering angle| above 1.5 δ_max), or a
//! time that is not finite or runs backwards, never reaches the control law. The command
//! instead comes from estop's one straight-stop law ([`super::straight_stop`]): the last
//! steering angle held, the deceleration moving at the jerk limit from the one last commanded
//! to `fallback.deceleration` (or the plan's deceleration at the last reference, if harder),
//! zero throttle, and [`Command::status`] says [`Status::Fallback`] with the [`Fault`]. The
//! brake never steps at the switch. The next valid measurement resumes normal control. Should
//! any computed command value be non-finite (not expected for validated inputs), the same
//! fallback is returned with [`Fault::Numerical`].
//!
//! # A stop always ends at standstill
//!
//! Whatever the lateral law does, the stop ends at rest. A [`TrackingLossMonitor`] watches
//! every tracked step ([`super::tracking_loss`]): |e₁| above `max_lateral_error` for longer
//! than a debounce, a closest point that no longer advances while the vehicle moves, or a
//! vehicle still moving well after the plan's end. Any of these latches the *lost-tracking
//! stop* for the rest of the stop (a replan does not undo it): the straight stop continuing
//! from the deceleration being commanded, to the fallback deceleration or the plan's if
//! harder, with the steering held but bounded by the friction circle at the current speed
//! (moving to that bound at the rate limit), and [`Status::TrackingLost`] naming the symptom.
//! The estimator and the closest point keep running so the tracking state stays reported.
//!
//! # Brake efficiency
//!
//! The controller's feed-forward and its fallback convert deceleration to brake torque with the
//! brake efficiency of the vehicle it is given ([`Vehicle::brake_torque_for`]: 0.85 for
//! [`Vehicle::mkz`], 1.0 for the paper's design vehicle [`Vehicle::paper`]); the simulated
//! plant applies its own true vehicle's.

use super::gain_schedule::GainSchedule;
use super::lag_lqr::LagLqrWeights;
use super::lag_model::SteeringActuatorModel;
use super::law::Law;
use super::longitudinal::{LongitudinalConfig, LongitudinalController};
use super::mpc::{Mpc, MpcPlan, MpcSettings, MpcTables};
use super::reference::{ErrorStates, PathPoint, ReferenceConfig, ReferenceTracker, error_states};
use super::status::{Fault, Status};
use super::steering::{SteeringLimiter, SteeringLimits, steering_wheel_angle};
use super::straight_stop::{StraightStop, StraightStopSettings};
use super::tracking_law::{Braking, LawDesign, LawInput, TrackingLaw};
use super::tracking_loss::{
    LossCause, TrackingLossMonitor, TrackingLossSettings, TrackingSample, friction_limited_steering,
};
use super::{Command, Measurement, Tracking};
use crate::error::{Domain, Error, Result, positive};
use crate::estimation::{KalmanConfig, LateralVelocityFilter};
use crate::planning::{MAX_SPEED, Point, Trajectory};
use crate::vehicle::Vehicle;

/// Largest plausible |coordinate| of a position, m.
const MAX_COORDINATE: f64 = 1e7;
/// Lowest plausible speed (a little rolling back), m/s.
const MIN_SPEED: f64 = -1.0;
/// Times earlier than the last step by more than this count as running backwards, s.
const TIME_TOLERANCE: f64 = 1e-9;
/// Share of the friction circle's lateral room (beside the braking) that the steering held by
/// the lost-tracking stop may use.
const LOST_TRACKING_FRICTION_SHARE: f64 = 0.8;

/// What a step knows before the law runs: the estimate, the closest point and the errors.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Observation {
    /// Measured speed, ≥ 0, m/s.
    speed: f64,
    point: PathPoint,
    errors: ErrorStates,
    lateral_velocity: f64,
    /// Tracking or estimator fault.
    status: Status,
}

impl Observation {
    fn tracking(&self, feedforward: f64) -> Tracking {
        let (point, errors) = (&self.point, &self.errors);
        Tracking {
            reference_time: point.time,
            reference_position: point.position,
            reference_heading: point.heading,
            reference_curvature: point.curvature,
            reference_speed: point.speed,
            e1: errors.e1,
            e1_rate: errors.e1_rate,
            e2: errors.e2,
            e2_rate: errors.e2_rate,
            feedforward,
            lateral_velocity: self.lateral_velocity,
        }
    }
}

/// Who commands the stop: the law, or the straight stop and why.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// The law follows the plan.
    Tracking,
    /// A measurement (or a computed value) was rejected: the straight stop until a valid
    /// measurement arrives.
    Rejected(StraightStop),
    /// Tracking was lost: the straight stop for the rest of the stop.
    Lost(LossCause, StraightStop),
}

/// Settings of the [`Controller`]; `Default` gives the MKZ values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// Closest-point search (default: [`ReferenceConfig::default`], the MKZ's curvature limit).
    pub reference: ReferenceConfig,
    /// Eq. (12) gains and brake limits (default: [`LongitudinalConfig::mkz`]).
    pub longitudinal: LongitudinalConfig,
    /// The lateral-velocity filter (default: [`KalmanConfig::mkz`], the paper's sensor noise).
    pub estimator: KalmanConfig,
    /// Below this speed the steering is held, m/s. Default 0.2 m/s.
    pub steering_hold_speed: f64,
    /// The straight stop of the safe fallback (default [`StraightStopSettings::default`]:
    /// 3 m/s² at 6 m/s³); its target is the plan's deceleration when that is harder.
    pub fallback: StraightStopSettings,
    /// Longest step used for integration and rate limits, s. Default 0.1 s: after a longer
    /// gap the steering moves at most 0.1 s worth of rate.
    pub max_step: f64,
    /// Largest plausible |yaw rate|, rad/s. Default 3 rad/s (a car at the friction limit
    /// stays below ≈ 1.5 rad/s).
    pub max_yaw_rate: f64,
    /// |e₁| above which the status reports [`Status::LargeDeviation`], m. Default 2 m.
    pub max_lateral_error: f64,
    /// Use the filtered yaw and yaw rate in the error states (default true); false uses the
    /// raw measurements (the filter still provides v_y).
    pub use_filtered_heading: bool,
    /// When tracking counts as lost (default [`TrackingLossSettings::default`]).
    pub tracking_loss: TrackingLossSettings,
    /// Road friction μ the controller assumes (the plan's; default 1.0, dry asphalt). Bounds
    /// the steering of the lost-tracking stop.
    pub mu: f64,
    /// The path-tracking law (default [`Law::Lqr`]).
    pub law: Law,
    /// The steering actuator the lag-aware laws assume (default
    /// [`SteeringActuatorModel::dbw`]).
    pub steering_actuator: SteeringActuatorModel,
    /// Weights of [`Law::LagLqr`] (default [`LagLqrWeights::mkz`]).
    pub lag_lqr: LagLqrWeights,
    /// Settings of [`Law::Mpc`] (default [`MpcSettings::mkz`]).
    pub mpc: MpcSettings,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            reference: ReferenceConfig::default(),
            longitudinal: LongitudinalConfig::mkz(),
            estimator: KalmanConfig::mkz(),
            steering_hold_speed: 0.2,
            fallback: StraightStopSettings::default(),
            max_step: 0.1,
            max_yaw_rate: 3.0,
            max_lateral_error: 2.0,
            use_filtered_heading: true,
            tracking_loss: TrackingLossSettings::default(),
            mu: 1.0,
            law: Law::default(),
            steering_actuator: SteeringActuatorModel::dbw(),
            lag_lqr: LagLqrWeights::mkz(),
            mpc: MpcSettings::mkz(),
        }
    }
}

impl ControllerConfig {
    /// The paper's controller: the defaults with the LQR of eq. (15) (and eq. 12's braking).
    /// For reproducing the paper, and for tests written against it.
    pub fn paper() -> Self {
        ControllerConfig {
            law: Law::Lqr,
            ..ControllerConfig::default()
        }
    }

    /// Defaults with the curvature limit and the brake torque limit of `vehicle`.
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        let defaults = Self::default();
        ControllerConfig {
            reference: ReferenceConfig::for_vehicle(vehicle),
            longitudinal: LongitudinalConfig {
                max_brake_torque: vehicle.max_brake_torque,
                standstill_brake_torque: defaults
                    .longitudinal
                    .standstill_brake_torque
                    .min(vehicle.max_brake_torque),
                ..defaults.longitudinal
            },
            ..defaults
        }
    }

    /// Checks every setting (names are the field names).
    pub fn validate(&self) -> Result<()> {
        self.reference.validate()?;
        self.longitudinal.validate()?;
        self.estimator.validate()?;
        let d = Domain::Control;
        crate::error::non_negative(d, "steering_hold_speed", self.steering_hold_speed)?;
        self.fallback.validate([
            "fallback_deceleration",
            "fallback_jerk",
            "fallback_max_deceleration",
            "fallback_speed_gain",
        ])?;
        positive(d, "max_step", self.max_step)?;
        positive(d, "max_yaw_rate", self.max_yaw_rate)?;
        positive(d, "max_lateral_error", self.max_lateral_error)?;
        self.tracking_loss.validate()?;
        self.steering_actuator
            .validate(["steering_time_constant", "steering_delay"])?;
        self.lag_lqr.validate()?;
        self.mpc.validate()?;
        positive(d, "mu", self.mu)?;
        if self.mu > crate::planning::friction::MAX_MU {
            return Err(Error::invalid(
                d,
                "mu",
                format!(
                    "must be at most {}, got {}",
                    crate::planning::friction::MAX_MU,
                    self.mu
                ),
            ));
        }
        Ok(())
    }
}

/// The path-tracking and braking controller (see the module documentation).
#[derive(Debug, Clone)]
pub struct Controller {
    vehicle: Vehicle,
    schedule: GainSchedule,
    trajectory: Trajectory,
    config: ControllerConfig,
    tracker: ReferenceTracker,
    filter: LateralVelocityFilter,
    monitor: TrackingLossMonitor,
    law: TrackingLaw,
    longitudinal: LongitudinalController,
    limiter: SteeringLimiter,
    mode: Mode,
    last_time: Option<f64>,
    last_position: Option<Point>,
    last_command: Command,
}

impl Controller {
    /// A controller for `vehicle` following `trajectory` (t = 0 at the trigger) with the gains
    /// of `schedule` (the LQR's, and the MPC's when it falls back to the LQR). With
    /// [`Law::Mpc`] this builds the MPC's tables (about 1 ms on x86): see
    /// [`Controller::with_mpc_tables`] to build them once.
    pub fn new(
        vehicle: Vehicle,
        schedule: GainSchedule,
        trajectory: Trajectory,
        config: ControllerConfig,
    ) -> Result<Controller> {
        let tables = match config.law {
            Law::Mpc => {
                config.validate()?;
                Some(MpcTables::new(
                    &config.mpc,
                    &vehicle,
                    &config.steering_actuator,
                )?)
            }
            _ => None,
        };
        Self::build(vehicle, schedule, trajectory, config, tables)
    }

    /// As [`Controller::new`] with the MPC's tables built beforehand ([`MpcTables::new`] for
    /// this vehicle and `config`): what a gateway does, so that the trigger only copies the
    /// trajectory. Tables that do not fit `config` are an error (argument `mpc_tables`).
    pub fn with_mpc_tables(
        vehicle: Vehicle,
        schedule: GainSchedule,
        trajectory: Trajectory,
        config: ControllerConfig,
        tables: &MpcTables,
    ) -> Result<Controller> {
        Self::build(vehicle, schedule, trajectory, config, Some(tables.clone()))
    }

    fn build(
        vehicle: Vehicle,
        schedule: GainSchedule,
        trajectory: Trajectory,
        config: ControllerConfig,
        tables: Option<MpcTables>,
    ) -> Result<Controller> {
        vehicle.validate()?;
        config.validate()?;
        if trajectory.segments().is_empty() {
            return Err(Error::invalid(
                Domain::Control,
                "trajectory",
                "must have at least one segment",
            ));
        }
        let tracker = ReferenceTracker::new(&trajectory, config.reference)?;
        let filter = LateralVelocityFilter::new(&vehicle, config.estimator)?;
        let longitudinal = LongitudinalController::new(config.longitudinal, &vehicle)?;
        let design = LawDesign {
            law: config.law,
            vehicle: &vehicle,
            mu: config.mu,
            actuator: &config.steering_actuator,
            lag_lqr: &config.lag_lqr,
            mpc: config.mpc,
        };
        let law = TrackingLaw::new(&design, tables)?;
        Ok(Controller {
            vehicle,
            schedule,
            trajectory,
            config,
            tracker,
            filter,
            monitor: TrackingLossMonitor::new(config.tracking_loss),
            law,
            longitudinal,
            limiter: SteeringLimiter::new(SteeringLimits::of(&vehicle)),
            mode: Mode::Tracking,
            last_time: None,
            last_position: None,
            last_command: Command::default(),
        })
    }

    /// The vehicle the controller was built for.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The gain schedule.
    pub fn schedule(&self) -> &GainSchedule {
        &self.schedule
    }

    /// The trajectory being followed.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The lateral-velocity filter.
    pub fn filter(&self) -> &LateralVelocityFilter {
        &self.filter
    }

    /// The last command returned (default before the first step).
    pub fn last_command(&self) -> &Command {
        &self.last_command
    }

    /// The model-predictive law ([`Law::Mpc`] only).
    pub fn mpc(&self) -> Option<&Mpc> {
        self.law.mpc().map(|law| law.mpc())
    }

    /// The model-predictive law's plan in force ([`Law::Mpc`]; None before its first solve,
    /// after a failed one and for the other laws).
    pub fn mpc_in_force(&self) -> Option<&MpcPlan> {
        self.mpc().and_then(Mpc::plan)
    }

    /// Prepares the model-predictive law ([`Law::Mpc`]) before the stop: one solve at the
    /// trajectory's start, from `measurement` taken as on the plan (zero path errors, its
    /// speed and road-wheel angle), kept as the warm start of the first step (see
    /// [`Mpc::prepare`]). Nothing else changes (the first step is still the first: no time,
    /// filter or tracking state is set). False for the other laws, a measurement that is not
    /// finite and a solve that failed.
    pub fn prepare(&mut self, measurement: &Measurement) -> bool {
        let max_curvature = self.config.reference.max_curvature;
        self.law
            .mpc_mut()
            .is_some_and(|law| law.prepare(&self.trajectory, max_curvature, measurement))
    }

    /// Follows `trajectory` from now on (a replan after the trigger). The closest-point search
    /// restarts over the whole new trajectory from the last measured position (or its start);
    /// the filter, the steering limiter and the speed integral carry over. May allocate; not
    /// meant for every step. A trajectory without segments is ignored. A lost-tracking stop
    /// stays one: the new trajectory is tracked (for the reported state) but not followed.
    pub fn replace_trajectory(&mut self, trajectory: Trajectory) {
        if trajectory.segments().is_empty() {
            return;
        }
        // The tracker's settings were validated in `new`, so this cannot fail; keep the old
        // tracker if it ever did.
        if let Ok(mut tracker) = ReferenceTracker::new(&trajectory, self.config.reference) {
            if let Some(p) = self.last_position {
                tracker.reset(&trajectory, &p);
            }
            self.tracker = tracker;
            self.trajectory = trajectory;
            self.monitor.restart_progress();
            self.law.replan();
        }
    }

    /// One control step at `now` (s since the trigger) with `measurement`: admission,
    /// reference, tracking-loss guard, then law, longitudinal and limits (or the lost-tracking
    /// stop).
    pub fn step(&mut self, now: f64, measurement: &Measurement) -> Command {
        let dt = match self.admit(now, measurement) {
            Ok(dt) => dt,
            Err(fault) => return self.fallback(fault, measurement),
        };
        let observation = self.observe(dt, measurement);
        self.guard(now, measurement, &observation);
        let command = match self.mode {
            Mode::Lost(cause, stop) => {
                let tracking = observation.tracking(0.0);
                self.lost_tracking_stop(now, dt, (cause, stop), measurement, tracking)
            }
            Mode::Tracking | Mode::Rejected(_) => self.follow(now, dt, measurement, &observation),
        };
        let finite = [
            command.steering_angle,
            command.steering_wheel_angle,
            command.wheel_torque,
            command.brake_torque,
            command.throttle,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite {
            return self.fallback(Fault::Numerical, measurement);
        }
        self.last_position = Some(measurement.position);
        self.last_command = command;
        command
    }

    /// dt since the last step (0 at the first, clamped to `max_step`) for a valid time and
    /// measurement, which also ends a fallback episode; else the fault.
    fn admit(&mut self, now: f64, m: &Measurement) -> std::result::Result<f64, Fault> {
        let dt = self.advance_time(now)?;
        self.check(m)?;
        if let Mode::Rejected(_) = self.mode {
            self.mode = Mode::Tracking;
        }
        Ok(dt)
    }

    /// dt since the last step (0 at the first), clamped to `max_step`.
    fn advance_time(&mut self, now: f64) -> std::result::Result<f64, Fault> {
        if !now.is_finite() {
            return Err(Fault::Time);
        }
        let dt = match self.last_time {
            Some(last) if now < last - TIME_TOLERANCE => {
                // Resynchronise so the next step is measured from here.
                self.last_time = Some(now);
                return Err(Fault::Time);
            }
            Some(last) => (now - last).clamp(0.0, self.config.max_step),
            None => 0.0,
        };
        self.last_time = Some(now);
        Ok(dt)
    }

    fn check(&self, m: &Measurement) -> std::result::Result<(), Fault> {
        if !m
            .position
            .iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_COORDINATE)
        {
            return Err(Fault::Position);
        }
        if !m.heading.is_finite() {
            return Err(Fault::Heading);
        }
        if !(m.yaw_rate.is_finite() && m.yaw_rate.abs() <= self.config.max_yaw_rate) {
            return Err(Fault::YawRate);
        }
        if !(m.speed.is_finite() && (MIN_SPEED..=MAX_SPEED).contains(&m.speed)) {
            return Err(Fault::Speed);
        }
        if !(m.steering_angle.is_finite()
            && m.steering_angle.abs() <= 1.5 * self.vehicle.max_steering_angle)
        {
            return Err(Fault::SteeringAngle);
        }
        Ok(())
    }

    /// Estimation, closest point and error states on a validated measurement.
    fn observe(&mut self, dt: f64, m: &Measurement) -> Observation {
        if self.limiter.last().is_none() {
            self.limiter.seed(m.steering_angle);
        }
        let speed = m.speed.max(0.0);
        let mut status = Status::Tracking;
        let mut estimate_ok = true;
        if self.filter.is_initialized() && dt > 0.0 {
            estimate_ok &= self.filter.predict(dt, speed, m.steering_angle).is_ok();
        }
        estimate_ok &= self.filter.update(m.heading, m.yaw_rate).is_ok();
        let (lateral_velocity, yaw_rate, heading) = if estimate_ok {
            let x = self.filter.state();
            if self.config.use_filtered_heading {
                (x.x, x.y, x.z)
            } else {
                (x.x, m.yaw_rate, m.heading)
            }
        } else {
            status = Status::EstimatorFault;
            (0.0, m.yaw_rate, m.heading)
        };
        let point = self.tracker.update(&self.trajectory, &m.position);
        let errors = error_states(
            &point,
            &m.position,
            heading,
            speed,
            lateral_velocity,
            yaw_rate,
        );
        Observation {
            speed,
            point,
            errors,
            lateral_velocity,
            status,
        }
    }

    /// The tracking-loss guard: while tracking, the monitor sees the step; a loss starts the
    /// lost-tracking stop for the rest of the stop, from the steering and deceleration last
    /// commanded.
    fn guard(&mut self, now: f64, m: &Measurement, o: &Observation) {
        let Mode::Tracking = self.mode else {
            return;
        };
        let sample = TrackingSample {
            now,
            speed: m.speed,
            reference_time: o.point.time,
            end_time: self.trajectory.end_time(),
            large_deviation: o.errors.e1.abs() > self.config.max_lateral_error,
        };
        if let Some(cause) = self.monitor.update(&sample) {
            let stop = self.start_straight_stop(now, o.speed, m.steering_angle);
            self.mode = Mode::Lost(cause, stop);
        }
    }

    /// Law, longitudinal and limits on a tracked step.
    fn follow(&mut self, now: f64, dt: f64, m: &Measurement, o: &Observation) -> Command {
        let input = LawInput {
            now,
            dt,
            vehicle: &self.vehicle,
            schedule: &self.schedule,
            trajectory: &self.trajectory,
            max_curvature: self.config.reference.max_curvature,
            speed: o.speed,
            point: &o.point,
            errors: &o.errors,
            measured_steering: m.steering_angle,
            held: self.limiter.last().unwrap_or(m.steering_angle),
            hold: o.speed < self.config.steering_hold_speed,
        };
        let steer = self.law.step(&input);
        let (brake_torque, standstill) = self.brake(now, dt, o, steer.braking);
        let steering = self.limiter.apply(steer.desired, dt).angle;
        let deceleration = self.vehicle.deceleration_from(brake_torque);
        self.law
            .record(now, steering, m.steering_angle, deceleration);
        let status = match (steer.braking, o.status) {
            _ if standstill => Status::Standstill,
            (Braking::Predictive(Err(failure)), _) => Status::SolverFallback(failure),
            (_, Status::Tracking) if o.errors.e1.abs() > self.config.max_lateral_error => {
                Status::LargeDeviation
            }
            (_, status) => status,
        };
        self.command(
            steering,
            brake_torque,
            o.tracking(steer.feedforward),
            status,
        )
    }

    /// The brake torque of this step and whether the stop is at standstill. Eq. (12) runs at
    /// every step (its state stays current for the laws that use it); while the MPC brakes,
    /// its integral is held at zero, so that it takes over cleanly.
    fn brake(&mut self, now: f64, dt: f64, o: &Observation, braking: Braking) -> (f64, bool) {
        // At the end of the plan: its closest point is, or its time is over (a vehicle that
        // came to rest a little short of the end, where the plan still moves, holds the brake
        // instead of creeping: the brake-only law cannot drive it on).
        let end = self.trajectory.end_time();
        let at_end = o.point.time >= end - TIME_TOLERANCE || now >= end;
        if let Braking::Predictive(_) = braking {
            self.longitudinal.reset();
        }
        let (point, speed) = (&o.point, o.speed);
        let eq12 = self
            .longitudinal
            .step(dt, point.speed, point.acceleration, speed, at_end);
        let torque = match braking {
            Braking::Predictive(Ok(deceleration)) if !eq12.standstill => self
                .vehicle
                .brake_torque_for(deceleration)
                .clamp(0.0, self.config.longitudinal.max_brake_torque),
            _ => eq12.brake_torque,
        };
        (torque, eq12.standstill)
    }

    /// The lost-tracking stop (see the module documentation): the straight stop's
    /// deceleration, the steering held within the friction circle at the current speed.
    fn lost_tracking_stop(
        &mut self,
        now: f64,
        dt: f64,
        (cause, mut stop): (LossCause, StraightStop),
        m: &Measurement,
        tracking: Tracking,
    ) -> Command {
        let speed = m.speed.max(0.0);
        let deceleration = stop.step(now, speed);
        self.mode = Mode::Lost(cause, stop);
        let bound = friction_limited_steering(
            &self.vehicle,
            self.config.mu,
            speed,
            deceleration,
            LOST_TRACKING_FRICTION_SHARE,
        );
        let held = self.limiter.last().unwrap_or(stop.steering_angle());
        let steering = self.limiter.apply(held.clamp(-bound, bound), dt).angle;
        let brake_torque = self
            .vehicle
            .brake_torque_for(deceleration)
            .clamp(0.0, self.config.longitudinal.max_brake_torque);
        self.command(
            steering,
            brake_torque,
            tracking,
            Status::TrackingLost(cause),
        )
    }

    /// The command for a road-wheel angle and a brake torque, with zero throttle.
    fn command(
        &self,
        steering: f64,
        brake_torque: f64,
        tracking: Tracking,
        status: Status,
    ) -> Command {
        Command {
            steering_angle: steering,
            steering_wheel_angle: steering_wheel_angle(&self.vehicle, steering),
            wheel_torque: -brake_torque,
            brake_torque,
            throttle: 0.0,
            tracking,
            status,
        }
    }

    /// The safe command: the straight stop, started at the first rejected step from the
    /// steering and deceleration last commanded (the lost-tracking stop's, if tracking is
    /// lost).
    fn fallback(&mut self, fault: Fault, m: &Measurement) -> Command {
        // `advance_time` has set `last_time` to `now` unless `now` is not finite.
        let now = self.last_time.unwrap_or(0.0);
        let speed = if fault == Fault::Speed {
            f64::NAN
        } else {
            m.speed
        };
        let mut stop = match self.mode {
            Mode::Rejected(stop) | Mode::Lost(_, stop) => stop,
            Mode::Tracking => self.start_straight_stop(now, speed, m.steering_angle),
        };
        let mut command = stop.command(
            now,
            speed,
            Status::Fallback(fault),
            self.last_command.tracking,
        );
        command.brake_torque = command
            .brake_torque
            .clamp(0.0, self.config.longitudinal.max_brake_torque);
        command.wheel_torque = -command.brake_torque;
        self.mode = match self.mode {
            Mode::Lost(cause, _) => {
                if let Some(angle) = self.limiter.last() {
                    // The lost-tracking stop has been moving the held angle: keep its last
                    // value.
                    command.steering_angle = angle;
                    command.steering_wheel_angle = steering_wheel_angle(&self.vehicle, angle);
                }
                Mode::Lost(cause, stop)
            }
            Mode::Tracking | Mode::Rejected(_) => Mode::Rejected(stop),
        };
        self.last_command = command;
        command
    }

    /// A straight stop continuing from the last command: its steering (else the measured
    /// angle, clamped, else straight) and its deceleration, towards the fallback deceleration
    /// or the plan's at the last reference, if harder (within what the brakes give).
    fn start_straight_stop(&self, now: f64, speed: f64, measured_steering: f64) -> StraightStop {
        let max_angle = self.vehicle.max_steering_angle;
        let steering = match self.limiter.last() {
            Some(last) if last.is_finite() => last,
            _ if measured_steering.is_finite() => measured_steering.clamp(-max_angle, max_angle),
            _ => 0.0,
        };
        let planned = -self
            .trajectory
            .state(self.tracker.time())
            .tangential_acceleration();
        let settings = self.config.fallback;
        let target = if planned.is_finite() {
            settings
                .deceleration
                .max(planned.min(self.vehicle.max_deceleration()))
        } else {
            settings.deceleration
        };
        let settings = StraightStopSettings {
            deceleration: target,
            max_deceleration: settings.max_deceleration.max(target),
            ..settings
        };
        let current = self
            .vehicle
            .deceleration_from(self.last_command.brake_torque);
        StraightStop::continuing(settings, self.vehicle, now, speed, steering, current)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SolveFailure;
    use crate::control::closed_loop_check::lane_change;
    use proptest::prelude::*;

    fn controller() -> Controller {
        Controller::new(
            Vehicle::mkz(),
            GainSchedule::mkz().unwrap(),
            lane_change(15.0),
            ControllerConfig::paper(),
        )
        .unwrap()
    }

    fn on_path(speed: f64) -> Measurement {
        Measurement {
            position: Point::new(0.0, 0.0),
            heading: 0.0,
            yaw_rate: 0.0,
            speed,
            steering_angle: 0.02,
        }
    }

    #[test]
    fn first_step_is_seeded_and_on_path_is_quiet() {
        let mut c = controller();
        let cmd = c.step(0.0, &on_path(15.0));
        assert_eq!(cmd.status, Status::Tracking);
        // dt = 0 at the first step: the rate limiter holds the measured angle.
        assert_eq!(cmd.steering_angle, 0.02);
        assert!((cmd.steering_wheel_angle - 0.02 * 14.8).abs() < 1e-12);
        assert_eq!(cmd.throttle, 0.0);
        assert!(
            cmd.brake_torque > 0.0,
            "the plan decelerates from the start"
        );
        assert!(cmd.tracking.e1.abs() < 1e-9 && cmd.tracking.e2.abs() < 1e-9);
    }

    #[test]
    fn bad_measurements_fall_back_safely() {
        let mut c = controller();
        let good = c.step(0.0, &on_path(15.0));
        let cases: [(Measurement, Fault); 6] = [
            (
                Measurement {
                    position: Point::new(f64::NAN, 0.0),
                    ..on_path(15.0)
                },
                Fault::Position,
            ),
            (
                Measurement {
                    heading: f64::INFINITY,
                    ..on_path(15.0)
                },
                Fault::Heading,
            ),
            (
                Measurement {
                    yaw_rate: 50.0,
                    ..on_path(15.0)
                },
                Fault::YawRate,
            ),
            (
                Measurement {
                    speed: -5.0,
                    ..on_path(15.0)
                },
                Fault::Speed,
            ),
            (
                Measurement {
                    speed: f64::NAN,
                    ..on_path(15.0)
                },
                Fault::Speed,
            ),
            (
                Measurement {
                    steering_angle: 3.0,
                    ..on_path(15.0)
                },
                Fault::SteeringAngle,
            ),
        ];
        let vehicle = Vehicle::mkz();
        let jerk = ControllerConfig::default().fallback.jerk;
        let mut previous = vehicle.deceleration_from(good.brake_torque);
        for (k, (m, fault)) in cases.iter().enumerate() {
            let cmd = c.step(0.01 * (k + 1) as f64, m);
            assert_eq!(cmd.status, Status::Fallback(*fault));
            assert_eq!(cmd.steering_angle, good.steering_angle, "steering held");
            assert!(cmd.brake_torque.is_finite());
            // The straight stop continues from the deceleration being commanded, at the jerk
            // limit (no step at the switch).
            let a = vehicle.deceleration_from(cmd.brake_torque);
            assert!(
                (a - previous).abs() <= jerk * 0.01 + 1e-9,
                "step {k}: {previous} → {a}"
            );
            assert!(
                a >= previous - 1e-12,
                "braking more towards the fallback deceleration"
            );
            previous = a;
            assert_eq!(cmd.throttle, 0.0);
        }
        // Time: NaN, then backwards; then normal control resumes.
        assert_eq!(
            c.step(f64::NAN, &on_path(15.0)).status,
            Status::Fallback(Fault::Time)
        );
        assert_eq!(
            c.step(-1.0, &on_path(15.0)).status,
            Status::Fallback(Fault::Time)
        );
        assert_eq!(c.step(-0.99, &on_path(15.0)).status, Status::Tracking);
    }

    #[test]
    fn stops_and_holds_at_the_end() {
        let mut c = controller();
        let end = c.trajectory().state(c.trajectory().end_time()).position;
        let m = Measurement {
            position: end,
            heading: 0.0,
            yaw_rate: 0.0,
            speed: 0.0,
            steering_angle: 0.0,
        };
        let mut cmd = c.step(0.0, &m);
        for k in 1..50 {
            cmd = c.step(0.01 * k as f64, &m);
        }
        assert_eq!(cmd.status, Status::Standstill);
        assert!(cmd.brake_torque >= 1000.0);
        // A replan resumes tracking on the new trajectory from the current position.
        c.replace_trajectory(lane_change(10.0));
        let cmd = c.step(1.0, &m);
        assert!(cmd.tracking.reference_time > 0.9 * c.trajectory().end_time());
    }

    /// At rest a little short of the end once the plan's time is over, where the plan still
    /// asks for motion: every law holds the brake (standstill) instead of letting it creep.
    #[test]
    fn at_rest_short_of_the_end_after_the_plan_holds_the_brake() {
        for law in Law::ALL {
            let mut c = Controller::new(
                Vehicle::mkz(),
                GainSchedule::mkz().unwrap(),
                lane_change(10.0),
                ControllerConfig {
                    law,
                    ..ControllerConfig::default()
                },
            )
            .unwrap();
            let end_time = c.trajectory().end_time();
            // Short of the end, where the plan's speed is still above standstill.
            let mut t_short = end_time;
            while c.trajectory().state(t_short).speed() < 0.15 {
                t_short -= 0.01;
            }
            let short = c.trajectory().state(t_short);
            assert!(short.speed() > 0.1, "{law:?}: {}", short.speed());
            let m = Measurement {
                position: short.position,
                heading: short.velocity.y.atan2(short.velocity.x),
                yaw_rate: 0.0,
                speed: 0.003,
                steering_angle: 0.0,
            };
            let before = c.step(end_time - 0.5, &m);
            assert_ne!(
                before.status,
                Status::Standstill,
                "{law:?} before the plan's end"
            );
            let mut cmd = before;
            for k in 0..20 {
                cmd = c.step(end_time + 0.01 * f64::from(k), &m);
            }
            assert_eq!(cmd.status, Status::Standstill, "{law:?}");
            assert!(cmd.brake_torque >= 1000.0, "{law:?}: {}", cmd.brake_torque);
        }
    }

    /// Far off the path for longer than the debounce: the lost-tracking stop takes over for
    /// good, braking at the jerk limit from the deceleration being commanded, the steering
    /// moving at the rate limit to within the friction-circle bound.
    #[test]
    fn lost_tracking_brakes_straight_to_rest() {
        let mut c = controller();
        let v = Vehicle::mkz();
        let config = ControllerConfig::default();
        let off = |speed: f64| Measurement {
            position: Point::new(0.0, 3.0),
            steering_angle: 0.3,
            ..on_path(speed)
        };
        let dt = 0.01;
        let mut previous: Option<Command> = None;
        let mut lost_at = None;
        let mut speed = 15.0;
        for k in 0..800 {
            let t = k as f64 * dt;
            let cmd = c.step(t, &off(speed));
            if let Some(p) = previous
                && cmd.status.is_tracking_lost()
            {
                lost_at.get_or_insert(t);
                assert_eq!(cmd.status, Status::TrackingLost(LossCause::Deviation));
                assert_eq!(cmd.status.reason(), Some("deviation"));
                let (a0, a1) = (
                    v.deceleration_from(p.brake_torque),
                    v.deceleration_from(cmd.brake_torque),
                );
                assert!(
                    (a1 - a0).abs() <= config.fallback.jerk * dt + 1e-9,
                    "{a0} → {a1}"
                );
                let rate = (cmd.steering_angle - p.steering_angle).abs() / dt;
                assert!(rate <= v.max_steering_rate + 1e-9);
                assert_eq!(cmd.throttle, 0.0);
                speed = (speed - a1 * dt).max(0.0);
            }
            previous = Some(cmd);
        }
        let lost_at = lost_at.unwrap();
        // |e₁| = 3 m > 2 m from the first step; lost after the 0.3 s debounce.
        assert!((lost_at - 0.31).abs() < 0.015, "{lost_at}");
        let last = previous.unwrap();
        assert!(last.status.is_tracking_lost(), "latched");
        let a = v.deceleration_from(last.brake_torque);
        assert!(a >= config.fallback.deceleration - 1e-9, "braking at {a}");
        assert!(speed == 0.0, "{speed}");
        // Back on the path: still the lost-tracking stop (latched, even after a replan).
        c.replace_trajectory(lane_change(10.0));
        let cmd = c.step(8.5, &on_path(0.0));
        assert!(cmd.status.is_tracking_lost());
    }

    #[test]
    fn lost_tracking_steering_is_bounded_at_speed() {
        let mut c = controller();
        let v = Vehicle::mkz();
        let off = Measurement {
            position: Point::new(20.0, 6.0),
            steering_angle: 0.5,
            ..on_path(15.0)
        };
        let mut cmd = c.step(0.0, &off);
        for k in 1..300 {
            cmd = c.step(0.01 * k as f64, &off);
        }
        assert!(cmd.status.is_tracking_lost());
        let a = v.deceleration_from(cmd.brake_torque);
        let bound = friction_limited_steering(&v, 1.0, 15.0, a, LOST_TRACKING_FRICTION_SHARE);
        assert!(bound < 0.2, "{bound}");
        assert!(
            (cmd.steering_angle.abs() - bound).abs() < 1e-9,
            "{}",
            cmd.steering_angle
        );
    }

    /// A prepared MPC solves once at the trajectory's start and keeps no plan (the first step
    /// solves again, warm); the other laws, a non-finite or too slow measurement prepare
    /// nothing, and a prepared controller's first step is still the first (no time set).
    #[test]
    fn prepare_solves_the_model_predictive_law_once_and_keeps_no_plan() {
        let config = ControllerConfig {
            law: Law::Mpc,
            ..ControllerConfig::default()
        };
        let build = || {
            Controller::new(
                Vehicle::mkz(),
                GainSchedule::mkz().unwrap(),
                lane_change(15.0),
                config,
            )
            .unwrap()
        };
        let mut c = build();
        assert!(c.prepare(&on_path(15.0)));
        assert!(c.mpc_in_force().is_none());
        assert_eq!(c.last_command().status, Status::default());
        let first = c.step(0.0, &on_path(15.0));
        assert_eq!(first.status, Status::Tracking);
        let warm = c.mpc_in_force().unwrap().iterations;
        let mut cold = build();
        cold.step(0.0, &on_path(15.0));
        assert!(warm < cold.mpc_in_force().unwrap().iterations);
        let nan = Measurement {
            speed: f64::NAN,
            ..on_path(15.0)
        };
        assert!(!build().prepare(&nan));
        assert!(!build().prepare(&on_path(1.0)));
        assert!(!controller().prepare(&on_path(15.0)));
    }

    /// A replan keeps the model-predictive law warm: after the plan is replaced by the same
    /// plan, or by a replan from where the vehicle is (shifted onto the stop's clock), the next
    /// solve takes about the ADMM iterations of a steady one, far fewer than a cold start.
    #[test]
    fn a_replan_keeps_the_model_predictive_law_warm() {
        use crate::planning::StopOptions;
        use crate::sim::{Plant, PlantInput, PlantParameters, PlantState};
        let vehicle = Vehicle::mkz();
        let waypoints = crate::control::closed_loop_check::lane_change_waypoints();
        let plan = crate::planning::plan_stop(&waypoints, 15.0, &StopOptions::paper()).unwrap();
        let config = ControllerConfig {
            law: Law::Mpc,
            ..ControllerConfig::default()
        };
        let mut c = Controller::new(
            vehicle,
            GainSchedule::mkz().unwrap(),
            plan.trajectory.clone(),
            config,
        )
        .unwrap();
        let start = PlantState::moving(waypoints.first(), plan.heading, plan.speed);
        let mut plant = Plant::new(PlantParameters::nominal(vehicle), &start).unwrap();
        let mut step = |c: &mut Controller, k: usize| {
            let t = k as f64 * 0.02;
            let s = *plant.state();
            let m = Measurement {
                position: s.position,
                heading: s.heading,
                yaw_rate: s.yaw_rate,
                speed: s.vx,
                steering_angle: s.steering_angle,
            };
            let command = c.step(t, &m);
            let next = *plant.step(0.02, &PlantInput::from(&command)).unwrap();
            let solved = c.mpc_in_force().unwrap();
            assert_eq!(solved.time, t);
            (solved.iterations, next)
        };
        let (cold, _) = step(&mut c, 0);
        let steady: Vec<usize> = (1..20).map(|k| step(&mut c, k).0).collect();
        let steady_max = steady[5..].iter().copied().max().unwrap();
        assert!(steady_max < cold, "steady {steady:?}, cold {cold}");
        // The same plan again.
        c.replace_trajectory(c.trajectory().clone());
        let (same, _) = step(&mut c, 20);
        assert!(same <= steady_max, "same plan: {same}, steady {steady:?}");
        let (steady, states): (Vec<usize>, Vec<PlantState>) =
            (21..30).map(|k| step(&mut c, k)).unzip();
        let state = states[states.len() - 1];
        // A replan from where the vehicle is, at its speed.
        let travelled = c
            .trajectory()
            .arc_length(c.last_command().tracking.reference_time);
        let path = crate::sim::draws::path_from(&waypoints, travelled).unwrap();
        let replan = crate::planning::plan_stop(&path, state.vx, &StopOptions::paper()).unwrap();
        c.replace_trajectory(replan.trajectory.shifted(30.0 * 0.02).unwrap());
        let (here, _) = step(&mut c, 30);
        let steady_max = steady.iter().copied().max().unwrap();
        assert!(
            here <= steady_max + 2 && here < cold,
            "replan: {here}, steady {steady:?}, cold {cold}"
        );
    }

    /// The MPC's tables, built once, serve any number of controllers; tables built for
    /// another vehicle are refused, naming the argument. A failed solve (here: one ADMM
    /// iteration allowed) gives the LQR's command for that step, finite, with the status saying
    /// why.
    #[test]
    fn mpc_tables_are_shared_and_a_failed_solve_falls_back_to_the_lqr() {
        let vehicle = Vehicle::mkz();
        let config = ControllerConfig {
            law: Law::Mpc,
            ..ControllerConfig::default()
        };
        let tables = MpcTables::new(&config.mpc, &vehicle, &config.steering_actuator).unwrap();
        let schedule = GainSchedule::mkz().unwrap();
        let mut a = Controller::with_mpc_tables(
            vehicle,
            schedule.clone(),
            lane_change(15.0),
            config,
            &tables,
        )
        .unwrap();
        let mut lqr = controller();
        let m = on_path(15.0);
        let (ca, cl) = (a.step(0.0, &m), lqr.step(0.0, &m));
        assert_eq!(ca.status, Status::Tracking);
        assert!(ca.brake_torque > 0.0 && cl.brake_torque > 0.0);
        let heavier = Vehicle {
            m: 2000.0,
            ..vehicle
        };
        let err = Controller::with_mpc_tables(
            heavier,
            schedule.clone(),
            lane_change(15.0),
            config,
            &tables,
        )
        .unwrap_err();
        assert_eq!(err.argument(), Some("mpc_tables"));
        let starved = ControllerConfig {
            mpc: MpcSettings {
                admm: super::super::mpc::stage_qp::AdmmSettings {
                    max_iterations: 1,
                    eps_abs: 1e-12,
                    eps_rel: 1e-12,
                    ..config.mpc.admm
                },
                ..config.mpc
            },
            ..config
        };
        let mut b =
            Controller::with_mpc_tables(vehicle, schedule, lane_change(15.0), starved, &tables)
                .unwrap();
        let off = Measurement {
            position: Point::new(5.0, 0.3),
            ..on_path(15.0)
        };
        let (cb, cl) = (b.step(0.0, &off), controller().step(0.0, &off));
        assert_eq!(
            cb.status,
            Status::SolverFallback(SolveFailure::IterationLimit)
        );
        assert_eq!(cb.status.reason(), Some("iteration_limit"));
        // The LQR's steering (same measurement, seeded alike) and eq. (12)'s braking.
        assert!((cb.steering_angle - cl.steering_angle).abs() < 1e-12);
        assert!(cb.steering_angle.is_finite() && cb.brake_torque.is_finite());
    }

    #[test]
    fn rejects_bad_construction() {
        let bad = ControllerConfig {
            max_step: 0.0,
            ..ControllerConfig::default()
        };
        let err = Controller::new(
            Vehicle::mkz(),
            GainSchedule::mkz().unwrap(),
            lane_change(15.0),
            bad,
        )
        .unwrap_err();
        assert_eq!(err.argument(), Some("max_step"));
    }

    proptest! {
        #![proptest_config(estop_test_support::config(64))]

        /// Any sequence of bounded finite (even absurd) measurements gives finite commands
        /// within the actuator limits.
        #[test]
        fn commands_are_finite_and_limited(
            steps in proptest::collection::vec(
                (0.0f64..0.05, -200.0f64..200.0, -200.0f64..200.0, -10.0f64..10.0,
                 -5.0f64..5.0, -2.0f64..60.0, -1.0f64..1.0),
                1..40,
            )
        ) {
            let mut c = controller();
            let mut t = 0.0;
            let v = Vehicle::mkz();
            for (dt, x, y, psi, r, speed, delta) in steps {
                t += dt;
                let cmd = c.step(t, &Measurement {
                    position: Point::new(x, y),
                    heading: psi,
                    yaw_rate: r,
                    speed,
                    steering_angle: delta,
                });
                for value in [cmd.steering_angle, cmd.steering_wheel_angle, cmd.wheel_torque,
                              cmd.brake_torque, cmd.throttle, cmd.tracking.e1, cmd.tracking.e2] {
                    prop_assert!(value.is_finite());
                }
                prop_assert!(cmd.steering_angle.abs() <= v.max_steering_angle + 1e-12);
                prop_assert!((0.0..=3250.0).contains(&cmd.brake_torque));
                prop_assert_eq!(cmd.throttle, 0.0);
            }
        }
    }
}
