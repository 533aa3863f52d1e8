//! Lost tracking: when following the plan no longer brings the vehicle to rest, the stop ends
//! straight.
//!
//! Whatever the lateral law, an emergency stop must end at standstill. A path-tracking law that
//! diverges (an actuator much slower than its model, a plan beyond the tyres) would otherwise
//! keep following the planned speed at the closest point, which is not zero while the closest
//! point is not the end: a car that left the path can drive on, or in circles, until someone
//! intervenes. [`TrackingLossMonitor`] watches three symptoms on every tracked step:
//!
//! * **deviation**: |e₁| above the controller's `max_lateral_error` (the
//!   [`super::Status::LargeDeviation`] status) for longer than `deviation_time`;
//! * **stalled**: the closest point has not advanced by `progress_step` of trajectory time for
//!   `stall_time` while the vehicle moves faster than `stall_speed` (a car moving away from
//!   the path, or circling, has a reference that no longer advances);
//! * **overrun**: the vehicle still moves (faster than `overrun_speed`, a creep counts)
//!   `overrun_time` after the plan's end time.
//!
//! The first symptom latches the controller into the lost-tracking stop (see
//! [`super::Controller`]): estop's one straight-stop law ([`super::StraightStop`]) continuing
//! from the deceleration being commanded, to the fallback deceleration (or the plan's, if
//! harder). The steering is held, but never at more than the angle whose steady-state lateral
//! acceleration fits in what the friction circle leaves beside the braking
//! ([`friction_limited_steering`]): at walking pace a held full lock is harmless, at speed it
//! would use up the front tyres the braking needs. The angle moves towards that bound at the
//! steering rate limit. [`super::Status::TrackingLost`] names the symptom.

use crate::GRAVITY;
use crate::error::{Domain, Result, positive};
use crate::vehicle::Vehicle;

/// Why the controller stopped tracking the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum LossCause {
    /// |e₁| stayed above `max_lateral_error` for longer than `deviation_time`.
    Deviation,
    /// The closest point stopped advancing while the vehicle kept moving.
    Stalled,
    /// The vehicle kept moving past the plan's end time plus `overrun_time`.
    Overrun,
}

impl LossCause {
    /// Short name ("deviation", "stalled", "overrun").
    pub fn name(&self) -> &'static str {
        match self {
            LossCause::Deviation => "deviation",
            LossCause::Stalled => "stalled",
            LossCause::Overrun => "overrun",
        }
    }
}

/// Thresholds of the [`TrackingLossMonitor`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingLossSettings {
    /// How long |e₁| may stay above `max_lateral_error` before tracking counts as lost, s.
    /// Default 0.3 s (a transient spike from a noisy position is shorter).
    pub deviation_time: f64,
    /// How long the closest point may stay put while the vehicle moves, s. Default 1 s.
    pub stall_time: f64,
    /// Advance of the closest point's trajectory time that counts as progress, s.
    /// Default 0.05 s.
    pub progress_step: f64,
    /// Below this speed the vehicle counts as not moving (no stall, no overrun), m/s.
    /// Default 1 m/s.
    pub stall_speed: f64,
    /// How long after the plan's end time the vehicle may still move, s. Default 2 s.
    pub overrun_time: f64,
    /// Above this speed the vehicle counts as moving for the overrun, m/s. Default 0.1 m/s
    /// (the longitudinal controller's standstill speed): a stop that creeps on is not over.
    pub overrun_speed: f64,
}

impl Default for TrackingLossSettings {
    fn default() -> Self {
        TrackingLossSettings {
            deviation_time: 0.3,
            stall_time: 1.0,
            progress_step: 0.05,
            stall_speed: 1.0,
            overrun_time: 2.0,
            overrun_speed: 0.1,
        }
    }
}

impl TrackingLossSettings {
    /// Checks every field (names `tracking_loss.<field>`).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        positive(d, "tracking_loss.deviation_time", self.deviation_time)?;
        positive(d, "tracking_loss.stall_time", self.stall_time)?;
        positive(d, "tracking_loss.progress_step", self.progress_step)?;
        positive(d, "tracking_loss.stall_speed", self.stall_speed)?;
        positive(d, "tracking_loss.overrun_time", self.overrun_time)?;
        positive(d, "tracking_loss.overrun_speed", self.overrun_speed)?;
        Ok(())
    }
}

/// What the monitor is told at each tracked step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingSample {
    /// Time of the step, s.
    pub now: f64,
    /// Measured speed, m/s.
    pub speed: f64,
    /// Trajectory time of the closest point, s.
    pub reference_time: f64,
    /// The plan's end time, s.
    pub end_time: f64,
    /// |e₁| is above the controller's `max_lateral_error`.
    pub large_deviation: bool,
}

/// Watches the tracked steps for the symptoms of lost tracking (see the module documentation).
/// No allocation, no clock: time is the sample's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingLossMonitor {
    settings: TrackingLossSettings,
    deviation_since: Option<f64>,
    progress: Option<(f64, f64)>,
}

impl TrackingLossMonitor {
    /// A monitor with `settings` (validated by the caller).
    pub fn new(settings: TrackingLossSettings) -> Self {
        TrackingLossMonitor {
            settings,
            deviation_since: None,
            progress: None,
        }
    }

    /// Forgets the progress made (after a replan: the new trajectory has its own times).
    pub fn restart_progress(&mut self) {
        self.progress = None;
    }

    /// One tracked step: the symptom, if tracking is lost.
    pub fn update(&mut self, s: &TrackingSample) -> Option<LossCause> {
        let cfg = &self.settings;
        if s.large_deviation {
            let since = *self.deviation_since.get_or_insert(s.now);
            if s.now - since > cfg.deviation_time {
                return Some(LossCause::Deviation);
            }
        } else {
            self.deviation_since = None;
        }
        if s.speed > cfg.overrun_speed && s.now > s.end_time + cfg.overrun_time {
            return Some(LossCause::Overrun);
        }
        let moving = s.speed > cfg.stall_speed;
        match self.progress {
            Some((at, reference)) if moving && s.reference_time < reference + cfg.progress_step => {
                if s.now - at > cfg.stall_time {
                    return Some(LossCause::Stalled);
                }
            }
            _ => self.progress = Some((s.now, s.reference_time)),
        }
        None
    }
}

/// Largest |road-wheel angle| whose steady-state lateral acceleration v² δ / (L + K_us v²)
/// fits in the friction circle beside a braking `deceleration`, with a margin: a lateral
/// acceleration of at most `share` · √((μ g)² − d²). Large at low speed (capped at the
/// vehicle's angle limit), rad.
pub fn friction_limited_steering(
    vehicle: &Vehicle,
    mu: f64,
    speed: f64,
    deceleration: f64,
    share: f64,
) -> f64 {
    let grip = mu * GRAVITY;
    let lateral = share * (grip * grip - deceleration * deceleration).max(0.0).sqrt();
    let v2 = speed * speed;
    let per_angle = v2 / (vehicle.wheelbase() + vehicle.understeer_gradient() * v2);
    if per_angle <= 0.0 || !per_angle.is_finite() {
        return vehicle.max_steering_angle;
    }
    (lateral / per_angle).min(vehicle.max_steering_angle)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(now: f64, speed: f64, reference_time: f64, large: bool) -> TrackingSample {
        TrackingSample {
            now,
            speed,
            reference_time,
            end_time: 5.0,
            large_deviation: large,
        }
    }

    #[test]
    fn a_tracked_stop_is_never_lost() {
        // Reference advancing with time, small errors, stopping at the end.
        let mut m = TrackingLossMonitor::new(TrackingLossSettings::default());
        for k in 0..=600 {
            let t = k as f64 * 0.01;
            let speed = (15.0 - 3.0 * t).max(0.0);
            assert_eq!(m.update(&sample(t, speed, t.min(5.0), false)), None);
        }
    }

    #[test]
    fn each_symptom_is_detected_after_its_time() {
        let s = TrackingLossSettings::default();
        // Deviation: debounced.
        let mut m = TrackingLossMonitor::new(s);
        let mut lost_at = None;
        for k in 0..100 {
            let t = k as f64 * 0.01;
            if let Some(c) = m.update(&sample(t, 10.0, t, t >= 0.2)) {
                lost_at = Some((t, c));
                break;
            }
        }
        let (t, c) = lost_at.unwrap();
        assert_eq!(c, LossCause::Deviation);
        assert!((t - (0.2 + s.deviation_time)).abs() < 0.011, "{t}");
        // A spike shorter than the debounce is not a loss.
        let mut m = TrackingLossMonitor::new(s);
        for k in 0..100 {
            let t = k as f64 * 0.01;
            let spike = (0.2..0.4).contains(&t);
            assert_eq!(m.update(&sample(t, 10.0, t, spike)), None);
        }
        // Stalled: the reference stops at 1.0 while the car moves on.
        let mut m = TrackingLossMonitor::new(s);
        let mut lost = None;
        for k in 0..400 {
            let t = k as f64 * 0.01;
            if let Some(c) = m.update(&sample(t, 5.0, t.min(1.0), false)) {
                lost = Some((t, c));
                break;
            }
        }
        let (t, c) = lost.unwrap();
        assert_eq!(c, LossCause::Stalled);
        assert!(
            t > 1.0 + s.stall_time - 0.06 && t < 1.0 + s.stall_time + 0.02,
            "{t}"
        );
        // ... but not when the car is slow.
        let mut m = TrackingLossMonitor::new(s);
        for k in 0..400 {
            let t = k as f64 * 0.01;
            assert_eq!(m.update(&sample(t, 0.5, t.min(1.0), false)), None);
        }
        // Overrun: still moving 2 s after the plan's end (reference advancing: a slow plan),
        // even creeping at walking pace, slower than the stall speed.
        for speed in [2.0, 0.3] {
            let mut m = TrackingLossMonitor::new(s);
            let mut lost = None;
            for k in 0..1000 {
                let t = k as f64 * 0.01;
                if let Some(c) = m.update(&sample(t, speed, 0.5 * t, false)) {
                    lost = Some((t, c));
                    break;
                }
            }
            let (t, c) = lost.unwrap();
            assert_eq!(c, LossCause::Overrun);
            assert!((t - 7.0).abs() < 0.011, "{t}");
        }
    }

    #[test]
    fn friction_limited_steering_is_the_steady_state_bound() {
        let v = Vehicle::mkz();
        // At speed: v² δ / (L + K_us v²) = 0.8 √(g² − 3²).
        let d = friction_limited_steering(&v, 1.0, 15.0, 3.0, 0.8);
        let a = 225.0 * d / (v.wheelbase() + v.understeer_gradient() * 225.0);
        let expected = 0.8 * (GRAVITY * GRAVITY - 9.0).sqrt();
        assert!((a - expected).abs() < 1e-9, "{a} {expected}");
        // At walking pace and at rest: the angle limit.
        assert_eq!(
            friction_limited_steering(&v, 1.0, 1.0, 3.0, 0.8),
            v.max_steering_angle
        );
        assert_eq!(
            friction_limited_steering(&v, 1.0, 0.0, 3.0, 0.8),
            v.max_steering_angle
        );
        // Braking at the whole circle leaves no steering.
        assert_eq!(friction_limited_steering(&v, 0.5, 15.0, 9.0, 0.8), 0.0);
    }

    #[test]
    fn bad_settings_are_named() {
        let s = TrackingLossSettings {
            stall_time: 0.0,
            ..TrackingLossSettings::default()
        };
        assert_eq!(
            s.validate().unwrap_err().argument(),
            Some("tracking_loss.stall_time")
        );
    }
}
