//! The plan scheduler: the SafePath held, the planning jobs asked of the shell, their retries
//! and the plan kept ready for a trigger; after the trigger, the replans.
//!
//! * PASSIVE: a stop plan along the latest fresh SafePath from the latest pose is asked for when
//!   a new path arrives and every `replan_period`; a job left unanswered for [`PLAN_RETRY`] is
//!   given up and asked again. The newest answer is the plan a trigger uses.
//! * Tracking (after the trigger): a material difference between the measured state and the
//!   plan asks for a replan from the measured state along the path held since the trigger (see
//!   [`crate::settings::ReplanSettings`]), at most every `replan.interval`.
//!
//! Only the answer to the job last asked for is used; the trigger, the hand-over to the
//! fallback and the reset forget the job under way.

use std::time::Duration;

use estop_core::control::{Command, Measurement};
use estop_core::planning::{Point, StopOptions};

use crate::codec::estop::PlanSource;
use crate::codec::safe_path::{SafePathHeader, SafePathPoint};
use crate::measurement::MeasurementState;
use crate::planning::{PlanOutcome, PlanRequest};
use crate::safe_path::{Intake, SafePathAssembler, WorldPath, to_world};
use crate::settings::Settings;
use crate::stop::ReadyPlan;

/// How long a planning job may stay unanswered before another is issued.
pub const PLAN_RETRY: Duration = Duration::from_secs(1);

/// What a SafePath that completed became.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathIntake {
    /// Held, in the world frame, for the next plans.
    Received {
        /// Sequence id.
        seq: u8,
        /// Number of points.
        points: usize,
    },
    /// Its pose stamp is unknown or too old: not used.
    Rejected {
        /// Sequence id.
        seq: u8,
    },
}

/// A replan asked for while tracking, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Replan {
    /// The job.
    pub request: PlanRequest,
    /// Measured minus planned speed, m/s.
    pub speed_error: f64,
    /// Lateral error e₁, m.
    pub lateral_error: f64,
    /// Heading error e₂, rad.
    pub heading_error: f64,
}

/// The plan scheduler (see the module documentation).
#[derive(Debug, Clone)]
pub struct PlanScheduler {
    assembler: SafePathAssembler,
    path: Option<WorldPath>,
    path_dirty: bool,
    next_plan_id: u64,
    /// The job under way: its id and when it was asked for.
    outstanding: Option<(u64, Duration)>,
    last_plan_request: Option<Duration>,
    plan: Option<ReadyPlan>,
    /// The running tracker's time origin (a replan's trajectory is shifted onto it).
    tracking_origin: Duration,
    last_replan_request: Option<Duration>,
}

impl Default for PlanScheduler {
    fn default() -> Self {
        PlanScheduler {
            assembler: SafePathAssembler::default(),
            path: None,
            path_dirty: false,
            next_plan_id: 1,
            outstanding: None,
            last_plan_request: None,
            plan: None,
            tracking_origin: Duration::ZERO,
            last_replan_request: None,
        }
    }
}

impl PlanScheduler {
    /// A SafePathHeader opens a new path.
    pub fn path_header(&mut self, h: &SafePathHeader) {
        self.assembler.header(h);
    }

    /// A SafePath point; when it completes the path, the path is put in the world frame with
    /// the pose its header refers to (received within `path_max_age`) and held.
    pub fn path_point(
        &mut self,
        now: Duration,
        p: &SafePathPoint,
        meas: &MeasurementState,
        path_max_age: Duration,
    ) -> Option<PathIntake> {
        let Intake::Complete {
            seq,
            pose_stamp,
            points,
        } = self.assembler.point(p)
        else {
            return None;
        };
        Some(match meas.pose_with_stamp(now, pose_stamp, path_max_age) {
            Some((pose, at)) => {
                let n = points.len();
                self.path = Some(WorldPath {
                    seq,
                    points: to_world(&pose, &points),
                    pose_time: at,
                });
                self.path_dirty = true;
                PathIntake::Received { seq, points: n }
            }
            None => PathIntake::Rejected { seq },
        })
    }

    /// The SafePath held (the latest complete one, in the world frame), however old.
    pub fn path(&self) -> Option<&WorldPath> {
        self.path.as_ref()
    }

    fn fresh_path(&self, now: Duration, max_age: Duration) -> Option<&WorldPath> {
        self.path
            .as_ref()
            .filter(|path| now.saturating_sub(path.pose_time) <= max_age)
    }

    /// The ready plan, if its path and the plan itself are not older than `max_age`.
    pub fn usable_plan(&self, now: Duration, max_age: Duration) -> Option<&ReadyPlan> {
        self.fresh_path(now, max_age)?;
        self.plan
            .as_ref()
            .filter(|p| now.saturating_sub(p.start) <= max_age)
    }

    /// The stop a trigger at `now` would use, with the plan for a path-tracking stop.
    pub fn decide(
        &self,
        now: Duration,
        max_age: Duration,
        tracker_available: bool,
    ) -> (PlanSource, Option<&ReadyPlan>) {
        if self.path.is_none() {
            return (PlanSource::FallbackNoPath, None);
        }
        if self.fresh_path(now, max_age).is_none() {
            return (PlanSource::FallbackStalePath, None);
        }
        match self.usable_plan(now, max_age) {
            Some(plan) if tracker_available => (PlanSource::SafePath, Some(plan)),
            Some(_) => (PlanSource::FallbackNoTracker, None),
            None if self.plan.is_some() => (PlanSource::FallbackStalePath, None),
            // Planning failed, or the first plan of this path is not back yet.
            None => (PlanSource::FallbackPlanError, None),
        }
    }

    /// The trigger: the stop the supervisor takes, and the ready plan when it tracks one (whose
    /// time origin becomes the tracker's). A job still running was asked for in PASSIVE: its
    /// answer is not used.
    pub fn start_stop(
        &mut self,
        now: Duration,
        max_age: Duration,
        tracker_available: bool,
    ) -> (PlanSource, Option<ReadyPlan>) {
        let (source, with_plan) = self.decide(now, max_age, tracker_available);
        let with_plan = with_plan.is_some();
        self.outstanding = None;
        self.last_replan_request = None;
        let plan = if with_plan { self.plan.take() } else { None };
        if let Some(p) = &plan {
            self.tracking_origin = p.origin;
        }
        (source, plan)
    }

    /// Forgets the job under way (the fallback took over: no replan can be followed).
    pub fn cancel(&mut self) {
        self.outstanding = None;
    }

    /// The stop is over (reset): no job under way, no replan interval running.
    pub fn end_stop(&mut self) {
        self.outstanding = None;
        self.last_replan_request = None;
    }

    fn job_running(&self, now: Duration) -> bool {
        self.outstanding
            .is_some_and(|(_, at)| now.saturating_sub(at) < PLAN_RETRY)
    }

    fn request(
        &mut self,
        from: (Point, f64, f64),
        start: Duration,
        origin: Duration,
        options: StopOptions,
    ) -> Option<PlanRequest> {
        let path = self.path.as_ref()?;
        let (position, heading, speed) = from;
        let request = plan_request(
            self.next_plan_id,
            path,
            position,
            heading,
            speed,
            start,
            origin,
            options,
        );
        self.next_plan_id += 1;
        self.outstanding = Some((request.id, start));
        Some(request)
    }

    /// PASSIVE: the planning job due at `now`, if any (a new path, or `replan_period` since
    /// the last job, with no job running and a fresh path, pose and speed).
    pub fn poll_request(
        &mut self,
        now: Duration,
        s: &Settings,
        meas: &MeasurementState,
    ) -> Option<PlanRequest> {
        self.fresh_path(now, s.path_max_age)?;
        if self.job_running(now) {
            return None;
        }
        let periodic = self
            .last_plan_request
            .is_none_or(|at| now.saturating_sub(at) >= s.replan_period);
        if !(self.path_dirty || periodic) {
            return None;
        }
        let (Some(pose), Some(speed)) = (meas.pose_at(now), meas.speed(now)) else {
            return None;
        };
        let request = self.request(
            (pose.position, pose.heading, speed),
            now,
            now,
            s.plan_options,
        )?;
        self.last_plan_request = Some(now);
        self.path_dirty = false;
        Some(request)
    }

    /// While tracking: the replan due when the measured state `m` differs materially from the
    /// plan at the closest point (`command.tracking`), if none ran in the last
    /// `replan.interval`. `planned_acceleration` gives the replan's start acceleration.
    pub fn poll_replan(
        &mut self,
        now: Duration,
        s: &Settings,
        m: &Measurement,
        command: &Command,
        planned_acceleration: impl FnOnce() -> Option<f64>,
    ) -> Option<Replan> {
        let r = s.replan;
        if !r.enabled
            || self.job_running(now)
            || self
                .last_replan_request
                .is_some_and(|at| now.saturating_sub(at) < r.interval)
            || !(m.speed.is_finite() && m.speed >= r.min_speed)
        {
            return None;
        }
        let t = &command.tracking;
        let speed_error = m.speed - t.reference_speed;
        let material = speed_error.abs() > r.speed_error
            || t.e1.abs() > r.lateral_error
            || t.e2.abs() > r.heading_error;
        // The path held since the trigger: the stop is committed to it, however old it gets.
        if !material || self.path.is_none() {
            return None;
        }
        let options = StopOptions {
            start_acceleration: planned_acceleration().unwrap_or(0.0),
            ..s.plan_options
        };
        let origin = self.tracking_origin;
        let request = self.request((m.position, m.heading, m.speed), now, origin, options)?;
        self.last_replan_request = Some(now);
        Some(Replan {
            request,
            speed_error,
            lateral_error: t.e1,
            heading_error: t.e2,
        })
    }

    /// The answer to a job: None unless it answers the job under way (which it ends). The
    /// caller keeps a PASSIVE answer with [`PlanScheduler::keep`] or hands a replan to the
    /// tracker.
    pub fn answer(&mut self, outcome: PlanOutcome) -> Option<Result<ReadyPlan, estop_core::Error>> {
        if self.outstanding.map(|(id, _)| id) != Some(outcome.id) {
            return None;
        }
        self.outstanding = None;
        let id = outcome.id;
        Some(outcome.result.map(|plan| ReadyPlan {
            id,
            plan,
            start: outcome.start,
            origin: outcome.origin,
        }))
    }

    /// PASSIVE: the plan a trigger uses from now on (None after a failure: no stale plan).
    pub fn keep(&mut self, plan: Option<ReadyPlan>) {
        self.plan = plan;
    }
}

/// A planning job from `position` (heading `heading`, `speed`) along `path` (the job starts the
/// plan on the path's curve: see [`crate::planning`]).
#[allow(clippy::too_many_arguments)]
fn plan_request(
    id: u64,
    path: &WorldPath,
    position: Point,
    heading: f64,
    speed: f64,
    start: Duration,
    origin: Duration,
    options: StopOptions,
) -> PlanRequest {
    PlanRequest {
        id,
        seq: path.seq,
        points: path.points.clone(),
        position,
        speed: speed.max(0.0),
        heading,
        start,
        origin,
        options,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::dbw_report::WheelSpeed;
    use crate::codec::pose::{Pose, PoseMotion};
    use estop_core::control::Tracking;
    use estop_core::planning::StopPlan;

    const MS: Duration = Duration::from_millis(1);

    /// A measurement state with a pose at x = 100 m (stamp 1) and a speed, received at `at`.
    fn meas(at: Duration, speed: f64) -> MeasurementState {
        let s = Settings::default();
        let mut m = MeasurementState::new(
            s.measurement_max_age,
            s.vehicle.wheel_radius,
            s.vehicle.steering_ratio,
        );
        m.pose(
            at,
            &Pose {
                x: 100.0,
                y: 0.0,
                stamp: 1,
                valid: true,
            },
        );
        m.pose_motion(
            at,
            &PoseMotion {
                heading: 0.0,
                speed,
                yaw_rate: 0.0,
                stamp: 1,
            },
        );
        let w = speed / s.vehicle.wheel_radius;
        m.wheel_speed(
            at,
            &WheelSpeed {
                front_left: w,
                front_right: w,
                rear_left: w,
                rear_right: w,
            },
        );
        m
    }

    fn with_path(pose_time: Duration) -> PlanScheduler {
        PlanScheduler {
            path: Some(WorldPath {
                seq: 3,
                points: (0..8)
                    .map(|i| Point::new(100.0 + 10.0 * f64::from(i), 0.0))
                    .collect(),
                pose_time,
            }),
            path_dirty: true,
            ..PlanScheduler::default()
        }
    }

    fn ready(id: u64, start: Duration) -> ReadyPlan {
        let req = PlanRequest {
            id,
            seq: 3,
            points: vec![
                Point::new(0.0, 0.0),
                Point::new(10.0, 0.0),
                Point::new(20.0, 0.0),
            ],
            position: Point::zeros(),
            speed: 5.0,
            heading: 0.0,
            start,
            origin: start,
            options: StopOptions::default(),
        };
        let out = req.execute();
        ReadyPlan {
            id,
            plan: out.result.unwrap(),
            start,
            origin: start,
        }
    }

    fn answer_to(
        request: &PlanRequest,
        result: Result<StopPlan, estop_core::Error>,
    ) -> PlanOutcome {
        PlanOutcome {
            id: request.id,
            start: request.start,
            origin: request.origin,
            result,
        }
    }

    /// A path and a plan are usable up to `path_max_age` old, not a nanosecond more; the
    /// decision names why a stop would not track.
    #[test]
    fn paths_and_plans_are_fresh_up_to_their_age_limit() {
        let age = Settings::default().path_max_age;
        let t0 = 10 * MS;
        let mut p = PlanScheduler::default();
        assert_eq!(p.decide(t0, age, true).0, PlanSource::FallbackNoPath);
        p = with_path(t0);
        assert_eq!(p.decide(t0, age, true).0, PlanSource::FallbackPlanError);
        p.keep(Some(ready(1, t0 + 5 * MS)));
        assert_eq!(p.decide(t0 + age, age, true).0, PlanSource::SafePath);
        assert!(p.usable_plan(t0 + age, age).is_some());
        assert_eq!(
            p.decide(t0 + age, age, false).0,
            PlanSource::FallbackNoTracker
        );
        let stale = t0 + age + Duration::from_nanos(1);
        assert_eq!(p.decide(stale, age, true).0, PlanSource::FallbackStalePath);
        assert!(p.usable_plan(stale, age).is_none());
        // A fresh path with a plan older than the limit: stale too (not a planning error).
        let mut q = with_path(t0 + 500 * MS);
        q.keep(Some(ready(1, t0)));
        assert_eq!(q.decide(t0 + age, age, true).0, PlanSource::SafePath);
        assert_eq!(q.decide(stale, age, true).0, PlanSource::FallbackStalePath);
        // The trigger takes the plan (and its origin), and only when it tracks.
        let (source, plan) = p.start_stop(t0 + age, age, true);
        assert_eq!(
            (source, plan.map(|p| p.id)),
            (PlanSource::SafePath, Some(1))
        );
        assert_eq!(p.tracking_origin, t0 + 5 * MS);
        assert!(p.plan.is_none());
        let (source, plan) = q.start_stop(t0 + age, age, false);
        assert_eq!(
            (source, plan.is_none()),
            (PlanSource::FallbackNoTracker, true)
        );
        assert!(q.plan.is_some(), "not taken when not tracked");
    }

    /// Jobs: at once for a new path, then every `replan_period`; never two at a time, unless
    /// the one under way has gone unanswered for `PLAN_RETRY`; each with a new id; only the
    /// answer to the job under way is taken.
    #[test]
    fn asks_for_jobs_when_due_and_retries_the_unanswered() {
        let s = Settings::default();
        let t0 = 10 * MS;
        let mut p = with_path(t0);
        let m = |now| meas(now, 10.0);
        let first = p.poll_request(t0, &s, &m(t0)).expect("a new path: at once");
        assert_eq!(
            (first.id, first.seq, first.start, first.origin),
            (1, 3, t0, t0)
        );
        assert_eq!(first.points[0], Point::new(100.0, 0.0));
        assert_eq!(first.points.len(), 8, "the waypoint at the vehicle dropped");
        // Unanswered: nothing until PLAN_RETRY has passed, even when a new path arrives.
        p.path_dirty = true;
        let retry = t0 + PLAN_RETRY;
        assert!(
            p.poll_request(retry - Duration::from_nanos(1), &s, &m(t0 + 900 * MS))
                .is_none()
        );
        p.path = Some(WorldPath {
            pose_time: t0 + 900 * MS,
            ..p.path.clone().unwrap()
        });
        let second = p
            .poll_request(retry, &s, &m(t0 + 900 * MS))
            .expect("retried");
        assert_eq!(second.id, 2);
        // The late answer to the first job is not taken; the answer to the second is.
        assert!(
            p.answer(answer_to(
                &first,
                Err(estop_core::Error::invalid(
                    estop_core::Domain::Planning,
                    "waypoints",
                    "x"
                ))
            ))
            .is_none()
        );
        let plan = ready(2, retry).plan;
        let got = p.answer(answer_to(&second, Ok(plan))).unwrap().unwrap();
        assert_eq!((got.id, got.start, got.origin), (2, retry, retry));
        assert!(
            p.answer(answer_to(
                &second,
                Err(estop_core::Error::invalid(
                    estop_core::Domain::Planning,
                    "waypoints",
                    "x"
                ))
            ))
            .is_none(),
            "answered once"
        );
        // Periodic: replan_period after the last job, not before.
        let next = retry + s.replan_period;
        assert!(
            p.poll_request(next - Duration::from_nanos(1), &s, &m(next - 100 * MS))
                .is_none()
        );
        let third = p
            .poll_request(next, &s, &m(next - 100 * MS))
            .expect("periodic");
        assert_eq!(third.id, 3);
        // A stale path, a missing pose or speed: no job.
        let mut old = with_path(t0);
        assert!(
            old.poll_request(t0 + s.path_max_age + MS, &s, &m(t0 + s.path_max_age))
                .is_none()
        );
        assert!(
            old.poll_request(t0, &s, &meas(Duration::from_secs(5), 1.0))
                .is_none()
        );
    }

    fn tracking(reference_speed: f64, e1: f64, e2: f64) -> Command {
        Command {
            tracking: Tracking {
                reference_speed,
                e1,
                e2,
                ..Tracking::default()
            },
            ..Command::default()
        }
    }

    fn measured(speed: f64) -> Measurement {
        Measurement {
            position: Point::new(120.0, 0.4),
            heading: 0.05,
            yaw_rate: 0.0,
            speed,
            steering_angle: 0.0,
        }
    }

    /// Replans: when any of the speed, lateral and heading errors exceeds its threshold (not
    /// at it), above the minimum speed, at most every interval, with no job under way; from the
    /// measured state along the path held, on the tracker's clock, starting at the planned
    /// acceleration.
    #[test]
    fn replans_when_the_state_differs_materially() {
        // Thresholds exact in binary, so that "at the threshold" is exact.
        let s = Settings {
            replan: crate::settings::ReplanSettings {
                speed_error: 0.25,
                lateral_error: 0.25,
                heading_error: 0.125,
                ..crate::settings::ReplanSettings::default()
            },
            ..Settings::default()
        };
        let r = s.replan;
        let t0 = Duration::from_secs(2);
        let mut p = with_path(Duration::ZERO);
        p.tracking_origin = Duration::from_millis(1500);
        let accel = || Some(-2.5);
        // At the thresholds: nothing; just over any one of them: a replan.
        for at in [
            tracking(10.0 - r.speed_error, r.lateral_error, r.heading_error),
            tracking(10.0 + r.speed_error, -r.lateral_error, -r.heading_error),
        ] {
            assert!(p.poll_replan(t0, &s, &measured(10.0), &at, accel).is_none());
        }
        for (c, what) in [
            (
                tracking(10.0 - r.speed_error - 1e-6, 0.0, 0.0),
                "slower than planned",
            ),
            (
                tracking(10.0 + r.speed_error + 1e-6, 0.0, 0.0),
                "faster than planned",
            ),
            (tracking(10.0, -r.lateral_error - 1e-6, 0.0), "lateral"),
            (tracking(10.0, 0.0, r.heading_error + 1e-6), "heading"),
        ] {
            let mut q = p.clone();
            let replan = q
                .poll_replan(t0, &s, &measured(10.0), &c, accel)
                .expect(what);
            assert!(
                (replan.speed_error - (10.0 - c.tracking.reference_speed)).abs() < 1e-12,
                "{what}"
            );
            assert_eq!(
                (replan.lateral_error, replan.heading_error),
                (c.tracking.e1, c.tracking.e2)
            );
            let req = replan.request;
            // The path held, and the measured position the plan starts beside.
            assert_eq!(req.points, p.path.as_ref().unwrap().points, "{what}");
            assert_eq!(req.position, Point::new(120.0, 0.4), "{what}");
            assert_eq!((req.heading, req.speed), (0.05, 10.0));
            assert_eq!((req.start, req.origin), (t0, Duration::from_millis(1500)));
            assert_eq!(req.options.start_acceleration, -2.5);
            // One at a time, and not again within the interval.
            assert!(
                q.poll_replan(t0 + MS, &s, &measured(10.0), &c, accel)
                    .is_none()
            );
            q.cancel();
            assert!(
                q.poll_replan(
                    t0 + r.interval - Duration::from_nanos(1),
                    &s,
                    &measured(10.0),
                    &c,
                    accel
                )
                .is_none()
            );
            assert!(
                q.poll_replan(t0 + r.interval, &s, &measured(10.0), &c, accel)
                    .is_some(),
                "{what}"
            );
        }
        let off = tracking(10.0, 1.0, 0.0);
        // Below the minimum speed (at it still replans), unknown speed, disabled, no path.
        assert!(
            p.clone()
                .poll_replan(t0, &s, &measured(r.min_speed), &off, accel)
                .is_some()
        );
        assert!(
            p.clone()
                .poll_replan(t0, &s, &measured(r.min_speed - 1e-6), &off, accel)
                .is_none()
        );
        assert!(
            p.clone()
                .poll_replan(t0, &s, &measured(f64::NAN), &off, accel)
                .is_none()
        );
        let disabled = Settings {
            replan: crate::settings::ReplanSettings {
                enabled: false,
                ..r
            },
            ..s.clone()
        };
        assert!(
            p.clone()
                .poll_replan(t0, &disabled, &measured(10.0), &off, accel)
                .is_none()
        );
        assert!(
            PlanScheduler::default()
                .poll_replan(t0, &s, &measured(10.0), &off, accel)
                .is_none()
        );
        // No planned acceleration: the replan starts at zero.
        let req = p
            .clone()
            .poll_replan(t0, &s, &measured(10.0), &off, || None)
            .unwrap()
            .request;
        assert_eq!(req.options.start_acceleration, 0.0);
        // The stop's end forgets the interval and the job.
        let mut q = p.clone();
        assert!(
            q.poll_replan(t0, &s, &measured(10.0), &off, accel)
                .is_some()
        );
        q.end_stop();
        assert!(
            q.poll_replan(t0 + MS, &s, &measured(10.0), &off, accel)
                .is_some()
        );
    }
}
