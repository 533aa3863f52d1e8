//! The replay journal: the supervisor calls that are not received frames (ticks, planning
//! results, local triggers), each with the exact supervisor time it was made at, so that a
//! replay of the candump log drives the supervisor exactly as this run did.
//!
//! The frames alone do not determine a run: the control loop's ticks come when the run loop
//! wakes, and a plan arrives when the planner thread finishes it. Written next to the candump
//! log (`<candump>.journal`), one line per call, times in integer microseconds of supervisor
//! time (the shell's clock has microsecond resolution, so these are the times the supervisor
//! was given, not roundings of them):
//!
//! ```text
//! start <origin_unix_us>        supervisor time 0 is this wall time; the candump log's
//!                               timestamps are origin + supervisor time
//! <t_us> <rx> tick              handle_tick(t) after the first <rx> received frames
//! <t_us> <rx> plan <id>         handle_plan(t, outcome of job <id>)
//! <t_us> <rx> local <trigger>   handle_local_trigger(t, signal | gpio | resume)
//! ```
//!
//! `<rx>` orders a call among the frames of the candump log (the k-th `-rx` line is the k-th
//! frame handled), which timestamps alone cannot do when two calls share a microsecond. A run
//! appended to an existing journal starts with its own `start` line.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::line_log::LineLog;

use estop_supervisor::supervisor::LocalTrigger;

/// A call recorded in the journal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Call {
    /// `handle_tick`.
    Tick,
    /// `handle_plan` with the outcome of this job.
    Plan(u64),
    /// `handle_local_trigger`.
    Local(LocalTrigger),
}

/// The journal's path for a candump log.
pub fn path_for(candump: &Path) -> PathBuf {
    let mut name = candump.as_os_str().to_owned();
    name.push(".journal");
    PathBuf::from(name)
}

/// The name of a local trigger in the journal.
pub fn trigger_name(trigger: LocalTrigger) -> &'static str {
    match trigger {
        LocalTrigger::Signal => "signal",
        LocalTrigger::Gpio => "gpio",
        LocalTrigger::Resume => "resume",
    }
}

/// One journal line.
pub fn line(t: Duration, rx: u64, call: Call) -> String {
    let us = t.as_micros();
    match call {
        Call::Tick => format!("{us} {rx} tick"),
        Call::Plan(id) => format!("{us} {rx} plan {id}"),
        Call::Local(trigger) => format!("{us} {rx} local {}", trigger_name(trigger)),
    }
}

/// The writer: a [`LineLog`] like the candump log's, so a slow disk never delays the control
/// loop.
#[derive(Debug)]
pub struct Journal {
    log: LineLog,
}

impl Journal {
    /// Opens (appends to) `path` and writes the `start` line of this run.
    pub fn open(path: &Path, origin_unix_us: u128) -> std::io::Result<Journal> {
        let mut file = File::options().create(true).append(true).open(path)?;
        writeln!(file, "start {origin_unix_us}")?;
        Ok(Journal {
            log: LineLog::spawn(file, "journal")?,
        })
    }

    /// Queues a call made at supervisor time `t` after `rx` received frames.
    pub fn record(&self, t: Duration, rx: u64, call: Call) {
        self.log.send(line(t, rx, call));
    }

    /// Lines dropped because the writer fell behind.
    pub fn dropped(&self) -> u64 {
        self.log.dropped()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_calls() {
        let t = Duration::from_micros(1_234_567);
        assert_eq!(line(t, 3, Call::Tick), "1234567 3 tick");
        assert_eq!(line(t, 0, Call::Plan(7)), "1234567 0 plan 7");
        assert_eq!(
            line(t, 9, Call::Local(LocalTrigger::Gpio)),
            "1234567 9 local gpio"
        );
        assert_eq!(
            path_for(Path::new("/tmp/frames.log")),
            PathBuf::from("/tmp/frames.log.journal")
        );
    }
}
