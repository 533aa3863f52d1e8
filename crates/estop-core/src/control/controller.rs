//! The path-tracking controller: one step maps a [`Measurement`] at time `now` to a
//! [`Command`] (sections 2.2, 3.1 and 3.3).
//!
//! Each step, in order:
//!
//! 1. checks the time and the measurement (see *Safe behaviour* below);
//! 2. runs the lateral-velocity Kalman filter ([`crate::estimation`]): predict over the step
//!    with the measured road-wheel angle and speed, update with the yaw and yaw rate;
//! 3. finds the closest point on the trajectory ([`super::reference`]) and the error states
//!    x = [e₁, ė₁, e₂, ė₂] from the filtered yaw, yaw rate and v_y;
//! 4. steering: δ = −K(v) x + δ_ff(v, κ, k₃) (eq. 15, 18-19) with K from the
//!    [`GainSchedule`], limited in angle and rate ([`super::steering`]) and converted to the
//!    steering-wheel angle; below `steering_hold_speed` the steering is held (at standstill it
//!    moves nothing but the tyres);
//! 5. braking: eq. (12) on the planned speed and acceleration at the closest point
//!    ([`super::longitudinal`]), zero throttle.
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
//! # Brake efficiency
//!
//! The controller's feed-forward and its fallback convert deceleration to brake torque with the
//! brake efficiency of the vehicle it is given ([`Vehicle::brake_torque_for`]: 0.85 for
//! [`Vehicle::mkz`], 1.0 for the paper's design vehicle [`Vehicle::paper`]); the simulated
//! plant applies its own true vehicle's.

use super::gain_schedule::GainSchedule;
use super::longitudinal::{LongitudinalConfig, LongitudinalController};
use super::reference::{ReferenceConfig, ReferenceTracker, error_states};
use super::steering::{SteeringLimiter, SteeringLimits, steering_wheel_angle};
use super::straight_stop::{StraightStop, StraightStopSettings};
use super::{Command, Measurement, Tracking, feedforward::steering_feedforward};
use crate::error::{Domain, Error, Result, positive};
use crate::estimation::{KalmanConfig, LateralVelocityFilter};
use crate::planning::{MAX_SPEED, Point, Trajectory};
use crate::vehicle::Vehicle;
use nalgebra::Vector4;

/// Largest plausible |coordinate| of a position, m.
const MAX_COORDINATE: f64 = 1e7;
/// Lowest plausible speed (a little rolling back), m/s.
const MIN_SPEED: f64 = -1.0;
/// Times earlier than the last step by more than this count as running backwards, s.
const TIME_TOLERANCE: f64 = 1e-9;

/// What the controller did this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Status {
    /// Normal path tracking.
    #[default]
    Tracking,
    /// At rest at the end of the stop, holding the brake.
    Standstill,
    /// Tracking, but the lateral error exceeds `max_lateral_error`.
    LargeDeviation,
    /// Tracking with the raw yaw and yaw rate and v_y = 0: the filter refused the step.
    EstimatorFault,
    /// The measurement or time was rejected: steering held, braking at the fallback
    /// deceleration.
    Fallback(Fault),
}

impl Status {
    /// True for [`Status::Fallback`].
    pub fn is_fallback(&self) -> bool {
        matches!(self, Status::Fallback(_))
    }

    /// Short name ("tracking", "standstill", "large_deviation", "estimator_fault",
    /// "fallback").
    pub fn name(&self) -> &'static str {
        match self {
            Status::Tracking => "tracking",
            Status::Standstill => "standstill",
            Status::LargeDeviation => "large_deviation",
            Status::EstimatorFault => "estimator_fault",
            Status::Fallback(_) => "fallback",
        }
    }
}

/// Why a step fell back to the safe command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Fault {
    /// `now` is not finite or earlier than the previous step.
    Time,
    /// The position is not finite or absurdly large.
    Position,
    /// The heading is not finite.
    Heading,
    /// The yaw rate is not finite or above `max_yaw_rate`.
    YawRate,
    /// The speed is not finite or outside [−1, 100] m/s.
    Speed,
    /// The measured steering angle is not finite or beyond 1.5 δ_max.
    SteeringAngle,
    /// A computed value was not finite.
    Numerical,
}

impl Fault {
    /// The offending measurement field ("now", "position", …, or "numerical").
    pub fn name(&self) -> &'static str {
        match self {
            Fault::Time => "now",
            Fault::Position => "position",
            Fault::Heading => "heading",
            Fault::YawRate => "yaw_rate",
            Fault::Speed => "speed",
            Fault::SteeringAngle => "steering_angle",
            Fault::Numerical => "numerical",
        }
    }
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
        }
    }
}

impl ControllerConfig {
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
    limiter: SteeringLimiter,
    longitudinal: LongitudinalController,
    last_time: Option<f64>,
    last_position: Option<Point>,
    last_command: Command,
    /// The straight stop while measurements are rejected (None while tracking).
    straight_stop: Option<StraightStop>,
}

impl Controller {
    /// A controller for `vehicle` following `trajectory` (t = 0 at the trigger) with the gains
    /// of `schedule`.
    pub fn new(
        vehicle: Vehicle,
        schedule: GainSchedule,
        trajectory: Trajectory,
        config: ControllerConfig,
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
        Ok(Controller {
            vehicle,
            schedule,
            trajectory,
            config,
            tracker,
            filter,
            limiter: SteeringLimiter::new(SteeringLimits::of(&vehicle)),
            longitudinal,
            last_time: None,
            last_position: None,
            last_command: Command::default(),
            straight_stop: None,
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

    /// Follows `trajectory` from now on (a replan after the trigger). The closest-point search
    /// restarts over the whole new trajectory from the last measured position (or its start);
    /// the filter, the steering limiter and the speed integral carry over. May allocate; not
    /// meant for every step. A trajectory without segments is ignored.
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
        }
    }

    /// One control step at `now` (s since the trigger) with `measurement`.
    pub fn step(&mut self, now: f64, measurement: &Measurement) -> Command {
        let dt = match self.advance_time(now) {
            Ok(dt) => dt,
            Err(fault) => return self.fallback(fault, measurement),
        };
        if let Err(fault) = self.check(measurement) {
            return self.fallback(fault, measurement);
        }
        let command = self.control(dt, measurement);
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
        self.straight_stop = None;
        self.last_position = Some(measurement.position);
        self.last_command = command;
        command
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

    /// The control law on a validated measurement.
    fn control(&mut self, dt: f64, m: &Measurement) -> Command {
        if self.limiter.last().is_none() {
            self.limiter.seed(m.steering_angle);
        }
        let speed = m.speed.max(0.0);

        // Estimation.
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

        // Reference and error states.
        let point = self.tracker.update(&self.trajectory, &m.position);
        let errors = error_states(
            &point,
            &m.position,
            heading,
            speed,
            lateral_velocity,
            yaw_rate,
        );
        let x = Vector4::new(errors.e1, errors.e1_rate, errors.e2, errors.e2_rate);

        // Steering: eq. (15) feedback plus eq. (18-19) feed-forward.
        let gain = self.schedule.gain(speed);
        let feedforward = steering_feedforward(&self.vehicle, speed, point.curvature, gain.z);
        let desired = if speed < self.config.steering_hold_speed {
            self.limiter.last().unwrap_or(m.steering_angle)
        } else {
            -(gain * x).x + feedforward
        };
        let steering = self.limiter.apply(desired, dt);

        // Braking: eq. (12).
        let at_end = point.time >= self.trajectory.end_time() - TIME_TOLERANCE;
        let longitudinal =
            self.longitudinal
                .step(dt, point.speed, point.acceleration, speed, at_end);

        if longitudinal.standstill {
            status = Status::Standstill;
        } else if errors.e1.abs() > self.config.max_lateral_error && status == Status::Tracking {
            status = Status::LargeDeviation;
        }
        Command {
            steering_angle: steering.angle,
            steering_wheel_angle: steering_wheel_angle(&self.vehicle, steering.angle),
            wheel_torque: longitudinal.wheel_torque,
            brake_torque: longitudinal.brake_torque,
            throttle: 0.0,
            tracking: Tracking {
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
                lateral_velocity,
            },
            status,
        }
    }

    /// The safe command: the straight stop, started at the first rejected step from the
    /// steering and deceleration last commanded.
    fn fallback(&mut self, fault: Fault, m: &Measurement) -> Command {
        // `advance_time` has set `last_time` to `now` unless `now` is not finite.
        let now = self.last_time.unwrap_or(0.0);
        let speed = if fault == Fault::Speed {
            f64::NAN
        } else {
            m.speed
        };
        let mut stop = match self.straight_stop {
            Some(stop) => stop,
            None => self.start_straight_stop(now, speed, m.steering_angle),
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
        self.straight_stop = Some(stop);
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
    use crate::control::closed_loop_check::lane_change;
    use proptest::prelude::*;

    fn controller() -> Controller {
        Controller::new(
            Vehicle::mkz(),
            GainSchedule::mkz().unwrap(),
            lane_change(15.0),
            ControllerConfig::default(),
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
        #![proptest_config(ProptestConfig::with_cases(64))]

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
