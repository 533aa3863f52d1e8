//! Security checks of the threat model (README, "Threat model"): the SIL server serves
//! loopback only, a reset needs the configured token, nothing from the autonomy ends a stop,
//! and the configuration must not be writable by anyone but its owner.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::Path;
use std::time::Duration;

use estop_gateway::config::{self, ConfigError, check_permissions};
use estop_gateway::io::socketcand::{ServerError, ServerSettings, Socketcand};
use estop_supervisor::codec::dbw_command::{BrakeCmd, SteeringCmd, ThrottleCmd};
use estop_supervisor::codec::estop::{EstopReset, EstopTrigger};
use estop_supervisor::codec::{MAX_SIGNALS, Message, REGISTRY, by_name};
use estop_supervisor::frame::{Bus, CanFrame};
use estop_supervisor::supervisor::{Event, Output, ResetRejection, Settings, State, Supervisor};

const MS: Duration = Duration::from_millis(1);

#[test]
fn the_socketcand_server_refuses_every_non_loopback_address() {
    let settings = ServerSettings {
        handshake_delay: Duration::ZERO,
        client_queue: 4,
    };
    // The check comes before any bind: none of these is ever listened on.
    for addr in [
        "0.0.0.0:0",
        "[::]:0",
        "192.0.2.1:29536",
        "10.0.0.1:0",
        "169.254.1.1:0",
        "[fe80::1]:0",
        "[::ffff:127.0.0.1]:0",
    ] {
        let (tx, _rx) = std::sync::mpsc::channel();
        let e = Socketcand::start(addr.parse().unwrap(), settings, tx).unwrap_err();
        assert!(matches!(e, ServerError::NotLoopback(_)), "{addr}: {e}");
        assert!(e.to_string().contains("loopback"), "{e}");
    }
}

struct Harness {
    sup: Supervisor,
    now: Duration,
    events: Vec<Event>,
    forwarded_to_vehicle: Vec<CanFrame>,
}

impl Harness {
    fn new(settings: Settings) -> Self {
        Harness {
            sup: Supervisor::new(settings).unwrap(),
            now: Duration::ZERO,
            events: Vec::new(),
            forwarded_to_vehicle: Vec::new(),
        }
    }

    fn step(&mut self, dt: Duration, input: Option<(Bus, CanFrame)>) {
        self.now += dt;
        if let Some((bus, frame)) = input {
            self.sup.handle_frame(self.now, bus, frame);
        }
        self.sup.handle_tick(self.now);
        while let Some(o) = self.sup.poll_output() {
            match o {
                Output::Event(e) => self.events.push(e),
                Output::Forward {
                    to: Bus::Vehicle,
                    frame,
                } => self.forwarded_to_vehicle.push(frame),
                _ => {}
            }
        }
    }

    fn standstill(&mut self, time: Duration) {
        let zero = (by_name("WheelSpeed").unwrap().encode)(&[0.0; MAX_SIGNALS]).unwrap();
        let end = self.now + time;
        while self.now < end {
            self.step(10 * MS, Some((Bus::Vehicle, zero)));
        }
    }

    /// Triggered from the autonomy bus, then held at standstill until STOPPED.
    fn stopped(settings: Settings) -> Self {
        let mut h = Harness::new(settings);
        h.step(
            MS,
            Some((Bus::Autonomy, EstopTrigger::default().encode().unwrap())),
        );
        assert_eq!(h.sup.state(), State::Active);
        h.standstill(Duration::from_secs(2));
        assert_eq!(h.sup.state(), State::Stopped);
        h
    }

    fn reset(&mut self, bus: Bus, token: u32) {
        self.step(MS, Some((bus, EstopReset { token }.encode().unwrap())));
    }
}

#[test]
fn a_reset_needs_the_configured_token() {
    let settings = Settings {
        reset_token: 0x1234_5678,
        ..Settings::default()
    };
    let mut h = Harness::stopped(settings);
    for wrong in [0, 0x1234_5679, 0x5AFE_57A2, u32::MAX] {
        h.reset(Bus::Vehicle, wrong);
        assert_eq!(h.sup.state(), State::Stopped, "reset by token {wrong:#x}");
        assert_eq!(
            h.events.last(),
            Some(&Event::ResetRejected(ResetRejection::Token))
        );
    }
    h.reset(Bus::Vehicle, 0x1234_5678);
    assert_eq!(h.sup.state(), State::Passive);
    assert_eq!(h.events.last(), Some(&Event::Reset));
}

#[test]
fn a_reset_is_refused_from_a_bus_not_allowed_to_reset_and_while_moving() {
    let settings = Settings {
        reset_from_autonomy: false,
        ..Settings::default()
    };
    let token = settings.reset_token;
    let mut h = Harness::stopped(settings);
    h.reset(Bus::Autonomy, token);
    assert_eq!(h.sup.state(), State::Stopped);
    assert_eq!(
        h.events.last(),
        Some(&Event::ResetRejected(ResetRejection::Bus))
    );
    // While ACTIVE (moving, no wheel speed) the right token does nothing either.
    let mut h = Harness::new(Settings::default());
    h.step(
        MS,
        Some((Bus::Autonomy, EstopTrigger::default().encode().unwrap())),
    );
    h.reset(Bus::Vehicle, token);
    assert_eq!(h.sup.state(), State::Active);
}

#[test]
fn no_autonomy_frame_cancels_a_trigger() {
    let mut h = Harness::new(Settings::default());
    h.step(
        MS,
        Some((Bus::Autonomy, EstopTrigger::default().encode().unwrap())),
    );
    assert_eq!(h.sup.state(), State::Active);
    // Everything the autonomy could send: fresh commands with EN set and clear, every message
    // of the DBC with zero signals, another trigger, and a reset with a wrong token.
    let mut frames = Vec::new();
    for (count, enable) in (0u8..50).zip([true, false].into_iter().cycle()) {
        for f in [
            BrakeCmd {
                enable,
                count,
                ..BrakeCmd::default()
            }
            .encode(),
            ThrottleCmd {
                enable,
                count,
                ..ThrottleCmd::default()
            }
            .encode(),
            SteeringCmd {
                enable,
                count,
                ..SteeringCmd::default()
            }
            .encode(),
        ] {
            frames.push(f.unwrap());
        }
    }
    frames.extend(
        REGISTRY
            .iter()
            .filter_map(|c| (c.encode)(&[0.0; MAX_SIGNALS]).ok()),
    );
    frames.push(EstopReset { token: 7 }.encode().unwrap());
    for frame in frames {
        h.step(MS, Some((Bus::Autonomy, frame)));
        assert_ne!(h.sup.state(), State::Passive, "cancelled by {frame}");
    }
    assert!(
        h.forwarded_to_vehicle.iter().all(|f| {
            let id = f.standard_data_id();
            ![BrakeCmd::ID, ThrottleCmd::ID, SteeringCmd::ID]
                .map(Some)
                .contains(&id)
        }),
        "an autonomy command reached the vehicle during the stop"
    );
}

/// A directory of its own for one test, removed when dropped.
struct TempDir(std::path::PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("estop-security-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn temp_config(dir: &TempDir, mode: u32) -> std::path::PathBuf {
    let path = dir.0.join(format!("gateway-{mode:o}.toml"));
    std::fs::write(&path, "[reset]\ntoken = 0x12345678\n").unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
    path
}

#[test]
fn a_config_file_others_can_write_is_rejected() {
    let dir = TempDir::new("mode");
    for mode in [0o666, 0o646, 0o664, 0o620, 0o602, 0o777] {
        let path = temp_config(&dir, mode);
        let e = config::load(&path).unwrap_err();
        assert!(
            matches!(e, ConfigError::Permissions { .. }),
            "{mode:o}: {e}"
        );
        assert!(e.to_string().contains("chmod go-w"), "{e}");
        assert!(e.to_string().contains(&*path.to_string_lossy()), "{e}");
    }
    for mode in [0o600, 0o644, 0o400, 0o640] {
        let path = temp_config(&dir, mode);
        let c = config::load(&path).unwrap_or_else(|e| panic!("{mode:o}: {e}"));
        assert_eq!(c.reset.token, 0x1234_5678);
    }
}

#[test]
fn a_config_file_owned_by_another_user_is_rejected() {
    let dir = TempDir::new("owner");
    // Root owns every file of this machine, so the owner check runs on the real file (owned by
    // the current user: accepted) and on the mode/owner/user triples it decides on.
    let path = temp_config(&dir, 0o644);
    let meta = std::fs::metadata(&path).unwrap();
    let me = std::fs::metadata("/proc/self").unwrap().uid();
    assert_eq!(meta.uid(), me);
    assert!(check_permissions(&path, meta.mode(), meta.uid(), me).is_ok());
    let p = Path::new("gateway.toml");
    assert!(check_permissions(p, 0o100644, 1000, 1000).is_ok());
    assert!(
        check_permissions(p, 0o100644, 0, 1000).is_ok(),
        "root-owned"
    );
    let e = check_permissions(p, 0o100644, 1001, 1000).unwrap_err();
    assert!(matches!(e, ConfigError::Permissions { .. }));
    assert!(e.to_string().contains("uid 1001"), "{e}");
    assert!(check_permissions(p, 0o100664, 1000, 1000).is_err());
    assert!(check_permissions(p, 0o100602, 0, 0).is_err());
}
