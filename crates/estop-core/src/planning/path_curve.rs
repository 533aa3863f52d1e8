//! The geometry a path of waypoints means: eq. (13)'s minimum-jerk spline through the waypoints
//! with arrival times at a constant speed and that speed along the first and last segments.
//!
//! Scaling every time by the same factor scales the velocity and leaves the curve unchanged
//! (the cost ∫‖x⃛‖² dt scales uniformly), so the curve does not depend on the speed: it is the
//! path's shape, with a tangent and a curvature at every point, where the polyline of the
//! waypoints has corners. Its trajectory runs at about 1 m/s, so its time is about the arc
//! length.
//!
//! A stop planned from a point **on this curve**, heading along its tangent, follows the same
//! path as one planned from the path's start: where a plan starts between two waypoints (the
//! gateway plans every 0.2 s from wherever the car is), starting from the measured position
//! and heading instead would put the position's noise and the polyline's corner into the first
//! segment's geometry, which at half a metre asks tens of m/s² of lateral acceleration.
//! [`PathCurve::ahead_of`] gives that stop's start and waypoints.

use crate::control::reference::{ReferenceConfig, ReferenceTracker, path_point};
use crate::error::Result;
use crate::planning::min_jerk::{BoundaryConditions, min_jerk};
use crate::planning::trajectory::Trajectory;
use crate::planning::waypoints::{Point, Waypoints};

/// A waypoint closer than this to the start, m along the path, is dropped from a stop planned
/// from a point of the curve: the start's tangent keeps the plan on the curve there, and a
/// first segment this short would have to bend within a fraction of a second.
pub const MIN_FIRST_SEGMENT: f64 = 2.0;

/// Largest curvature reported, 1/m (far tighter than any car turns: the clamp only keeps the
/// value finite at a cusp).
const MAX_CURVATURE: f64 = 10.0;

/// A point of the curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Curve time, s (about the arc length from the first waypoint, m).
    pub along: f64,
    /// Position, m.
    pub position: Point,
    /// Heading of the tangent, rad, counter-clockwise from +x.
    pub heading: f64,
    /// Signed curvature, 1/m, positive to the left.
    pub curvature: f64,
}

/// The path's curve (see the module documentation).
#[derive(Debug, Clone)]
pub struct PathCurve {
    waypoints: Waypoints,
    trajectory: Trajectory,
}

impl PathCurve {
    /// The curve of `waypoints` (the min-jerk solve of eq. 13 at 1 m/s).
    pub fn new(waypoints: &Waypoints) -> Result<Self> {
        let times = waypoints.cumulative_distance().to_vec();
        let p = waypoints.points();
        let direction = |a: Option<&Point>, b: Option<&Point>| match (a, b) {
            (Some(a), Some(b)) => (b - a).normalize(),
            _ => Point::x(),
        };
        let n = p.len();
        let boundary = BoundaryConditions {
            start_velocity: direction(p.first(), p.get(1)),
            start_acceleration: Point::zeros(),
            end_velocity: direction(p.get(n.wrapping_sub(2)), p.last()),
            end_acceleration: Point::zeros(),
        };
        Ok(PathCurve {
            trajectory: min_jerk(waypoints, &times, &boundary)?,
            waypoints: waypoints.clone(),
        })
    }

    /// The curve as a trajectory at about 1 m/s.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The waypoints.
    pub fn waypoints(&self) -> &Waypoints {
        &self.waypoints
    }

    /// The point of the curve at curve time `along` (clamped to the curve).
    pub fn at(&self, along: f64) -> CurvePoint {
        let p = path_point(&self.trajectory, along, MAX_CURVATURE, Point::x());
        CurvePoint {
            along: p.time,
            position: p.position,
            heading: p.heading,
            curvature: p.curvature,
        }
    }

    /// The point of the curve closest to `position` (over the whole curve; before its start or
    /// beyond its end, that end).
    pub fn closest(&self, position: &Point) -> Result<CurvePoint> {
        let config = ReferenceConfig {
            max_curvature: MAX_CURVATURE,
            ..ReferenceConfig::default()
        };
        let mut tracker = ReferenceTracker::new(&self.trajectory, config)?;
        tracker.reset(&self.trajectory, position);
        Ok(self.at(tracker.time()))
    }

    /// A stop's path from the curve's point `from`: that point, then the waypoints more than
    /// [`MIN_FIRST_SEGMENT`] ahead of it along the curve (at least the last one). Errors name
    /// `waypoints` when no two points remain.
    pub fn ahead_of(&self, from: &CurvePoint) -> Result<Waypoints> {
        let cumulative = self.waypoints.cumulative_distance();
        let mut points = Vec::with_capacity(cumulative.len() + 1);
        points.push(from.position);
        let last = self.waypoints.len().saturating_sub(1);
        for (i, (p, &s)) in self.waypoints.points().iter().zip(cumulative).enumerate() {
            let ahead = s - from.along;
            if ahead > MIN_FIRST_SEGMENT || (i == last && ahead > Waypoints::MIN_SPACING) {
                points.push(*p);
            }
        }
        Waypoints::new(points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{LANE_CHANGE_WAYPOINTS, lane_change};

    fn lane() -> Waypoints {
        lane_change(LANE_CHANGE_WAYPOINTS).unwrap()
    }

    #[test]
    fn the_curve_passes_through_the_waypoints_and_does_not_depend_on_the_speed() {
        let w = lane();
        let curve = PathCurve::new(&w).unwrap();
        for (p, &s) in w.points().iter().zip(w.cumulative_distance()) {
            assert!((curve.at(s).position - p).norm() < 1e-9);
        }
        // The same solve at 15 m/s: the same curve, 15 times faster.
        let times: Vec<f64> = w.cumulative_distance().iter().map(|s| s / 15.0).collect();
        let (u0, u1) = (Point::x(), Point::x());
        let fast = min_jerk(
            &w,
            &times,
            &BoundaryConditions {
                start_velocity: u0 * 15.0,
                start_acceleration: Point::zeros(),
                end_velocity: u1 * 15.0,
                end_acceleration: Point::zeros(),
            },
        )
        .unwrap();
        for k in 0..=100 {
            let s = w.length() * f64::from(k) / 100.0;
            let a = curve.trajectory().state(s).position;
            let b = fast.state(s / 15.0).position;
            assert!((a - b).norm() < 1e-8, "at {s}: {a:?} {b:?}");
        }
        // The lane change's curvature: y = D (s − sin 2πs / 2π), peak y'' = 2π D / ℓ².
        let peak = (0..=700)
            .map(|k| curve.at(f64::from(k) * 0.1).curvature.abs())
            .fold(0.0, f64::max);
        let exact = 2.0 * std::f64::consts::PI * 4.0 / 625.0;
        assert!((peak - exact).abs() < 0.15 * exact, "{peak} vs {exact}");
    }

    #[test]
    fn a_stop_from_the_curve_starts_on_it_and_skips_a_waypoint_just_ahead() {
        let w = lane();
        let curve = PathCurve::new(&w).unwrap();
        // 1 cm off the curve, 0.6 m before the waypoint at x = 25.
        let on = curve.at(24.4 + 0.2);
        let normal = Point::new(-on.heading.sin(), on.heading.cos());
        let car = on.position + normal * 0.01;
        let from = curve.closest(&car).unwrap();
        assert!((from.position - on.position).norm() < 1e-6);
        assert!((from.heading - on.heading).abs() < 1e-6);
        let path = curve.ahead_of(&from).unwrap();
        assert_eq!(path.first(), from.position);
        assert!(
            path.points()[1].x > 29.0,
            "the waypoint 0.6 m ahead is dropped"
        );
        assert_eq!(path.last(), w.last());
        // At the path's end only the last waypoint remains ahead.
        let near_end = curve.closest(&Point::new(69.0, 4.0)).unwrap();
        assert_eq!(curve.ahead_of(&near_end).unwrap().len(), 2);
        let at_end = curve.closest(&Point::new(75.0, 4.0)).unwrap();
        assert!(curve.ahead_of(&at_end).is_err());
    }
}
