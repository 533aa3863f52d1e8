//! The steering command: angle and rate limits on the road-wheel angle, and the conversion to
//! the steering-wheel angle the DBW steering module takes.
//!
//! Limits are the vehicle's (documented MKZ defaults in [`crate::vehicle::Vehicle`]):
//! |δ| ≤ 0.554 rad (470° at the steering wheel / 14.8) and |δ̇| ≤ 0.590 rad/s (500°/s / 14.8).
//! The rate limiter starts from the measured road-wheel angle at the first step, so taking over
//! from the autonomy never steps the wheel.

use crate::vehicle::Vehicle;

/// Angle and rate limits of the road-wheel angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringLimits {
    /// Largest |δ|, rad.
    pub max_angle: f64,
    /// Largest |δ̇|, rad/s.
    pub max_rate: f64,
}

impl SteeringLimits {
    /// The vehicle's limits.
    pub fn of(vehicle: &Vehicle) -> Self {
        SteeringLimits {
            max_angle: vehicle.max_steering_angle,
            max_rate: vehicle.max_steering_rate,
        }
    }
}

/// What the limiter did to a request.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limited {
    /// The limited road-wheel angle, rad.
    pub angle: f64,
    /// The angle limit was active.
    pub angle_limited: bool,
    /// The rate limit was active.
    pub rate_limited: bool,
}

/// Angle and rate limiter with memory of the last output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringLimiter {
    limits: SteeringLimits,
    last: Option<f64>,
}

impl SteeringLimiter {
    /// A limiter with no history (seed it with the measured angle).
    pub fn new(limits: SteeringLimits) -> Self {
        SteeringLimiter { limits, last: None }
    }

    /// Starts the rate limiter from `angle` (the measured road-wheel angle), clamped to the
    /// angle limit; a non-finite angle is ignored.
    pub fn seed(&mut self, angle: f64) {
        if angle.is_finite() {
            self.last = Some(angle.clamp(-self.limits.max_angle, self.limits.max_angle));
        }
    }

    /// The last output (or seed), if any.
    pub fn last(&self) -> Option<f64> {
        self.last
    }

    /// Limits `desired` in angle, then in rate over `dt` seconds from the last output. With no
    /// history only the angle limit applies. A non-finite request holds the last output (0 with
    /// no history).
    pub fn apply(&mut self, desired: f64, dt: f64) -> Limited {
        let max = self.limits.max_angle;
        let desired = if desired.is_finite() {
            desired
        } else {
            self.last.unwrap_or(0.0)
        };
        let clamped = desired.clamp(-max, max);
        let angle_limited = clamped != desired;
        let (angle, rate_limited) = match self.last {
            Some(last) => {
                let step = self.limits.max_rate * dt.max(0.0);
                let angle = clamped.clamp(last - step, last + step);
                (angle, angle != clamped)
            }
            None => (clamped, false),
        };
        self.last = Some(angle);
        Limited {
            angle,
            angle_limited,
            rate_limited,
        }
    }
}

/// Steering-wheel angle for a road-wheel angle: δ · steering ratio (14.8 for the MKZ), rad.
pub fn steering_wheel_angle(vehicle: &Vehicle, road_wheel_angle: f64) -> f64 {
    road_wheel_angle * vehicle.steering_ratio
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_angle_and_rate() {
        let v = Vehicle::mkz();
        let mut l = SteeringLimiter::new(SteeringLimits::of(&v));
        let first = l.apply(2.0, 0.01);
        assert_eq!(first.angle, v.max_steering_angle);
        assert!(first.angle_limited && !first.rate_limited);
        let mut l = SteeringLimiter::new(SteeringLimits::of(&v));
        l.seed(0.1);
        let r = l.apply(0.5, 0.01);
        assert!((r.angle - (0.1 + 0.01 * v.max_steering_rate)).abs() < 1e-15 && r.rate_limited);
        let r = l.apply(f64::NAN, 0.01);
        assert!((r.angle - (0.1 + 0.01 * v.max_steering_rate)).abs() < 1e-15);
        // Zero or negative dt: no motion.
        let held = l.apply(-0.3, -1.0).angle;
        assert_eq!(held, r.angle);
        assert!((steering_wheel_angle(&v, 0.1) - 1.48).abs() < 1e-12);
    }
}
