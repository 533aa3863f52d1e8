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

use std::io::BufRead;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use estop_gateway::check;
use estop_gateway::config::{self, Config};
use estop_gateway::shell::{self, TransportChoice};
use estop_supervisor::codec::{self, Values};
use estop_supervisor::frame::CanFrame;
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
    Codec,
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
            // Hidden: the codec test interface (see tests/test_gateway_codec.py).
            "codec" if args.len() == 1 => return Ok(Mode::Codec),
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
        Ok(Mode::Codec) => codec_session(),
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

/// Line protocol on stdin/stdout for checking the codec against cantools:
/// `list`, `encode NAME SIG=VALUE …` → `ok HEX`, `decode NAME HEX` → `ok SIG=VALUE …`;
/// failures answer `err MESSAGE`. `INVALID` stands for a signal's invalid value.
fn codec_session() -> ExitCode {
    let stdin = std::io::stdin();
    for line in stdin.lock().lines() {
        let Ok(line) = line else { break };
        println!("{}", codec_line(&line));
    }
    ExitCode::SUCCESS
}

fn codec_line(line: &str) -> String {
    let mut words = line.split_whitespace();
    match (words.next(), words.next()) {
        (Some("list"), None) => {
            let mut out = Vec::new();
            for c in codec::REGISTRY {
                out.push(format!("message {} {} {}", c.name, c.id, c.dlc));
                for s in c.signals {
                    out.push(format!(
                        "signal {} {} {} {} {:?} {:?} {:?} {:?} {} {}",
                        s.name,
                        s.start,
                        s.length,
                        u8::from(s.signed),
                        s.scale,
                        s.offset,
                        s.min,
                        s.max,
                        if s.unit.is_empty() { "-" } else { s.unit },
                        s.invalid.map_or_else(|| "-".to_owned(), |v| v.to_string())
                    ));
                }
            }
            out.push("end".into());
            out.join("\n")
        }
        (Some("encode"), Some(name)) => {
            let Some(c) = codec::by_name(name) else {
                return format!("err unknown message {name}");
            };
            let mut values: Values = [0.0; codec::MAX_SIGNALS];
            let mut given = vec![false; c.signals.len()];
            for pair in words {
                let Some((key, value)) = pair.split_once('=') else {
                    return format!("err bad pair {pair}");
                };
                let Some(i) = c.signals.iter().position(|s| s.name == key) else {
                    return format!("err unknown signal {key}");
                };
                let v = if value == "INVALID" {
                    f64::NAN
                } else {
                    match value.parse::<f64>() {
                        // NaN is reserved for INVALID.
                        Ok(v) if v.is_nan() => return format!("err {key}: NaN is not a value"),
                        Ok(v) => v,
                        Err(e) => return format!("err {key}: {e}"),
                    }
                };
                if let (Some(slot), Some(g)) = (values.get_mut(i), given.get_mut(i)) {
                    *slot = v;
                    *g = true;
                }
            }
            if let Some(i) = given.iter().position(|g| !g) {
                let missing = c.signals.get(i).map_or("?", |s| s.name);
                return format!("err missing signal {missing}");
            }
            match (c.encode)(&values) {
                Ok(frame) => format!(
                    "ok {}",
                    frame
                        .data()
                        .iter()
                        .map(|b| format!("{b:02x}"))
                        .collect::<String>()
                ),
                Err(e) => format!("err {e}"),
            }
        }
        (Some("decode"), Some(name)) => {
            let Some(c) = codec::by_name(name) else {
                return format!("err unknown message {name}");
            };
            let hex = words.next().unwrap_or("");
            let bytes: Option<Vec<u8>> = (0..hex.len() / 2)
                .map(|i| {
                    hex.get(2 * i..2 * i + 2)
                        .and_then(|b| u8::from_str_radix(b, 16).ok())
                })
                .collect();
            let Some(bytes) = bytes.filter(|_| hex.len().is_multiple_of(2)) else {
                return format!("err bad hex {hex}");
            };
            let frame = match CanFrame::standard(c.id, &bytes) {
                Ok(f) => f,
                Err(e) => return format!("err {e}"),
            };
            match (c.decode)(&frame) {
                Ok(values) => {
                    let pairs: Vec<String> = c
                        .signals
                        .iter()
                        .zip(values.iter())
                        .map(|(s, v)| {
                            if v.is_nan() {
                                format!("{}=INVALID", s.name)
                            } else {
                                format!("{}={v:?}", s.name)
                            }
                        })
                        .collect();
                    format!("ok {}", pairs.join(" "))
                }
                Err(e) => format!("err {e}"),
            }
        }
        _ => format!("err unknown command {line:?}"),
    }
}
