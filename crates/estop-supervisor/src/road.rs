//! What a stop learns about the road: estop-core's online friction estimator
//! ([`estop_core::estimation::friction`]) fed from the drive-by-wire bus.
//!
//! From the trigger on, each Accel report (0x06B, about 100 Hz) is one reading: its longitudinal
//! and lateral specific force, with the measured speed, yaw rate and road-wheel angle of that
//! instant and the brakes' actual torque from the latest fresh BrakeInfo (0x074; none fresh:
//! no braking evidence). A reading the measurements cannot complete (no fresh speed, yaw rate
//! or steering) is skipped, and one the estimator refuses (a value no car reads) leaves the
//! interval as it was: what arrives on the bus never ends the stop. In PASSIVE nothing is
//! estimated (the autonomy's driving says little about the road and costs the loop).
//!
//! The estimate is observed only: the stop does not change with it (replanning for the road
//! measured no better in the core loop: `estop_core::planning::FrictionReplan`).

use std::time::Duration;

use estop_core::Vehicle;
use estop_core::estimation::{
    FrictionEstimate, FrictionEstimator, FrictionEstimatorConfig, FrictionReading,
};

use crate::codec::dbw_report::{Accel, BrakeInfo};
use crate::measurement::MeasurementState;

/// The road estimate of one stop.
#[derive(Debug, Clone)]
pub struct RoadEstimate {
    /// The estimator a stop starts from (`None` for a vehicle it cannot take).
    fresh: Option<FrictionEstimator>,
    /// The running stop's estimator and its time origin (the trigger).
    running: Option<(FrictionEstimator, Duration)>,
    /// The latest BrakeInfo's applied torque, N·m, and when it came.
    brake: Option<(f64, Duration)>,
    max_age: Duration,
}

impl RoadEstimate {
    /// The estimate for `vehicle` (nominal: the estimator's parameter box covers the real one),
    /// BrakeInfo older than `max_age` not used.
    pub fn new(vehicle: Vehicle, max_age: Duration) -> Self {
        RoadEstimate {
            fresh: FrictionEstimator::new(vehicle, FrictionEstimatorConfig::default()).ok(),
            running: None,
            brake: None,
            max_age,
        }
    }

    /// A stop starts at `now`: a fresh interval.
    pub fn start(&mut self, now: Duration) {
        self.running = self.fresh.clone().map(|e| (e, now));
    }

    /// The stop ended (back to PASSIVE): no more readings.
    pub fn stop(&mut self) {
        self.running = None;
    }

    /// Records a BrakeInfo report.
    pub fn brake_info(&mut self, now: Duration, b: &BrakeInfo) {
        self.brake = b
            .torque_actual
            .is_finite()
            .then_some((b.torque_actual, now));
    }

    /// Takes an Accel report at `now` as one reading, during a stop.
    pub fn accel(&mut self, now: Duration, a: &Accel, meas: &MeasurementState) {
        let Some((estimator, origin)) = self.running.as_mut() else {
            return;
        };
        let m = meas.measurement(now, f64::NAN);
        if !(m.speed.is_finite() && m.yaw_rate.is_finite() && m.steering_angle.is_finite()) {
            return;
        }
        // BrakeInfo's torque is a magnitude; the estimator's wheel torque is negative braking.
        let brake = self
            .brake
            .filter(|(_, at)| now.saturating_sub(*at) <= self.max_age)
            .map_or(0.0, |(torque, _)| -torque.abs());
        let reading = FrictionReading {
            time: now.saturating_sub(*origin).as_secs_f64(),
            speed: m.speed,
            yaw_rate: m.yaw_rate,
            steering_angle: m.steering_angle,
            longitudinal_acceleration: a.longitudinal,
            lateral_acceleration: a.lateral,
            wheel_torque: brake,
        };
        // Refused (a value no car reads, or a report at the same instant): the interval stands.
        let _ = estimator.update(&reading);
    }

    /// The interval so far (no evidence outside a stop).
    pub fn estimate(&self) -> FrictionEstimate {
        self.running
            .as_ref()
            .map_or(FrictionEstimate::UNKNOWN, |(e, _)| e.estimate())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::dbw_report::{Gyro, SteeringReport, WheelSpeed};

    const MS: Duration = Duration::from_millis(1);

    fn measured(now: Duration, speed: f64, yaw_rate: f64) -> MeasurementState {
        let v = Vehicle::mkz();
        let mut m = MeasurementState::new(Duration::from_millis(100), v.wheel_radius, 1.0);
        let w = speed / v.wheel_radius;
        m.wheel_speed(
            now,
            &WheelSpeed {
                front_left: w,
                front_right: w,
                rear_left: w,
                rear_right: w,
            },
        );
        m.gyro(
            now,
            &Gyro {
                roll_rate: 0.0,
                yaw_rate,
            },
        );
        m.steering_report(
            now,
            &SteeringReport {
                angle: Some(0.0),
                ..SteeringReport::default()
            },
        );
        m
    }

    #[test]
    fn hard_braking_on_ice_is_bounded_and_nothing_outside_a_stop() {
        // Straight, 3000 N·m of brakes giving 2.9 m/s² (0.3 g): the brakes' deficit bounds μ
        // (at the box's heaviest car and lowest η: 0.50 above, 0.30 below).
        let mut road = RoadEstimate::new(Vehicle::mkz(), Duration::from_millis(100));
        let brake = BrakeInfo {
            torque_actual: 3000.0,
            ..BrakeInfo::default()
        };
        let accel = Accel {
            longitudinal: -0.3 * estop_core::GRAVITY,
            lateral: 0.0,
            vertical: 0.0,
        };
        let t0 = Duration::from_secs(5);
        // Before the trigger: ignored.
        road.brake_info(t0, &brake);
        road.accel(t0, &accel, &measured(t0, 14.0, 0.0));
        assert_eq!(road.estimate(), FrictionEstimate::UNKNOWN);
        road.start(t0);
        for k in 0..100u32 {
            let now = t0 + 10 * k * MS;
            road.brake_info(now, &brake);
            road.accel(
                now,
                &accel,
                &measured(now, 14.0 - 0.029 * f64::from(k), 0.0),
            );
        }
        let e = road.estimate();
        assert!(
            e.lower > 0.29 && e.upper.is_some_and(|u| (0.3..0.55).contains(&u)),
            "{e:?}"
        );
        road.stop();
        assert_eq!(road.estimate(), FrictionEstimate::UNKNOWN);
    }

    #[test]
    fn without_measurements_or_with_nonsense_it_keeps_what_it_had() {
        let mut road = RoadEstimate::new(Vehicle::mkz(), Duration::from_millis(100));
        let t0 = Duration::from_secs(1);
        road.start(t0);
        let stale = measured(Duration::ZERO, 14.0, 0.0);
        let accel = Accel {
            longitudinal: -2.0,
            lateral: 1.0,
            vertical: 0.0,
        };
        road.accel(t0 + 500 * MS, &accel, &stale);
        assert_eq!(road.estimate(), FrictionEstimate::UNKNOWN);
        let now = t0 + 600 * MS;
        let nonsense = Accel {
            longitudinal: f64::NAN,
            lateral: 1e9,
            vertical: 0.0,
        };
        road.accel(now, &nonsense, &measured(now, 14.0, 0.0));
        road.brake_info(
            now,
            &BrakeInfo {
                torque_actual: f64::INFINITY,
                ..BrakeInfo::default()
            },
        );
        assert_eq!(road.estimate(), FrictionEstimate::UNKNOWN);
    }
}
