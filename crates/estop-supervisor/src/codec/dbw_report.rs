//! DBW reports (vehicle → autonomy): BrakeReport 0x061, ThrottleReport 0x063, SteeringReport
//! 0x065, GearReport 0x067, WheelSpeed 0x06A, Accel 0x06B, Gyro 0x06C, BrakeInfo 0x074.

use super::dbw_command::PEDAL_PER_BIT;
use super::{CodecError, GEAR_NAMES, Gear, Message, Reader, Signal, Values, Writer};

/// km/h per m/s.
const KMH_PER_MS: f64 = 3.6;

const fn pedal(name: &'static str, start: u8) -> Signal {
    Signal::scaled(name, start, 16, false, PEDAL_PER_BIT, 0.0, 1.0, "")
}

/// Status flags of byte 7 shared by the brake and throttle reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ModuleFlags {
    /// ENABLED: the module is under by-wire control.
    pub enabled: bool,
    /// OVERRIDE: the driver has overridden.
    pub overridden: bool,
    /// DRIVER: driver activity on the pedal.
    pub driver: bool,
    /// FLTWDC: watchdog counter fault.
    pub fault_watchdog: bool,
    /// FLT1: fault 1.
    pub fault1: bool,
    /// FLT2: fault 2.
    pub fault2: bool,
    /// FLTPWR: power fault.
    pub fault_power: bool,
    /// TMOUT: command timeout.
    pub timeout: bool,
}

impl ModuleFlags {
    const SIGNALS: [Signal; 8] = [
        Signal::flag("ENABLED", 56),
        Signal::flag("OVERRIDE", 57),
        Signal::flag("DRIVER", 58),
        Signal::flag("FLTWDC", 59),
        Signal::flag("FLT1", 60),
        Signal::flag("FLT2", 61),
        Signal::flag("FLTPWR", 62),
        Signal::flag("TMOUT", 63),
    ];

    fn write(&self, w: Writer) -> Writer {
        w.flag(self.enabled)
            .flag(self.overridden)
            .flag(self.driver)
            .flag(self.fault_watchdog)
            .flag(self.fault1)
            .flag(self.fault2)
            .flag(self.fault_power)
            .flag(self.timeout)
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, CodecError> {
        Ok(ModuleFlags {
            enabled: r.flag()?,
            overridden: r.flag()?,
            driver: r.flag()?,
            fault_watchdog: r.flag()?,
            fault1: r.flag()?,
            fault2: r.flag()?,
            fault_power: r.flag()?,
            timeout: r.flag()?,
        })
    }
}

/// BrakeReport 0x061.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BrakeReport {
    /// PI: pedal input, fraction 0-1.
    pub pedal_input: f64,
    /// PC: pedal command, fraction 0-1.
    pub pedal_command: f64,
    /// PO: pedal output, fraction 0-1.
    pub pedal_output: f64,
    /// WDCBRK: the watchdog is braking.
    pub watchdog_braking: bool,
    /// WDCSRC: watchdog fault source.
    pub watchdog_source: u8,
    /// Byte-7 flags.
    pub flags: ModuleFlags,
}

impl Message for BrakeReport {
    const NAME: &'static str = "BrakeReport";
    const ID: u16 = 0x061;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &{
        let f = ModuleFlags::SIGNALS;
        [
            pedal("PI", 0),
            pedal("PC", 16),
            pedal("PO", 32),
            Signal::flag("WDCBRK", 51),
            Signal::uint("WDCSRC", 52, 4, 0.0, 15.0),
            f[0],
            f[1],
            f[2],
            f[3],
            f[4],
            f[5],
            f[6],
            f[7],
        ]
    };

    fn to_values(&self) -> Values {
        let w = Writer::new()
            .put(self.pedal_input)
            .put(self.pedal_command)
            .put(self.pedal_output)
            .flag(self.watchdog_braking)
            .put(f64::from(self.watchdog_source));
        self.flags.write(w).done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(BrakeReport {
            pedal_input: r.real(),
            pedal_command: r.real(),
            pedal_output: r.real(),
            watchdog_braking: r.flag()?,
            watchdog_source: r.choice(|v| (v <= 15).then_some(v))?,
            flags: ModuleFlags::read(&mut r)?,
        })
    }
}

/// ThrottleReport 0x063.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThrottleReport {
    /// PI: pedal input, fraction 0-1.
    pub pedal_input: f64,
    /// PC: pedal command, fraction 0-1.
    pub pedal_command: f64,
    /// PO: pedal output, fraction 0-1.
    pub pedal_output: f64,
    /// WDCSRC: watchdog fault source.
    pub watchdog_source: u8,
    /// Byte-7 flags.
    pub flags: ModuleFlags,
}

impl Message for ThrottleReport {
    const NAME: &'static str = "ThrottleReport";
    const ID: u16 = 0x063;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &{
        let f = ModuleFlags::SIGNALS;
        [
            pedal("PI", 0),
            pedal("PC", 16),
            pedal("PO", 32),
            Signal::uint("WDCSRC", 52, 4, 0.0, 15.0),
            f[0],
            f[1],
            f[2],
            f[3],
            f[4],
            f[5],
            f[6],
            f[7],
        ]
    };

    fn to_values(&self) -> Values {
        let w = Writer::new()
            .put(self.pedal_input)
            .put(self.pedal_command)
            .put(self.pedal_output)
            .put(f64::from(self.watchdog_source));
        self.flags.write(w).done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(ThrottleReport {
            pedal_input: r.real(),
            pedal_command: r.real(),
            pedal_output: r.real(),
            watchdog_source: r.choice(|v| (v <= 15).then_some(v))?,
            flags: ModuleFlags::read(&mut r)?,
        })
    }
}

/// SteeringReport 0x065.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SteeringReport {
    /// Steering-wheel angle, rad, positive left; None when the module reports it invalid.
    pub angle: Option<f64>,
    /// Commanded steering-wheel angle, rad.
    pub command: f64,
    /// Vehicle speed, m/s (unsigned on this firmware).
    pub speed: f64,
    /// Driver torque on the wheel, N·m.
    pub torque: f64,
    /// ENABLED.
    pub enabled: bool,
    /// OVERRIDE.
    pub overridden: bool,
    /// FLTPWR.
    pub fault_power: bool,
    /// FLTWDC.
    pub fault_watchdog: bool,
    /// FLTBUS1.
    pub fault_bus1: bool,
    /// FLTBUS2.
    pub fault_bus2: bool,
    /// FLTCAL.
    pub fault_calibration: bool,
    /// TMOUT.
    pub timeout: bool,
}

impl Message for SteeringReport {
    const NAME: &'static str = "SteeringReport";
    const ID: u16 = 0x065;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::scaled("ANGLE", 0, 16, true, 0.1, -3276.7, 3276.7, "deg").with_invalid(-32768),
        Signal::scaled("CMD", 16, 16, true, 0.1, -3276.8, 3276.7, "deg"),
        Signal::scaled("SPEED", 32, 16, false, 0.01, 0.0, 655.35, "km/h"),
        Signal::scaled("TORQUE", 48, 8, true, 0.0625, -8.0, 7.9375, "N.m"),
        Signal::flag("ENABLED", 56),
        Signal::flag("OVERRIDE", 57),
        Signal::flag("FLTPWR", 58),
        Signal::flag("FLTWDC", 59),
        Signal::flag("FLTBUS1", 60),
        Signal::flag("FLTBUS2", 61),
        Signal::flag("FLTCAL", 62),
        Signal::flag("TMOUT", 63),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(self.angle.map_or(f64::NAN, f64::to_degrees))
            .put(self.command.to_degrees())
            .put(self.speed * KMH_PER_MS)
            .put(self.torque)
            .flag(self.enabled)
            .flag(self.overridden)
            .flag(self.fault_power)
            .flag(self.fault_watchdog)
            .flag(self.fault_bus1)
            .flag(self.fault_bus2)
            .flag(self.fault_calibration)
            .flag(self.timeout)
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        let angle = r.real();
        Ok(SteeringReport {
            angle: (!angle.is_nan()).then(|| angle.to_radians()),
            command: r.real().to_radians(),
            speed: r.real() / KMH_PER_MS,
            torque: r.real(),
            enabled: r.flag()?,
            overridden: r.flag()?,
            fault_power: r.flag()?,
            fault_watchdog: r.flag()?,
            fault_bus1: r.flag()?,
            fault_bus2: r.flag()?,
            fault_calibration: r.flag()?,
            timeout: r.flag()?,
        })
    }
}

/// GearReport 0x067.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GearReport {
    /// Current gear.
    pub state: Gear,
    /// OVERRIDE: the driver moved the lever.
    pub overridden: bool,
    /// Gear last commanded.
    pub command: Gear,
    /// FLTBUS.
    pub fault_bus: bool,
    /// REJECT: why the last command was rejected (0 = not rejected).
    pub reject: u8,
}

impl Message for GearReport {
    const NAME: &'static str = "GearReport";
    const ID: u16 = 0x067;
    const DLC: u8 = 2;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("STATE", 0, 3, 0.0, 5.0).with_choices(GEAR_NAMES),
        Signal::flag("OVERRIDE", 3),
        Signal::uint("CMD", 4, 3, 0.0, 5.0).with_choices(GEAR_NAMES),
        Signal::flag("FLTBUS", 7),
        Signal::uint("REJECT", 8, 3, 0.0, 7.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.state.raw()))
            .flag(self.overridden)
            .put(f64::from(self.command.raw()))
            .flag(self.fault_bus)
            .put(f64::from(self.reject))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(GearReport {
            state: r.choice(Gear::from_raw)?,
            overridden: r.flag()?,
            command: r.choice(Gear::from_raw)?,
            fault_bus: r.flag()?,
            reject: r.choice(|v| (v <= 7).then_some(v))?,
        })
    }
}

const fn wheel(name: &'static str, start: u8) -> Signal {
    Signal::scaled(name, start, 16, true, 0.01, -327.68, 327.67, "rad/s")
}

/// WheelSpeed 0x06A: wheel angular speeds, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelSpeed {
    /// Front left, rad/s.
    pub front_left: f64,
    /// Front right, rad/s.
    pub front_right: f64,
    /// Rear left, rad/s.
    pub rear_left: f64,
    /// Rear right, rad/s.
    pub rear_right: f64,
}

impl WheelSpeed {
    /// Vehicle speed, m/s: mean wheel speed times the rolling radius.
    pub fn vehicle_speed(&self, wheel_radius: f64) -> f64 {
        0.25 * (self.front_left + self.front_right + self.rear_left + self.rear_right)
            * wheel_radius
    }
}

impl Message for WheelSpeed {
    const NAME: &'static str = "WheelSpeed";
    const ID: u16 = 0x06A;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        wheel("FL", 0),
        wheel("FR", 16),
        wheel("RL", 32),
        wheel("RR", 48),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(self.front_left)
            .put(self.front_right)
            .put(self.rear_left)
            .put(self.rear_right)
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(WheelSpeed {
            front_left: r.real(),
            front_right: r.real(),
            rear_left: r.real(),
            rear_right: r.real(),
        })
    }
}

const fn accel(name: &'static str, start: u8) -> Signal {
    Signal::scaled(name, start, 16, true, 0.01, -327.68, 327.67, "m/s^2")
}

/// Accel 0x06B, m/s².
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Accel {
    /// Lateral, m/s².
    pub lateral: f64,
    /// Longitudinal, m/s².
    pub longitudinal: f64,
    /// Vertical, m/s².
    pub vertical: f64,
}

impl Message for Accel {
    const NAME: &'static str = "Accel";
    const ID: u16 = 0x06B;
    const DLC: u8 = 6;
    const SIGNALS: &'static [Signal] = &[accel("LAT", 0), accel("LONG", 16), accel("VERT", 32)];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(self.lateral)
            .put(self.longitudinal)
            .put(self.vertical)
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(Accel {
            lateral: r.real(),
            longitudinal: r.real(),
            vertical: r.real(),
        })
    }
}

/// Gyro 0x06C, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Gyro {
    /// Roll rate, rad/s.
    pub roll_rate: f64,
    /// Yaw rate, rad/s, positive counter-clockwise.
    pub yaw_rate: f64,
}

impl Message for Gyro {
    const NAME: &'static str = "Gyro";
    const ID: u16 = 0x06C;
    const DLC: u8 = 4;
    const SIGNALS: &'static [Signal] = &[
        Signal::scaled("ROLL", 0, 16, true, 0.0002, -6.5536, 6.5534, "rad/s"),
        Signal::scaled("YAW", 16, 16, true, 0.0002, -6.5536, 6.5534, "rad/s"),
    ];

    fn to_values(&self) -> Values {
        Writer::new().put(self.roll_rate).put(self.yaw_rate).done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(Gyro {
            roll_rate: r.real(),
            yaw_rate: r.real(),
        })
    }
}

/// BrakeInfo 0x074.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BrakeInfo {
    /// Brake torque requested, N·m.
    pub torque_request: f64,
    /// Brake torque applied, N·m.
    pub torque_actual: f64,
    /// Wheel torque, N·m.
    pub wheel_torque: f64,
    /// Acceleration over ground, m/s².
    pub accel_over_ground: f64,
}

impl Message for BrakeInfo {
    const NAME: &'static str = "BrakeInfo";
    const ID: u16 = 0x074;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::scaled(
            "BRAKE_TORQUE_REQUEST",
            0,
            12,
            false,
            4.0,
            0.0,
            16_380.0,
            "N.m",
        ),
        Signal::scaled(
            "BRAKE_TORQUE_ACTUAL",
            16,
            12,
            false,
            4.0,
            0.0,
            16_380.0,
            "N.m",
        ),
        Signal::scaled(
            "WHEEL_TORQUE",
            32,
            14,
            true,
            4.0,
            -32_768.0,
            32_764.0,
            "N.m",
        ),
        Signal::scaled(
            "ACCEL_OVER_GROUND",
            48,
            10,
            true,
            0.035,
            -17.92,
            17.885,
            "m/s^2",
        ),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(self.torque_request)
            .put(self.torque_actual)
            .put(self.wheel_torque)
            .put(self.accel_over_ground)
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(BrakeInfo {
            torque_request: r.real(),
            torque_actual: r.real(),
            wheel_torque: r.real(),
            accel_over_ground: r.real(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CanFrame;

    #[test]
    fn steering_report_invalid_angle() {
        let frame = CanFrame::standard(0x065, &[0x00, 0x80, 0, 0, 0x10, 0x27, 0, 0]).unwrap();
        let r = SteeringReport::decode(&frame).unwrap();
        assert_eq!(r.angle, None);
        assert!((r.speed - 100.0 / 3.6).abs() < 1e-12);
        assert_eq!(r.encode().unwrap(), frame);
    }

    #[test]
    fn wheel_speed_to_vehicle_speed() {
        let w = WheelSpeed {
            front_left: 40.0,
            front_right: 40.0,
            rear_left: 40.0,
            rear_right: 40.0,
        };
        let back = WheelSpeed::decode(&w.encode().unwrap()).unwrap();
        assert!((back.vehicle_speed(0.334) - 13.36).abs() < 1e-9);
    }
}
