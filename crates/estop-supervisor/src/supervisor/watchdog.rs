//! The watchdog on the autonomy's DBW commands: arming, silence and the COUNT check.
//!
//! The supervisor arms once each of the autonomy's BrakeCmd, ThrottleCmd and SteeringCmd has
//! been seen (with EN set on at least one, when `arm_requires_enable`), and disarms only on an
//! explicit disengagement (all three seen with EN clear), never on silence. Armed, the silence
//! of any of the three for longer than `command_timeout` triggers the stop. A malformed command
//! is no sign of life; once an ID's COUNT has been seen rolling (+1 per frame), a command that
//! breaks the sequence is none either (the DBW's own counter watchdog refuses it too).

use std::time::Duration;

use crate::codec::Message;
use crate::codec::dbw_command::{BrakeCmd, COUNT_BYTE, SteeringCmd, ThrottleCmd};
use crate::frame::CanFrame;

/// The three commands whose silence triggers the stop, in COUNT order.
pub const WATCHED: [u16; 3] = [BrakeCmd::ID, ThrottleCmd::ID, SteeringCmd::ID];

/// The last forwarded command of one ID.
#[derive(Debug, Clone, Copy, Default)]
struct Watch {
    /// When the last sign of life of this ID arrived.
    seen: Option<Duration>,
    /// The last forwarded COUNT (whatever it was: the takeover continues from it).
    count: Option<u8>,
    enabled: bool,
    /// The autonomy's COUNT has been seen rolling (+1 per frame) on this ID.
    counting: bool,
}

/// A change of the armed state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arming {
    /// Silence now triggers.
    Armed,
    /// The autonomy disengaged: silence no longer triggers.
    Disarmed,
}

/// The watchdog (see the module documentation).
#[derive(Debug, Clone, Default)]
pub struct Watchdog {
    watches: [Watch; 3],
    armed: bool,
    last_steering_command: Option<f64>,
}

impl Watchdog {
    /// True when silence triggers.
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// The steering-wheel angle of the autonomy's last SteeringCmd, rad.
    pub fn last_steering_command(&self) -> Option<f64> {
        self.last_steering_command
    }

    /// The COUNT of each watched command the gateway's own commands start from: one past the
    /// last the autonomy sent (0 when none was seen).
    pub fn next_counts(&self) -> [u8; 3] {
        self.watches
            .map(|w| w.count.map_or(0, |c| c.wrapping_add(1)))
    }

    /// When silence triggers: the first instant after `command_timeout` past the oldest of the
    /// last signs of life. None while disarmed (or before any command).
    pub fn silence_deadline(&self, command_timeout: Duration) -> Option<Duration> {
        if !self.armed {
            return None;
        }
        self.watches
            .iter()
            .filter_map(|w| w.seen)
            .min()
            .map(|seen| seen + command_timeout + Duration::from_nanos(1))
    }

    /// A watched command `id` forwarded from the autonomy at `now`. Arming changes only while
    /// `may_change_arming` (PASSIVE); the change, if any, is returned.
    pub fn observe(
        &mut self,
        now: Duration,
        id: u16,
        frame: &CanFrame,
        arm_requires_enable: bool,
        may_change_arming: bool,
    ) -> Option<Arming> {
        let enabled = match id {
            BrakeCmd::ID => BrakeCmd::decode(frame).map(|c| c.enable),
            ThrottleCmd::ID => ThrottleCmd::decode(frame).map(|c| c.enable),
            _ => SteeringCmd::decode(frame).map(|c| {
                self.last_steering_command = Some(c.angle);
                c.enable
            }),
        };
        // A malformed command does not count as a sign of life.
        let enabled = enabled.ok()?;
        let slot = WATCHED.iter().position(|&w| w == id);
        if let Some(w) = slot.and_then(|i| self.watches.get_mut(i)) {
            let count = frame.data().get(COUNT_BYTE).copied();
            let follows = matches!((w.count, count), (Some(p), Some(c)) if c == p.wrapping_add(1));
            // Once the autonomy's COUNT is seen rolling, a command that breaks it (a frozen
            // counter, or a babbling controller's random ones) is no sign of life: the DBW's
            // counter watchdog refuses such commands too. An autonomy that never rolls its
            // counter (COUNT is optional) is judged by its frames alone.
            w.counting |= follows;
            if follows || !w.counting {
                w.seen = Some(now);
            }
            w.count = count;
            w.enabled = enabled;
        }
        let all_seen = self.watches.iter().all(|w| w.seen.is_some());
        let any_enabled = self.watches.iter().any(|w| w.enabled);
        let arm = all_seen && (any_enabled || !arm_requires_enable);
        // Disarm only on an explicit disengagement, never on silence.
        if arm != self.armed && may_change_arming && (arm || (all_seen && !any_enabled)) {
            self.armed = arm;
            return Some(if arm { Arming::Armed } else { Arming::Disarmed });
        }
        None
    }

    /// Forgets every command and disarms (at a reset); the last steering command is kept.
    pub fn reset(&mut self) {
        self.watches = [Watch::default(); 3];
        self.armed = false;
    }
}
