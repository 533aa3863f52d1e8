//! The straight stop: steering held, a jerk-limited deceleration to rest. estop's one
//! straight-stop law, used by the [`super::Controller`] when it cannot track (a rejected
//! measurement) and by the gateway's fallback stop (no path, a stale one, a lost tracker).
//!
//! The reference deceleration moves at the jerk limit j from its initial value a₀ to the target
//! deceleration a: a_ref(t) = min(a, a₀ + j·t) (or max(a, a₀ − j·t) when a₀ > a). From rest
//! of the brake a₀ = 0, so a_ref = min(a, j·t) and the reference speed v_ref(t) = v₀ − ∫a_ref
//! reaches zero at t_stop = v₀/a + a/(2j) when v₀ ≥ a²/(2j). A stop that takes over from
//! another ([`StraightStop::continuing`]) starts at the deceleration being commanded, so the
//! brake never lets go at the switch. The commanded deceleration is the reference plus a
//! proportional correction on the speed error,
//!
//! ```text
//!     a_cmd = clamp(a_ref + k_v (v − v_ref), 0, a_max),    T = R_w m a_cmd / η,
//! ```
//!
//! itself rate-limited to j (so the deceleration never steps), with the torque from the one
//! braking model [`Vehicle::brake_torque_for`] (η the brake efficiency the vehicle assumes).
//! Throttle is zero; the road-wheel angle is held at its value at the start.

use super::status::Status;
use super::steering::steering_wheel_angle;
use super::{Command, Tracking};
use crate::error::{Domain, Error, Result, finite, positive};
use crate::vehicle::Vehicle;

/// Parameters of the straight stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightStopSettings {
    /// Target deceleration a, m/s² (> 0).
    pub deceleration: f64,
    /// Jerk limit j, m/s³ (> 0).
    pub jerk: f64,
    /// Largest deceleration the speed correction may ask for, m/s² (≥ a).
    pub max_deceleration: f64,
    /// Speed-error gain k_v, 1/s (≥ 0).
    pub speed_gain: f64,
}

impl Default for StraightStopSettings {
    /// 3 m/s² reached in 0.5 s (6 m/s³): firmer than Autoware's −2.5 m/s² minimal-risk stop,
    /// inside UN R157's 4 m/s² for a minimal-risk manoeuvre; the speed correction may ask for
    /// up to 4 m/s².
    fn default() -> Self {
        StraightStopSettings {
            deceleration: 3.0,
            jerk: 6.0,
            max_deceleration: 4.0,
            speed_gain: 0.5,
        }
    }
}

impl StraightStopSettings {
    /// Checks every field; errors name the argument as the caller spells it, `names` being
    /// the names of (deceleration, jerk, max_deceleration, speed_gain).
    pub fn validate(&self, names: [&'static str; 4]) -> Result<()> {
        let d = Domain::Control;
        let [deceleration, jerk, max_deceleration, speed_gain] = names;
        positive(d, deceleration, self.deceleration)?;
        positive(d, jerk, self.jerk)?;
        positive(d, max_deceleration, self.max_deceleration)?;
        if self.max_deceleration < self.deceleration {
            return Err(Error::invalid(
                d,
                max_deceleration,
                format!(
                    "must be >= the deceleration {}, got {}",
                    self.deceleration, self.max_deceleration
                ),
            ));
        }
        finite(d, speed_gain, self.speed_gain)?;
        if self.speed_gain < 0.0 {
            return Err(Error::invalid(
                d,
                speed_gain,
                format!("must be >= 0, got {}", self.speed_gain),
            ));
        }
        Ok(())
    }
}

/// The straight stop (see the module documentation). Time is an argument (s, any origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightStop {
    settings: StraightStopSettings,
    vehicle: Vehicle,
    start: f64,
    initial_speed: f64,
    initial_deceleration: f64,
    steering_angle: f64,
    last: Option<(f64, f64)>,
}

impl StraightStop {
    /// Starts at `now` from `speed` (m/s) with the brake released, holding `steering_angle`
    /// (road wheel, rad). A non-finite speed or angle counts as 0.
    pub fn new(
        settings: StraightStopSettings,
        vehicle: Vehicle,
        now: f64,
        speed: f64,
        steering_angle: f64,
    ) -> Self {
        StraightStop {
            settings,
            vehicle,
            start: if now.is_finite() { now } else { 0.0 },
            initial_speed: if speed.is_finite() {
                speed.max(0.0)
            } else {
                0.0
            },
            initial_deceleration: 0.0,
            steering_angle: if steering_angle.is_finite() {
                steering_angle
            } else {
                0.0
            },
            last: None,
        }
    }

    /// Takes over a stop that is already braking at `deceleration` m/s² (clamped to [0,
    /// `max_deceleration`]; a non-finite value starts at the target): the reference and the
    /// command start there and move to the target at the jerk limit.
    pub fn continuing(
        settings: StraightStopSettings,
        vehicle: Vehicle,
        now: f64,
        speed: f64,
        steering_angle: f64,
        deceleration: f64,
    ) -> Self {
        let a0 = if deceleration.is_finite() {
            deceleration.clamp(0.0, settings.max_deceleration)
        } else {
            settings.deceleration
        };
        let stop = Self::new(settings, vehicle, now, speed, steering_angle);
        StraightStop {
            initial_deceleration: a0,
            last: Some((stop.start, a0)),
            ..stop
        }
    }

    /// The settings.
    pub fn settings(&self) -> &StraightStopSettings {
        &self.settings
    }

    /// The road-wheel angle held, rad.
    pub fn steering_angle(&self) -> f64 {
        self.steering_angle
    }

    /// The deceleration last commanded, m/s² (the initial one before the first step).
    pub fn deceleration(&self) -> f64 {
        self.last.map_or(self.initial_deceleration, |(_, a)| a)
    }

    /// Time for the reference deceleration to go from a₀ to a, s.
    fn ramp_time(&self) -> f64 {
        (self.settings.deceleration - self.initial_deceleration).abs() / self.settings.jerk
    }

    /// Reference deceleration `t` s after the start, m/s² (≥ 0; 0 once the reference is at
    /// rest).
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

    /// Reference speed `t` s after the start, m/s (≥ 0).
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

    /// One step at `now` with the measured `speed` (m/s; a non-finite value is replaced by the
    /// reference speed): the deceleration to command, m/s², in [0, `max_deceleration`] and
    /// within the jerk limit of the previous step's.
    pub fn step(&mut self, now: f64, speed: f64) -> f64 {
        let s = self.settings;
        let now = if now.is_finite() {
            now
        } else {
            self.last.map_or(self.start, |(at, _)| at)
        };
        let t = (now - self.start).max(0.0);
        let v_ref = self.reference_speed(t);
        let speed = if speed.is_finite() { speed } else { v_ref };
        let target = if v_ref > 0.0 {
            (self.reference_deceleration(t) + s.speed_gain * (speed - v_ref))
                .clamp(0.0, s.max_deceleration)
        } else {
            // The reference is at rest: keep braking at the target until the vehicle is.
            s.deceleration
        };
        let deceleration = match self.last {
            Some((at, previous)) => {
                let dt = (now - at).max(0.0);
                target.clamp(previous - s.jerk * dt, previous + s.jerk * dt)
            }
            None => target.min(s.jerk * t),
        };
        self.last = Some((now, deceleration));
        deceleration
    }

    /// One step as a [`Command`] (see [`StraightStop::step`]): the held steering, the brake
    /// torque of the deceleration ([`Vehicle::brake_torque_for`]), zero throttle, `status`
    /// and `tracking` as given.
    pub fn command(&mut self, now: f64, speed: f64, status: Status, tracking: Tracking) -> Command {
        let deceleration = self.step(now, speed);
        let brake_torque = self.vehicle.brake_torque_for(deceleration);
        Command {
            steering_angle: self.steering_angle,
            steering_wheel_angle: steering_wheel_angle(&self.vehicle, self.steering_angle),
            wheel_torque: -brake_torque,
            brake_torque,
            throttle: 0.0,
            tracking,
            status,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start(speed: f64) -> StraightStop {
        StraightStop::new(
            StraightStopSettings::default(),
            Vehicle::mkz(),
            0.0,
            speed,
            0.02,
        )
    }

    #[test]
    fn reference_matches_the_closed_form() {
        let s = StraightStopSettings::default();
        let f = start(13.4);
        // t_stop = v0/a + a/(2j)
        let t_stop = 13.4 / s.deceleration + s.deceleration / (2.0 * s.jerk);
        assert!(f.reference_speed(t_stop - 1e-6) > 0.0);
        assert!(f.reference_speed(t_stop + 1e-6) == 0.0);
        assert!((f.reference_speed(t_stop - 1e-3) - s.deceleration * 1e-3).abs() < 1e-6);
        // During the ramp v = v0 - j t²/2.
        assert!((f.reference_speed(0.25) - (13.4 - 0.5 * s.jerk * 0.0625)).abs() < 1e-12);
    }

    #[test]
    fn a_simulated_stop_is_straight_jerk_limited_and_reaches_rest() {
        let s = StraightStopSettings::default();
        let vehicle = Vehicle::mkz();
        let mut f = start(13.4);
        let dt = 0.002;
        let mut v = 13.4_f64;
        let mut previous = 0.0_f64;
        let mut t = 0.0;
        while v > 0.0 && t < 20.0 {
            let c = f.command(t, v, Status::Tracking, Tracking::default());
            assert_eq!(c.throttle, 0.0);
            assert_eq!(c.steering_angle, 0.02);
            assert!(c.brake_torque >= 0.0);
            let a = vehicle.deceleration_from(c.brake_torque);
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
        let s = StraightStopSettings::default();
        let vehicle = Vehicle::mkz();
        for a0 in [0.0, 1.2, 3.0, 3.6] {
            let mut f = StraightStop::continuing(s, vehicle, 3.0, 10.0, 0.05, a0);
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
            let c = f.command(3.0, 10.0, Status::Tracking, Tracking::default());
            let a = vehicle.deceleration_from(c.brake_torque);
            assert!((a - a0).abs() < 1e-9, "first command at {a}, not {a0}");
            assert_eq!(c.steering_angle, 0.05);
        }
        // A non-finite deceleration takes the target at once.
        let f = StraightStop::continuing(s, vehicle, 3.0, 10.0, 0.0, f64::NAN);
        assert_eq!(f.reference_deceleration(0.0), s.deceleration);
    }

    #[test]
    fn non_finite_inputs_give_finite_commands() {
        let mut f = StraightStop::new(
            StraightStopSettings::default(),
            Vehicle::mkz(),
            f64::NAN,
            f64::NAN,
            f64::INFINITY,
        );
        for (now, speed) in [(0.1, f64::NAN), (f64::NAN, 5.0), (0.2, f64::INFINITY)] {
            let c = f.command(now, speed, Status::Tracking, Tracking::default());
            assert!(c.brake_torque.is_finite() && c.steering_angle.is_finite());
        }
    }

    #[test]
    fn bad_settings_are_named() {
        let s = StraightStopSettings {
            max_deceleration: 1.0,
            ..StraightStopSettings::default()
        };
        let names = ["a", "j", "fallback.max_deceleration", "k"];
        let err = s.validate(names).unwrap_err();
        assert_eq!(err.argument(), Some("fallback.max_deceleration"));
        let s = StraightStopSettings {
            jerk: f64::NAN,
            ..StraightStopSettings::default()
        };
        assert_eq!(s.validate(names).unwrap_err().argument(), Some("j"));
    }
}
