//! The stop itself: a [`StopController`] turns measurements into actuator commands once the
//! gateway has taken over.
//!
//! Two controllers exist behind the same trait: the path-tracking controller that follows the
//! pre-planned stop along the SafePath (installed through a [`TrackerFactory`]; the default
//! [`NoTracker`] installs none), and the straight-ahead [`fallback::FallbackStop`] used when
//! there is no path, a stale one, a planning error, or no tracker.

pub mod fallback;

use std::time::Duration;

use estop_core::control::{Command, Measurement};
use estop_core::planning::StopPlan;

/// A controller that stops the vehicle. Called once per control period while the gateway
/// drives; `now` is the supervisor's clock.
pub trait StopController: Send {
    /// One control step.
    fn step(&mut self, now: Duration, measurement: &Measurement) -> Command;
}

/// A ready plan handed to the tracker factory at the trigger.
#[derive(Debug, Clone)]
pub struct ReadyPlan {
    /// Identifier of the planning request.
    pub id: u64,
    /// The plan (trajectory time 0 = `start`).
    pub plan: StopPlan,
    /// Supervisor time the plan's trajectory starts at (the time of the measurement it was
    /// planned from).
    pub start: Duration,
}

/// Builds the path-tracking controller for a ready plan at the trigger. The seam where
/// estop-core's path-tracking controller is plugged in.
pub trait TrackerFactory: Send {
    /// False when no tracker can ever be built (the status then reports the fallback).
    fn available(&self) -> bool {
        true
    }

    /// A controller following `plan` from `measurement` at `now`, or None when the plan cannot
    /// be followed (the supervisor then uses the fallback and reports why).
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
