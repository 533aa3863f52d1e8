//! The fallback stop: straight ahead, steering held, jerk-limited deceleration to rest.
//!
//! The law is estop-core's one straight stop ([`StraightStop`]: the reference deceleration
//! ramps at the jerk limit to the target, a proportional correction on the speed error, the
//! torque from the vehicle's braking model with its brake efficiency); this module adapts it to
//! the supervisor's clock and the [`StopController`] trait. When the path-tracking stop hands
//! over ([`FallbackStop::continuing`]) the stop starts at the deceleration being commanded, so
//! the brake never lets go at the switch.

use std::time::Duration;

use estop_core::Vehicle;
use estop_core::control::{Command, Measurement, Status, StraightStop, Tracking};

use super::StopController;
pub use crate::settings::FallbackSettings;

/// The straight-ahead fallback stop.
#[derive(Debug, Clone)]
pub struct FallbackStop {
    stop: StraightStop,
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
            stop: StraightStop::new(
                settings,
                vehicle,
                now.as_secs_f64(),
                measurement.speed,
                steering_angle,
            ),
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
        FallbackStop {
            stop: StraightStop::continuing(
                settings,
                vehicle,
                now.as_secs_f64(),
                measurement.speed,
                steering_angle,
                deceleration,
            ),
        }
    }

    /// Reference deceleration at `t` s after the start, m/s² (≥ 0).
    pub fn reference_deceleration(&self, t: f64) -> f64 {
        self.stop.reference_deceleration(t)
    }

    /// Reference speed at `t` s after the start, m/s (≥ 0).
    pub fn reference_speed(&self, t: f64) -> f64 {
        self.stop.reference_speed(t)
    }
}

impl StopController for FallbackStop {
    fn step(&mut self, now: Duration, measurement: &Measurement) -> Command {
        // The fallback follows its own straight-line profile; which stop is running is
        // reported as the plan source in EstopStatus, not in the status here.
        self.stop.command(
            now.as_secs_f64(),
            measurement.speed,
            Status::Tracking,
            Tracking::default(),
        )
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

    /// The adapter is the core law on the supervisor's clock: the same commands, bit for bit,
    /// from rest of the brake and when continuing (the law's closed forms are tested in
    /// estop-core's `control::straight_stop`).
    #[test]
    fn is_the_core_straight_stop_on_the_supervisor_clock() {
        let s = FallbackSettings::default();
        let vehicle = Vehicle::mkz();
        let at = Duration::from_secs(3);
        for a0 in [None, Some(0.0), Some(1.2), Some(3.6), Some(f64::NAN)] {
            let (mut f, mut core) = match a0 {
                None => (
                    FallbackStop::new(s, vehicle, at, &measurement(13.4), 0.02),
                    StraightStop::new(s, vehicle, 3.0, 13.4, 0.02),
                ),
                Some(a0) => (
                    FallbackStop::continuing(s, vehicle, at, &measurement(13.4), 0.02, a0),
                    StraightStop::continuing(s, vehicle, 3.0, 13.4, 0.02, a0),
                ),
            };
            let mut v = 13.4_f64;
            for k in 0..3000 {
                let now = at + Duration::from_millis(2 * k);
                let c = f.step(now, &measurement(v));
                let expected =
                    core.command(now.as_secs_f64(), v, Status::Tracking, Tracking::default());
                assert_eq!(c, expected, "a0 = {a0:?}, step {k}");
                assert_eq!(c.throttle, 0.0);
                assert_eq!(c.steering_angle, 0.02);
                v = (v - vehicle.deceleration_from(c.brake_torque) * 0.002).max(0.0);
            }
            assert_eq!(v, 0.0, "a0 = {a0:?}: at rest");
        }
    }
}
