//! The configuration file: reading it, checking who may write it, and naming it in errors.
//!
//! The schema, its defaults and its validation are `estop_supervisor::config` (pure: the same
//! text gives the same settings wherever it is parsed); this module only adds the file.

use std::path::{Path, PathBuf};

pub use estop_supervisor::config::Config;
use estop_supervisor::config::ConfigError as TextError;
use estop_supervisor::settings::SettingsError;

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message (with line and column).
        message: String,
    },
    /// Someone other than its owner (or root) could change the file.
    #[error("{path}: {reason}")]
    Permissions {
        /// The file.
        path: PathBuf,
        /// The mode or owner that makes it unsafe.
        reason: String,
    },
    /// A value is outside its domain.
    #[error("{}:{} {source}", path.display(), line.map_or_else(String::new, |n| format!("{n}:")))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The offending setting.
        source: SettingsError,
        /// The line that sets it, when the file sets it.
        line: Option<usize>,
    },
}

/// The configuration decides what the gateway forwards and who may reset it (the reset token):
/// a file that someone other than its owner can write hands that to them. Rejects a file
/// writable by group or others (`mode & 0o022`), and one owned by anyone but `user` (the
/// gateway's effective uid) or root (who can write every file anyway).
pub fn check_permissions(path: &Path, mode: u32, owner: u32, user: u32) -> Result<(), ConfigError> {
    let reason = if mode & 0o022 != 0 {
        format!(
            "mode {:03o} lets group or others write it; chmod go-w",
            mode & 0o777
        )
    } else if owner != user && owner != 0 {
        format!("owned by uid {owner}, not by the gateway's user (uid {user}) or root")
    } else {
        return Ok(());
    };
    Err(ConfigError::Permissions {
        path: path.to_owned(),
        reason,
    })
}

/// Parses TOML text ([`Config::from_toml`]); `path` names the file in errors.
pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
    Config::from_toml(text).map_err(|e| match e {
        TextError::Invalid { source, line } => ConfigError::Invalid {
            path: path.to_owned(),
            source,
            line,
        },
        other => ConfigError::Parse {
            path: path.to_owned(),
            message: other.to_string(),
        },
    })
}

/// Reads and checks a file, which only its owner may be able to write
/// ([`check_permissions`]).
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    use std::io::Read;
    use std::os::unix::fs::MetadataExt;
    let io = |source| ConfigError::Io {
        path: path.to_owned(),
        source,
    };
    // Mode and owner of the file actually opened (not of whatever the path names later).
    let mut file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    // `/proc/self` belongs to the process's effective user.
    let user = std::fs::metadata("/proc/self").map_err(io)?.uid();
    check_permissions(path, meta.mode(), meta.uid(), user)?;
    let mut text = String::new();
    file.read_to_string(&mut text).map_err(io)?;
    parse(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every error names the file, then the key (the keys' messages are the schema's,
    /// tested in `estop_supervisor::config`).
    #[test]
    fn errors_name_the_file_and_the_key() {
        let path = Path::new("test.toml");
        let e = parse("[timing]\ncommand_timeout_s = 0.2\n", path).unwrap_err();
        assert!(matches!(e, ConfigError::Invalid { .. }), "{e}");
        assert!(
            e.to_string()
                .starts_with("test.toml:2: invalid `timing.command_timeout`"),
            "{e}"
        );
        let e = parse("[timing\n", path).unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
        assert!(e.to_string().starts_with("test.toml: "), "{e}");
        let e = parse("[buses]\nautonomy = \"can0\"\nvehicle = \"can0\"\n", path).unwrap_err();
        // A whole section's error names the section's header line.
        assert!(
            e.to_string().starts_with("test.toml:1: invalid `buses`"),
            "{e}"
        );
        assert_eq!(parse("", path).unwrap(), Config::default());
        let e = load(Path::new("/nonexistent/estop.toml")).unwrap_err();
        assert!(matches!(e, ConfigError::Io { .. }), "{e}");
    }
}
