//! The cost of a gateway-loop trial against a core-loop trial with the same law, plan options
//! and draws (realistic plant, lane change): `cargo run --release -p estop-gateway-loop
//! --example loop_cost -- [TRIALS] [SPEED] [law] [profile]`. One thread; the two loops
//! alternate trial by trial so that the machine's load falls on both alike. Prints the median
//! time per trial of each and their ratio.

mod common;

use std::sync::Arc;
use std::time::Instant;

use estop_core::planning::plan_stop;
use estop_core::scenario::{LANE_CHANGE_WAYPOINTS, lane_change};
use estop_core::sim::{ClosedLoop, LoopSettings};
use estop_gateway_loop::{GatewayLoop, GatewayLoopSettings};
use estop_supervisor::stop::tracking::PathTracking;
use estop_supervisor::supervisor::Settings;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let trials: u64 = args.get(1).map_or(Ok(20), |s| s.parse())?;
    let speed: f64 = args.get(2).map_or(Ok(13.4), |s| s.parse())?;
    let settings = common::with_law_and_profile(Settings::default(), &args)?;
    let w = lane_change(LANE_CHANGE_WAYPOINTS)?;
    let gateway = GatewayLoop::new(
        settings.clone(),
        GatewayLoopSettings::default(),
        &w,
        speed,
        LoopSettings::default(),
    )?;
    // The core loop with the gateway's controller settings (law, LQR gains, limits).
    let tracking = PathTracking::from_settings(&settings)?.ok_or("no path tracking")?;
    let core = ClosedLoop::from_parts(
        plan_stop(&w, speed, &settings.plan_options)?,
        settings.vehicle,
        tracking.schedule().clone(),
        *tracking.config(),
        &w,
        LoopSettings::default(),
    )?;
    let g = common::realistic_campaign(Arc::new(gateway))?;
    let c = common::realistic_campaign(Arc::new(core))?;
    let (mut tg, mut tc) = (Vec::new(), Vec::new());
    let (mut sg, mut sc) = (0.0, 0.0);
    for i in 0..trials {
        let t = Instant::now();
        sg += g.trial(i, false)?.summary.stop_time;
        tg.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        sc += c.trial(i, false)?.summary.stop_time;
        tc.push(t.elapsed().as_secs_f64());
    }
    println!(
        "mean stop time: gateway loop {:.2} s (after the fault), core loop {:.2} s (after the trigger)",
        sg / trials as f64,
        sc / trials as f64
    );
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let (mg, mc) = (median(&mut tg), median(&mut tc));
    println!(
        "{} trials, {speed} m/s, {:?}/{:?}: gateway loop {:.1} ms, core loop {:.1} ms per trial (median), ratio {:.2}",
        trials,
        settings.control.law,
        settings.plan_options.profile,
        mg * 1e3,
        mc * 1e3,
        mg / mc
    );
    Ok(())
}
