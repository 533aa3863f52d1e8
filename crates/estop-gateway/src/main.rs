//! `estop-gateway`: the inline CAN gateway.
//!
//! ```text
//! estop-gateway --config FILE            run on the SocketCAN interfaces of FILE
//! estop-gateway --sil 127.0.0.1:PORT     run on a socketcand server (defaults, or with --config)
//! estop-gateway --check-config FILE [--strict]   check FILE, summarise it, warn (exit 1 with
//!                                                --strict when there are warnings)
//! ```
//!
//! Exit status 2 is an invalid command line or configuration, in every mode (a file that does
//! not load, or settings the supervisor or the path tracker reject): no restart can mend it,
//! and the systemd unit does not retry it (`RestartPreventExitStatus=2`). 1 is any other
//! failure to run.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use estop_gateway::check;
use estop_gateway::config::{self, Config};
use estop_gateway::shell::{self, TransportChoice};
use estop_supervisor::stop::tracking::PathTracking;

const USAGE: &str = "usage:
  estop-gateway --config FILE [--sil 127.0.0.1:PORT]
  estop-gateway --sil 127.0.0.1:PORT
  estop-gateway --check-config FILE [--strict]
  estop-gateway --version";

enum Mode {
    Run {
        config: Option<PathBuf>,
        sil: Option<SocketAddr>,
    },
    Check {
        path: PathBuf,
        strict: bool,
    },
    Version,
    Help,
}

fn parse_args(args: &[String]) -> Result<Mode, String> {
    let mut config = None;
    let mut sil = None;
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--config" => config = Some(PathBuf::from(it.next().ok_or("--config needs a FILE")?)),
            "--sil" => {
                let addr = it.next().ok_or("--sil needs 127.0.0.1:PORT")?;
                let addr: SocketAddr = addr
                    .parse()
                    .map_err(|e| format!("--sil {addr}: {e} (expected 127.0.0.1:PORT)"))?;
                if !addr.ip().is_loopback() {
                    return Err(format!(
                        "--sil {addr}: the socketcand server binds loopback addresses only"
                    ));
                }
                sil = Some(addr);
            }
            "--check-config" => {
                let file = it.next().ok_or("--check-config needs a FILE")?;
                let strict = match it.next().map(String::as_str) {
                    None => false,
                    Some("--strict") => true,
                    Some(other) => return Err(format!("unknown argument {other:?}")),
                };
                if let Some(extra) = it.next() {
                    return Err(format!("unknown argument {extra:?}"));
                }
                return Ok(Mode::Check {
                    path: PathBuf::from(file),
                    strict,
                });
            }
            "--version" => return Ok(Mode::Version),
            "--help" | "-h" => return Ok(Mode::Help),
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    if config.is_none() && sil.is_none() {
        return Err("nothing to do".into());
    }
    Ok(Mode::Run { config, sil })
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match parse_args(&args) {
        Ok(Mode::Version) => {
            println!("estop-gateway {}", env!("CARGO_PKG_VERSION"));
            ExitCode::SUCCESS
        }
        Ok(Mode::Help) => {
            println!("{USAGE}");
            ExitCode::SUCCESS
        }
        Ok(Mode::Check { path, strict }) => check_config(&path, strict),
        Ok(Mode::Run { config, sil }) => {
            let loaded = match &config {
                Some(path) => config::load(path),
                None => Ok(Config::default()),
            };
            let config = match loaded {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let choice = sil.map_or(TransportChoice::SocketCan, TransportChoice::Sil);
            match shell::run(&config, &choice) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e @ shell::ShellError::Settings(_)) => {
                    eprintln!("error: invalid configuration: {e}");
                    ExitCode::from(2)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Err(e) => {
            eprintln!("error: {e}\n{USAGE}");
            ExitCode::from(2)
        }
    }
}

/// `--check-config`: exit 0 when the file is valid (1 with `--strict` when there are
/// warnings), 2 when it is not.
fn check_config(path: &Path, strict: bool) -> ExitCode {
    let config = match config::load(path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // Also design the gain schedule: a weight set without a stabilising LQR is an error of the
    // file, found here rather than at start-up.
    let checked = config
        .settings()
        .and_then(|s| PathTracking::from_settings(&s).map(|_| ()))
        .and_then(|()| check::summary(path, &config));
    match checked {
        Ok(text) => {
            print!("{text}");
            let warnings = check::warnings(&config);
            for w in &warnings {
                eprintln!("warning: {}: {w}", path.display());
            }
            if strict && !warnings.is_empty() {
                eprintln!(
                    "error: {}: {} warning(s) with --strict",
                    path.display(),
                    warnings.len()
                );
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("error: {}: {e}", path.display());
            ExitCode::from(2)
        }
    }
}
