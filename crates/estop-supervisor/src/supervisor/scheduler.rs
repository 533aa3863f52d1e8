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
use estop_core::planning::{Point, StopOptions, path_ahead};

use crate::codec::estop::PlanSource;
use crate::codec::safe_path::{SafePathHeader, SafePathPoint};
use crate::measurement::MeasurementState;
use crate::planning::{PlanOutcome, PlanRequest};
use crate::safe_path::{Intake, SafePathAssembler, WorldPath, to_world};
use crate::settings::Settings;
use crate::stop::ReadyPlan;

/// How long a planning job may stay unanswered before another is issued.
pub const PLAN_RETRY: Duration = Duration::from_secs(1);
/// Waypoints closer than this ahead of the vehicle are dropped when planning from the current
/// position, m.
const MIN_AHEAD: f64 = 0.5;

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

/// A planning job from `position` (heading `heading`, `speed`) along `path`: the position,
/// then the waypoints still ahead of it.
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
        points: path_ahead(position, heading, &path.points, MIN_AHEAD),
        speed: speed.max(0.0),
        heading,
        start,
        origin,
        options,
    }
}
