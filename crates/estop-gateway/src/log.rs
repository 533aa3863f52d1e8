//! Structured logs: one logfmt line per event on stderr (journald keeps them on the Pi).
//!
//! `t=12.345678 level=info event=triggered cause=command_timeout source=fallback_no_path`

use std::fmt::{Display, Write as _};
use std::io::Write as _;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Duration;

/// Severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Errors.
    Error = 0,
    /// Warnings.
    Warn = 1,
    /// State changes and notable events.
    Info = 2,
    /// Everything.
    Debug = 3,
}

impl Level {
    /// Parses "error", "warn", "info", "debug".
    pub fn parse(s: &str) -> Option<Level> {
        Some(match s {
            "error" => Level::Error,
            "warn" => Level::Warn,
            "info" => Level::Info,
            "debug" => Level::Debug,
            _ => return None,
        })
    }

    fn name(self) -> &'static str {
        match self {
            Level::Error => "error",
            Level::Warn => "warn",
            Level::Info => "info",
            Level::Debug => "debug",
        }
    }
}

static LEVEL: AtomicU8 = AtomicU8::new(Level::Info as u8);

/// Sets the most verbose level written.
pub fn set_level(level: Level) {
    LEVEL.store(level as u8, Ordering::Relaxed);
}

/// True if `level` is written.
pub fn enabled(level: Level) -> bool {
    level as u8 <= LEVEL.load(Ordering::Relaxed)
}

/// Formats one line (without the newline).
pub fn format_line(
    t: Duration,
    level: Level,
    event: &str,
    fields: &[(&str, &dyn Display)],
) -> String {
    let mut line = format!(
        "t={:.6} level={} event={}",
        t.as_secs_f64(),
        level.name(),
        event
    );
    for (key, value) in fields {
        let value = value.to_string();
        if value.is_empty() || value.contains([' ', '"', '=']) {
            let _ = write!(line, " {key}={value:?}");
        } else {
            let _ = write!(line, " {key}={value}");
        }
    }
    line
}

/// Writes one event if its level is enabled.
pub fn emit(t: Duration, level: Level, event: &str, fields: &[(&str, &dyn Display)]) {
    if enabled(level) {
        let line = format_line(t, level, event, fields);
        let _ = writeln!(std::io::stderr().lock(), "{line}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logfmt_quotes_when_needed() {
        let line = format_line(
            Duration::from_millis(1500),
            Level::Warn,
            "plan_failed",
            &[("id", &3), ("error", &"invalid `waypoints`: too short")],
        );
        assert_eq!(
            line,
            "t=1.500000 level=warn event=plan_failed id=3 error=\"invalid `waypoints`: too short\""
        );
        assert_eq!(Level::parse("debug"), Some(Level::Debug));
        assert_eq!(Level::parse("loud"), None);
    }
}
