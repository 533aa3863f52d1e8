//! DBW commands (autonomy → vehicle): BrakeCmd 0x060, ThrottleCmd 0x062, SteeringCmd 0x064,
//! GearCmd 0x066.

use super::{CodecError, GEAR_NAMES, Gear, Message, Reader, Signal, Values, Writer};

/// Pedal fraction per PCMD bit (pedal and percent modes).
pub const PEDAL_PER_BIT: f64 = 1.0 / 65_535.0;
/// Largest brake torque request, N·m (torque modes, 1 N·m per bit).
pub const MAX_BRAKE_TORQUE: f64 = 3250.0;
/// Byte holding the rolling COUNT of the brake, throttle and steering commands.
pub const COUNT_BYTE: usize = 7;

/// What a BrakeCmd's PCMD means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum BrakeCmdType {
    /// No command.
    #[default]
    None,
    /// Pedal position, 1/65535 per bit (0.15-0.50 useful).
    Pedal,
    /// Percent of full braking, 1/65535 per bit.
    Percent,
    /// Open-loop brake torque, 1 N·m per bit (0-3250).
    Torque,
    /// Closed-loop brake torque request, 1 N·m per bit (0-3250).
    TorqueRequest,
}

impl BrakeCmdType {
    fn from_raw(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::Pedal,
            2 => Self::Percent,
            3 => Self::Torque,
            4 => Self::TorqueRequest,
            _ => return None,
        })
    }

    fn raw(self) -> u8 {
        match self {
            Self::None => 0,
            Self::Pedal => 1,
            Self::Percent => 2,
            Self::Torque => 3,
            Self::TorqueRequest => 4,
        }
    }
}

/// BrakeCmd 0x060.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BrakeCmd {
    /// Raw PCMD; its meaning depends on `cmd_type` (see [`BrakeCmd::torque`]).
    pub pcmd: u16,
    /// Brake on/off lamp command (BCMD).
    pub boo: bool,
    /// Allow the module to drive the brake lamp (ABOO).
    pub allow_boo: bool,
    /// Meaning of PCMD.
    pub cmd_type: BrakeCmdType,
    /// EN: enable the module.
    pub enable: bool,
    /// CLEAR: clear a driver override.
    pub clear: bool,
    /// IGNORE: ignore driver override (never set by the gateway).
    pub ignore: bool,
    /// RES1: reserved.
    pub reserved: bool,
    /// Rolling watchdog counter.
    pub count: u8,
}

impl BrakeCmd {
    /// A closed-loop torque request of `torque` N·m (rounded to 1 N·m, 0-3250), enabled, with
    /// the given COUNT. IGNORE and CLEAR are never set.
    pub fn torque_request(torque: f64, count: u8) -> Result<Self, CodecError> {
        if !torque.is_finite() {
            return Err(CodecError::NotFinite {
                message: Self::NAME,
                signal: "PCMD",
                value: torque,
            });
        }
        if !(0.0..=MAX_BRAKE_TORQUE).contains(&torque) {
            return Err(CodecError::OutOfRange {
                message: Self::NAME,
                signal: "PCMD",
                value: torque,
                min: 0.0,
                max: MAX_BRAKE_TORQUE,
            });
        }
        Ok(BrakeCmd {
            // In [0, 3250] by the check above.
            pcmd: torque.round() as u16,
            cmd_type: BrakeCmdType::TorqueRequest,
            enable: true,
            count,
            ..Self::default()
        })
    }

    /// The requested torque, N·m, in the torque modes.
    pub fn torque(&self) -> Option<f64> {
        matches!(
            self.cmd_type,
            BrakeCmdType::Torque | BrakeCmdType::TorqueRequest
        )
        .then_some(f64::from(self.pcmd))
    }

    /// The requested pedal fraction (0-1) in the pedal and percent modes.
    pub fn pedal(&self) -> Option<f64> {
        matches!(self.cmd_type, BrakeCmdType::Pedal | BrakeCmdType::Percent)
            .then_some(f64::from(self.pcmd) * PEDAL_PER_BIT)
    }
}

impl Message for BrakeCmd {
    const NAME: &'static str = "BrakeCmd";
    const ID: u16 = 0x060;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("PCMD", 0, 16, 0.0, 65_535.0),
        Signal::flag("BCMD", 16),
        Signal::flag("ABOO", 17),
        Signal::uint("CMD_TYPE", 20, 4, 0.0, 4.0).with_choices(&[
            (0, "NONE"),
            (1, "PEDAL"),
            (2, "PERCENT"),
            (3, "TORQUE"),
            (4, "TORQUE_RQ"),
        ]),
        Signal::flag("EN", 24),
        Signal::flag("CLEAR", 25),
        Signal::flag("IGNORE", 26),
        Signal::flag("RES1", 31),
        Signal::uint("COUNT", 56, 8, 0.0, 255.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.pcmd))
            .flag(self.boo)
            .flag(self.allow_boo)
            .put(f64::from(self.cmd_type.raw()))
            .flag(self.enable)
            .flag(self.clear)
            .flag(self.ignore)
            .flag(self.reserved)
            .put(f64::from(self.count))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(BrakeCmd {
            pcmd: r.u16()?,
            boo: r.flag()?,
            allow_boo: r.flag()?,
            cmd_type: r.choice(BrakeCmdType::from_raw)?,
            enable: r.flag()?,
            clear: r.flag()?,
            ignore: r.flag()?,
            reserved: r.flag()?,
            count: r.u8()?,
        })
    }
}

/// What a ThrottleCmd's PCMD means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ThrottleCmdType {
    /// No command.
    #[default]
    None,
    /// Pedal position, 1/65535 per bit (0.15-0.80 useful).
    Pedal,
    /// Percent of full throttle, 1/65535 per bit.
    Percent,
}

impl ThrottleCmdType {
    fn from_raw(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::Pedal,
            2 => Self::Percent,
            _ => return None,
        })
    }

    fn raw(self) -> u8 {
        match self {
            Self::None => 0,
            Self::Pedal => 1,
            Self::Percent => 2,
        }
    }
}

/// ThrottleCmd 0x062.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThrottleCmd {
    /// Raw PCMD (1/65535 per bit).
    pub pcmd: u16,
    /// Meaning of PCMD.
    pub cmd_type: ThrottleCmdType,
    /// EN: enable the module.
    pub enable: bool,
    /// CLEAR: clear a driver override.
    pub clear: bool,
    /// IGNORE: ignore driver override (never set by the gateway).
    pub ignore: bool,
    /// RES1: reserved.
    pub reserved: bool,
    /// Rolling watchdog counter.
    pub count: u8,
}

impl ThrottleCmd {
    /// A percent-mode throttle command of `fraction` (0-1), enabled.
    pub fn percent(fraction: f64, count: u8) -> Result<Self, CodecError> {
        if !(0.0..=1.0).contains(&fraction) {
            return Err(CodecError::OutOfRange {
                message: Self::NAME,
                signal: "PCMD",
                value: fraction,
                min: 0.0,
                max: 1.0,
            });
        }
        Ok(ThrottleCmd {
            // In [0, 65535] because fraction is in [0, 1] (NaN fails the check above).
            pcmd: (fraction / PEDAL_PER_BIT).round() as u16,
            cmd_type: ThrottleCmdType::Percent,
            enable: true,
            count,
            ..Self::default()
        })
    }

    /// Requested pedal fraction (0-1).
    pub fn fraction(&self) -> f64 {
        f64::from(self.pcmd) * PEDAL_PER_BIT
    }
}

impl Message for ThrottleCmd {
    const NAME: &'static str = "ThrottleCmd";
    const ID: u16 = 0x062;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("PCMD", 0, 16, 0.0, 65_535.0),
        Signal::uint("CMD_TYPE", 20, 4, 0.0, 2.0).with_choices(&[
            (0, "NONE"),
            (1, "PEDAL"),
            (2, "PERCENT"),
        ]),
        Signal::flag("EN", 24),
        Signal::flag("CLEAR", 25),
        Signal::flag("IGNORE", 26),
        Signal::flag("RES1", 31),
        Signal::uint("COUNT", 56, 8, 0.0, 255.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.pcmd))
            .put(f64::from(self.cmd_type.raw()))
            .flag(self.enable)
            .flag(self.clear)
            .flag(self.ignore)
            .flag(self.reserved)
            .put(f64::from(self.count))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(ThrottleCmd {
            pcmd: r.u16()?,
            cmd_type: r.choice(ThrottleCmdType::from_raw)?,
            enable: r.flag()?,
            clear: r.flag()?,
            ignore: r.flag()?,
            reserved: r.flag()?,
            count: r.u8()?,
        })
    }
}

/// SteeringCmd 0x064.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SteeringCmd {
    /// Steering-wheel angle, rad, positive left (SCMD, 0.1° per bit, ±470°).
    pub angle: f64,
    /// EN: enable the module.
    pub enable: bool,
    /// CLEAR: clear a driver override.
    pub clear: bool,
    /// IGNORE: ignore driver override (never set by the gateway).
    pub ignore: bool,
    /// QUIET: no audible warnings.
    pub quiet: bool,
    /// SVEL, raw: rate limit (0 = maximum; 2 or 4 deg/s per bit by firmware).
    pub rate_limit: u8,
    /// Rolling watchdog counter.
    pub count: u8,
}

impl Message for SteeringCmd {
    const NAME: &'static str = "SteeringCmd";
    const ID: u16 = 0x064;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::scaled("SCMD", 0, 16, true, 0.1, -470.0, 470.0, "deg"),
        Signal::flag("EN", 16),
        Signal::flag("CLEAR", 17),
        Signal::flag("IGNORE", 18),
        Signal::flag("QUIET", 20),
        Signal::uint("SVEL", 24, 8, 0.0, 255.0),
        Signal::uint("COUNT", 56, 8, 0.0, 255.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(self.angle.to_degrees())
            .flag(self.enable)
            .flag(self.clear)
            .flag(self.ignore)
            .flag(self.quiet)
            .put(f64::from(self.rate_limit))
            .put(f64::from(self.count))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(SteeringCmd {
            angle: r.real().to_radians(),
            enable: r.flag()?,
            clear: r.flag()?,
            ignore: r.flag()?,
            quiet: r.flag()?,
            rate_limit: r.u8()?,
            count: r.u8()?,
        })
    }
}

/// GearCmd 0x066.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GearCmd {
    /// Requested gear.
    pub gear: Gear,
    /// CLEAR: clear a driver override.
    pub clear: bool,
}

impl Message for GearCmd {
    const NAME: &'static str = "GearCmd";
    const ID: u16 = 0x066;
    const DLC: u8 = 1;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("GCMD", 0, 3, 0.0, 5.0).with_choices(GEAR_NAMES),
        Signal::flag("CLEAR", 7),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.gear.raw()))
            .flag(self.clear)
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(GearCmd {
            gear: r.choice(Gear::from_raw)?,
            clear: r.flag()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brake_torque_request_round_trips() {
        let cmd = BrakeCmd::torque_request(1861.4, 42).unwrap();
        let frame = cmd.encode().unwrap();
        assert_eq!(frame.data()[COUNT_BYTE], 42);
        let back = BrakeCmd::decode(&frame).unwrap();
        assert_eq!(back.torque(), Some(1861.0));
        assert!(back.enable && !back.ignore && !back.clear);
        assert!(BrakeCmd::torque_request(3250.5, 0).is_err());
        assert!(BrakeCmd::torque_request(-1.0, 0).is_err());
        assert!(BrakeCmd::torque_request(f64::NAN, 0).is_err());
    }

    #[test]
    fn steering_angle_is_si() {
        let cmd = SteeringCmd {
            angle: 1.0,
            enable: true,
            count: 255,
            ..Default::default()
        };
        let back = SteeringCmd::decode(&cmd.encode().unwrap()).unwrap();
        assert!((back.angle - 1.0).abs() < 0.05_f64.to_radians());
        let too_far = SteeringCmd {
            angle: 471.0_f64.to_radians(),
            ..Default::default()
        };
        assert!(too_far.encode().is_err());
    }

    #[test]
    fn throttle_percent() {
        let t = ThrottleCmd::percent(0.0, 7).unwrap();
        assert_eq!(t.fraction(), 0.0);
        assert!(ThrottleCmd::percent(1.5, 0).is_err());
        assert!(ThrottleCmd::percent(f64::NAN, 0).is_err());
    }
}
