//! The INS pose, a separate device whose frames keep coming when the autonomy dies:
//! Pose 0x0A0 (position) and PoseMotion 0x0A1 (heading, speed, yaw rate), paired by STAMP.
//!
//! World frame: the INS's local metric frame, x and y in metres, heading counter-clockwise
//! from +x (readers wrap it to (−π, π]).

use super::{CodecError, Message, Reader, Signal, Values, Writer};

/// Pose 0x0A0: position of the centre of gravity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Rolling stamp shared with [`PoseMotion`] and referenced by SafePath headers.
    pub stamp: u8,
    /// The INS solution is valid.
    pub valid: bool,
}

impl Message for Pose {
    const NAME: &'static str = "Pose";
    const ID: u16 = 0x0A0;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::scaled("X", 0, 24, true, 0.01, -83_886.08, 83_886.07, "m"),
        Signal::scaled("Y", 24, 24, true, 0.01, -83_886.08, 83_886.07, "m"),
        Signal::uint("STAMP", 48, 8, 0.0, 255.0),
        Signal::flag("VALID", 56),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(self.x)
            .put(self.y)
            .put(f64::from(self.stamp))
            .flag(self.valid)
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(Pose {
            x: r.real(),
            y: r.real(),
            stamp: r.u8()?,
            valid: r.flag()?,
        })
    }
}

/// PoseMotion 0x0A1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseMotion {
    /// Heading ψ, rad, counter-clockwise from +x (the wire carries ±3.2768 rad; readers wrap
    /// it to (−π, π] with [`estop_core::angle::wrap_angle`]).
    pub heading: f64,
    /// Speed over ground along the heading, m/s.
    pub speed: f64,
    /// Yaw rate, rad/s, positive counter-clockwise.
    pub yaw_rate: f64,
    /// Stamp of the [`Pose`] this motion belongs to.
    pub stamp: u8,
}

impl Message for PoseMotion {
    const NAME: &'static str = "PoseMotion";
    const ID: u16 = 0x0A1;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::scaled("HEADING", 0, 16, true, 0.0001, -3.2768, 3.2767, "rad"),
        Signal::scaled("SPEED", 16, 16, true, 0.01, -327.68, 327.67, "m/s"),
        Signal::scaled("YAW_RATE", 32, 16, true, 0.0001, -3.2768, 3.2767, "rad/s"),
        Signal::uint("STAMP", 48, 8, 0.0, 255.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(self.heading)
            .put(self.speed)
            .put(self.yaw_rate)
            .put(f64::from(self.stamp))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(PoseMotion {
            heading: r.real(),
            speed: r.real(),
            yaw_rate: r.real(),
            stamp: r.u8()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estop_core::angle::wrap_angle;
    use std::f64::consts::PI;

    #[test]
    fn heading_is_wrapped() {
        let m = PoseMotion {
            heading: 3.0 * PI / 2.0,
            speed: 13.4,
            yaw_rate: -0.1,
            stamp: 9,
        };
        assert!(m.encode().is_err(), "3π/2 is outside the wire range");
        let m = PoseMotion { heading: 3.2, ..m };
        let back = PoseMotion::decode(&m.encode().unwrap()).unwrap();
        assert!((wrap_angle(back.heading) - (3.2 - 2.0 * PI)).abs() < 1e-4);
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
    }
}
