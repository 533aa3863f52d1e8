//! Pre-planning and replanning: the supervisor asks for a stop plan along the latest SafePath
//! from the latest pose; the shell runs [`PlanRequest::execute`] off the frame path and off the
//! control loop (the planner thread) and hands the [`PlanOutcome`] back with
//! `Supervisor::handle_plan`.
//!
//! Where a plan starts: at the point of the SafePath's curve (estop-core's [`PathCurve`]: the
//! geometry its waypoints mean) closest to the measured position, heading along the curve,
//! then the waypoints ahead of that point. The measured position and heading never enter the
//! plan's geometry: planned from a noisy position half a metre before a waypoint, the first
//! segment would have to bend by the position's noise and the polyline's corner within a
//! fraction of a second (tens of m/s² of lateral acceleration), and a replan from a state
//! with a heading error would draw a new path swinging around the old one. The tracker
//! measures and corrects the car's offset from the curve; the plan re-times the stop from the
//! measured speed along the same path.
//!
//! Time base: a plan's trajectory starts (t = 0) at the state it was planned from. A replan
//! after the trigger must be followed by a tracker whose clock started at an earlier plan's
//! start (its `origin`), so its trajectory is shifted by `start − origin` here, on the planner
//! thread (`Trajectory::shifted`), and the tracker's clock never runs backwards.

use std::time::Duration;

use estop_core::planning::{PathCurve, Point, StopOptions, StopPlan, Waypoints, plan_stop};

/// A plan's verdict (feasible, marginal or infeasible), as logged with each ready plan.
pub use estop_core::planning::Verdict;

/// A planning job.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// Identifier echoed in the outcome.
    pub id: u64,
    /// Sequence id of the SafePath.
    pub seq: u8,
    /// The SafePath's waypoints, world frame.
    pub points: Vec<Point>,
    /// The measured position the plan starts from (on the path's curve, closest to it), m.
    pub position: Point,
    /// Speed at the start of the plan, m/s.
    pub speed: f64,
    /// The measured heading, rad (logged; the plan heads along the path's curve).
    pub heading: f64,
    /// Supervisor time of the measurement the plan starts from.
    pub start: Duration,
    /// Supervisor time the trajectory's t = 0 is put at (≤ `start`; `start` in PASSIVE).
    pub origin: Duration,
    /// Options of `plan_stop` (the heading is the path curve's at the start; the start
    /// acceleration is the planned one at a replan, 0 in PASSIVE).
    pub options: StopOptions,
}

/// The result of a planning job.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    /// The request's identifier.
    pub id: u64,
    /// The request's start time.
    pub start: Duration,
    /// The request's origin (trajectory t = 0).
    pub origin: Duration,
    /// The plan or why there is none.
    pub result: Result<StopPlan, estop_core::Error>,
}

impl PlanRequest {
    /// Runs estop-core's `plan_stop` (section 3.2 / 4.2) from the point of the path's curve
    /// closest to `position` (see the module documentation); pure and deterministic.
    pub fn execute(&self) -> PlanOutcome {
        let offset = self.start.saturating_sub(self.origin).as_secs_f64();
        let result = Waypoints::new(self.points.clone())
            .and_then(|w| PathCurve::new(&w))
            .and_then(|curve| {
                let from = curve.closest(&self.position)?;
                let options = StopOptions {
                    heading: Some(from.heading),
                    ..self.options
                };
                plan_stop(&curve.ahead_of(&from)?, self.speed.max(0.0), &options)
            })
            .and_then(|plan| {
                if offset > 0.0 {
                    Ok(StopPlan {
                        trajectory: plan.trajectory.shifted(offset)?,
                        ..plan
                    })
                } else {
                    Ok(plan)
                }
            });
        PlanOutcome {
            id: self.id,
            start: self.start,
            origin: self.origin.min(self.start),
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
            position: Point::zeros(),
            speed: 10.0,
            heading: 0.0,
            start: Duration::ZERO,
            origin: Duration::ZERO,
            options: StopOptions::default(),
        };
        let out = req.execute();
        let plan = out.result.unwrap();
        assert!((plan.trajectory.state(plan.trajectory.end_time()).speed()).abs() < 1e-6);
        assert_eq!(plan.trajectory.start_time(), 0.0);
        // A replan for a tracker whose clock started 1.5 s earlier: the same plan, shifted.
        let replan = PlanRequest {
            start: Duration::from_millis(2500),
            origin: Duration::from_millis(1000),
            ..req.clone()
        }
        .execute();
        let shifted = replan.result.unwrap().trajectory;
        assert_eq!(replan.origin, Duration::from_millis(1000));
        assert!((shifted.start_time() - 1.5).abs() < 1e-12);
        for t in [0.0, 0.7, 2.0, plan.trajectory.end_time()] {
            let (a, b) = (plan.trajectory.state(t), shifted.state(t + 1.5));
            assert!((a.position - b.position).norm() < 1e-9, "at {t}");
            assert!((a.velocity - b.velocity).norm() < 1e-9, "at {t}");
        }
        let bad = PlanRequest {
            points: vec![Point::zeros(), Point::zeros()],
            ..req
        };
        assert!(bad.execute().result.is_err());
    }
}
