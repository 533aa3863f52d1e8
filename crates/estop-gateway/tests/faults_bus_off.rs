//! Bus-off and restart on the SocketCAN path, against decoded error frames, and what a
//! bus-off of either bus does to a stop (simulated clock, see `common`).
//!
//! The SocketCAN receive thread decodes every error frame (`from_socketcan` → the socketcan
//! crate's `CanError`), logs it, and feeds [`BusHealth`]: a bus-off controller is restarted
//! through netlink after `buses.restart_after_s` (at most once per that interval) unless the
//! kernel's `restart-ms` restarted it first (CAN_ERR_RESTARTED or any data frame clears the
//! state). The supervisor is not told: a bus-off autonomy side looks like the autonomy's
//! silence (a stop), a bus-off vehicle side loses the gateway's commands until the restart.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::time::{Duration, Instant};

use common::{DBW_TIMEOUT, MS, World};
use estop_gateway::io::socketcan::{BusHealth, HealthAction, Received, from_socketcan};
use estop_supervisor::codec::estop::Cause;
use estop_supervisor::supervisor::{Settings, State};
use socketcan::{CanError, CanErrorFrame};

// linux/can/error.h
const CAN_ERR_TX_TIMEOUT: u32 = 0x001;
const CAN_ERR_LOSTARB: u32 = 0x002;
const CAN_ERR_CRTL: u32 = 0x004;
const CAN_ERR_PROT: u32 = 0x008;
const CAN_ERR_ACK: u32 = 0x020;
const CAN_ERR_BUSOFF: u32 = 0x040;
const CAN_ERR_BUSERROR: u32 = 0x080;
const CAN_ERR_RESTARTED: u32 = 0x100;
const CAN_ERR_CNT: u32 = 0x200;
const CRTL_RX_WARNING: u8 = 0x04;
const CRTL_TX_WARNING: u8 = 0x08;
const CRTL_RX_PASSIVE: u8 = 0x10;
const CRTL_TX_PASSIVE: u8 = 0x20;
const PROT_BIT1: u8 = 0x10;
const PROT_LOC_ACK: u8 = 0x19;

fn decoded(bits: u32, data: &[u8]) -> CanError {
    let frame = CanErrorFrame::new_error(bits, data).unwrap();
    match from_socketcan(socketcan::CanFrame::Error(frame)) {
        Some(Received::Error(e)) => e,
        other => panic!("{bits:#x}: not decoded as an error: {other:?}"),
    }
}

#[test]
fn every_error_class_is_decoded() {
    let lost = decoded(CAN_ERR_LOSTARB, &[5]);
    assert_eq!(lost.lost_arbitration(), Some(5));
    let passive = decoded(CAN_ERR_CRTL, &[0, CRTL_RX_PASSIVE | CRTL_TX_PASSIVE]);
    let problems = passive.controller().unwrap();
    assert!(problems.contains(socketcan::errors::ControllerProblems::TX_PASSIVE));
    assert!(!passive.is_bus_off());
    let prot = decoded(CAN_ERR_PROT, &[0, 0, PROT_BIT1, PROT_LOC_ACK]);
    assert!(prot.protocol().is_some());
    assert!(decoded(CAN_ERR_ACK, &[]).is_no_ack());
    assert!(decoded(CAN_ERR_TX_TIMEOUT, &[]).is_transmit_timeout());
    assert!(decoded(CAN_ERR_BUSERROR, &[]).is_bus_error());
    let counters = decoded(CAN_ERR_CNT, &[0, 0, 0, 0, 0, 0, 200, 7]);
    assert_eq!(counters.counters(), Some((200, 7)));
    // The kernel's bus-off notification usually carries the controller state too.
    let off = decoded(CAN_ERR_BUSOFF | CAN_ERR_CRTL, &[0, CRTL_TX_PASSIVE]);
    assert!(off.is_bus_off());
    assert!(off.controller().is_some());
    assert!(decoded(CAN_ERR_RESTARTED, &[]).is_restarted());
    // Every error is printable for the log.
    for e in [lost, passive, prot, off] {
        assert!(!e.to_string().is_empty());
    }
}

#[test]
fn an_error_storm_leads_to_one_restart_per_interval_until_the_bus_recovers() {
    let t0 = Instant::now();
    let at = |ms: u64| t0 + Duration::from_millis(ms);
    let mut h = BusHealth::new(Some(Duration::from_millis(100)));
    // Warnings, error-passive, protocol errors: no restart.
    for (i, e) in [
        decoded(CAN_ERR_CRTL, &[0, CRTL_RX_WARNING | CRTL_TX_WARNING]),
        decoded(CAN_ERR_CRTL, &[0, CRTL_TX_PASSIVE]),
        decoded(
            CAN_ERR_PROT | CAN_ERR_BUSERROR,
            &[0, 0, PROT_BIT1, PROT_LOC_ACK],
        ),
        decoded(CAN_ERR_ACK, &[]),
    ]
    .iter()
    .enumerate()
    {
        h.on_error(at(i as u64), e);
        assert!(!h.is_bus_off());
        assert_eq!(h.poll(at(i as u64 + 500)), HealthAction::None);
    }
    // Bus-off at 10 ms; repeated bus-off frames do not move the deadline.
    let off = decoded(CAN_ERR_BUSOFF, &[]);
    h.on_error(at(10), &off);
    h.on_error(at(60), &off);
    assert!(h.is_bus_off());
    assert_eq!(h.poll(at(109)), HealthAction::None);
    assert_eq!(h.poll(at(110)), HealthAction::Restart);
    // The restart did not help (still bus-off): retried once per interval, not in a loop.
    let polls: Vec<_> = (111..=400).map(|ms| h.poll(at(ms))).collect();
    let restarts = polls
        .iter()
        .filter(|&&a| a == HealthAction::Restart)
        .count();
    assert_eq!(restarts, 2, "restarts at 210 and 310 ms");
    assert_eq!(h.restarts(), 3);
    // The kernel reports the restart: healthy again.
    h.on_error(at(401), &decoded(CAN_ERR_RESTARTED, &[]));
    assert!(!h.is_bus_off());
    assert_eq!(h.poll(at(1000)), HealthAction::None);
    // A second bus-off, recovered by traffic (the kernel's restart-ms came first).
    h.on_error(at(1000), &off);
    h.on_frame();
    assert_eq!(h.poll(at(2000)), HealthAction::None);
}

fn driving_world() -> World {
    let mut w = World::new(Settings::default());
    assert!(w.run_until(Duration::from_secs(5), |w| w.sup.is_armed()));
    w.run(Duration::from_secs(1));
    w
}

#[test]
fn autonomy_bus_off_is_the_autonomy_falling_silent() {
    let mut w = driving_world();
    let t0 = w.now;
    w.autonomy_bus_off = true;
    assert!(w.run_until(Duration::from_millis(100), |w| w.state() == State::Active));
    let reaction = w.now - t0;
    // The last autonomy command was at most 20 ms before the bus-off.
    assert!(
        reaction <= w.sup.settings().command_timeout + 3 * MS,
        "{reaction:?}"
    );
    assert_eq!(w.sup.cause(), Cause::CommandTimeout);
    // The bus restarts (the autonomy still alive): its commands no longer matter.
    w.run(Duration::from_millis(300));
    w.autonomy_bus_off = false;
    assert!(w.run_until(Duration::from_secs(20), |w| w.state() == State::Stopped));
    w.assert_invariants();
    assert!(w.car.speed < 1e-9);
}

#[test]
fn vehicle_bus_off_mid_stop_loses_commands_until_the_restart_then_the_stop_resumes() {
    for outage_ms in [40u64, 150, 400] {
        let mut w = driving_world();
        w.local_trigger();
        w.run(Duration::from_millis(500));
        assert_eq!(w.state(), State::Active);
        let commands_before = w.stats.gateway_commands;
        let speed_before = w.car.speed;
        w.vehicle_bus_off = true;
        w.run(Duration::from_millis(outage_ms));
        assert_eq!(
            w.stats.gateway_commands, commands_before,
            "nothing gets through"
        );
        w.vehicle_bus_off = false;
        let restarted = w.now;
        // The next command period delivers EN-set commands again.
        assert!(
            w.run_until(Duration::from_millis(25), |w| w.stats.gateway_commands
                >= commands_before + 3)
        );
        let resume = w.now - restarted;
        assert!(resume <= w.sup.settings().command_period + MS, "{resume:?}");
        assert!(w.run_until(Duration::from_secs(20), |w| w.state() == State::Stopped));
        let s = &w.stats;
        // The supervisor does not know which frames were lost: COUNT goes on counting them,
        // so the DBW sees one jump per command ID after the outage (a watchdog counter fault
        // that, on the DBW, can only apply the brakes), and a gap of the outage's length.
        assert_eq!(s.count_faults, 3, "outage {outage_ms} ms");
        assert_eq!(s.autonomy_commands_in_takeover, 0);
        assert!(s.max_takeover_gap >= Duration::from_millis(outage_ms));
        if outage_ms < DBW_TIMEOUT.as_millis() as u64 - 20 {
            assert!(s.max_takeover_gap < DBW_TIMEOUT);
        }
        assert!(w.car.speed < 1e-9);
        println!(
            "vehicle bus-off {outage_ms} ms at {speed_before:.2} m/s: commands resumed {:.1} ms \
             after the restart, largest gap {:.0} ms",
            resume.as_secs_f64() * 1e3,
            s.max_takeover_gap.as_secs_f64() * 1e3
        );
    }
}
