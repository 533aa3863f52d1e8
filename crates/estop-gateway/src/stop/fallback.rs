//! The fallback stop: straight ahead, steering held, jerk-limited deceleration to rest.
//!
//! The reference deceleration moves at the jerk limit j from its initial value a₀ to the
//! configured deceleration a: a_ref(t) = min(a, a₀ + j·t) (or max(a, a₀ − j·t) when a₀ > a).
//! From PASSIVE a₀ = 0, so a_ref = min(a, j·t) and the reference speed v_ref(t) = v₀ − ∫a_ref
//! reaches zero at t_stop = v₀/a + a/(2j) when v₀ ≥ a²/(2j). When the path-tracking stop hands
//! over ([`FallbackStop::continuing`]) a₀ is the deceleration it was braking at, so the brake
//! never lets go at the switch. The brake command is the feed-forward torque of
//! the reference plus a proportional correction on the speed error,
//!
//! ```text
//!     a_cmd = clamp(a_ref + k_v (v − v_ref), 0, a_max),    T = m · a_cmd · r_w / η,
//! ```
//!
//! itself rate-limited to j (so the deceleration never steps), with m the mass, r_w the wheel
//! radius and η the brake efficiency. Throttle is zero; the road-wheel angle is held at its
//! value at the trigger.

use std::time::Duration;

use estop_core::Vehicle;
use estop_core::control::{Command, Measurement, Status, Tracking};

use super::StopController;

/// Parameters of the fallback stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FallbackSettings {
    /// Target deceleration a, m/s² (> 0).
    pub deceleration: f64,
    /// Jerk limit j, m/s³ (> 0).
    pub jerk: f64,
    /// Largest deceleration the speed correction may ask for, m/s² (≥ a).
    pub max_deceleration: f64,
    /// Speed-error gain k_v, 1/s (≥ 0).
    pub speed_gain: f64,
    /// Brake efficiency η in (0, 1].
    pub brake_efficiency: f64,
}

impl Default for FallbackSettings {
    /// 3 m/s² reached in 0.5 s (6 m/s³): firmer than Autoware's −2.5 m/s² MRM, inside UN R157's
    /// 4 m/s² for a minimal-risk manoeuvre.
    fn default() -> Self {
        FallbackSettings {
            deceleration: 3.0,
            jerk: 6.0,
            max_deceleration: 4.0,
            speed_gain: 0.5,
            brake_efficiency: 0.85,
        }
    }
}

/// The straight-ahead fallback stop.
#[derive(Debug, Clone)]
pub struct FallbackStop {
    settings: FallbackSettings,
    vehicle: Vehicle,
    start: Duration,
    initial_speed: f64,
    initial_deceleration: f64,
    steering_angle: f64,
    last: Option<(Duration, f64)>,
}

impl FallbackStop {
    /// Starts at `now` from `measurement`, holding `steering_angle` (road wheel, rad).
    pub fn new(
        settings: FallbackSettings,
        vehicle: Vehicle,
        now: Duration,
        measurement: &Measurement,
        steering_angle: f64,
    ) -> Self {
        FallbackStop {
            settings,
            vehicle,
            start: now,
            initial_speed: measurement.speed.max(0.0),
            initial_deceleration: 0.0,
            steering_angle,
            last: None,
        }
    }

    /// Takes over a stop that is already braking at `deceleration` m/s² (clamped to [0, the
    /// largest allowed]): the reference and the command start there and move to the target at
    /// the jerk limit.
    pub fn continuing(
        settings: FallbackSettings,
        vehicle: Vehicle,
        now: Duration,
        measurement: &Measurement,
        steering_angle: f64,
        deceleration: f64,
    ) -> Self {
        let a0 = if deceleration.is_finite() {
            deceleration.clamp(0.0, settings.max_deceleration)
        } else {
            settings.deceleration
        };
        FallbackStop {
            initial_deceleration: a0,
            last: Some((now, a0)),
            ..Self::new(settings, vehicle, now, measurement, steering_angle)
        }
    }

    /// Time for the reference deceleration to go from a₀ to a, s.
    fn ramp_time(&self) -> f64 {
        (self.settings.deceleration - self.initial_deceleration).abs() / self.settings.jerk
    }

    /// Reference deceleration at `t` s after the start, m/s² (≥ 0).
    pub fn reference_deceleration(&self, t: f64) -> f64 {
        let s = &self.settings;
        if self.reference_speed(t) <= 0.0 {
            return 0.0;
        }
        let a0 = self.initial_deceleration;
        let t = t.max(0.0);
        if a0 <= s.deceleration {
            (a0 + s.jerk * t).min(s.deceleration)
        } else {
            (a0 - s.jerk * t).max(s.deceleration)
        }
    }

    /// Reference speed at `t` s after the start, m/s (≥ 0).
    pub fn reference_speed(&self, t: f64) -> f64 {
        let s = &self.settings;
        let t = t.max(0.0);
        let a0 = self.initial_deceleration;
        // Signed jerk of the ramp from a₀ to a.
        let j = if a0 <= s.deceleration {
            s.jerk
        } else {
            -s.jerk
        };
        let ramp = self.ramp_time();
        let lost = if t <= ramp {
            a0 * t + 0.5 * j * t * t
        } else {
            a0 * ramp + 0.5 * j * ramp * ramp + s.deceleration * (t - ramp)
        };
        (self.initial_speed - lost).max(0.0)
    }

    /// Brake torque for a deceleration, N·m.
    fn torque(&self, deceleration: f64) -> f64 {
        self.vehicle.m * deceleration * self.vehicle.wheel_radius / self.settings.brake_efficiency
    }
}

impl StopController for FallbackStop {
    fn step(&mut self, now: Duration, measurement: &Measurement) -> Command {
        let s = self.settings;
        let t = now.saturating_sub(self.start).as_secs_f64();
        let v_ref = self.reference_speed(t);
        let speed = if measurement.speed.is_finite() {
            measurement.speed
        } else {
            v_ref
        };
        let target = if v_ref > 0.0 {
            (self.reference_deceleration(t) + s.speed_gain * (speed - v_ref))
                .clamp(0.0, s.max_deceleration)
        } else {
            // The reference is at rest: keep braking at the target until the vehicle is.
            s.deceleration
        };
        // Rate-limit the deceleration to the jerk limit between steps.
        let deceleration = match self.last {
            Some((at, previous)) => {
                let dt = now.saturating_sub(at).as_secs_f64();
                target.clamp(previous - s.jerk * dt, previous + s.jerk * dt)
            }
            None => target.min(s.jerk * t),
        };
        self.last = Some((now, deceleration));
        let brake_torque = self.torque(deceleration);
        Command {
            steering_angle: self.steering_angle,
            steering_wheel_angle: self.steering_angle * self.vehicle.steering_ratio,
            wheel_torque: -brake_torque,
            brake_torque,
            throttle: 0.0,
            tracking: Tracking::default(),
            // The fallback follows its own straight-line profile; which stop is running is
            // reported as the plan source in EstopStatus, not here.
            status: Status::Tracking,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estop_core::planning::Point;

    fn measurement(speed: f64) -> Measurement {
        Measurement {
            position: Point::zeros(),
            heading: 0.0,
            yaw_rate: 0.0,
            speed,
            steering_angle: 0.02,
        }
    }

    #[test]
    fn reference_matches_the_closed_form() {
        let s = FallbackSettings::default();
        let f = FallbackStop::new(s, Vehicle::mkz(), Duration::ZERO, &measurement(13.4), 0.02);
        // t_stop = v0/a + a/(2j)
        let t_stop = 13.4 / s.deceleration + s.deceleration / (2.0 * s.jerk);
        assert!(f.reference_speed(t_stop - 1e-6) > 0.0);
        assert!(f.reference_speed(t_stop + 1e-6) == 0.0);
        assert!((f.reference_speed(t_stop - 1e-3) - s.deceleration * 1e-3).abs() < 1e-6);
        // During the ramp v = v0 - j t²/2.
        assert!((f.reference_speed(0.25) - (13.4 - 0.5 * s.jerk * 0.0625)).abs() < 1e-12);
    }

    #[test]
    fn simulated_stop_is_straight_jerk_limited_and_reaches_rest() {
        let s = FallbackSettings::default();
        let vehicle = Vehicle::mkz();
        let mut f = FallbackStop::new(s, vehicle, Duration::ZERO, &measurement(13.4), 0.02);
        let dt = 0.002;
        let mut v = 13.4_f64;
        let mut previous = 0.0_f64;
        let mut t = 0.0;
        while v > 0.0 && t < 20.0 {
            let c = f.step(Duration::from_secs_f64(t), &measurement(v));
            assert_eq!(c.throttle, 0.0);
            assert_eq!(c.steering_angle, 0.02);
            assert!(c.brake_torque >= 0.0);
            let a = c.brake_torque * s.brake_efficiency / (vehicle.m * vehicle.wheel_radius);
            assert!(a <= s.max_deceleration + 1e-9);
            assert!((a - previous).abs() <= s.jerk * dt + 1e-9, "jerk at t={t}");
            previous = a;
            v -= a * dt;
            t += dt;
        }
        let t_stop = 13.4 / s.deceleration + s.deceleration / (2.0 * s.jerk);
        assert!(
            (t - t_stop).abs() < 0.1,
            "stopped at {t}, expected {t_stop}"
        );
    }

    /// Taking over at a deceleration a₀: the reference is ∫ of a ramp from a₀ to a at the jerk
    /// limit (closed form below), and the command starts at a₀ (no release of the brake).
    #[test]
    fn continuing_starts_at_the_current_deceleration() {
        let s = FallbackSettings::default();
        let vehicle = Vehicle::mkz();
        let at = Duration::from_secs(3);
        for a0 in [0.0, 1.2, 3.0, 3.6] {
            let mut f = FallbackStop::continuing(s, vehicle, at, &measurement(10.0), 0.05, a0);
            let ramp = (s.deceleration - a0).abs() / s.jerk;
            let j = if a0 <= s.deceleration {
                s.jerk
            } else {
                -s.jerk
            };
            // Closed form: during the ramp v = v0 − a0 t − j t²/2, then linear at a.
            let t = 0.5 * ramp;
            let v = 10.0 - a0 * t - 0.5 * j * t * t;
            assert!((f.reference_speed(t) - v).abs() < 1e-12, "a0 = {a0}");
            let t = ramp + 1.0;
            let v = 10.0 - a0 * ramp - 0.5 * j * ramp * ramp - s.deceleration;
            assert!((f.reference_speed(t) - v).abs() < 1e-12, "a0 = {a0}");
            assert!((f.reference_deceleration(0.0) - a0).abs() < 1e-12);
            let c = f.step(at, &measurement(10.0));
            let a = c.brake_torque * s.brake_efficiency / (vehicle.m * vehicle.wheel_radius);
            assert!((a - a0).abs() < 1e-9, "first command at {a}, not {a0}");
            assert_eq!(c.steering_angle, 0.05);
        }
        // A non-finite deceleration takes the target at once.
        let f = FallbackStop::continuing(s, vehicle, at, &measurement(10.0), 0.0, f64::NAN);
        assert_eq!(f.reference_deceleration(0.0), s.deceleration);
    }
}
