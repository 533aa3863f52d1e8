//! The path-tracking stop: estop-core's [`Controller`] following the pre-planned [`StopPlan`]
//! with the law of `control.law` ([`Law`]): the LQR steering of eq. 15 with the feed-forward
//! of eq. 18-19 and the braking of eq. 12, the lag-augmented LQR, or the model-predictive law
//! (steering and braking in one problem, with the LQR as its fallback).
//!
//! * [`PathTracking`] is the [`TrackerFactory`]: it designs the [`GainSchedule`] once, at
//!   start-up, from the configured vehicle and LQR weights (24 CARE solves, far too slow for
//!   the trigger), and for the model-predictive law its [`MpcTables`] (the prediction model's
//!   discretisations). At the trigger it only builds a [`Controller`] around the ready plan (a
//!   copy of the trajectory, an `Arc` of the schedule and of the tables, the MPC's workspace):
//!   no planning, no gain design, no discretisation. For the model-predictive law the
//!   tracker of each ready plan is built when the plan becomes ready, in PASSIVE, and its
//!   first solve made there ([`Controller::prepare`]): at the trigger the first step is
//!   warm-started and costs what a steady step costs (a cold first solve cost up to 50 times
//!   more, and stalled the aarch64 gateway under qemu long enough for its INS pose to look
//!   like a jump).
//! * [`PathTracker`] is the [`StopController`]. Its clock: trajectory time t = 0 at the plan's
//!   start state, the pose it was planned from, which is up to one PASSIVE replanning period
//!   before the trigger. The tracker calls `Controller::step` with t = now − origin, so the
//!   first step after the trigger is already at the plan time matching the trigger; the
//!   controller's reference is the closest point of the path to the measured position (not a
//!   point in time), so the car, which kept driving in the meantime, is tracked from where it
//!   is. What the late start leaves is a speed difference (the plan began braking at its
//!   start); when it is material the supervisor replans from the actual state (see
//!   `Settings::replan`), on the planner thread, with the new trajectory shifted onto the
//!   same clock, and the tracker swaps it in with `Controller::replace_trajectory`.
//!
//! [`StopPlan`]: estop_core::planning::StopPlan

use std::time::Duration;

use estop_core::Vehicle;
use estop_core::control::{
    Command, Controller, ControllerConfig, GainSchedule, Law, LongitudinalConfig, Measurement,
    MpcTables, default_speeds,
};

use super::{ReadyPlan, StopController, TrackerFactory};
use crate::settings::{ControlSettings, Settings, SettingsError};

/// Builds [`PathTracker`]s; holds the gain schedule (and the MPC's tables) made at start-up.
#[derive(Debug, Clone)]
pub struct PathTracking {
    vehicle: Vehicle,
    schedule: GainSchedule,
    config: ControllerConfig,
    mpc_tables: Option<MpcTables>,
    /// The tracker prepared for the ready plan (its id and origin), model-predictive law only.
    prepared: Option<(u64, Duration, PathTracker)>,
}

impl PathTracking {
    /// Designs the gain schedule for `vehicle` with `control`'s weights on the default speed
    /// grid, the controller settings with `control`'s law, the road's friction `mu` (the
    /// nominal one, `StopOptions::nominal_mu`) and the brake limits of the gateway, and for the model-predictive law its
    /// tables. Slow (one CARE and one Lyapunov solve per grid speed): call once, at start-up.
    pub fn new(
        vehicle: &Vehicle,
        control: &ControlSettings,
        mu: f64,
        max_brake_torque: f64,
    ) -> Result<Self, estop_core::Error> {
        let schedule = GainSchedule::with_weights(vehicle, &default_speeds(), &control.weights)?;
        let mkz = LongitudinalConfig::mkz();
        let config = ControllerConfig {
            law: control.law,
            mu,
            steering_hold_speed: control.steering_hold_speed,
            longitudinal: LongitudinalConfig {
                max_brake_torque,
                standstill_brake_torque: mkz.standstill_brake_torque.min(max_brake_torque),
                ..mkz
            },
            ..ControllerConfig::for_vehicle(vehicle)
        };
        config.validate()?;
        let mpc_tables = match config.law {
            Law::Mpc => Some(MpcTables::new(
                &config.mpc,
                vehicle,
                &config.steering_actuator,
            )?),
            _ => None,
        };
        Ok(PathTracking {
            vehicle: *vehicle,
            schedule,
            config,
            mpc_tables,
            prepared: None,
        })
    }

    /// The factory the settings ask for: None when `control.path_tracking` is off. Errors
    /// (a weight set whose Riccati equation has no stabilising solution, …) name `control`.
    pub fn from_settings(settings: &Settings) -> Result<Option<Self>, SettingsError> {
        if !settings.control.path_tracking {
            return Ok(None);
        }
        Self::new(
            &settings.vehicle,
            &settings.control,
            settings.plan_options.nominal_mu(),
            settings.max_brake_torque,
        )
        .map(Some)
        .map_err(|e| SettingsError {
            field: "control",
            reason: e.to_string(),
        })
    }

    /// The gain schedule.
    pub fn schedule(&self) -> &GainSchedule {
        &self.schedule
    }

    /// The controller settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The tracker for `plan` at the trigger: the one prepared for it
    /// ([`TrackerFactory::prepare`]), else one built now ([`PathTracking::build`]).
    pub fn take(&mut self, plan: &ReadyPlan) -> Option<PathTracker> {
        match self.prepared.take() {
            Some((id, origin, tracker)) if id == plan.id && origin == plan.origin => Some(tracker),
            _ => self.build(plan),
        }
    }

    /// A tracker for `plan` (None if the controller rejects its trajectory).
    pub fn build(&self, plan: &ReadyPlan) -> Option<PathTracker> {
        let trajectory = plan.plan.trajectory.clone();
        let schedule = self.schedule.clone();
        match &self.mpc_tables {
            Some(tables) => {
                Controller::with_mpc_tables(self.vehicle, schedule, trajectory, self.config, tables)
            }
            None => Controller::new(self.vehicle, schedule, trajectory, self.config),
        }
        .ok()
        .map(|controller| PathTracker {
            controller,
            origin: plan.origin,
        })
    }
}

impl TrackerFactory for PathTracking {
    fn prepare(&mut self, plan: &ReadyPlan, measurement: &Measurement) {
        self.prepared = None;
        if self.mpc_tables.is_none() {
            return;
        }
        if let Some(mut tracker) = self.build(plan) {
            tracker.controller.prepare(measurement);
            self.prepared = Some((plan.id, plan.origin, tracker));
        }
    }

    fn tracker(
        &mut self,
        plan: &ReadyPlan,
        _now: Duration,
        _measurement: &Measurement,
    ) -> Option<Box<dyn StopController>> {
        self.take(plan)
            .map(|t| Box::new(t) as Box<dyn StopController>)
    }
}

/// The path-tracking stop controller (see the module documentation).
#[derive(Debug, Clone)]
pub struct PathTracker {
    controller: Controller,
    origin: Duration,
}

impl PathTracker {
    /// Supervisor time of the trajectory's t = 0.
    pub fn origin(&self) -> Duration {
        self.origin
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Trajectory time at supervisor time `now`, s.
    pub fn time(&self, now: Duration) -> f64 {
        signed_seconds(now, self.origin)
    }
}

/// a − b in seconds, negative when a < b.
fn signed_seconds(a: Duration, b: Duration) -> f64 {
    if a >= b {
        (a - b).as_secs_f64()
    } else {
        -(b - a).as_secs_f64()
    }
}

impl StopController for PathTracker {
    fn step(&mut self, now: Duration, measurement: &Measurement) -> Command {
        self.controller.step(self.time(now), measurement)
    }

    fn replan(&mut self, plan: ReadyPlan) -> bool {
        let trajectory = if plan.origin == self.origin {
            plan.plan.trajectory
        } else {
            // Not expected (replans are requested on this tracker's clock); re-shift rather
            // than follow the plan on the wrong clock.
            match plan
                .plan
                .trajectory
                .shifted(signed_seconds(plan.origin, self.origin))
            {
                Ok(t) => t,
                Err(_) => return false,
            }
        };
        if trajectory.segments().is_empty() {
            return false;
        }
        self.controller.replace_trajectory(trajectory);
        true
    }

    fn planned_acceleration(&self) -> Option<f64> {
        let t = self.controller.last_command().tracking.reference_time;
        let a = self
            .controller
            .trajectory()
            .state(t)
            .tangential_acceleration();
        a.is_finite().then_some(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::PlanRequest;
    use estop_core::control::Status;
    use estop_core::planning::{Point, StopOptions};

    fn lane_change() -> Vec<Point> {
        estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)
            .unwrap()
            .points()
            .to_vec()
    }

    fn plan(start: Duration, origin: Duration, from: Point, speed: f64) -> ReadyPlan {
        let out = PlanRequest {
            id: 1,
            seq: 0,
            points: lane_change(),
            position: from,
            speed,
            heading: 0.0,
            start,
            origin,
            options: StopOptions::paper(),
        }
        .execute();
        ReadyPlan {
            id: out.id,
            plan: out.result.unwrap(),
            start: out.start,
            origin: out.origin,
        }
    }

    fn measurement(x: f64, speed: f64) -> Measurement {
        Measurement {
            position: Point::new(x, 0.0),
            heading: 0.0,
            yaw_rate: 0.0,
            speed,
            steering_angle: 0.0,
        }
    }

    #[test]
    fn the_schedule_uses_the_configured_weights() {
        let v = Vehicle::mkz();
        let t = PathTracking::new(&v, &ControlSettings::default(), 1.0, 3250.0).unwrap();
        // K(v) against a direct LQR design at a grid speed and between grid speeds.
        for speed in [0.5, 7.3, 13.4, 40.0] {
            let direct =
                estop_core::control::lqr_gain(&v, speed, &ControlSettings::gateway_weights())
                    .unwrap();
            let k = t.schedule().gain(speed);
            assert!(
                (k - direct).norm() <= 1e-3 * direct.norm(),
                "{speed}: {k} vs {direct}"
            );
        }
        assert_eq!(t.config().longitudinal.max_brake_torque, 3250.0);
        let bad = ControlSettings {
            steering_hold_speed: -1.0,
            ..ControlSettings::default()
        };
        assert!(PathTracking::new(&v, &bad, 1.0, 3250.0).is_err());
    }

    /// Every law of `control.law` gives a tracker that brakes along the plan; the MPC's tables
    /// are made once, by the factory, and shared by its trackers.
    #[test]
    fn every_law_tracks_and_the_mpc_tables_are_made_at_start_up() {
        let v = Vehicle::mkz();
        for law in Law::ALL {
            let control = ControlSettings {
                law,
                ..ControlSettings::default()
            };
            let f = PathTracking::new(&v, &control, 0.9, 3250.0).unwrap();
            assert_eq!(f.config().law, law);
            assert_eq!(f.config().mu, 0.9);
            assert_eq!(f.mpc_tables.is_some(), law == Law::Mpc, "{law:?}");
            let t0 = Duration::from_secs(1);
            let p = plan(t0, t0, Point::new(0.0, 0.0), 13.4);
            let mut tracker = f.build(&p).unwrap();
            assert_eq!(tracker.controller().config().law, law);
            let mut c = Command::default();
            for i in 0..25_u64 {
                let now = t0 + Duration::from_millis(20 * i);
                let x = 13.4 * 0.02 * i as f64;
                c = tracker.step(now, &measurement(x, 13.4));
            }
            assert_eq!(c.status, Status::Tracking, "{law:?}");
            assert!(c.brake_torque > 0.0, "{law:?}: {c:?}");
            assert!(c.steering_angle.is_finite(), "{law:?}: {c:?}");
        }
        let bad = ControlSettings {
            law: Law::Mpc,
            ..ControlSettings::default()
        };
        assert!(PathTracking::new(&v, &bad, f64::NAN, 3250.0).is_err());
    }

    /// The plan was made 0.2 s before the trigger: the first step runs at t = 0.2 s of the
    /// plan, finds the reference where the car is, and brakes.
    #[test]
    fn starts_at_the_plan_time_of_the_trigger() {
        let v = Vehicle::mkz();
        let mut f = PathTracking::new(&v, &ControlSettings::default(), 1.0, 3250.0).unwrap();
        let planned_at = Duration::from_millis(10_000);
        let p = plan(planned_at, planned_at, Point::new(2.0, 0.0), 13.4);
        let now = planned_at + Duration::from_millis(200);
        let mut tracker = f.tracker(&p, now, &measurement(4.68, 13.4)).unwrap();
        let c = tracker.step(now, &measurement(4.68, 13.4));
        assert_eq!(c.status, Status::Tracking);
        // The closest point to x = 4.68 is 2.68 m along the plan: ≈ 0.2 s at 13.4 m/s.
        assert!(
            (c.tracking.reference_time - 0.2).abs() < 0.01,
            "{:?}",
            c.tracking
        );
        assert!(c.brake_torque > 0.0);
        let a = tracker.planned_acceleration().unwrap();
        assert!(a < -1.0, "planned deceleration {a}");
    }

    /// A replan on the tracker's clock: the reference time continues from the shifted
    /// trajectory, the clock never runs backwards, and a plan on another clock is re-shifted.
    #[test]
    fn replans_keep_one_clock() {
        let v = Vehicle::mkz();
        let f = PathTracking::new(&v, &ControlSettings::default(), 1.0, 3250.0).unwrap();
        let t0 = Duration::from_secs(5);
        let mut tracker = f.build(&plan(t0, t0, Point::new(0.0, 0.0), 13.4)).unwrap();
        let now = t0 + Duration::from_secs(1);
        tracker.step(now, &measurement(12.0, 12.0));
        // Replanned from x = 12 at t0 + 1 s, on the tracker's clock.
        let replan = plan(now, t0, Point::new(12.0, 0.0), 12.0);
        assert!((replan.plan.trajectory.start_time() - 1.0).abs() < 1e-12);
        assert!(tracker.replan(replan));
        let later = now + Duration::from_millis(2);
        let c = tracker.step(later, &measurement(12.03, 12.0));
        assert_eq!(c.status, Status::Tracking);
        assert!(
            (c.tracking.reference_time - 1.0).abs() < 0.01,
            "{:?}",
            c.tracking
        );
        // The same replan made on its own clock (origin = start) is shifted by the tracker.
        let own = plan(now, now, Point::new(12.0, 0.0), 12.0);
        assert!(tracker.replan(own));
        assert!((tracker.controller().trajectory().start_time() - 1.0).abs() < 1e-9);
        let c = tracker.step(later + Duration::from_millis(2), &measurement(12.05, 12.0));
        assert_eq!(c.status, Status::Tracking);
    }

    /// With the model-predictive law the tracker of a ready plan is prepared before the
    /// trigger: the first step after it is warm-started (no more ADMM iterations than a steady
    /// step, where a cold one takes twice as many), its command the MPC's; a trigger on
    /// another plan builds its tracker then, as before.
    #[test]
    fn the_first_model_predictive_step_after_the_trigger_is_warm() {
        let v = Vehicle::mkz();
        let control = ControlSettings {
            law: Law::Mpc,
            ..ControlSettings::default()
        };
        let mut f = PathTracking::new(&v, &control, 1.0, 3250.0).unwrap();
        let planned_at = Duration::from_secs(10);
        let p = plan(planned_at, planned_at, Point::new(-2.68, 0.0), 13.4);
        let trigger = planned_at + Duration::from_millis(200);
        let iterations = |t: &mut PathTracker| -> Vec<usize> {
            (0..10_u64)
                .map(|i| {
                    let now = trigger + Duration::from_millis(20 * i);
                    let c = t.step(now, &measurement(13.4 * 0.02 * i as f64, 13.4));
                    assert_eq!(c.status, Status::Tracking, "step {i}");
                    t.controller().mpc_in_force().map_or(0, |p| p.iterations)
                })
                .collect()
        };
        f.prepare(&p, &measurement(-2.68, 13.4));
        let mut prepared = f.take(&p).unwrap();
        assert!(
            f.prepared.is_none(),
            "a prepared tracker serves one trigger"
        );
        let mut built = f.take(&p).unwrap();
        let (warm, cold) = (iterations(&mut prepared), iterations(&mut built));
        let steady = *cold[1..].iter().max().unwrap();
        assert!(
            warm[0] <= steady,
            "prepared {warm:?}, built at the trigger {cold:?}"
        );
        assert!(
            cold[0] >= 2 * steady,
            "prepared {warm:?}, built at the trigger {cold:?}"
        );
        // A trigger on another plan than the prepared one: built then, cold.
        f.prepare(&p, &measurement(-2.68, 13.4));
        let mut other = f
            .take(&ReadyPlan {
                id: p.id + 1,
                ..p.clone()
            })
            .unwrap();
        assert_eq!(iterations(&mut other)[0], cold[0]);
        // The other laws prepare nothing.
        let lqr_control = ControlSettings {
            law: Law::Lqr,
            ..ControlSettings::default()
        };
        let mut lqr = PathTracking::new(&v, &lqr_control, 1.0, 3250.0).unwrap();
        lqr.prepare(&p, &measurement(-2.68, 13.4));
        assert!(lqr.prepared.is_none());
    }
}
