//! Forwarding rules: deny by default, each rule a small pure function of the supervisor's mode,
//! the direction and the class of the frame (model: openpilot's panda safety).
//!
//! PASSIVE the gateway is transparent: every frame is forwarded both ways unchanged. While it
//! has taken over (ACTIVE or STOPPED):
//!
//! * autonomy → vehicle: nothing is forwarded except standard data frames whose ID is on the
//!   configured allowlist (empty by default; DBW IDs 0x060-0x07F can never be on it);
//! * vehicle → autonomy: DBW reports and every non-command frame are forwarded (the autonomy
//!   keeps seeing the car); DBW command IDs are never echoed back.
//!
//! The tests scan the whole 11-bit ID space, extended and remote frames, in every mode.

use crate::codec::Message;
use crate::codec::estop::{EstopReset, EstopStatus, EstopTrigger};
use crate::codec::pose::{Pose, PoseMotion};
use crate::codec::safe_path::{SafePathHeader, SafePathPoint};
use crate::frame::{Bus, CanFrame, CanId, FrameKind};

/// First identifier of the DBW range.
pub const DBW_FIRST_ID: u16 = 0x060;
/// Last identifier of the DBW range.
pub const DBW_LAST_ID: u16 = 0x07F;
/// Last DBW command identifier (commands are the even IDs 0x060-0x068).
pub const DBW_LAST_COMMAND_ID: u16 = 0x068;

/// What the forwarding rules need to know about the supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Transparent.
    Passive,
    /// ACTIVE or STOPPED: the gateway drives the DBW modules.
    Takeover,
}

/// Forward or block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Verdict {
    /// Send unchanged to the other bus.
    Forward,
    /// Drop.
    Block,
}

/// Class of a frame for the rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Class {
    /// A DBW command ID (0x060, 0x062, 0x064, 0x066, 0x068).
    DbwCommand,
    /// Any other ID of the DBW range 0x060-0x07F (reports).
    DbwReport,
    /// EstopTrigger or EstopReset.
    EstopControl,
    /// EstopStatus.
    EstopStatus,
    /// Pose, PoseMotion, SafePathHeader, SafePath.
    EstopData,
    /// Any other standard data frame.
    OtherStandard(u16),
    /// An extended-ID data frame.
    Extended,
    /// A remote frame (any ID).
    Remote,
}

/// True for the DBW command IDs.
pub fn is_dbw_command_id(id: u16) -> bool {
    (DBW_FIRST_ID..=DBW_LAST_COMMAND_ID).contains(&id) && id.is_multiple_of(2)
}

/// True for any ID of the DBW range.
pub fn is_dbw_id(id: u16) -> bool {
    (DBW_FIRST_ID..=DBW_LAST_ID).contains(&id)
}

/// Classifies a frame.
pub fn classify(frame: &CanFrame) -> Class {
    match (frame.kind(), frame.id()) {
        (FrameKind::Remote, _) => Class::Remote,
        (FrameKind::Data, CanId::Extended(_)) => Class::Extended,
        (FrameKind::Data, CanId::Standard(id)) => classify_standard(id),
    }
}

fn classify_standard(id: u16) -> Class {
    if is_dbw_command_id(id) {
        Class::DbwCommand
    } else if is_dbw_id(id) {
        Class::DbwReport
    } else if id == EstopTrigger::ID || id == EstopReset::ID {
        Class::EstopControl
    } else if id == EstopStatus::ID {
        Class::EstopStatus
    } else if [
        Pose::ID,
        PoseMotion::ID,
        SafePathHeader::ID,
        SafePathPoint::ID,
    ]
    .contains(&id)
    {
        Class::EstopData
    } else {
        Class::OtherStandard(id)
    }
}

/// Autonomy → vehicle.
pub fn autonomy_to_vehicle(mode: Mode, class: Class, allowlist: &[u16]) -> Verdict {
    match (mode, class) {
        (Mode::Passive, _) => Verdict::Forward,
        (Mode::Takeover, Class::OtherStandard(id)) if allowlist.contains(&id) => Verdict::Forward,
        (Mode::Takeover, _) => Verdict::Block,
    }
}

/// Vehicle → autonomy.
pub fn vehicle_to_autonomy(mode: Mode, class: Class) -> Verdict {
    match (mode, class) {
        (Mode::Passive, _) => Verdict::Forward,
        (Mode::Takeover, Class::DbwCommand) => Verdict::Block,
        (
            Mode::Takeover,
            Class::DbwReport
            | Class::EstopControl
            | Class::EstopStatus
            | Class::EstopData
            | Class::OtherStandard(_)
            | Class::Extended
            | Class::Remote,
        ) => Verdict::Forward,
    }
}

/// The verdict for `frame` received on `from`.
pub fn verdict(mode: Mode, from: Bus, frame: &CanFrame, allowlist: &[u16]) -> Verdict {
    let class = classify(frame);
    match from {
        Bus::Autonomy => autonomy_to_vehicle(mode, class, allowlist),
        Bus::Vehicle => vehicle_to_autonomy(mode, class),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames_for(id: u16) -> [CanFrame; 3] {
        [
            CanFrame::standard(id, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
            CanFrame::remote(CanId::Standard(id), 8).unwrap(),
            CanFrame::new(CanId::Extended(u32::from(id)), &[0; 8]).unwrap(),
        ]
    }

    #[test]
    fn passive_forwards_the_whole_id_space_both_ways() {
        for id in 0..=0x7FF_u16 {
            for f in frames_for(id) {
                for bus in Bus::ALL {
                    assert_eq!(verdict(Mode::Passive, bus, &f, &[]), Verdict::Forward);
                }
            }
        }
    }

    #[test]
    fn takeover_blocks_every_autonomy_frame_by_default() {
        for id in 0..=0x7FF_u16 {
            for f in frames_for(id) {
                assert_eq!(
                    verdict(Mode::Takeover, Bus::Autonomy, &f, &[]),
                    Verdict::Block,
                    "{f}"
                );
            }
        }
    }

    #[test]
    fn takeover_allowlist_only_opens_standard_data_frames_outside_the_dbw_range() {
        let allow: Vec<u16> = (0..=0x7FF).collect();
        for id in 0..=0x7FF_u16 {
            let [data, remote, ext] = frames_for(id);
            let open = !(is_dbw_id(id)
                || [
                    EstopTrigger::ID,
                    EstopReset::ID,
                    EstopStatus::ID,
                    Pose::ID,
                    PoseMotion::ID,
                    SafePathHeader::ID,
                    SafePathPoint::ID,
                ]
                .contains(&id));
            let expect = if open {
                Verdict::Forward
            } else {
                Verdict::Block
            };
            assert_eq!(
                verdict(Mode::Takeover, Bus::Autonomy, &data, &allow),
                expect,
                "{id:#x}"
            );
            assert_eq!(
                verdict(Mode::Takeover, Bus::Autonomy, &remote, &allow),
                Verdict::Block
            );
            assert_eq!(
                verdict(Mode::Takeover, Bus::Autonomy, &ext, &allow),
                Verdict::Block
            );
        }
    }

    #[test]
    fn takeover_never_echoes_commands_but_forwards_everything_else_to_the_autonomy() {
        let commands = [0x060, 0x062, 0x064, 0x066, 0x068];
        for id in 0..=0x7FF_u16 {
            let [data, remote, ext] = frames_for(id);
            let expect = if commands.contains(&id) {
                Verdict::Block
            } else {
                Verdict::Forward
            };
            assert_eq!(
                verdict(Mode::Takeover, Bus::Vehicle, &data, &[]),
                expect,
                "{id:#x}"
            );
            assert_eq!(
                verdict(Mode::Takeover, Bus::Vehicle, &remote, &[]),
                Verdict::Forward
            );
            assert_eq!(
                verdict(Mode::Takeover, Bus::Vehicle, &ext, &[]),
                Verdict::Forward
            );
        }
    }

    #[test]
    fn classes() {
        assert_eq!(classify_standard(0x060), Class::DbwCommand);
        assert_eq!(classify_standard(0x068), Class::DbwCommand);
        assert_eq!(classify_standard(0x06A), Class::DbwReport);
        assert_eq!(classify_standard(0x07F), Class::DbwReport);
        assert_eq!(classify_standard(0x080), Class::OtherStandard(0x080));
        assert_eq!(classify_standard(0x050), Class::EstopControl);
        assert_eq!(classify_standard(0x0B1), Class::EstopData);
    }
}
