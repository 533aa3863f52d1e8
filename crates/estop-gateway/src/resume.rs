//! Resuming a stop that a restart of the gateway interrupted.
//!
//! If the gateway process dies while ACTIVE (a crash, the watchdog, an operator's `kill`), the
//! DBW modules get no more commands: after their 100 ms timeout they release brake and steering
//! and the car coasts. A restarted gateway must not arm on its own beside a silent autonomy,
//! so without a memory of the stop nothing would finish it. The [`StopMarker`] is that memory:
//! a file created when a stop begins and removed when it is reset. At start-up a marker that is
//! present means a stop was under way: the gateway resumes it at once (cause
//! [`Cause::Resumed`], the straight fallback — the plan died with the process), and the car is
//! stopped and held until an `EstopReset` as after any stop.
//!
//! The marker belongs on a tmpfs that lives as long as the boot (`/run`, systemd's
//! `RuntimeDirectory` with `RuntimeDirectoryPreserve=restart`). Failing to write or remove it
//! is logged and never stops the gateway.
//!
//! [`Cause::Resumed`]: estop_supervisor::codec::estop::Cause::Resumed

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// The file whose presence says a stop is under way; `None` disables resuming.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StopMarker {
    path: Option<PathBuf>,
}

impl StopMarker {
    /// A marker at `path`; an empty path disables it.
    pub fn new(path: &str) -> Self {
        StopMarker {
            path: (!path.is_empty()).then(|| PathBuf::from(path)),
        }
    }

    /// The marker's path, if enabled.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// True if a stop was under way when the previous process ended.
    pub fn present(&self) -> bool {
        self.path.as_deref().is_some_and(Path::exists)
    }

    /// Records that a stop is under way (written to a temporary file, then renamed, so a
    /// marker is never half-written).
    pub fn set(&self, cause: &str) -> io::Result<()> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        let mut tmp = path.clone().into_os_string();
        tmp.push(".tmp");
        fs::write(&tmp, format!("{cause}\n"))?;
        fs::rename(&tmp, path)
    }

    /// Records that the stop was reset; a marker already gone is no error.
    pub fn clear(&self) -> io::Result<()> {
        match &self.path {
            Some(path) => match fs::remove_file(path) {
                Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            },
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_clear_and_present() {
        let dir = std::env::temp_dir().join(format!("estop-marker-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("stop-in-progress");
        let m = StopMarker::new(path.to_str().unwrap());
        m.clear().unwrap();
        assert!(!m.present());
        m.set("command_timeout").unwrap();
        assert!(m.present());
        assert_eq!(fs::read_to_string(&path).unwrap(), "command_timeout\n");
        // A second process sees it.
        assert!(StopMarker::new(path.to_str().unwrap()).present());
        m.clear().unwrap();
        m.clear().unwrap();
        assert!(!m.present());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn disabled_and_unwritable_markers() {
        let off = StopMarker::new("");
        assert_eq!(off.path(), None);
        assert!(!off.present());
        off.set("x").unwrap();
        off.clear().unwrap();
        let nowhere = StopMarker::new("/nonexistent-estop-dir/stop-in-progress");
        assert!(nowhere.set("x").is_err());
        assert!(!nowhere.present());
    }
}
