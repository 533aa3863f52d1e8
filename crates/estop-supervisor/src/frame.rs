//! CAN frames as the gateway sees them, independent of the transport.

use std::fmt;

/// Largest 11-bit identifier.
pub const MAX_STANDARD_ID: u32 = 0x7FF;
/// Largest 29-bit identifier.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;

/// The two sides of the gateway.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Bus {
    /// The autonomy computer's side.
    Autonomy,
    /// The drive-by-wire side.
    Vehicle,
}

impl Bus {
    /// Both buses.
    pub const ALL: [Bus; 2] = [Bus::Autonomy, Bus::Vehicle];

    /// The other side.
    pub fn other(self) -> Bus {
        match self {
            Bus::Autonomy => Bus::Vehicle,
            Bus::Vehicle => Bus::Autonomy,
        }
    }

    /// Channel name (socketcand channel, log label).
    pub fn name(self) -> &'static str {
        match self {
            Bus::Autonomy => "autonomy",
            Bus::Vehicle => "vehicle",
        }
    }

    /// Parses a channel name.
    pub fn from_name(name: &str) -> Option<Bus> {
        match name {
            "autonomy" => Some(Bus::Autonomy),
            "vehicle" => Some(Bus::Vehicle),
            _ => None,
        }
    }
}

impl fmt::Display for Bus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A CAN identifier: 11-bit standard or 29-bit extended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CanId {
    /// 11-bit identifier.
    Standard(u16),
    /// 29-bit identifier.
    Extended(u32),
}

impl CanId {
    /// A standard identifier, if `id` fits in 11 bits.
    pub fn standard(id: u16) -> Option<CanId> {
        (u32::from(id) <= MAX_STANDARD_ID).then_some(CanId::Standard(id))
    }

    /// An extended identifier, if `id` fits in 29 bits.
    pub fn extended(id: u32) -> Option<CanId> {
        (id <= MAX_EXTENDED_ID).then_some(CanId::Extended(id))
    }

    /// The raw identifier value.
    pub fn raw(self) -> u32 {
        match self {
            CanId::Standard(id) => u32::from(id),
            CanId::Extended(id) => id,
        }
    }

    /// True for 29-bit identifiers.
    pub fn is_extended(self) -> bool {
        matches!(self, CanId::Extended(_))
    }
}

/// Kind of frame. Error frames are reported by the transport, never forwarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// A data frame.
    Data,
    /// A remote transmission request (DLC without data).
    Remote,
}

/// A classic CAN frame (DLC 0-8).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: CanId,
    kind: FrameKind,
    dlc: u8,
    data: [u8; 8],
}

/// Why a frame could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameError {
    /// The identifier does not fit its format.
    #[error("CAN id {id:#x} does not fit in {bits} bits")]
    Id {
        /// The identifier given.
        id: u32,
        /// 11 or 29.
        bits: u8,
    },
    /// More than 8 data bytes.
    #[error("classic CAN frames carry at most 8 bytes, got {0}")]
    Length(usize),
}

impl CanFrame {
    /// A data frame; `data` must be at most 8 bytes.
    pub fn new(id: CanId, data: &[u8]) -> Result<CanFrame, FrameError> {
        Self::check_id(id)?;
        let mut bytes = [0u8; 8];
        let dst = bytes
            .get_mut(..data.len())
            .ok_or(FrameError::Length(data.len()))?;
        dst.copy_from_slice(data);
        Ok(CanFrame {
            id,
            kind: FrameKind::Data,
            // data.len() <= 8 was checked by the slice above.
            dlc: data.len() as u8,
            data: bytes,
        })
    }

    /// A remote frame with the given DLC (0-8).
    pub fn remote(id: CanId, dlc: u8) -> Result<CanFrame, FrameError> {
        Self::check_id(id)?;
        if dlc > 8 {
            return Err(FrameError::Length(usize::from(dlc)));
        }
        Ok(CanFrame {
            id,
            kind: FrameKind::Remote,
            dlc,
            data: [0; 8],
        })
    }

    /// A standard data frame with an 11-bit `id`.
    pub fn standard(id: u16, data: &[u8]) -> Result<CanFrame, FrameError> {
        let can_id = CanId::standard(id).ok_or(FrameError::Id {
            id: u32::from(id),
            bits: 11,
        })?;
        Self::new(can_id, data)
    }

    fn check_id(id: CanId) -> Result<(), FrameError> {
        match id {
            CanId::Standard(v) if u32::from(v) > MAX_STANDARD_ID => Err(FrameError::Id {
                id: u32::from(v),
                bits: 11,
            }),
            CanId::Extended(v) if v > MAX_EXTENDED_ID => Err(FrameError::Id { id: v, bits: 29 }),
            _ => Ok(()),
        }
    }

    /// The identifier.
    pub fn id(&self) -> CanId {
        self.id
    }

    /// The 11-bit identifier of a standard data frame, None otherwise.
    pub fn standard_data_id(&self) -> Option<u16> {
        match (self.id, self.kind) {
            (CanId::Standard(id), FrameKind::Data) => Some(id),
            _ => None,
        }
    }

    /// Data or remote.
    pub fn kind(&self) -> FrameKind {
        self.kind
    }

    /// Data length code.
    pub fn dlc(&self) -> u8 {
        self.dlc
    }

    /// The data bytes (empty for remote frames).
    pub fn data(&self) -> &[u8] {
        match self.kind {
            FrameKind::Data => self.data.get(..usize::from(self.dlc)).unwrap_or(&[]),
            FrameKind::Remote => &[],
        }
    }

    /// All eight payload bytes, zero beyond the DLC.
    pub fn payload(&self) -> [u8; 8] {
        self.data
    }
}

impl fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self}")
    }
}

/// candump notation: `123#DEADBEEF`, `12345678#00`, `123#R4`.
impl fmt::Display for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.id {
            CanId::Standard(id) => write!(f, "{id:03X}#")?,
            CanId::Extended(id) => write!(f, "{id:08X}#")?,
        }
        match self.kind {
            FrameKind::Remote => write!(f, "R{}", self.dlc),
            FrameKind::Data => self.data().iter().try_for_each(|b| write!(f, "{b:02X}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_and_formats() {
        let f = CanFrame::standard(0x123, &[0xDE, 0xAD]).unwrap();
        assert_eq!(f.to_string(), "123#DEAD");
        assert_eq!(f.data(), &[0xDE, 0xAD]);
        assert_eq!(f.dlc(), 2);
        let e = CanFrame::new(CanId::Extended(0x1234567), &[]).unwrap();
        assert_eq!(e.to_string(), "01234567#");
        let r = CanFrame::remote(CanId::Standard(0x7FF), 4).unwrap();
        assert_eq!(r.to_string(), "7FF#R4");
        assert!(r.data().is_empty());
    }

    #[test]
    fn rejects_bad_frames() {
        assert!(CanFrame::standard(0x800, &[]).is_err());
        assert!(CanFrame::new(CanId::Extended(0x2000_0000), &[]).is_err());
        assert!(CanFrame::standard(0x1, &[0; 9]).is_err());
        assert!(CanFrame::remote(CanId::Standard(1), 9).is_err());
        assert_eq!(Bus::Autonomy.other(), Bus::Vehicle);
        assert_eq!(Bus::from_name("vehicle"), Some(Bus::Vehicle));
        assert_eq!(Bus::from_name("can0"), None);
    }
}
