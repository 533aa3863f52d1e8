//! What a stop plan asks of the car, in one word: whether the worse axle's loaded friction
//! circle ([`super::friction::FrictionReport::worse_axle_loaded`]) keeps a margin, and whether
//! the steering actuator can give the road-wheel angle and rate the path demands.
//!
//! The steering demand is the steady-state road-wheel angle δ = L κ + K a_y (κ the path
//! curvature, a_y the lateral acceleration, K the understeer gradient), sampled along the
//! trajectory; its rate is the finite difference between samples. Below
//! [`STEERING_MIN_SPEED`] the direction of motion, and with it κ, is not defined (the last
//! centimetres of a stop) and the samples are skipped.

use std::fmt;

use super::trajectory::Trajectory;
use crate::error::{Domain, Error, Result};
use crate::vehicle::Vehicle;

/// Default margin: a plan whose worse axle stays at or below 90 % of its circle is feasible.
pub const DEFAULT_MARGIN: f64 = 0.9;
/// Slowest sample whose steering demand counts, m/s.
pub const STEERING_MIN_SPEED: f64 = 1.0;
/// Samples of the trajectory for the steering demand.
const STEERING_SAMPLES: usize = 600;

/// Road-wheel steering the plan demands.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SteeringDemand {
    /// Peak |δ|, rad.
    pub peak_angle: f64,
    /// Peak |δ̇|, rad/s.
    pub peak_rate: f64,
}

impl SteeringDemand {
    /// The demand of `trajectory` for `vehicle` (see the module).
    pub fn of(trajectory: &Trajectory, vehicle: &Vehicle) -> Self {
        let (l, k) = (vehicle.wheelbase(), vehicle.understeer_gradient());
        let mut demand = SteeringDemand::default();
        let mut previous: Option<(f64, f64)> = None;
        for t in trajectory.sample_times(STEERING_SAMPLES) {
            let state = trajectory.state(t);
            if state.speed() < STEERING_MIN_SPEED {
                previous = None;
                continue;
            }
            let angle = l * state.curvature() + k * state.lateral_acceleration();
            demand.peak_angle = demand.peak_angle.max(angle.abs());
            if let Some((t0, a0)) = previous
                && t > t0
            {
                demand.peak_rate = demand.peak_rate.max(((angle - a0) / (t - t0)).abs());
            }
            previous = Some((t, angle));
        }
        demand
    }
}

/// The plan's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The worse axle stays within the margin and the steering within its limits.
    Feasible,
    /// The worse axle is beyond the margin but within its circle.
    Marginal,
    /// The worse axle is beyond its circle, or the steering beyond its angle or rate.
    Infeasible,
}

impl Verdict {
    /// The verdict for a worse-axle peak `peak`, a steering demand and `vehicle`'s limits.
    pub fn of(peak: f64, steering: &SteeringDemand, vehicle: &Vehicle, margin: f64) -> Self {
        let steering_ok = steering.peak_angle <= vehicle.max_steering_angle
            && steering.peak_rate <= vehicle.max_steering_rate;
        if !steering_ok || peak.is_nan() || peak > 1.0 {
            Verdict::Infeasible
        } else if peak > margin {
            Verdict::Marginal
        } else {
            Verdict::Feasible
        }
    }

    /// Its name: "feasible", "marginal" or "infeasible".
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Feasible => "feasible",
            Verdict::Marginal => "marginal",
            Verdict::Infeasible => "infeasible",
        }
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Checks a margin: in (0, 1].
pub fn check_margin(margin: f64) -> Result<f64> {
    if margin.is_finite() && margin > 0.0 && margin <= 1.0 {
        Ok(margin)
    } else {
        Err(Error::invalid(
            Domain::Planning,
            "margin",
            format!("must lie in (0, 1], got {margin}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_verdict_follows_the_margin_and_the_circle() {
        let v = Vehicle::mkz();
        let easy = SteeringDemand::default();
        assert_eq!(Verdict::of(0.5, &easy, &v, 0.9), Verdict::Feasible);
        assert_eq!(Verdict::of(0.9, &easy, &v, 0.9), Verdict::Feasible);
        assert_eq!(Verdict::of(0.95, &easy, &v, 0.9), Verdict::Marginal);
        assert_eq!(Verdict::of(1.0, &easy, &v, 0.9), Verdict::Marginal);
        assert_eq!(Verdict::of(1.01, &easy, &v, 0.9), Verdict::Infeasible);
        assert_eq!(Verdict::of(f64::NAN, &easy, &v, 0.9), Verdict::Infeasible);
        let fast = SteeringDemand {
            peak_angle: 0.0,
            peak_rate: 2.0 * v.max_steering_rate,
        };
        assert_eq!(Verdict::of(0.5, &fast, &v, 0.9), Verdict::Infeasible);
        assert!(check_margin(0.0).is_err() && check_margin(1.1).is_err());
        assert_eq!(
            check_margin(f64::NAN).unwrap_err().argument(),
            Some("margin")
        );
    }

    #[test]
    fn a_circle_at_constant_speed_asks_the_steady_state_angle_and_no_rate() {
        // Waypoints on a circle of radius 50 m travelled at 10 m/s.
        let r = 50.0;
        let pts: Vec<[f64; 2]> = (0..13)
            .map(|i| {
                let th = 0.6 * i as f64 / 12.0;
                [r * th.sin(), r * (1.0 - th.cos())]
            })
            .collect();
        let w = crate::planning::Waypoints::from_xy(&pts).unwrap();
        let t = crate::planning::arrival_times(&w, 10.0, 0.0).unwrap();
        let v = |th: f64| crate::planning::Point::new(th.cos(), th.sin()) * 10.0;
        let a = |th: f64| crate::planning::Point::new(-th.sin(), th.cos()) * (100.0 / r);
        let bc = crate::planning::BoundaryConditions {
            start_velocity: v(0.0),
            start_acceleration: a(0.0),
            end_velocity: v(0.6),
            end_acceleration: a(0.6),
        };
        let tr = crate::planning::min_jerk(&w, &t, &bc).unwrap();
        let vehicle = Vehicle::mkz();
        let d = SteeringDemand::of(&tr, &vehicle);
        let want = vehicle.wheelbase() / r + vehicle.understeer_gradient() * 100.0 / r;
        assert!(
            (d.peak_angle - want).abs() < 5e-3 * want,
            "{} vs {want}",
            d.peak_angle
        );
        assert!(d.peak_rate < 1e-2 * want, "{}", d.peak_rate);
    }
}
