//! Typed, range-checked codec of every frame the gateway reads or writes.
//!
//! `python/estop/estop.dbc` (package data of the Python package, the one copy) is the source of
//! truth. Each message is a typed value (SI units, enums, flags) implementing [`Message`]; its
//! [`Message::SIGNALS`] table mirrors the DBC line by line (start bit, length, sign, scale,
//! offset, range) and the tests in `tests/test_gateway_codec.py` check the table and every
//! encode/decode against cantools.
//!
//! Encoding range-checks every signal in DBC units before packing; decoding range-checks every
//! raw value after unpacking. A frame with the wrong ID, DLC or kind is rejected.
//!
//! Families: [`dbw_command`] (autonomy → vehicle), [`dbw_report`] (vehicle → autonomy),
//! [`pose`] (the INS), [`safe_path`] (the safe waypoint stream), [`estop`] (trigger, reset,
//! status).

pub mod dbw_command;
pub mod dbw_report;
pub mod estop;
pub mod pose;
pub mod safe_path;

use crate::frame::{CanFrame, CanId, FrameKind};

/// Largest number of signals in one message.
pub const MAX_SIGNALS: usize = 16;

/// Signal values of one message in DBC (physical) units, in the order of
/// [`Message::SIGNALS`]. NaN marks a signal's declared invalid value.
pub type Values = [f64; MAX_SIGNALS];

/// One signal as the DBC declares it (little-endian byte order throughout).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signal {
    /// Signal name.
    pub name: &'static str,
    /// Start bit (bit 0 = LSB of byte 0).
    pub start: u8,
    /// Length in bits (1-32).
    pub length: u8,
    /// Two's-complement signed.
    pub signed: bool,
    /// Physical = raw · scale + offset.
    pub scale: f64,
    /// Physical = raw · scale + offset.
    pub offset: f64,
    /// Smallest physical value.
    pub min: f64,
    /// Largest physical value.
    pub max: f64,
    /// Unit in the DBC.
    pub unit: &'static str,
    /// A raw value meaning "invalid" (decoded as NaN), if any.
    pub invalid: Option<i64>,
    /// The names of its values (the DBC's `VAL_` table, without the invalid marker).
    pub choices: &'static [(i64, &'static str)],
}

impl Signal {
    /// An unsigned integer signal with scale 1 and range `[min, max]`.
    pub const fn uint(name: &'static str, start: u8, length: u8, min: f64, max: f64) -> Self {
        Signal {
            name,
            start,
            length,
            signed: false,
            scale: 1.0,
            offset: 0.0,
            min,
            max,
            unit: "",
            invalid: None,
            choices: &[],
        }
    }

    /// A one-bit flag.
    pub const fn flag(name: &'static str, start: u8) -> Self {
        Self::uint(name, start, 1, 0.0, 1.0)
    }

    /// A scaled signal.
    #[allow(clippy::too_many_arguments)]
    pub const fn scaled(
        name: &'static str,
        start: u8,
        length: u8,
        signed: bool,
        scale: f64,
        min: f64,
        max: f64,
        unit: &'static str,
    ) -> Self {
        Signal {
            name,
            start,
            length,
            signed,
            scale,
            offset: 0.0,
            min,
            max,
            unit,
            invalid: None,
            choices: &[],
        }
    }

    /// The same signal with a raw value that means "invalid".
    pub const fn with_invalid(mut self, raw: i64) -> Self {
        self.invalid = Some(raw);
        self
    }

    /// The same signal with named values (an enumeration).
    pub const fn with_choices(mut self, choices: &'static [(i64, &'static str)]) -> Self {
        self.choices = choices;
        self
    }

    /// The name of raw value `raw`, if the DBC names it.
    pub fn choice_name(&self, raw: i64) -> Option<&'static str> {
        self.choices
            .iter()
            .find(|(v, _)| *v == raw)
            .map(|(_, n)| *n)
    }

    fn tolerance(&self) -> f64 {
        self.scale.abs() * 1e-6
    }

    fn raw_bounds(&self) -> (i64, i64) {
        let bits = u32::from(self.length.min(63));
        if self.signed {
            (-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1)
        } else {
            (0, (1i64 << bits) - 1)
        }
    }

    fn mask(&self) -> u64 {
        (1u64 << u32::from(self.length.min(63))) - 1
    }
}

/// Why a frame or a value could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    /// The frame's identifier is not the message's.
    #[error("{message}: expected id {expected:#05x}, got {got:?}")]
    WrongId {
        /// Message name.
        message: &'static str,
        /// The message's identifier.
        expected: u16,
        /// The frame's identifier.
        got: CanId,
    },
    /// The frame's DLC is not the message's.
    #[error("{message}: expected DLC {expected}, got {got}")]
    WrongLength {
        /// Message name.
        message: &'static str,
        /// The message's DLC.
        expected: u8,
        /// The frame's DLC.
        got: u8,
    },
    /// A remote frame where a data frame is expected.
    #[error("{message}: remote frame, expected data")]
    NotData {
        /// Message name.
        message: &'static str,
    },
    /// A signal value outside its DBC range.
    #[error("{message}.{signal}: {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
        /// The value, DBC units.
        value: f64,
        /// DBC minimum.
        min: f64,
        /// DBC maximum.
        max: f64,
    },
    /// NaN or infinite where a number is needed.
    #[error("{message}.{signal}: {value} is not finite")]
    NotFinite {
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
        /// The value.
        value: f64,
    },
    /// A value that must be an integer (flag, counter, enumeration) is not one of its values.
    #[error("{message}.{signal}: {value} is not one of its integer values")]
    NotInteger {
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
        /// The value.
        value: f64,
    },
}

/// A typed message of the DBC.
pub trait Message: Sized {
    /// Message name in the DBC.
    const NAME: &'static str;
    /// 11-bit identifier.
    const ID: u16;
    /// Data length.
    const DLC: u8;
    /// Signals in DBC order.
    const SIGNALS: &'static [Signal];

    /// Signal values in DBC units, in the order of [`Message::SIGNALS`].
    fn to_values(&self) -> Values;

    /// The typed message from signal values in DBC units (integers and flags are checked here;
    /// physical ranges are checked by [`Message::encode`]).
    fn from_values(values: &Values) -> Result<Self, CodecError>;

    /// Encodes, range-checking every signal.
    fn encode(&self) -> Result<CanFrame, CodecError> {
        encode_values(
            Self::NAME,
            Self::ID,
            Self::DLC,
            Self::SIGNALS,
            &self.to_values(),
        )
    }

    /// Decodes, checking ID, DLC, kind and every signal's range.
    fn decode(frame: &CanFrame) -> Result<Self, CodecError> {
        Self::from_values(&decode_values(
            Self::NAME,
            Self::ID,
            Self::DLC,
            Self::SIGNALS,
            frame,
        )?)
    }

    /// True if `frame` carries this message's identifier (standard data frame).
    fn matches(frame: &CanFrame) -> bool {
        frame.standard_data_id() == Some(Self::ID)
    }
}

fn encode_values(
    message: &'static str,
    id: u16,
    dlc: u8,
    signals: &[Signal],
    values: &Values,
) -> Result<CanFrame, CodecError> {
    let mut word = 0u64;
    for (signal, &value) in signals.iter().zip(values.iter()) {
        let raw = if value.is_nan() && signal.invalid.is_some() {
            signal.invalid.unwrap_or(0)
        } else {
            physical_to_raw(message, signal, value)?
        };
        // Two's complement truncated to the signal's width.
        word |= ((raw as u64) & signal.mask()) << u32::from(signal.start);
    }
    let bytes = word.to_le_bytes();
    let data = bytes.get(..usize::from(dlc)).unwrap_or(&bytes);
    CanFrame::standard(id, data).map_err(|_| CodecError::WrongLength {
        message,
        expected: dlc,
        got: dlc,
    })
}

fn physical_to_raw(message: &'static str, signal: &Signal, value: f64) -> Result<i64, CodecError> {
    if !value.is_finite() {
        return Err(CodecError::NotFinite {
            message,
            signal: signal.name,
            value,
        });
    }
    let tol = signal.tolerance();
    if value < signal.min - tol || value > signal.max + tol {
        return Err(CodecError::OutOfRange {
            message,
            signal: signal.name,
            value,
            min: signal.min,
            max: signal.max,
        });
    }
    let scaled = ((value - signal.offset) / signal.scale).round();
    let (lo, hi) = signal.raw_bounds();
    if !(lo as f64..=hi as f64).contains(&scaled) {
        return Err(CodecError::OutOfRange {
            message,
            signal: signal.name,
            value,
            min: signal.min,
            max: signal.max,
        });
    }
    // In [lo, hi] ⊂ i64 by the check above.
    Ok(scaled as i64)
}

fn decode_values(
    message: &'static str,
    id: u16,
    dlc: u8,
    signals: &[Signal],
    frame: &CanFrame,
) -> Result<Values, CodecError> {
    if frame.id() != CanId::Standard(id) {
        return Err(CodecError::WrongId {
            message,
            expected: id,
            got: frame.id(),
        });
    }
    if frame.kind() != FrameKind::Data {
        return Err(CodecError::NotData { message });
    }
    if frame.dlc() != dlc {
        return Err(CodecError::WrongLength {
            message,
            expected: dlc,
            got: frame.dlc(),
        });
    }
    let word = u64::from_le_bytes(frame.payload());
    let mut values = [0.0; MAX_SIGNALS];
    for (signal, slot) in signals.iter().zip(values.iter_mut()) {
        let bits = (word >> u32::from(signal.start)) & signal.mask();
        let raw = if signal.signed && signal.length > 0 {
            let shift = 64 - u32::from(signal.length);
            ((bits << shift) as i64) >> shift
        } else {
            bits as i64
        };
        if signal.invalid == Some(raw) {
            *slot = f64::NAN;
            continue;
        }
        let value = raw as f64 * signal.scale + signal.offset;
        let tol = signal.tolerance();
        if value < signal.min - tol || value > signal.max + tol {
            return Err(CodecError::OutOfRange {
                message,
                signal: signal.name,
                value,
                min: signal.min,
                max: signal.max,
            });
        }
        *slot = value;
    }
    Ok(values)
}

/// Reads signal values in order while building a typed message.
pub(crate) struct Reader<'a> {
    message: &'static str,
    signals: &'static [Signal],
    values: &'a Values,
    next: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new<M: Message>(values: &'a Values) -> Self {
        Reader {
            message: M::NAME,
            signals: M::SIGNALS,
            values,
            next: 0,
        }
    }

    fn take(&mut self) -> (&'static str, f64) {
        let i = self.next;
        self.next += 1;
        let name = self.signals.get(i).map_or("?", |s| s.name);
        (name, self.values.get(i).copied().unwrap_or(f64::NAN))
    }

    /// A physical value (range checked on encode).
    pub(crate) fn real(&mut self) -> f64 {
        self.take().1
    }

    /// An integer in `[lo, hi]`.
    pub(crate) fn int(&mut self, lo: i64, hi: i64) -> Result<i64, CodecError> {
        let (signal, value) = self.take();
        if value.fract() == 0.0 && value >= lo as f64 && value <= hi as f64 {
            // Integral and inside [lo, hi] by the check above.
            Ok(value as i64)
        } else {
            Err(CodecError::NotInteger {
                message: self.message,
                signal,
                value,
            })
        }
    }

    pub(crate) fn flag(&mut self) -> Result<bool, CodecError> {
        Ok(self.int(0, 1)? == 1)
    }

    pub(crate) fn u8(&mut self) -> Result<u8, CodecError> {
        Ok(self.int(0, 255)? as u8)
    }

    pub(crate) fn u16(&mut self) -> Result<u16, CodecError> {
        Ok(self.int(0, 65_535)? as u16)
    }

    pub(crate) fn u32(&mut self) -> Result<u32, CodecError> {
        Ok(self.int(0, i64::from(u32::MAX))? as u32)
    }

    /// An enumeration value; `parse` maps the integer, None is rejected.
    pub(crate) fn choice<T>(&mut self, parse: impl Fn(u8) -> Option<T>) -> Result<T, CodecError> {
        let (signal, value) = (
            self.signals.get(self.next).map_or("?", |s| s.name),
            self.values.get(self.next).copied().unwrap_or(f64::NAN),
        );
        let v = self.u8()?;
        parse(v).ok_or(CodecError::NotInteger {
            message: self.message,
            signal,
            value,
        })
    }
}

/// Writes signal values in order.
pub(crate) struct Writer {
    values: Values,
    next: usize,
}

impl Writer {
    pub(crate) fn new() -> Self {
        Writer {
            values: [0.0; MAX_SIGNALS],
            next: 0,
        }
    }

    pub(crate) fn put(mut self, value: f64) -> Self {
        if let Some(slot) = self.values.get_mut(self.next) {
            *slot = value;
        }
        self.next += 1;
        self
    }

    pub(crate) fn flag(self, value: bool) -> Self {
        self.put(if value { 1.0 } else { 0.0 })
    }

    pub(crate) fn done(self) -> Values {
        self.values
    }
}

/// An entry of the message registry: a message reached by name or identifier (the Python
/// bindings' codec and the tests).
#[derive(Debug, Clone, Copy)]
pub struct Codec {
    /// Message name.
    pub name: &'static str,
    /// Identifier.
    pub id: u16,
    /// Data length.
    pub dlc: u8,
    /// Signals.
    pub signals: &'static [Signal],
    /// Values → typed message → frame.
    pub encode: fn(&Values) -> Result<CanFrame, CodecError>,
    /// Frame → typed message → values.
    pub decode: fn(&CanFrame) -> Result<Values, CodecError>,
}

fn encode_via<M: Message>(values: &Values) -> Result<CanFrame, CodecError> {
    M::from_values(values)?.encode()
}

fn decode_via<M: Message>(frame: &CanFrame) -> Result<Values, CodecError> {
    Ok(M::decode(frame)?.to_values())
}

const fn entry<M: Message>() -> Codec {
    Codec {
        name: M::NAME,
        id: M::ID,
        dlc: M::DLC,
        signals: M::SIGNALS,
        encode: encode_via::<M>,
        decode: decode_via::<M>,
    }
}

/// Every message of `python/estop/estop.dbc`.
pub const REGISTRY: &[Codec] = &[
    entry::<dbw_command::BrakeCmd>(),
    entry::<dbw_report::BrakeReport>(),
    entry::<dbw_command::ThrottleCmd>(),
    entry::<dbw_report::ThrottleReport>(),
    entry::<dbw_command::SteeringCmd>(),
    entry::<dbw_report::SteeringReport>(),
    entry::<dbw_command::GearCmd>(),
    entry::<dbw_report::GearReport>(),
    entry::<dbw_report::WheelSpeed>(),
    entry::<dbw_report::Accel>(),
    entry::<dbw_report::Gyro>(),
    entry::<dbw_report::BrakeInfo>(),
    entry::<estop::EstopTrigger>(),
    entry::<estop::EstopReset>(),
    entry::<estop::EstopStatus>(),
    entry::<pose::Pose>(),
    entry::<pose::PoseMotion>(),
    entry::<safe_path::SafePathHeader>(),
    entry::<safe_path::SafePathPoint>(),
];

/// The registry entry of the message called `name`.
pub fn by_name(name: &str) -> Option<&'static Codec> {
    REGISTRY.iter().find(|c| c.name == name)
}

/// The registry entry of the message with standard identifier `id`.
pub fn by_id(id: u16) -> Option<&'static Codec> {
    REGISTRY.iter().find(|c| c.id == id)
}

/// The DBC's names of the gear positions (GearCmd.GCMD, GearReport.STATE and CMD).
pub const GEAR_NAMES: &[(i64, &str)] = &[
    (0, "NONE"),
    (1, "PARK"),
    (2, "REVERSE"),
    (3, "NEUTRAL"),
    (4, "DRIVE"),
    (5, "LOW"),
];

/// Gear positions shared by GearCmd and GearReport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Gear {
    /// No request / unknown.
    #[default]
    None,
    /// Park.
    Park,
    /// Reverse.
    Reverse,
    /// Neutral.
    Neutral,
    /// Drive.
    Drive,
    /// Low.
    Low,
}

impl Gear {
    /// From the DBC value.
    pub fn from_raw(v: u8) -> Option<Gear> {
        Some(match v {
            0 => Gear::None,
            1 => Gear::Park,
            2 => Gear::Reverse,
            3 => Gear::Neutral,
            4 => Gear::Drive,
            5 => Gear::Low,
            _ => return None,
        })
    }

    /// The DBC value.
    pub fn raw(self) -> u8 {
        match self {
            Gear::None => 0,
            Gear::Park => 1,
            Gear::Reverse => 2,
            Gear::Neutral => 3,
            Gear::Drive => 4,
            Gear::Low => 5,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_is_complete_and_unique() {
        assert_eq!(REGISTRY.len(), 19);
        for (i, a) in REGISTRY.iter().enumerate() {
            assert!(a.signals.len() <= MAX_SIGNALS, "{}", a.name);
            for b in REGISTRY.iter().skip(i + 1) {
                assert_ne!(a.id, b.id);
                assert_ne!(a.name, b.name);
            }
            // Signals fit in the DLC and do not overlap.
            let mut used = 0u64;
            for s in a.signals {
                assert!((1..=32).contains(&s.length), "{}.{}", a.name, s.name);
                let mask = s.mask() << s.start;
                assert_eq!(used & mask, 0, "{}.{} overlaps", a.name, s.name);
                assert!(u32::from(s.start) + u32::from(s.length) <= 8 * u32::from(a.dlc));
                used |= mask;
            }
        }
        assert!(by_name("SteeringCmd").is_some());
        assert!(by_name("Nope").is_none());
        assert_eq!(by_id(0x058).map(|c| c.name), Some("EstopStatus"));
        assert!(by_id(0x123).is_none());
        // Named values are within the signal's range and unique.
        for s in REGISTRY.iter().flat_map(|c| c.signals) {
            for (i, (raw, name)) in s.choices.iter().enumerate() {
                assert!(
                    (s.min..=s.max).contains(&(*raw as f64)),
                    "{} {name}",
                    s.name
                );
                assert_eq!(s.choice_name(*raw), Some(*name));
                assert!(
                    s.choices
                        .iter()
                        .skip(i + 1)
                        .all(|(r, n)| r != raw && n != name)
                );
            }
        }
        assert_eq!(
            by_name("EstopStatus")
                .and_then(|c| c.signals.first())
                .and_then(|s| s.choice_name(2)),
            Some("STOPPED")
        );
        assert_eq!(
            by_name("Gyro")
                .and_then(|c| c.signals.first())
                .and_then(|s| s.choice_name(0)),
            None
        );
    }

    #[test]
    fn estop_ids_are_outside_the_dbw_range() {
        for c in REGISTRY {
            let dbw = matches!(c.name, n if !n.starts_with("Estop") && !n.starts_with("Pose") && !n.starts_with("SafePath"));
            assert_eq!(dbw, (0x060..=0x07F).contains(&c.id), "{}", c.name);
        }
    }

    #[test]
    fn rejects_wrong_frames() {
        use dbw_report::Gyro;
        let ok = Gyro {
            roll_rate: 0.0,
            yaw_rate: 0.1,
        }
        .encode()
        .unwrap();
        assert_eq!(Gyro::decode(&ok).unwrap().yaw_rate, 0.1);
        let wrong_len = CanFrame::standard(Gyro::ID, &[0; 3]).unwrap();
        assert!(matches!(
            Gyro::decode(&wrong_len),
            Err(CodecError::WrongLength { .. })
        ));
        let wrong_id = CanFrame::standard(0x123, &[0; 4]).unwrap();
        assert!(matches!(
            Gyro::decode(&wrong_id),
            Err(CodecError::WrongId { .. })
        ));
        let remote = CanFrame::remote(CanId::Standard(Gyro::ID), 4).unwrap();
        assert!(matches!(
            Gyro::decode(&remote),
            Err(CodecError::NotData { .. })
        ));
        let nan = Gyro {
            roll_rate: f64::NAN,
            yaw_rate: 0.0,
        };
        assert!(matches!(nan.encode(), Err(CodecError::NotFinite { .. })));
        let big = Gyro {
            roll_rate: 0.0,
            yaw_rate: 7.0,
        };
        assert!(matches!(
            big.encode(),
            Err(CodecError::OutOfRange { signal: "YAW", .. })
        ));
    }
}
