//! The takeover: which stop controller drives, the limits every command is held to, and the
//! DBW commands the gateway sends while it drives.
//!
//! * At the trigger the path-tracking controller follows the ready plan when there is one and
//!   a tracker is installed; otherwise the straight fallback stops the car. When the tracker
//!   rejects its measurements (a [`Status::Fallback`] command) or the INS pose jumps, the
//!   straight fallback takes over for good, holding the tracker's steering and continuing from
//!   the deceleration last commanded (one braking model: the torque read back with the same
//!   efficiency the fallback commands with).
//! * STOPPED, the brake is held (with everything the limits allow if the car creeps).
//! * Every command is limited (brake torque and steering-wheel angle inside the configured
//!   limits, throttle 0; a non-finite part replaced by the safe value), then sent as BrakeCmd,
//!   ThrottleCmd and SteeringCmd with EN set and IGNORE and CLEAR clear, the steering
//!   rate-limited between two sends, each COUNT continuing from the autonomy's.

use std::time::Duration;

use estop_core::control::{Command, Measurement, Status};

use crate::codec::Gear;
use crate::codec::Message;
use crate::codec::dbw_command::{BrakeCmd, GearCmd, SteeringCmd, ThrottleCmd};
use crate::codec::estop::PlanSource;
use crate::frame::CanFrame;
use crate::measurement::MeasurementState;
use crate::settings::Settings;
use crate::stop::fallback::FallbackStop;
use crate::stop::{ReadyPlan, StopController, TrackerFactory};

/// What one control step of the stop controller gave.
#[derive(Debug, Clone)]
pub enum Step {
    /// The straight fallback's command.
    Fallback(Command),
    /// The path-tracking controller's command, and the measurement it tracked (a replan is
    /// judged on both).
    Tracking(Command, Measurement),
    /// The tracker was replaced by the straight fallback this step; its first command.
    HandedOver {
        /// The fallback's first command.
        command: Command,
        /// The rejected field ("position", "speed", …), or "pose_jump".
        fault: &'static str,
    },
}

/// The takeover (see the module documentation).
pub struct Takeover {
    tracker: Box<dyn TrackerFactory>,
    controller: Option<Box<dyn StopController>>,
    source: PlanSource,
    /// The latest limited command.
    command: Command,
    /// Road-wheel angle held by the straight fallback, rad.
    held_steering: f64,
    /// The last steering-wheel angle sent, and when.
    sent_steering: Option<(Duration, f64)>,
    /// The COUNT of the next BrakeCmd, ThrottleCmd and SteeringCmd.
    counts: [u8; 3],
    parked: bool,
    standstill_since: Option<Duration>,
    /// The INS pose jumps counted when the stop began (see [`MeasurementState::pose_jumps`]).
    pose_jumps_at_trigger: u32,
}

impl Takeover {
    /// A takeover whose stops along a ready plan use `tracker`.
    pub fn new(tracker: Box<dyn TrackerFactory>) -> Self {
        Takeover {
            tracker,
            controller: None,
            source: PlanSource::None,
            command: Command::default(),
            held_steering: 0.0,
            sent_steering: None,
            counts: [0; 3],
            parked: false,
            standstill_since: None,
            pose_jumps_at_trigger: 0,
        }
    }

    /// False when no tracker can ever be built.
    pub fn tracker_available(&self) -> bool {
        self.tracker.available()
    }

    /// The stop in use (PlanSource::None before the first trigger and after a reset).
    pub fn source(&self) -> PlanSource {
        self.source
    }

    /// The latest limited command.
    pub fn command(&self) -> &Command {
        &self.command
    }

    /// The planned acceleration of the controller (tracking: the start acceleration of a
    /// replan).
    pub fn planned_acceleration(&self) -> Option<f64> {
        self.controller
            .as_ref()
            .and_then(|c| c.planned_acceleration())
    }

    /// PASSIVE: `plan` became ready; the tracker factory prepares its tracker (see
    /// [`TrackerFactory::prepare`]) from the latest measurement.
    pub fn prepare(&mut self, now: Duration, meas: &MeasurementState, plan: &ReadyPlan) {
        let steering = meas.steering_angle(now).unwrap_or(0.0);
        let measurement = meas.measurement(now, steering);
        self.tracker.prepare(plan, &measurement);
    }

    /// The GearReport says Park.
    pub fn set_parked(&mut self, parked: bool) {
        self.parked = parked;
    }

    /// The trigger at `now` with the scheduler's decision `(source, plan)`: the tracker along
    /// `plan` when there is one and the factory builds it, else the straight fallback (`source`
    /// SafePath then becomes FallbackNoTracker). The
    /// steering is held from the measured angle, else the autonomy's last steering command;
    /// `counts` are the first COUNTs to send.
    pub fn start(
        &mut self,
        now: Duration,
        s: &Settings,
        meas: &MeasurementState,
        (source, plan): (PlanSource, Option<ReadyPlan>),
        last_steering_command: Option<f64>,
        counts: [u8; 3],
    ) {
        self.standstill_since = None;
        self.pose_jumps_at_trigger = meas.pose_jumps();
        self.held_steering = meas
            .steering_angle(now)
            .or(last_steering_command.map(|a| a / s.vehicle.steering_ratio))
            .unwrap_or(0.0);
        let measurement = meas.measurement(now, self.held_steering);
        let tracker = plan.and_then(|p| self.tracker.tracker(&p, now, &measurement));
        let mut source = source;
        self.controller = match tracker {
            Some(t) => Some(t),
            None => {
                if source == PlanSource::SafePath {
                    source = PlanSource::FallbackNoTracker;
                }
                Some(Box::new(FallbackStop::new(
                    s.fallback,
                    s.vehicle,
                    now,
                    &measurement,
                    self.held_steering,
                )))
            }
        };
        self.source = source;
        self.counts = counts;
        self.sent_steering = last_steering_command.map(|a| (now, a));
    }

    /// Hands a replan to the tracker; true when it follows it.
    pub fn replan(&mut self, plan: ReadyPlan) -> bool {
        self.source == PlanSource::SafePath
            && self.controller.as_mut().is_some_and(|c| c.replan(plan))
    }

    /// One control step of the stop controller (ACTIVE); None when there is none.
    pub fn step(&mut self, now: Duration, s: &Settings, meas: &MeasurementState) -> Option<Step> {
        let measurement = meas.measurement(now, self.held_steering);
        let command = self.controller.as_mut()?.step(now, &measurement);
        Some(if self.source != PlanSource::SafePath {
            Step::Fallback(command)
        } else if meas.pose_jumps() != self.pose_jumps_at_trigger {
            // The INS jumped during the stop: the pose can no longer be trusted to steer by,
            // so the straight stop takes over from the last command sent.
            let previous = self.command;
            self.hand_over(now, s, &measurement, &previous, "pose_jump")
        } else if let Status::Fallback(fault) = command.status {
            self.hand_over(now, s, &measurement, &command, fault.name())
        } else {
            Step::Tracking(command, measurement)
        })
    }

    /// The tracker rejected its measurement: the straight fallback takes over, holding the
    /// tracker's (held) steering and continuing from the deceleration last commanded.
    fn hand_over(
        &mut self,
        now: Duration,
        s: &Settings,
        measurement: &Measurement,
        rejected: &Command,
        fault: &'static str,
    ) -> Step {
        // The one braking model: the torque the tracker commanded, read back with the same
        // efficiency the fallback will command with.
        let deceleration = s.vehicle.deceleration_from(self.command.brake_torque);
        let steering = if rejected.steering_angle.is_finite() {
            rejected.steering_angle
        } else {
            self.held_steering
        };
        self.held_steering = steering;
        let mut fallback = FallbackStop::continuing(
            s.fallback,
            s.vehicle,
            now,
            measurement,
            steering,
            deceleration,
        );
        let command = fallback.step(now, measurement);
        self.controller = Some(Box::new(fallback));
        self.source = PlanSource::FallbackTracker;
        Step::HandedOver { command, fault }
    }

    /// STOPPED: hold the brake (with everything the limits allow if the car creeps, as on a
    /// slope the hold torque cannot hold), steering as last commanded.
    pub fn hold(&self, now: Duration, s: &Settings, meas: &MeasurementState) -> Command {
        let creeping = meas
            .speed(now)
            .is_some_and(|v| v.abs() >= s.standstill_speed);
        let brake = if creeping {
            s.max_brake_torque
        } else {
            s.hold_brake_torque
        };
        Command {
            steering_angle: self.command.steering_angle,
            steering_wheel_angle: self.command.steering_wheel_angle,
            wheel_torque: -brake,
            brake_torque: brake,
            throttle: 0.0,
            tracking: self.command.tracking,
            status: Status::Standstill,
        }
    }

    /// Keeps `c` inside the configured limits and makes it the latest command; a non-finite
    /// part is replaced by the safe value (hold brake, held steering). True when a part was
    /// not finite.
    pub fn limit(&mut self, mut c: Command, s: &Settings) -> bool {
        let ratio = s.vehicle.steering_ratio;
        let non_finite = !(c.brake_torque.is_finite() && c.steering_wheel_angle.is_finite());
        if !c.brake_torque.is_finite() {
            c.brake_torque = s.hold_brake_torque;
        }
        if !c.steering_wheel_angle.is_finite() {
            c.steering_wheel_angle = self.held_steering * ratio;
        }
        c.brake_torque = c.brake_torque.clamp(0.0, s.max_brake_torque);
        let max = s.max_steering_wheel_angle;
        c.steering_wheel_angle = c.steering_wheel_angle.clamp(-max, max);
        c.steering_angle = c.steering_wheel_angle / ratio;
        c.throttle = 0.0;
        c.wheel_torque = -c.brake_torque;
        self.command = c;
        non_finite
    }

    /// ACTIVE: true once the car has been at standstill for `standstill_time`.
    pub fn has_stopped(&mut self, now: Duration, s: &Settings, meas: &MeasurementState) -> bool {
        if meas.at_standstill(now, s.standstill_speed) {
            let since = *self.standstill_since.get_or_insert(now);
            now.saturating_sub(since) >= s.standstill_time
        } else {
            self.standstill_since = None;
            false
        }
    }

    /// The DBW commands for the latest command at `now`: BrakeCmd, ThrottleCmd, SteeringCmd,
    /// and GearCmd Park when `stopped`, the settings ask for it and the car is not in Park yet.
    pub fn commands(
        &mut self,
        now: Duration,
        s: &Settings,
        stopped: bool,
    ) -> [Option<CanFrame>; 4] {
        let target = self.command.steering_wheel_angle;
        let steering = match self.sent_steering {
            Some((at, previous)) => {
                let step = s.max_steering_wheel_rate * now.saturating_sub(at).as_secs_f64();
                target.clamp(previous - step, previous + step)
            }
            None => target,
        };
        self.sent_steering = Some((now, steering));
        let [brake_count, throttle_count, steering_count] = self.counts;
        // The limits keep every value inside the DBC ranges, so encoding cannot fail; the
        // fallbacks below only guard against a future change of limits.
        let brake = BrakeCmd::torque_request(self.command.brake_torque, brake_count)
            .or_else(|_| BrakeCmd::torque_request(s.hold_brake_torque, brake_count));
        let throttle = ThrottleCmd::percent(0.0, throttle_count);
        let steer = SteeringCmd {
            angle: steering,
            enable: true,
            clear: false,
            ignore: false,
            quiet: false,
            rate_limit: s.steering_rate_limit,
            count: steering_count,
        };
        for c in &mut self.counts {
            *c = c.wrapping_add(1);
        }
        let park = (stopped && s.park_when_stopped && !self.parked).then_some(GearCmd {
            gear: Gear::Park,
            clear: false,
        });
        [
            brake.and_then(|b| b.encode()).ok(),
            throttle.and_then(|t| t.encode()).ok(),
            steer.encode().ok(),
            park.and_then(|g| g.encode().ok()),
        ]
    }

    /// The reset: no controller, no stop, no steering sent.
    pub fn release(&mut self) {
        self.source = PlanSource::None;
        self.controller = None;
        self.sent_steering = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::dbw_report::SteeringReport;
    use crate::stop::NoTracker;
    use estop_core::control::Tracking;

    const MS: Duration = Duration::from_millis(1);

    fn meas_at(now: Duration, speed: f64, wheel_angle: Option<f64>) -> MeasurementState {
        let s = Settings::default();
        let mut m = MeasurementState::new(
            s.measurement_max_age,
            s.vehicle.wheel_radius,
            s.vehicle.steering_ratio,
        );
        m.steering_report(
            now,
            &SteeringReport {
                angle: wheel_angle,
                speed,
                ..Default::default()
            },
        );
        m
    }

    fn started(now: Duration, meas: &MeasurementState, last_steering: Option<f64>) -> Takeover {
        let mut t = Takeover::new(Box::new(NoTracker));
        t.start(
            now,
            &Settings::default(),
            meas,
            (PlanSource::FallbackNoPath, None),
            last_steering,
            [7, 8, 9],
        );
        t
    }

    /// The steering held: the measured road-wheel angle, else the autonomy's last command
    /// (a steering-wheel angle) over the steering ratio, else straight.
    #[test]
    fn holds_the_measured_steering_else_the_last_command() {
        let s = Settings::default();
        let ratio = s.vehicle.steering_ratio;
        let now = 10 * MS;
        for (wheel, last, held) in [
            (Some(0.74), Some(2.96), 0.74 / ratio),
            (None, Some(2.96), 2.96 / ratio),
            (None, None, 0.0),
        ] {
            let meas = meas_at(now, 10.0, wheel);
            let mut t = started(now, &meas, last);
            assert_eq!(t.source(), PlanSource::FallbackNoPath);
            let Some(Step::Fallback(c)) = t.step(now, &s, &meas) else {
                panic!("the fallback drives");
            };
            assert!(
                (c.steering_angle - held).abs() < 1e-12,
                "{wheel:?} {last:?}: {c:?}"
            );
            assert!(!t.limit(c, &s));
            assert!((t.command().steering_wheel_angle - held * ratio).abs() < 1e-12);
            assert!((t.command().steering_angle - held).abs() < 1e-12);
        }
    }

    /// Every limit, and the safe value for each non-finite part on its own.
    #[test]
    fn limits_every_command() {
        let s = Settings::default();
        let ratio = s.vehicle.steering_ratio;
        let meas = meas_at(MS, 5.0, Some(0.3 * ratio));
        let mut t = started(MS, &meas, None);
        let command = |brake: f64, wheel: f64| Command {
            brake_torque: brake,
            steering_wheel_angle: wheel,
            steering_angle: 99.0,
            throttle: 0.7,
            wheel_torque: 5.0,
            tracking: Tracking::default(),
            status: Status::Tracking,
        };
        let max_wheel = s.max_steering_wheel_angle;
        for (brake, wheel, expect_brake, expect_wheel, non_finite) in [
            (1000.0, 1.0, 1000.0, 1.0, false),
            (-20.0, -1.0, 0.0, -1.0, false),
            (9000.0, 100.0, s.max_brake_torque, max_wheel, false),
            (10.0, -100.0, 10.0, -max_wheel, false),
            (f64::NAN, 1.0, s.hold_brake_torque, 1.0, true),
            (f64::INFINITY, 1.0, s.hold_brake_torque, 1.0, true),
            (1000.0, f64::NAN, 1000.0, 0.3 * ratio, true),
        ] {
            assert_eq!(
                t.limit(command(brake, wheel), &s),
                non_finite,
                "{brake} {wheel}"
            );
            let c = *t.command();
            assert_eq!(c.brake_torque, expect_brake, "{brake} {wheel}");
            assert!(
                (c.steering_wheel_angle - expect_wheel).abs() < 1e-12,
                "{brake} {wheel}"
            );
            assert_eq!(c.steering_angle, c.steering_wheel_angle / ratio);
            assert_eq!(c.wheel_torque, -c.brake_torque);
            assert_eq!(c.throttle, 0.0);
        }
    }

    /// Held at standstill with the hold torque; from the standstill speed on (a creep) with
    /// everything allowed.
    #[test]
    fn holds_harder_when_the_car_creeps() {
        let s = Settings::default();
        let t = started(MS, &meas_at(MS, 0.0, None), None);
        for (speed, brake) in [
            (0.0, s.hold_brake_torque),
            (s.standstill_speed * 0.99, s.hold_brake_torque),
            (s.standstill_speed, s.max_brake_torque),
            (1.0, s.max_brake_torque),
        ] {
            let c = t.hold(MS, &s, &meas_at(MS, speed, None));
            assert_eq!(c.brake_torque, brake, "{speed}");
            assert_eq!(c.wheel_torque, -brake);
            assert_eq!(c.status, Status::Standstill);
        }
        // Unknown speed (stale): the hold torque (the car is taken to be still).
        let c = t.hold(Duration::from_secs(5), &s, &meas_at(MS, 1.0, None));
        assert_eq!(c.brake_torque, s.hold_brake_torque);
    }

    /// STOPPED after exactly `standstill_time` below the standstill speed without a break.
    #[test]
    fn stops_after_the_standstill_time() {
        let s = Settings::default();
        let mut t = started(MS, &meas_at(MS, 0.0, None), None);
        let at = |now: Duration, v: f64| meas_at(now, v, None);
        let t0 = 100 * MS;
        assert!(!t.has_stopped(t0, &s, &at(t0, 0.01)));
        assert!(!t.has_stopped(t0 + 200 * MS, &s, &at(t0 + 200 * MS, 0.01)));
        // Moving again restarts the count.
        assert!(!t.has_stopped(t0 + 250 * MS, &s, &at(t0 + 250 * MS, 0.2)));
        let t1 = t0 + 260 * MS;
        assert!(!t.has_stopped(t1, &s, &at(t1, 0.0)));
        let almost = t1 + s.standstill_time - Duration::from_nanos(1);
        assert!(!t.has_stopped(almost, &s, &at(almost, 0.0)));
        let exactly = t1 + s.standstill_time;
        assert!(t.has_stopped(exactly, &s, &at(exactly, 0.0)));
    }

    /// Commands: EN set, COUNTs continuing from the given ones, the steering rate-limited
    /// between two sends, Park only when stopped, wanted and not already in Park.
    #[test]
    fn sends_limited_commands_with_rolling_counts() {
        let s = Settings::default();
        let meas = meas_at(MS, 5.0, Some(0.0));
        let mut t = started(MS, &meas, Some(0.0));
        let target = 4.0;
        t.limit(
            Command {
                steering_wheel_angle: target,
                brake_torque: 500.0,
                ..Command::default()
            },
            &s,
        );
        let mut previous = 0.0;
        for k in 0..4u8 {
            let now = MS + 20 * MS * u32::from(k + 1);
            let frames = t.commands(now, &s, false);
            let [Some(b), Some(th), Some(st), None] = frames else {
                panic!("{frames:?}");
            };
            let (b, th, st) = (
                BrakeCmd::decode(&b).unwrap(),
                ThrottleCmd::decode(&th).unwrap(),
                SteeringCmd::decode(&st).unwrap(),
            );
            assert_eq!((b.count, th.count, st.count), (7 + k, 8 + k, 9 + k));
            assert!(b.enable && th.enable && st.enable && !st.ignore && !st.clear);
            assert!((b.torque().unwrap() - 500.0).abs() < 1.0);
            // At most the wheel rate over the 20 ms since the last send, towards the target.
            let step = s.max_steering_wheel_rate * 0.02;
            let expected = (previous + step).min(target);
            assert!(
                (st.angle - expected).abs() < 2e-3,
                "send {k}: {} vs {expected}",
                st.angle
            );
            previous = expected;
        }
        // Within reach: exactly the target; then down, at most one step at a time.
        t.limit(
            Command {
                steering_wheel_angle: previous + 0.05,
                brake_torque: 500.0,
                ..Command::default()
            },
            &s,
        );
        let st = SteeringCmd::decode(&t.commands(MS * 100, &s, false)[2].unwrap()).unwrap();
        assert!((st.angle - (previous + 0.05)).abs() < 2e-3, "{}", st.angle);
        previous += 0.05;
        t.limit(
            Command {
                steering_wheel_angle: -4.0,
                ..Command::default()
            },
            &s,
        );
        let st = SteeringCmd::decode(&t.commands(MS * 120, &s, false)[2].unwrap()).unwrap();
        let step = s.max_steering_wheel_rate * 0.02;
        assert!((st.angle - (previous - step)).abs() < 2e-3, "{}", st.angle);
        let [.., park] = t.commands(MS * 200, &s, true);
        let gear = GearCmd::decode(&park.unwrap()).unwrap();
        assert_eq!(gear.gear, Gear::Park);
        t.set_parked(true);
        assert!(t.commands(MS * 220, &s, true)[3].is_none());
        t.set_parked(false);
        let no_park = Settings {
            park_when_stopped: false,
            ..Settings::default()
        };
        assert!(t.commands(MS * 240, &no_park, true)[3].is_none());
        // The first send after a start with no steering history goes straight to the target.
        let mut fresh = started(MS, &meas, None);
        fresh.limit(
            Command {
                steering_wheel_angle: 1.5,
                ..Command::default()
            },
            &s,
        );
        let st = SteeringCmd::decode(&fresh.commands(MS, &s, false)[2].unwrap()).unwrap();
        assert!((st.angle - 1.5).abs() < 2e-3);
        // A release forgets the controller and the steering sent.
        t.release();
        assert_eq!(t.source(), PlanSource::None);
        assert!(t.step(MS * 300, &s, &meas).is_none());
        assert_eq!(t.planned_acceleration(), None);
    }
}
