//! The autonomy computer: DBW commands with EN set and rolling counters at its command rate,
//! the SafePath stream (in the body frame of the latest INS pose it received, as the autonomy
//! sees the INS on its bus), and the misbehaviour of the faults (an EstopTrigger frame,
//! nonsense commands).
//!
//! While it drives well its brake and throttle commands are released pedals (the car coasts at
//! the entry speed: estop's plant has no drag) and its steering command is the kinematic angle
//! of the path's curvature where the car is.

use estop_core::angle::wrap_angle;
use estop_core::planning::Point;
use estop_supervisor::CanFrame;
use estop_supervisor::codec::Message;
use estop_supervisor::codec::dbw_command::{
    BrakeCmd, BrakeCmdType, PEDAL_PER_BIT, SteeringCmd, ThrottleCmd, ThrottleCmdType,
};
use estop_supervisor::codec::estop::{EstopTrigger, TriggerSource};
use estop_supervisor::codec::pose::{Pose, PoseMotion};
use estop_supervisor::codec::safe_path::{SafePathHeader, SafePathPoint};
use estop_supervisor::settings::MAX_STEERING_WHEEL_ANGLE;

/// A released pedal (Dataspeed: 0.15 is the pedal at rest).
const RELEASED_PEDAL: f64 = 0.15;
/// The reason code of the autonomy's EstopTrigger.
const TRIGGER_REASON: u8 = 1;

/// What the autonomy commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Intent {
    /// Drive along the path: released pedals, this steering-wheel angle, rad.
    Drive(f64),
    /// Nonsense: full left lock and full throttle.
    Nonsense,
}

/// The autonomy computer (see the module documentation).
#[derive(Debug, Clone)]
pub struct Autonomy {
    counts: [u8; 3],
    path_seq: u8,
    pending_pose: Option<Pose>,
    pending_motion: Option<PoseMotion>,
    /// The latest complete INS sample: stamp, position, heading.
    pose: Option<(u8, Point, f64)>,
}

impl Default for Autonomy {
    fn default() -> Self {
        Autonomy {
            // Counters start anywhere; these are recognisable in a log.
            counts: [17, 200, 254],
            path_seq: 0,
            pending_pose: None,
            pending_motion: None,
            pose: None,
        }
    }
}

impl Autonomy {
    /// A frame from the autonomy bus: the INS's Pose and PoseMotion are kept (paired by stamp)
    /// for the SafePath's body frame; everything else is ignored.
    pub fn receive(&mut self, frame: &CanFrame) {
        if let Ok(p) = Pose::decode(frame) {
            self.pending_pose = Some(p);
        } else if let Ok(m) = PoseMotion::decode(frame) {
            self.pending_motion = Some(m);
        } else {
            return;
        }
        if let (Some(p), Some(m)) = (self.pending_pose, self.pending_motion)
            && p.stamp == m.stamp
            && p.valid
        {
            self.pose = Some((p.stamp, Point::new(p.x, p.y), wrap_angle(m.heading)));
        }
    }

    /// The next round of BrakeCmd, ThrottleCmd and SteeringCmd.
    pub fn commands(&mut self, intent: Intent) -> Vec<CanFrame> {
        let [b, t, s] = self.counts;
        self.counts = self.counts.map(|c| c.wrapping_add(1));
        let released = (RELEASED_PEDAL / PEDAL_PER_BIT).round() as u16;
        let (throttle, throttle_type, steering) = match intent {
            Intent::Drive(angle) => (released, ThrottleCmdType::Pedal, angle),
            Intent::Nonsense => (u16::MAX, ThrottleCmdType::Percent, MAX_STEERING_WHEEL_ANGLE),
        };
        let brake = BrakeCmd {
            pcmd: released,
            cmd_type: BrakeCmdType::Pedal,
            enable: true,
            count: b,
            ..BrakeCmd::default()
        };
        let throttle = ThrottleCmd {
            pcmd: throttle,
            cmd_type: throttle_type,
            enable: true,
            count: t,
            ..ThrottleCmd::default()
        };
        let steer = SteeringCmd {
            angle: steering.clamp(-MAX_STEERING_WHEEL_ANGLE, MAX_STEERING_WHEEL_ANGLE),
            enable: true,
            count: s,
            ..SteeringCmd::default()
        };
        [brake.encode(), throttle.encode(), steer.encode()]
            .into_iter()
            .filter_map(Result::ok)
            .collect()
    }

    /// A SafePath of `points` (world frame, at most 255) in the body frame of the latest INS
    /// pose: the header then one frame per point; nothing before the first pose.
    pub fn safe_path(&mut self, points: &[Point]) -> Vec<CanFrame> {
        let Some((stamp, origin, heading)) = self.pose else {
            return Vec::new();
        };
        let Ok(n) = u8::try_from(points.len()) else {
            return Vec::new();
        };
        let seq = self.path_seq;
        self.path_seq = seq.wrapping_add(1);
        let (sin, cos) = heading.sin_cos();
        let header = SafePathHeader {
            seq,
            points: n,
            pose_stamp: stamp,
        };
        std::iter::once(header.encode())
            .chain(points.iter().zip(0u8..).map(|(p, index)| {
                let d = p - origin;
                SafePathPoint {
                    seq,
                    index,
                    x: cos * d.x + sin * d.y,
                    y: -sin * d.x + cos * d.y,
                }
                .encode()
            }))
            .filter_map(Result::ok)
            .collect()
    }

    /// The autonomy's EstopTrigger.
    pub fn trigger_frame() -> Option<CanFrame> {
        EstopTrigger {
            source: TriggerSource::Autonomy,
            reason: TRIGGER_REASON,
        }
        .encode()
        .ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estop_supervisor::codec::dbw_command::COUNT_BYTE;
    use estop_supervisor::measurement::PoseSample;
    use estop_supervisor::safe_path::{Intake, SafePathAssembler, to_world};

    #[test]
    fn commands_count_up_and_the_path_comes_back_in_the_world_frame() {
        let mut a = Autonomy::default();
        let first = a.commands(Intent::Drive(0.3));
        let second = a.commands(Intent::Nonsense);
        for (x, y) in first.iter().zip(&second) {
            assert_eq!(x.data()[COUNT_BYTE].wrapping_add(1), y.data()[COUNT_BYTE]);
        }
        assert!(SteeringCmd::decode(&second[2]).unwrap().angle > 8.0);
        assert!(
            a.safe_path(&[Point::zeros(), Point::x()]).is_empty(),
            "no pose yet"
        );
        let pose = Pose {
            x: 10.0,
            y: -2.0,
            stamp: 4,
            valid: true,
        };
        let motion = PoseMotion {
            heading: 0.7,
            speed: 10.0,
            yaw_rate: 0.0,
            stamp: 4,
        };
        a.receive(&pose.encode().unwrap());
        a.receive(&motion.encode().unwrap());
        let world = [
            Point::new(12.0, 1.0),
            Point::new(20.0, 5.0),
            Point::new(30.0, 4.0),
        ];
        let frames = a.safe_path(&world);
        assert_eq!(frames.len(), 4);
        let mut assembler = SafePathAssembler::default();
        assembler.header(&SafePathHeader::decode(&frames[0]).unwrap());
        let mut done = None;
        for f in &frames[1..] {
            if let Intake::Complete {
                points, pose_stamp, ..
            } = assembler.point(&SafePathPoint::decode(f).unwrap())
            {
                done = Some((points, pose_stamp));
            }
        }
        let (points, stamp) = done.unwrap();
        assert_eq!(stamp, 4);
        let sample = PoseSample {
            position: Point::new(10.0, -2.0),
            heading: 0.7,
            speed: 10.0,
            yaw_rate: 0.0,
            stamp: 4,
        };
        for (p, q) in to_world(&sample, &points).iter().zip(&world) {
            assert!((p - q).norm() < 2e-3, "{p:?} {q:?}");
        }
    }
}
