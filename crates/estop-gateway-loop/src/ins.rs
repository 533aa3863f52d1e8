//! The INS: Pose and PoseMotion (paired by a rolling stamp) on the autonomy bus, from a
//! measurement of the plant (its position and heading noise are the INS's).

use estop_core::angle::wrap_angle;
use estop_core::control::Measurement;
use estop_supervisor::CanFrame;
use estop_supervisor::codec::Message;
use estop_supervisor::codec::pose::{Pose, PoseMotion};

/// Largest |yaw rate| PoseMotion carries, rad/s (its signal's range).
const MAX_YAW_RATE: f64 = 3.2767;
/// Largest speed PoseMotion carries, m/s.
const MAX_SPEED: f64 = 327.67;

/// The INS (see the module documentation).
#[derive(Debug, Clone, Default)]
pub struct Ins {
    stamp: u8,
}

impl Ins {
    /// The next sample's Pose and PoseMotion frames from `m` (a saturating sensor: values
    /// beyond the wire's range are sent at its bound).
    pub fn frames(&mut self, m: &Measurement) -> Vec<CanFrame> {
        self.stamp = self.stamp.wrapping_add(1);
        let pose = Pose {
            x: m.position.x,
            y: m.position.y,
            stamp: self.stamp,
            valid: true,
        };
        let motion = PoseMotion {
            heading: wrap_angle(m.heading),
            speed: m.speed.clamp(0.0, MAX_SPEED),
            yaw_rate: m.yaw_rate.clamp(-MAX_YAW_RATE, MAX_YAW_RATE),
            stamp: self.stamp,
        };
        [pose.encode(), motion.encode()]
            .into_iter()
            .filter_map(Result::ok)
            .collect()
    }
}
