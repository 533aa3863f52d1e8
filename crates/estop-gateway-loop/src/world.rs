//! The world a gateway-loop run drives in: the safe path in the world frame (with a straight
//! run-up before its first waypoint when the drive before the fault starts ahead of it), the
//! reference curve the distance to the path is measured from, and the autonomy's driving before
//! the fault.
//!
//! * The **reference curve** is the path's curve (estop-core's [`PathCurve`]: eq. (13)'s
//!   spline through the points at a constant speed), the path the autonomy means, independent
//!   of what the gateway plans. The distance to the path is the true centre of gravity's e₁
//!   about its closest point (eq. 5 with the true position, the core loop's measure), found by
//!   estop-core's monotone closest-point tracker.
//! * **Before the fault** the autonomy drives the car along the curve at the entry speed: the
//!   car is where a well-behaved autonomy would have put it, with the kinematic steering angle
//!   of the curve's curvature. The car reaches the trigger point at the fault.

use estop_core::angle::wrap_angle;
use estop_core::error::{Domain, Error, Result};
use estop_core::planning::{PathCurve, Point, Trajectory, Waypoints};

/// The run-up starts this far before the car's start, m (the SafePath then always has a point
/// behind the car).
const RUN_UP_MARGIN: f64 = 5.0;

/// Most points a SafePath carries (the DBC's INDEX is 0-254).
pub const MAX_PATH_POINTS: usize = 255;

/// The car on the autonomy's rails at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RailState {
    /// Position, m.
    pub position: Point,
    /// Heading, rad, wrapped to (−π, π].
    pub heading: f64,
    /// Speed, m/s.
    pub speed: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Road-wheel angle of the curvature (kinematic single track, atan(L κ)), rad.
    pub steering_angle: f64,
}

/// The world of one run (see the module documentation).
#[derive(Debug, Clone)]
pub struct World {
    curve: PathCurve,
    end: Point,
    speed: f64,
    /// Where the car starts, m along the curve.
    start: f64,
}

impl World {
    /// The world of a run on `waypoints` entered at `speed`, the fault at `trigger` metres
    /// along the path after `fault_time` seconds of driving. Errors name `speed`, `trigger`
    /// or `waypoints` (more than [`MAX_PATH_POINTS`] − 1 of them).
    pub fn new(waypoints: &Waypoints, speed: f64, trigger: f64, fault_time: f64) -> Result<Self> {
        let d = Domain::Simulation;
        if !(speed.is_finite() && speed > 0.0) {
            return Err(Error::invalid(
                d,
                "speed",
                format!("the gateway loop drives to the fault at a speed > 0, got {speed}"),
            ));
        }
        if !(trigger.is_finite() && trigger >= 0.0 && trigger < waypoints.length()) {
            return Err(Error::invalid(
                d,
                "trigger",
                format!(
                    "must lie in [0, {}) m along the path, got {trigger}",
                    waypoints.length()
                ),
            ));
        }
        if waypoints.len() >= MAX_PATH_POINTS {
            return Err(Error::invalid(
                d,
                "waypoints",
                format!(
                    "a SafePath carries at most {} points with the run-up, got {}",
                    MAX_PATH_POINTS,
                    waypoints.len()
                ),
            ));
        }
        let w = waypoints.points();
        let (first, second) = match (w.first(), w.get(1)) {
            (Some(&a), Some(&b)) => (a, b),
            _ => return Err(Error::invalid(d, "waypoints", "need at least two")),
        };
        let u0 = (second - first).normalize();
        let driven = speed * fault_time;
        let run_up = (driven - trigger).max(0.0) + RUN_UP_MARGIN;
        let mut points = Vec::with_capacity(w.len() + 1);
        points.push(first - u0 * run_up);
        points.extend_from_slice(w);
        Ok(World {
            curve: PathCurve::new(&Waypoints::new(points)?)?,
            end: waypoints.last(),
            speed,
            start: run_up + trigger - driven,
        })
    }

    /// The reference curve (its trajectory runs at about 1 m/s: its time is about the arc
    /// length).
    pub fn reference(&self) -> &Trajectory {
        self.curve.trajectory()
    }

    /// The path's last waypoint (where the car should stop).
    pub fn end(&self) -> Point {
        self.end
    }

    /// The path the autonomy streams, world frame (the run-up's start, then the waypoints).
    pub fn points(&self) -> &[Point] {
        self.curve.waypoints().points()
    }

    /// Where the autonomy's driving puts the car `t` seconds into the run, m along the curve.
    pub fn along(&self, t: f64) -> f64 {
        self.start + self.speed * t
    }

    /// The car on the autonomy's rails at `t` seconds into the run.
    pub fn rails(&self, t: f64, wheelbase: f64) -> RailState {
        let p = self.curve.at(self.along(t));
        RailState {
            position: p.position,
            heading: wrap_angle(p.heading),
            speed: self.speed,
            yaw_rate: self.speed * p.curvature,
            steering_angle: (wheelbase * p.curvature).atan(),
        }
    }

    /// The points of the path from the last one at or behind `along` (m along the curve) to
    /// the end: what the autonomy sends when the car is there.
    pub fn ahead(&self, along: f64) -> &[Point] {
        let w = self.curve.waypoints();
        let from = w
            .cumulative_distance()
            .iter()
            .rposition(|&c| c <= along)
            .unwrap_or(0)
            .min(w.len().saturating_sub(2));
        w.points().get(from..).unwrap_or(w.points())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estop_core::scenario::{LANE_CHANGE_WAYPOINTS, lane_change};

    #[test]
    fn the_car_is_at_the_trigger_point_at_the_fault() {
        let w = lane_change(LANE_CHANGE_WAYPOINTS).unwrap();
        let world = World::new(&w, 15.0, 0.0, 1.0).unwrap();
        let at_fault = world.rails(1.0, 2.85);
        assert!((at_fault.position - w.first()).norm() < 1e-9);
        // The spline bends a little ahead of the lane change (eq. 13 spreads the curvature).
        assert!(at_fault.heading.abs() < 1e-3, "{}", at_fault.heading);
        assert_eq!(at_fault.speed, 15.0);
        // The run-up is straight: hardly any steering or yaw.
        let start = world.rails(0.0, 2.85);
        assert!(
            (start.position - Point::new(-15.0, 0.0)).norm() < 1e-2,
            "{start:?}"
        );
        assert!(
            start.steering_angle.abs() < 1e-3 && start.yaw_rate.abs() < 5e-3,
            "{start:?}"
        );
        // The SafePath starts with the point behind the car.
        assert_eq!(
            world.ahead(world.along(0.0)).first(),
            world.points().first()
        );
        assert_eq!(world.ahead(world.along(1.0)).first(), Some(&w.first()));
        // The reference passes through every waypoint.
        for p in w.points() {
            let closest = (0..=80_000)
                .map(|k| world.reference().end_time() * f64::from(k) / 80_000.0)
                .map(|t| (world.reference().state(t).position - p).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(closest < 1e-3, "{p:?}: {closest}");
        }
    }

    #[test]
    fn a_trigger_inside_the_path_needs_no_run_up_beyond_the_margin() {
        let w = lane_change(LANE_CHANGE_WAYPOINTS).unwrap();
        let world = World::new(&w, 10.0, 30.0, 1.0).unwrap();
        assert!((world.points()[0] - Point::new(-RUN_UP_MARGIN, 0.0)).norm() < 1e-9);
        let at_fault = world.rails(1.0, 2.85);
        // 30 m of arc along the lane change, on the reference curve.
        assert!((at_fault.position.x - 29.4).abs() < 0.7, "{at_fault:?}");
        assert!(at_fault.steering_angle.abs() > 1e-3);
    }

    #[test]
    fn bad_speeds_and_triggers_name_themselves() {
        let w = lane_change(LANE_CHANGE_WAYPOINTS).unwrap();
        for (speed, trigger, name) in [
            (0.0, 0.0, "speed"),
            (f64::NAN, 0.0, "speed"),
            (10.0, -1.0, "trigger"),
            (10.0, 71.0, "trigger"),
            (10.0, f64::INFINITY, "trigger"),
        ] {
            match World::new(&w, speed, trigger, 1.0) {
                Err(Error::InvalidArgument { argument, .. }) => assert_eq!(argument, name),
                other => panic!("{other:?}"),
            }
        }
    }
}
