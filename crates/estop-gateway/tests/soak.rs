//! Soak of the supervisor on a simulated clock: repeated drive → trigger → stop → reset
//! cycles with the autonomy, the INS, the DBW modules and the vehicle simulated at their real
//! rates (see `common`), scheduling stalls injected, every output checked.
//!
//! Why a simulated clock is equivalent to driving: the supervisor is sans-IO and
//! deterministic — its behaviour is a function of the sequence of (time, frame) inputs, and
//! here that sequence is the one the real buses produce (same devices, same rates, same
//! message content, real stop dynamics) — so an hour of simulated time exercises the same
//! code paths as an hour on the road, only faster. What a simulated clock cannot show
//! (wall-clock deadline misses, the process's memory, the transport) is measured by the SIL
//! soak (tests/sil/test_soak.py) on the real binary.
//!
//! `ESTOP_SOAK_SIM_S` sets the simulated duration (default 600 s for `make test`; `make soak`
//! runs 36 000 s, ten hours of driving, in about 20 s with the release build). Figures are
//! printed (run with `--nocapture`) and written to `$ESTOP_SOAK_OUT` (default
//! out/soak/rust_soak.json).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::time::{Duration, Instant};

use common::{CRUISE, Dice, MS, Stalls, TOKEN, World, rss_kib};
use estop_core::control::Law;
use estop_supervisor::settings::ControlSettings;
use estop_supervisor::supervisor::{Settings, State};

fn sim_seconds() -> u64 {
    std::env::var("ESTOP_SOAK_SIM_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(600)
}

#[test]
fn soak_repeated_stop_cycles_keep_every_invariant() {
    let target = Duration::from_secs(sim_seconds());
    let wall = Instant::now();
    // Unoptimised (`make test`) the LQR tracks the stops: there one model-predictive step
    // costs some 50 times the LQR's (600 s simulated: 230 s against 30 s), and this soak is of
    // the supervisor's cycles. Optimised (`make soak`) it runs the default law.
    let law = if cfg!(debug_assertions) {
        Law::Lqr
    } else {
        ControlSettings::default().law
    };
    let mut w = World::new(Settings {
        control: ControlSettings {
            law,
            ..ControlSettings::default()
        },
        ..Settings::default()
    });
    // A loaded Pi: the gateway is descheduled for 1-8 ms about 5 times a second.
    w.stalls = Some(Stalls {
        probability: 0.005,
        max_ms: 8,
        dice: Dice::new(0x50A4),
    });
    let mut cycle = 0u64;
    let mut rss_start = None;
    let mut max_stop_time = Duration::ZERO;
    while w.now < target {
        cycle += 1;
        // Drive: the autonomy commands, with a SafePath on odd cycles (the pre-planned stop)
        // and none on even ones (the fallback).
        w.autonomy_alive = true;
        w.send_path = cycle % 2 == 1;
        assert!(
            w.run_until(Duration::from_secs(30), |w| w.sup.is_armed()
                && (w.car.speed - CRUISE).abs() < 0.05),
            "cycle {cycle}: not armed at cruise"
        );
        w.run(Duration::from_secs(15));
        assert_eq!(w.state(), State::Passive, "cycle {cycle}: spurious trigger");
        // Trigger: silence, an EstopTrigger frame, or SIGUSR1, in turn.
        let t0 = w.now;
        match cycle % 3 {
            0 => w.autonomy_alive = false,
            1 => w.trigger_frame(),
            _ => w.local_trigger(),
        }
        assert!(
            w.run_until(Duration::from_millis(200), |w| w.state() == State::Active),
            "cycle {cycle}: no trigger"
        );
        // The autonomy dies or keeps sending: it makes no difference now.
        assert!(
            w.run_until(Duration::from_secs(30), |w| w.state() == State::Stopped),
            "cycle {cycle}: no stop"
        );
        max_stop_time = max_stop_time.max(w.now - t0);
        w.run(Duration::from_secs(2));
        assert!(w.car.speed.abs() < 1e-9, "cycle {cycle}: creeping");
        w.relocate();
        w.reset(TOKEN ^ 0xFFFF);
        w.run(100 * MS);
        assert_eq!(
            w.state(),
            State::Stopped,
            "cycle {cycle}: wrong token accepted"
        );
        w.reset(TOKEN);
        // Handled at once, or after a stall in progress.
        assert!(
            w.run_until(20 * MS, |w| w.state() == State::Passive),
            "cycle {cycle}: reset refused"
        );
        w.assert_invariants();
        if cycle == 1 {
            rss_start = Some(rss_kib());
        }
    }
    let rss_end = rss_kib();
    let s = &w.stats;
    let misses = w.sup.deadline_misses();
    let periods = w.now.as_micros() / w.sup.settings().control_period.as_micros();
    let report = format!(
        "{{\n  \"simulated_s\": {sim},\n  \"wall_s\": {wall:.1},\n  \"cycles\": {cycle},\n  \
         \"stops\": {stops},\n  \"distance_km\": {km:.1},\n  \"max_lateral_m\": {lat:.3},\n  \"max_trigger_to_stopped_s\": \
         {stop:.2},\n  \"frames_in\": {frames},\n  \"plans\": {plans},\n  \
         \"stalls\": {stalls},\n  \"stalled_s\": {stalled:.2},\n  \"deadline_misses\": {misses},\n  \
         \"control_periods\": {periods},\n  \"max_takeover_gap_ms\": {gap:.1},\n  \
         \"gateway_commands\": {cmds},\n  \"a2v_passthrough\": [{a2v_s}, {a2v_r}],\n  \
         \"v2a_passthrough\": [{v2a_s}, {v2a_r}],\n  \"rss_kib\": [{rss0}, {rss_end}],\n  \
         \"violations\": {viol}\n}}\n",
        sim = w.now.as_secs(),
        wall = wall.elapsed().as_secs_f64(),
        stops = s.stops,
        km = s.distance / 1e3,
        lat = s.max_lateral,
        stop = max_stop_time.as_secs_f64(),
        frames = s.frames_in,
        plans = s.plans,
        stalls = s.stalls,
        stalled = s.stalled_time.as_secs_f64(),
        gap = s.max_takeover_gap.as_secs_f64() * 1e3,
        cmds = s.gateway_commands,
        a2v_s = s.a2v_sent_passive,
        a2v_r = s.a2v_received,
        v2a_s = s.v2a_sent,
        v2a_r = s.v2a_received,
        rss0 = rss_start.unwrap_or(0),
        viol = s.violations,
    );
    println!("{report}");
    let out = std::env::var("ESTOP_SOAK_OUT").map_or_else(
        |_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../out/soak/rust_soak.json"),
        std::path::PathBuf::from,
    );
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    std::fs::write(&out, &report).unwrap();

    w.assert_invariants();
    assert_eq!(s.stops, cycle);
    assert_eq!(s.resets, cycle);
    // No frame lost on the pass-through path: every frame sent while PASSIVE arrived, in
    // order, and every report-side frame in every state.
    assert!(s.a2v_sent_passive > 0);
    assert_eq!(s.a2v_received, s.a2v_sent_passive);
    assert_eq!(s.v2a_received, s.v2a_sent);
    // Deadline misses: a stall of n ms can cost at most n / 2 ms control periods (2 ms).
    let bound = s.stalled_time.as_millis() as u64 / 2 + s.stalls;
    assert!(misses <= bound, "{misses} misses > {bound}");
    // Memory flat: the supervisor's state is bounded (allocation churn only).
    if let Some(r0) = rss_start {
        assert!(rss_end <= r0 + 4096, "RSS grew from {r0} to {rss_end} KiB");
    }
}
