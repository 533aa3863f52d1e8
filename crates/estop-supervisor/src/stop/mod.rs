//! The stop itself: a [`StopController`] turns measurements into actuator commands once the
//! gateway has taken over.
//!
//! Two controllers exist behind the same trait: the path-tracking controller that follows the
//! pre-planned stop along the SafePath ([`tracking::PathTracker`], built at the trigger by the
//! [`tracking::PathTracking`] factory through the [`TrackerFactory`] seam; [`NoTracker`] installs
//! none), and the straight-ahead [`fallback::FallbackStop`] used when there is no path, a stale
//! one, a planning error, no tracker, or when the tracker rejects its measurements.

pub mod fallback;
pub mod tracking;

use std::time::Duration;

use estop_core::control::{Command, Measurement};
use estop_core::planning::StopPlan;

/// A controller that stops the vehicle. Called once per control period while the gateway
/// drives; `now` is the supervisor's clock.
pub trait StopController: Send {
    /// One control step.
    fn step(&mut self, now: Duration, measurement: &Measurement) -> Command;

    /// Follows `plan` from now on (a replan after the trigger). False, and nothing changes,
    /// when this controller does not follow plans.
    fn replan(&mut self, _plan: ReadyPlan) -> bool {
        false
    }

    /// The planned tangential acceleration at the current reference point, m/s² (negative
    /// when braking), the start acceleration of a replan; None when no plan is followed.
    fn planned_acceleration(&self) -> Option<f64> {
        None
    }
}

/// A ready plan handed to the tracker factory at the trigger, or to the tracker on a replan.
#[derive(Debug, Clone)]
pub struct ReadyPlan {
    /// Identifier of the planning request.
    pub id: u64,
    /// The plan; its trajectory time 0 is at `origin`.
    pub plan: StopPlan,
    /// Supervisor time of the state the plan starts from (the measurement it was planned
    /// from).
    pub start: Duration,
    /// Supervisor time of the trajectory's t = 0: `start` for a plan made in PASSIVE, the
    /// running tracker's time origin for a replan (its trajectory is shifted to it).
    pub origin: Duration,
}

/// Builds the path-tracking controller for a ready plan at the trigger. The seam where
/// estop-core's path-tracking controller is plugged in.
pub trait TrackerFactory: Send {
    /// False when no tracker can ever be built (the status then reports the fallback).
    fn available(&self) -> bool {
        true
    }

    /// Prepares the tracker of `plan` before a trigger (PASSIVE, when the plan becomes ready;
    /// `measurement` is the latest): the work that would otherwise fall on the trigger's
    /// first step. The default prepares nothing.
    fn prepare(&mut self, _plan: &ReadyPlan, _measurement: &Measurement) {}

    /// A controller following `plan` from `measurement` at `now`, or None when the plan cannot
    /// be followed (the supervisor then uses the fallback and reports why). Called at the
    /// trigger: it must not plan or design gains (that work is done before).
    fn tracker(
        &mut self,
        plan: &ReadyPlan,
        now: Duration,
        measurement: &Measurement,
    ) -> Option<Box<dyn StopController>>;
}

/// No path-tracking controller installed: every stop is the fallback.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoTracker;

impl TrackerFactory for NoTracker {
    fn available(&self) -> bool {
        false
    }

    fn tracker(
        &mut self,
        _plan: &ReadyPlan,
        _now: Duration,
        _measurement: &Measurement,
    ) -> Option<Box<dyn StopController>> {
        None
    }
}
