//! A babbling autonomy on a simulated clock (see `common`): every DBW command ID every
//! millisecond with random content and counters, EN set — the worst case of the SIL babbling
//! test (tests/sil/test_faults.py), without its scheduling noise.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::time::Duration;

use common::{Dice, World};
use estop_supervisor::codec::estop::Cause;
use estop_supervisor::supervisor::{Settings, State};
use estop_supervisor::{Bus, CanFrame};

#[test]
fn a_dead_autonomy_that_babbles_commands_is_silent_and_cannot_disturb_the_stop() {
    let mut w = World::new(Settings::default());
    assert!(w.run_until(Duration::from_secs(5), |w| w.sup.is_armed()));
    // The autonomy dies; its bus keeps babbling valid-looking commands with wrong counters.
    // Its COUNT was rolling, so commands that break it are no sign of life: the babble is
    // silence, and the stop begins within the timeout (plus the rare babbled frame whose
    // random COUNT happens to follow the last one).
    w.babble = Some(Dice::new(0xBAB));
    w.autonomy_alive = false;
    let died = w.now;
    assert!(w.run_until(Duration::from_secs(2), |w| w.state() == State::Active));
    let reaction = w.now - died;
    println!("babbling dead autonomy: stop after {reaction:?}");
    assert!(reaction < Duration::from_millis(500), "{reaction:?}");
    assert_eq!(w.sup.cause(), Cause::CommandTimeout);
    let commands_before = w.stats.gateway_commands;
    // The babble goes on through the whole stop; none of it reaches the DBW, the gateway's
    // commands keep their cadence and counters, a remote e-stop amid it changes nothing.
    w.run(Duration::from_millis(300));
    w.trigger_frame();
    assert_eq!(w.sup.cause(), Cause::CommandTimeout);
    assert!(w.run_until(Duration::from_secs(20), |w| w.state() == State::Stopped));
    w.run(Duration::from_secs(1));
    assert!(w.stats.gateway_commands > commands_before);
    w.assert_invariants();
    assert!(w.car.speed < 1e-9);
}

/// Frames of the estop and DBW IDs with wrong lengths and fields outside the DBC's ranges.
fn junk(i: u64) -> Vec<(Bus, CanFrame)> {
    let n = usize::try_from(i % 8).unwrap();
    let bytes = [0xFFu8; 8];
    let short = |id: u16| CanFrame::standard(id, &bytes[..n.min(7)]).unwrap();
    let mut out = vec![
        // Pose, PoseMotion, SafePathHeader, SafePath, EstopReset, EstopStatus: short frames.
        (Bus::Autonomy, short(0x0A0)),
        (Bus::Autonomy, short(0x0A1)),
        (Bus::Autonomy, short(0x0B0)),
        (Bus::Autonomy, short(0x0B1)),
        (Bus::Autonomy, short(0x051)),
        (Bus::Autonomy, short(0x058)),
        // SafePathHeader with POINTS 0 and 1, SafePath with INDEX 255.
        (
            Bus::Autonomy,
            CanFrame::standard(0x0B0, &[7, (i % 2) as u8, 0]).unwrap(),
        ),
        (
            Bus::Autonomy,
            CanFrame::standard(0x0B1, &[7, 255, 0, 0, 0, 0, 0, 0]).unwrap(),
        ),
        // PoseMotion with the heading at +3.2767 rad (> pi) and the speed at -327.68 m/s.
        (
            Bus::Autonomy,
            CanFrame::standard(0x0A1, &[0xFF, 0x7F, 0, 0x80, 0, 0, 9, 0]).unwrap(),
        ),
        // DBW reports: short frames, SteeringReport with ANGLE 0x8000 (invalid).
        (Bus::Vehicle, short(0x061)),
        (Bus::Vehicle, short(0x065)),
        (Bus::Vehicle, short(0x067)),
        (Bus::Vehicle, short(0x06A)),
        (Bus::Vehicle, short(0x06C)),
        (
            Bus::Vehicle,
            CanFrame::standard(0x065, &[0, 0x80, 0, 0, 0, 0, 0, 0]).unwrap(),
        ),
    ];
    // Remote frames of the command IDs.
    out.push((
        Bus::Autonomy,
        CanFrame::remote(estop_supervisor::CanId::Standard(0x060), 8).unwrap(),
    ));
    out
}

#[test]
fn malformed_and_out_of_range_frames_never_trigger_nor_disturb_a_stop() {
    let mut w = World::new(Settings::default());
    w.send_path = true;
    assert!(w.run_until(Duration::from_secs(5), |w| w.sup.is_armed()));
    for i in 0..300u64 {
        for (bus, f) in junk(i) {
            w.inject(bus, f);
        }
        w.run(Duration::from_millis(10));
    }
    assert_eq!(w.state(), State::Passive, "junk triggered a stop");
    w.autonomy_alive = false;
    assert!(w.run_until(Duration::from_millis(100), |w| w.state() == State::Active));
    for i in 0..3000u64 {
        for (bus, f) in junk(i) {
            w.inject(bus, f);
        }
        w.run(Duration::from_millis(10));
        if w.state() == State::Stopped {
            break;
        }
    }
    assert_eq!(w.state(), State::Stopped);
    w.assert_invariants();
    assert!(w.car.speed < 1e-9);
}
