//! The supervisor's counters (reported in EstopStatus and the shell's log), in one place
//! (model: quinn-proto's `ConnectionStats`).

/// Counters of what the supervisor has done.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct Stats {
    /// Control periods missed since start-up (a late tick counts every whole period it
    /// skipped).
    pub deadline_misses: u64,
    /// Frames from the autonomy blocked since the last reset (ACTIVE or STOPPED).
    pub blocked: u64,
    /// Replans followed since the trigger.
    pub replans: u8,
}
