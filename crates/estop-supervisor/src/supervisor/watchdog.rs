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
        // Disarm only on an explicit disengagement, never on silence: a sign of life is never
        // forgotten (only a reset clears them), so once armed `all_seen` stays true and `arm`
        // turns false only when the commands seen say EN clear; silence brings no call here.
        if arm != self.armed && may_change_arming {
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

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);
    const TIMEOUT: Duration = Duration::from_millis(50);

    fn command(id: u16, enable: bool, count: u8) -> CanFrame {
        match id {
            BrakeCmd::ID => BrakeCmd {
                enable,
                ..BrakeCmd::torque_request(0.0, count).unwrap()
            }
            .encode(),
            ThrottleCmd::ID => ThrottleCmd {
                enable,
                ..ThrottleCmd::percent(0.0, count).unwrap()
            }
            .encode(),
            _ => SteeringCmd {
                angle: 0.25,
                enable,
                count,
                ..Default::default()
            }
            .encode(),
        }
        .unwrap()
    }

    /// Feeds the three commands at `now` with `counts`; the arming changes reported.
    fn all_three(w: &mut Watchdog, now: Duration, enable: bool, counts: [u8; 3]) -> Vec<Arming> {
        WATCHED
            .iter()
            .zip(counts)
            .filter_map(|(&id, c)| w.observe(now, id, &command(id, enable, c), true, true))
            .collect()
    }

    #[test]
    fn arms_once_when_all_three_are_seen_enabled_and_disarms_only_on_disengagement() {
        let mut w = Watchdog::default();
        assert!(!w.is_armed());
        assert_eq!(w.silence_deadline(TIMEOUT), None);
        // Two of three: not armed.
        assert_eq!(
            w.observe(
                Duration::ZERO,
                BrakeCmd::ID,
                &command(BrakeCmd::ID, true, 1),
                true,
                true
            ),
            None
        );
        assert_eq!(
            w.observe(
                Duration::ZERO,
                ThrottleCmd::ID,
                &command(ThrottleCmd::ID, true, 1),
                true,
                true
            ),
            None
        );
        assert!(!w.is_armed());
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            None,
            "silence counts only once armed"
        );
        assert_eq!(
            w.observe(
                MS,
                SteeringCmd::ID,
                &command(SteeringCmd::ID, true, 1),
                true,
                true
            ),
            Some(Arming::Armed)
        );
        assert!(w.is_armed());
        // Reported once, not on every command.
        assert_eq!(all_three(&mut w, 20 * MS, true, [2, 2, 2]), vec![]);
        assert!(w.is_armed());
        // One of three with EN clear keeps it armed; all three clear disarm.
        assert_eq!(
            w.observe(
                40 * MS,
                BrakeCmd::ID,
                &command(BrakeCmd::ID, false, 3),
                true,
                true
            ),
            None
        );
        assert!(w.is_armed());
        assert_eq!(
            all_three(&mut w, 60 * MS, false, [4, 3, 3]),
            vec![Arming::Disarmed]
        );
        assert!(!w.is_armed());
        assert_eq!(w.silence_deadline(TIMEOUT), None);
        // EN clear does not arm; without the EN requirement it does.
        assert_eq!(all_three(&mut w, 80 * MS, false, [5, 4, 4]), vec![]);
        let mut free = Watchdog::default();
        let changes: Vec<_> = WATCHED
            .iter()
            .filter_map(|&id| free.observe(Duration::ZERO, id, &command(id, false, 0), false, true))
            .collect();
        assert_eq!(changes, vec![Arming::Armed]);
        // Outside PASSIVE the arming never changes (the commands are counted all the same).
        let mut held = Watchdog::default();
        let changes: Vec<_> = WATCHED
            .iter()
            .filter_map(|&id| held.observe(Duration::ZERO, id, &command(id, true, 0), true, false))
            .collect();
        assert_eq!(changes, vec![]);
        assert!(!held.is_armed());
        assert_eq!(held.next_counts(), [1, 1, 1]);
    }

    #[test]
    fn silence_counts_from_the_oldest_sign_of_life() {
        let mut w = Watchdog::default();
        all_three(&mut w, 10 * MS, true, [7, 7, 7]);
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(60 * MS + Duration::from_nanos(1))
        );
        // Brake and steering come again; the throttle's silence still counts from 10 ms.
        w.observe(
            30 * MS,
            BrakeCmd::ID,
            &command(BrakeCmd::ID, true, 8),
            true,
            true,
        );
        w.observe(
            35 * MS,
            SteeringCmd::ID,
            &command(SteeringCmd::ID, true, 8),
            true,
            true,
        );
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(60 * MS + Duration::from_nanos(1))
        );
        w.observe(
            40 * MS,
            ThrottleCmd::ID,
            &command(ThrottleCmd::ID, true, 8),
            true,
            true,
        );
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(80 * MS + Duration::from_nanos(1))
        );
        // A malformed command is no sign of life.
        let short = CanFrame::standard(BrakeCmd::ID, &[0; 3]).unwrap();
        assert_eq!(w.observe(70 * MS, BrakeCmd::ID, &short, true, true), None);
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(80 * MS + Duration::from_nanos(1))
        );
        w.reset();
        assert!(!w.is_armed());
        assert_eq!(w.silence_deadline(TIMEOUT), None);
        assert_eq!(w.next_counts(), [0, 0, 0]);
    }

    #[test]
    fn a_rolling_count_must_keep_rolling() {
        let mut w = Watchdog::default();
        // Never rolling (always 5): every frame is a sign of life.
        for k in 0..3u32 {
            all_three(&mut w, MS * (20 * k), true, [5, 5, 5]);
        }
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(90 * MS + Duration::from_nanos(1))
        );
        // Rolling from 5 to 6: counting from now on.
        all_three(&mut w, 60 * MS, true, [6, 6, 6]);
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(110 * MS + Duration::from_nanos(1))
        );
        // Frozen at 6, or jumping to 9: no sign of life (the deadline stays).
        all_three(&mut w, 80 * MS, true, [6, 6, 6]);
        all_three(&mut w, 90 * MS, true, [9, 9, 9]);
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(110 * MS + Duration::from_nanos(1))
        );
        // Rolling again from the last one seen (9 → 10), through the wrap 255 → 0.
        all_three(&mut w, 100 * MS, true, [10, 10, 10]);
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(150 * MS + Duration::from_nanos(1))
        );
        all_three(&mut w, 110 * MS, true, [255, 255, 255]);
        all_three(&mut w, 120 * MS, true, [0, 0, 0]);
        assert_eq!(
            w.silence_deadline(TIMEOUT),
            Some(170 * MS + Duration::from_nanos(1))
        );
        // The takeover continues each ID's count.
        assert_eq!(w.next_counts(), [1, 1, 1]);
        w.observe(
            130 * MS,
            BrakeCmd::ID,
            &command(BrakeCmd::ID, true, 1),
            true,
            true,
        );
        assert_eq!(w.next_counts(), [2, 1, 1]);
    }

    #[test]
    fn remembers_the_last_steering_command() {
        let mut w = Watchdog::default();
        assert_eq!(w.last_steering_command(), None);
        w.observe(
            MS,
            BrakeCmd::ID,
            &command(BrakeCmd::ID, true, 0),
            true,
            true,
        );
        assert_eq!(w.last_steering_command(), None);
        w.observe(
            MS,
            SteeringCmd::ID,
            &command(SteeringCmd::ID, true, 0),
            true,
            true,
        );
        let angle = w.last_steering_command().unwrap();
        assert!((angle - 0.25).abs() < 1e-3, "{angle}");
        w.reset();
        assert_eq!(
            w.last_steering_command(),
            Some(angle),
            "kept across a reset"
        );
    }
}
