//! Pre-planning: the supervisor asks for a stop plan along the latest SafePath from the latest
//! pose; the shell runs [`PlanRequest::execute`] off the frame path (a worker thread) and hands
//! the [`PlanOutcome`] back with `Supervisor::handle_plan`.

use std::time::Duration;

use estop_core::planning::{Point, StopOptions, StopPlan, Waypoints, plan_stop};

/// A planning job.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// Identifier echoed in the outcome.
    pub id: u64,
    /// Sequence id of the SafePath.
    pub seq: u8,
    /// Waypoints, world frame.
    pub points: Vec<Point>,
    /// Speed at the start of the plan, m/s.
    pub speed: f64,
    /// Heading at the start, rad.
    pub heading: f64,
    /// Supervisor time of the measurement the plan starts from.
    pub start: Duration,
    /// Options of `plan_stop` (heading is set from `heading`).
    pub options: StopOptions,
}

/// The result of a planning job.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    /// The request's identifier.
    pub id: u64,
    /// The request's start time.
    pub start: Duration,
    /// The plan or why there is none.
    pub result: Result<StopPlan, estop_core::Error>,
}

impl PlanRequest {
    /// Runs estop-core's `plan_stop` (section 3.2 / 4.2); pure and deterministic.
    pub fn execute(&self) -> PlanOutcome {
        let options = StopOptions {
            heading: Some(self.heading),
            ..self.options
        };
        let result = Waypoints::new(self.points.clone())
            .and_then(|w| plan_stop(&w, self.speed.max(0.0), &options));
        PlanOutcome {
            id: self.id,
            start: self.start,
            result,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_a_straight_path_and_reports_errors() {
        let points: Vec<Point> = (0..6)
            .map(|i| Point::new(10.0 * f64::from(i), 0.0))
            .collect();
        let req = PlanRequest {
            id: 1,
            seq: 0,
            points,
            speed: 10.0,
            heading: 0.0,
            start: Duration::ZERO,
            options: StopOptions::default(),
        };
        let out = req.execute();
        let plan = out.result.unwrap();
        assert!((plan.trajectory.state(plan.trajectory.end_time()).speed()).abs() < 1e-6);
        let bad = PlanRequest {
            points: vec![Point::zeros(), Point::zeros()],
            ..req
        };
        assert!(bad.execute().result.is_err());
    }
}
