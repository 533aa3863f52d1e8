//! The safe path stream: a SafePathHeader 0x0B0 announcing sequence SEQ with POINTS points,
//! then one SafePath 0x0B1 frame per point (INDEX 0 to POINTS−1).
//!
//! Frame of the points: the vehicle body frame at the Pose whose STAMP is the header's
//! POSE_STAMP — origin at the centre of gravity, x forward, y left, metres. The gateway
//! transforms them to the world frame with that pose (see `crate::safe_path`).

use super::{CodecError, Message, Reader, Signal, Values, Writer};

/// Smallest number of points in a path.
pub const MIN_POINTS: u8 = 2;

/// SafePathHeader 0x0B0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SafePathHeader {
    /// Sequence id of the path (rolling).
    pub seq: u8,
    /// Number of points that follow (2-255).
    pub points: u8,
    /// Stamp of the Pose whose body frame the points are in.
    pub pose_stamp: u8,
}

impl Message for SafePathHeader {
    const NAME: &'static str = "SafePathHeader";
    const ID: u16 = 0x0B0;
    const DLC: u8 = 3;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("SEQ", 0, 8, 0.0, 255.0),
        Signal::uint("POINTS", 8, 8, 2.0, 255.0),
        Signal::uint("POSE_STAMP", 16, 8, 0.0, 255.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.seq))
            .put(f64::from(self.points))
            .put(f64::from(self.pose_stamp))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(SafePathHeader {
            seq: r.u8()?,
            points: r.choice(|p| (p >= MIN_POINTS).then_some(p))?,
            pose_stamp: r.u8()?,
        })
    }
}

/// SafePath 0x0B1: one point of path SEQ.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SafePathPoint {
    /// Sequence id of the path.
    pub seq: u8,
    /// Index of the point (0-254).
    pub index: u8,
    /// x, m, body frame (forward).
    pub x: f64,
    /// y, m, body frame (left).
    pub y: f64,
}

impl Message for SafePathPoint {
    const NAME: &'static str = "SafePath";
    const ID: u16 = 0x0B1;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("SEQ", 0, 8, 0.0, 255.0),
        Signal::uint("INDEX", 8, 8, 0.0, 254.0),
        Signal::scaled("X", 16, 24, true, 0.001, -8388.608, 8388.607, "m"),
        Signal::scaled("Y", 40, 24, true, 0.001, -8388.608, 8388.607, "m"),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.seq))
            .put(f64::from(self.index))
            .put(self.x)
            .put(self.y)
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(SafePathPoint {
            seq: r.u8()?,
            index: r.choice(|i| (i <= 254).then_some(i))?,
            x: r.real(),
            y: r.real(),
        })
    }
}
