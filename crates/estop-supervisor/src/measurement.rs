//! The controller's measurement, assembled from the DBW reports and the INS pose:
//! steering angle from SteeringReport, speed from WheelSpeed, yaw rate from Gyro, position and
//! heading from Pose + PoseMotion (paired by stamp).
//!
//! Every source is timestamped; a source older than the configured age is not used. The speed
//! falls back from WheelSpeed to SteeringReport to PoseMotion; when none is fresh the speed is
//! unknown, and an unknown speed is never taken for standstill.
//!
//! The INS reports at 50-100 Hz while the controller runs at 500 Hz: at 13 m/s the car moves
//! 13-27 cm between two poses, and a pose held that long adds its age to the loop's delay. The
//! controller's pose is therefore the latest INS sample carried forward to `now` at the
//! measured speed and yaw rate, over at most `max_age`, by estop-core's dead reckoning along a
//! constant-turn-rate arc ([`dead_reckoning::Pose::carried_forward`]).

use std::time::Duration;

use estop_core::angle::wrap_angle;
use estop_core::control::Measurement;
use estop_core::estimation::dead_reckoning;
use estop_core::planning::Point;

use crate::codec::dbw_report::{Gyro, SteeringReport, WheelSpeed};
use crate::codec::pose::{Pose, PoseMotion};

/// A value and when it was received.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stamped<T> {
    value: T,
    at: Duration,
}

/// A complete INS sample (position and motion with the same stamp).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// Position, m.
    pub position: Point,
    /// Heading, rad.
    pub heading: f64,
    /// Speed, m/s.
    pub speed: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// INS stamp.
    pub stamp: u8,
}

/// A new INS sample farther than this from the previous one carried forward to its arrival is
/// a jump, m. The carried-forward pose drifts by far less between two samples 10-20 ms apart
/// (speed and yaw-rate errors of a few per cent); a GNSS correction or a faulty INS moves it
/// by metres.
pub const POSE_JUMP_DISTANCE: f64 = 0.5;

/// A new INS heading differing by more than this from the previous one carried forward is a
/// jump, rad.
pub const POSE_JUMP_HEADING: f64 = 0.2;

/// Number of INS samples kept to resolve a SafePath's pose stamp. Far fewer than the 256
/// stamps of the rolling counter, so an old stamp is never mistaken for a new one.
pub const POSE_HISTORY: usize = 64;

/// The latest value of every measured quantity.
#[derive(Debug, Clone)]
pub struct MeasurementState {
    max_age: Duration,
    wheel_radius: f64,
    steering_ratio: f64,
    steering: Option<Stamped<f64>>,
    steering_speed: Option<Stamped<f64>>,
    wheel_speed: Option<Stamped<f64>>,
    yaw_rate: Option<Stamped<f64>>,
    pending_pose: Option<Stamped<Pose>>,
    pending_motion: Option<Stamped<PoseMotion>>,
    poses: Vec<Stamped<PoseSample>>,
    pose_jumps: u32,
}

impl MeasurementState {
    /// Sources older than `max_age` are ignored.
    pub fn new(max_age: Duration, wheel_radius: f64, steering_ratio: f64) -> Self {
        MeasurementState {
            max_age,
            wheel_radius,
            steering_ratio,
            steering: None,
            steering_speed: None,
            wheel_speed: None,
            yaw_rate: None,
            pending_pose: None,
            pending_motion: None,
            poses: Vec::with_capacity(POSE_HISTORY),
            pose_jumps: 0,
        }
    }

    fn fresh<T: Copy>(&self, now: Duration, s: Option<Stamped<T>>) -> Option<T> {
        s.filter(|s| now.saturating_sub(s.at) <= self.max_age)
            .map(|s| s.value)
    }

    /// Records a SteeringReport.
    pub fn steering_report(&mut self, now: Duration, r: &SteeringReport) {
        if let Some(angle) = r.angle {
            self.steering = Some(Stamped {
                value: angle / self.steering_ratio,
                at: now,
            });
        }
        self.steering_speed = Some(Stamped {
            value: r.speed,
            at: now,
        });
    }

    /// Records a WheelSpeed report.
    pub fn wheel_speed(&mut self, now: Duration, w: &WheelSpeed) {
        self.wheel_speed = Some(Stamped {
            value: w.vehicle_speed(self.wheel_radius),
            at: now,
        });
    }

    /// Records a Gyro report.
    pub fn gyro(&mut self, now: Duration, g: &Gyro) {
        self.yaw_rate = Some(Stamped {
            value: g.yaw_rate,
            at: now,
        });
    }

    /// Records a Pose; completes a sample if the motion with the same stamp is here.
    pub fn pose(&mut self, now: Duration, p: &Pose) {
        if !p.valid {
            return;
        }
        self.pending_pose = Some(Stamped { value: *p, at: now });
        self.pair(now);
    }

    /// Records a PoseMotion; completes a sample if the pose with the same stamp is here.
    pub fn pose_motion(&mut self, now: Duration, m: &PoseMotion) {
        self.pending_motion = Some(Stamped { value: *m, at: now });
        self.pair(now);
    }

    fn pair(&mut self, now: Duration) {
        let (Some(p), Some(m)) = (self.pending_pose, self.pending_motion) else {
            return;
        };
        if p.value.stamp != m.value.stamp || now.saturating_sub(p.at.min(m.at)) > self.max_age {
            return;
        }
        let sample = PoseSample {
            position: Point::new(p.value.x, p.value.y),
            heading: wrap_angle(m.value.heading),
            speed: m.value.speed,
            yaw_rate: m.value.yaw_rate,
            stamp: p.value.stamp,
        };
        if let Some(predicted) = self.pose_at(now) {
            let moved = (sample.position - predicted.position).norm();
            let turned = wrap_angle(sample.heading - predicted.heading).abs();
            // NaN compares false: a non-finite sample counts as a jump too.
            if !(moved <= POSE_JUMP_DISTANCE && turned <= POSE_JUMP_HEADING) {
                self.pose_jumps = self.pose_jumps.saturating_add(1);
            }
        }
        self.poses.retain(|s| s.value.stamp != sample.stamp);
        if self.poses.len() >= POSE_HISTORY {
            self.poses.remove(0);
        }
        self.poses.push(Stamped {
            value: sample,
            at: now,
        });
        self.pending_pose = None;
        self.pending_motion = None;
    }

    /// How many INS samples so far were discontinuous with the one before them (farther than
    /// [`POSE_JUMP_DISTANCE`] or [`POSE_JUMP_HEADING`] from it carried forward). The supervisor
    /// compares the count with its value at the trigger: a jump during a path-tracking stop
    /// hands the stop to the straight fallback.
    pub fn pose_jumps(&self) -> u32 {
        self.pose_jumps
    }

    /// The latest fresh INS sample.
    pub fn latest_pose(&self, now: Duration) -> Option<PoseSample> {
        self.fresh(now, self.poses.last().copied())
    }

    /// The latest fresh INS sample carried forward to `now` (see the module documentation).
    pub fn pose_at(&self, now: Duration) -> Option<PoseSample> {
        let latest = self.poses.last().copied()?;
        let dt = now.checked_sub(latest.at)?;
        if dt > self.max_age {
            return None;
        }
        let p = latest.value;
        let dt = dt.as_secs_f64();
        let speed = self.speed(now).unwrap_or(p.speed);
        let yaw_rate = self
            .fresh(now, self.yaw_rate)
            .filter(|r| r.is_finite())
            .unwrap_or(p.yaw_rate);
        let carried = dead_reckoning::Pose {
            position: p.position,
            heading: p.heading,
        }
        .carried_forward(speed, yaw_rate, dt);
        Some(PoseSample {
            position: carried.position,
            heading: carried.heading,
            speed,
            yaw_rate,
            ..p
        })
    }

    /// The INS sample with `stamp` received within `max_age` of `now`, and when it arrived.
    pub fn pose_with_stamp(
        &self,
        now: Duration,
        stamp: u8,
        max_age: Duration,
    ) -> Option<(PoseSample, Duration)> {
        self.poses
            .iter()
            .rev()
            .find(|s| s.value.stamp == stamp)
            .filter(|s| now.saturating_sub(s.at) <= max_age)
            .map(|s| (s.value, s.at))
    }

    /// Measured speed, m/s: WheelSpeed, else SteeringReport, else the INS; None if none is
    /// fresh.
    pub fn speed(&self, now: Duration) -> Option<f64> {
        self.fresh(now, self.wheel_speed)
            .or_else(|| self.fresh(now, self.steering_speed))
            .or_else(|| self.latest_pose(now).map(|p| p.speed))
            .filter(|v| v.is_finite())
    }

    /// Measured road-wheel angle, rad, if fresh.
    pub fn steering_angle(&self, now: Duration) -> Option<f64> {
        self.fresh(now, self.steering)
    }

    /// True when the speed is known and below `threshold`.
    pub fn at_standstill(&self, now: Duration, threshold: f64) -> bool {
        self.speed(now).is_some_and(|v| v.abs() < threshold)
    }

    /// The controller's measurement at `now`: the INS pose carried forward to `now`, the yaw
    /// rate from the Gyro (else the INS), the speed (clamped at 0), the road-wheel angle (else
    /// `steering_default`). An unknown position, heading, yaw rate or speed is NaN, never a
    /// plausible value: the path-tracking controller rejects it (and the supervisor falls back
    /// to the straight stop), the fallback stop uses only the speed and handles NaN.
    pub fn measurement(&self, now: Duration, steering_default: f64) -> Measurement {
        let pose = self.pose_at(now);
        Measurement {
            position: pose.map_or(Point::new(f64::NAN, f64::NAN), |p| p.position),
            heading: pose.map_or(f64::NAN, |p| p.heading),
            yaw_rate: self
                .fresh(now, self.yaw_rate)
                .or(pose.map(|p| p.yaw_rate))
                .unwrap_or(f64::NAN),
            speed: self.speed(now).map_or(f64::NAN, |v| v.max(0.0)),
            steering_angle: self.steering_angle(now).unwrap_or(steering_default),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn speed_sources_fall_back_and_expire() {
        let mut m = MeasurementState::new(100 * MS, 0.334, 14.8);
        assert_eq!(m.speed(Duration::ZERO), None);
        assert!(!m.at_standstill(Duration::ZERO, 0.1));
        let report = SteeringReport {
            angle: Some(1.48),
            speed: 5.0,
            ..Default::default()
        };
        m.steering_report(10 * MS, &report);
        assert_eq!(m.speed(20 * MS), Some(5.0));
        assert!((m.steering_angle(20 * MS).unwrap() - 0.1).abs() < 1e-12);
        m.wheel_speed(
            30 * MS,
            &WheelSpeed {
                front_left: 10.0,
                front_right: 10.0,
                rear_left: 10.0,
                rear_right: 10.0,
            },
        );
        assert!((m.speed(40 * MS).unwrap() - 3.34).abs() < 1e-12);
        assert_eq!(m.speed(300 * MS), None);
    }

    #[test]
    fn poses_pair_by_stamp() {
        let mut m = MeasurementState::new(100 * MS, 0.334, 14.8);
        let p = Pose {
            x: 1.0,
            y: 2.0,
            stamp: 5,
            valid: true,
        };
        m.pose(MS, &p);
        assert!(m.latest_pose(MS).is_none());
        m.pose_motion(
            2 * MS,
            &PoseMotion {
                heading: 0.5,
                speed: 3.0,
                yaw_rate: 0.1,
                stamp: 4,
            },
        );
        assert!(m.latest_pose(2 * MS).is_none());
        m.pose_motion(
            3 * MS,
            &PoseMotion {
                heading: 0.5,
                speed: 3.0,
                yaw_rate: 0.1,
                stamp: 5,
            },
        );
        let s = m.latest_pose(3 * MS).unwrap();
        assert_eq!(s.position, Point::new(1.0, 2.0));
        assert!(
            m.pose_with_stamp(3 * MS, 5, Duration::from_secs(1))
                .is_some()
        );
        assert!(
            m.pose_with_stamp(3 * MS, 6, Duration::from_secs(1))
                .is_none()
        );
        let meas = m.measurement(3 * MS, 0.0);
        assert_eq!(meas.heading, 0.5);
        assert_eq!(meas.speed, 3.0);
        // Unknown quantities are NaN, not zero.
        let empty = MeasurementState::new(100 * MS, 0.334, 14.8).measurement(MS, 0.1);
        assert!(empty.position.x.is_nan() && empty.heading.is_nan());
        assert!(empty.speed.is_nan() && empty.yaw_rate.is_nan());
        assert_eq!(empty.steering_angle, 0.1);
        // Expired: NaN again.
        assert!(m.measurement(200 * MS, 0.0).position.x.is_nan());
    }

    /// The pose carried forward along a constant-turn-rate arc: against the exact arc
    /// (x = R sin ψ, y = R (1 − cos ψ) from the origin heading +x), to second order in r Δt.
    #[test]
    fn poses_are_carried_forward_to_now() {
        let mut m = MeasurementState::new(200 * MS, 0.334, 14.8);
        let (v, r) = (13.4, 0.3);
        m.pose(
            10 * MS,
            &Pose {
                x: 0.0,
                y: 0.0,
                stamp: 1,
                valid: true,
            },
        );
        m.pose_motion(
            10 * MS,
            &PoseMotion {
                heading: 0.0,
                speed: v,
                yaw_rate: r,
                stamp: 1,
            },
        );
        for dt_ms in [0u32, 5, 20, 100] {
            let now = (10 + dt_ms) * MS;
            let p = m.pose_at(now).unwrap();
            let dt = f64::from(dt_ms) * 1e-3;
            let psi = r * dt;
            let exact = if dt == 0.0 {
                Point::zeros()
            } else {
                Point::new(v / r * psi.sin(), v / r * (1.0 - psi.cos()))
            };
            // Chord of the arc vs the arc: error ≈ v dt (r dt)² / 24.
            let tolerance = v * dt * psi * psi / 12.0 + 1e-12;
            assert!(
                (p.position - exact).norm() <= tolerance,
                "{dt_ms} ms: {p:?}"
            );
            assert!((p.heading - psi).abs() < 1e-12);
            let meas = m.measurement(now, 0.0);
            assert_eq!(meas.position, p.position);
        }
        // A fresh Gyro reading overrides the INS yaw rate.
        m.gyro(
            12 * MS,
            &Gyro {
                roll_rate: 0.0,
                yaw_rate: 0.0,
            },
        );
        let p = m.pose_at(30 * MS).unwrap();
        assert!((p.position - Point::new(v * 0.02, 0.0)).norm() < 1e-12);
        assert!(m.pose_at(211 * MS).is_none(), "older than max_age");
        assert!(m.pose_at(5 * MS).is_none(), "before the sample");
    }
}
