//! The supervisor's one timer table (model: quinn-proto's `TimerTable`): every deadline the
//! caller must wake up for, one slot per [`Timer`]. [`TimerTable::next_timeout`] is their
//! minimum, which `Supervisor::poll_timeout` reports.

use std::time::Duration;

/// The supervisor's deadlines, in the order `handle_tick` serves them when several are due at
/// once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Timer {
    /// PASSIVE and armed: the autonomy's oldest watched command goes silent for longer than
    /// `command_timeout` (the stop triggers). First, so that a stop due now is under way before
    /// anything else is served.
    Silence = 0,
    /// The next control step (every `control_period`, from the first tick on; it also counts
    /// the periods a late tick missed).
    Control = 1,
    /// ACTIVE or STOPPED: the gateway's next DBW commands (every `command_period`).
    Command = 2,
    /// The next EstopStatus heartbeat (every `status_period`, from the first tick on).
    Status = 3,
}

impl Timer {
    /// Every timer, in serving order.
    pub const ALL: [Timer; 4] = [
        Timer::Silence,
        Timer::Control,
        Timer::Command,
        Timer::Status,
    ];
}

/// A deadline per [`Timer`]; an unset slot is a timer that is not running.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimerTable {
    deadlines: [Option<Duration>; Timer::ALL.len()],
}

impl TimerTable {
    /// Starts (or moves) `timer` to expire at `at`.
    pub fn set(&mut self, timer: Timer, at: Duration) {
        if let Some(slot) = self.deadlines.get_mut(timer as usize) {
            *slot = Some(at);
        }
    }

    /// Sets `timer` to `at`, or stops it when `at` is None.
    pub fn put(&mut self, timer: Timer, at: Option<Duration>) {
        if let Some(slot) = self.deadlines.get_mut(timer as usize) {
            *slot = at;
        }
    }

    /// Stops `timer`.
    pub fn stop(&mut self, timer: Timer) {
        self.put(timer, None);
    }

    /// When `timer` expires, if it runs.
    pub fn get(&self, timer: Timer) -> Option<Duration> {
        self.deadlines.get(timer as usize).copied().flatten()
    }

    /// True when `timer` runs and its deadline is not after `now`.
    pub fn is_expired(&self, timer: Timer, now: Duration) -> bool {
        self.get(timer).is_some_and(|at| at <= now)
    }

    /// The earliest deadline of the running timers.
    pub fn next_timeout(&self) -> Option<Duration> {
        self.deadlines.iter().flatten().min().copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn the_next_timeout_is_the_earliest_running_timer() {
        let mut t = TimerTable::default();
        assert_eq!(t.next_timeout(), None);
        for timer in Timer::ALL {
            assert_eq!(t.get(timer), None);
            assert!(!t.is_expired(timer, Duration::MAX));
        }
        t.set(Timer::Status, 100 * MS);
        t.set(Timer::Control, 2 * MS);
        t.set(Timer::Command, 20 * MS);
        assert_eq!(t.next_timeout(), Some(2 * MS));
        t.put(Timer::Silence, Some(MS));
        assert_eq!(t.next_timeout(), Some(MS));
        t.stop(Timer::Silence);
        t.stop(Timer::Control);
        assert_eq!(t.next_timeout(), Some(20 * MS));
        assert_eq!(t.get(Timer::Silence), None);
        // Expired at and after the deadline, not before it.
        assert!(!t.is_expired(Timer::Command, 20 * MS - Duration::from_nanos(1)));
        assert!(t.is_expired(Timer::Command, 20 * MS));
        assert!(t.is_expired(Timer::Command, 21 * MS));
        t.put(Timer::Command, None);
        assert!(!t.is_expired(Timer::Command, Duration::MAX));
        assert_eq!(t.next_timeout(), Some(100 * MS));
        // Each timer has its own slot.
        for (i, timer) in Timer::ALL.into_iter().enumerate() {
            let at = MS * u32::try_from(i + 1).unwrap();
            t.set(timer, at);
            assert_eq!(t.get(timer), Some(at));
        }
        assert_eq!(t.next_timeout(), Some(MS));
    }
}
