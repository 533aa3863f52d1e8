//! Reassembly of the SafePath stream and its transformation to the world frame.
//!
//! A header opens sequence SEQ with POINTS points in the body frame of the pose POSE_STAMP;
//! points of that sequence fill their slots; when every slot is filled the path is complete
//! and is transformed with the referenced pose: p_world = p_pose + R(ψ_pose) · p_body.
//! A new header abandons an incomplete path; a point of another sequence is ignored.

use std::time::Duration;

use estop_core::planning::Point;

use crate::codec::safe_path::{SafePathHeader, SafePathPoint};
use crate::measurement::PoseSample;

/// A complete safe path in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldPath {
    /// Sequence id.
    pub seq: u8,
    /// Waypoints, world frame, m.
    pub points: Vec<Point>,
    /// When the pose the path refers to was received (the path's age counts from here).
    pub pose_time: Duration,
}

/// What a SafePath frame did.
#[derive(Debug, Clone, PartialEq)]
pub enum Intake {
    /// Nothing to report yet.
    Pending,
    /// The path is complete, in body frame, with its pose stamp.
    Complete {
        /// Sequence id.
        seq: u8,
        /// Stamp of the pose whose body frame the points are in.
        pose_stamp: u8,
        /// Body-frame points.
        points: Vec<Point>,
    },
    /// A point arrived for a sequence that is not open.
    Ignored,
}

/// Collects the frames of one sequence.
#[derive(Debug, Clone, Default)]
pub struct SafePathAssembler {
    open: Option<(SafePathHeader, Vec<Option<Point>>)>,
}

impl SafePathAssembler {
    /// A header opens a new sequence.
    pub fn header(&mut self, h: &SafePathHeader) {
        self.open = Some((*h, vec![None; usize::from(h.points)]));
    }

    /// A point fills its slot.
    pub fn point(&mut self, p: &SafePathPoint) -> Intake {
        let Some((header, slots)) = self.open.as_mut() else {
            return Intake::Ignored;
        };
        if header.seq != p.seq {
            return Intake::Ignored;
        }
        let Some(slot) = slots.get_mut(usize::from(p.index)) else {
            return Intake::Ignored;
        };
        *slot = Some(Point::new(p.x, p.y));
        if slots.iter().all(Option::is_some) {
            let points = slots.iter().flatten().copied().collect();
            let (seq, pose_stamp) = (header.seq, header.pose_stamp);
            self.open = None;
            return Intake::Complete {
                seq,
                pose_stamp,
                points,
            };
        }
        Intake::Pending
    }
}

/// Body frame of `pose` → world frame.
pub fn to_world(pose: &PoseSample, body: &[Point]) -> Vec<Point> {
    let (s, c) = pose.heading.sin_cos();
    body.iter()
        .map(|p| pose.position + Point::new(c * p.x - s * p.y, s * p.x + c * p.y))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assembles_in_any_order_and_transforms() {
        let mut a = SafePathAssembler::default();
        a.header(&SafePathHeader {
            seq: 3,
            points: 3,
            pose_stamp: 9,
        });
        let pt = |index, x| SafePathPoint {
            seq: 3,
            index,
            x,
            y: 0.0,
        };
        assert_eq!(a.point(&pt(2, 20.0)), Intake::Pending);
        assert_eq!(
            a.point(&SafePathPoint {
                seq: 4,
                ..pt(0, 0.0)
            }),
            Intake::Ignored
        );
        assert_eq!(a.point(&pt(7, 0.0)), Intake::Ignored);
        assert_eq!(a.point(&pt(0, 0.0)), Intake::Pending);
        let Intake::Complete { points, .. } = a.point(&pt(1, 10.0)) else {
            panic!("incomplete")
        };
        assert_eq!(points.len(), 3);
        let pose = PoseSample {
            position: Point::new(100.0, 50.0),
            heading: std::f64::consts::FRAC_PI_2,
            speed: 0.0,
            yaw_rate: 0.0,
            stamp: 9,
        };
        let w = to_world(&pose, &points);
        assert!((w[2] - Point::new(100.0, 70.0)).norm() < 1e-12);
        assert_eq!(a.point(&pt(0, 0.0)), Intake::Ignored);
    }
}
