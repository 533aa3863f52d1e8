//! A realistic campaign through the gateway loop, for development:
//! `cargo run --release -p estop-gateway-loop --example gateway_campaign -- TRIALS SPEED [law] [profile] [config.toml]`
//! prints P(fail), the worst distances, and the failing trials' causes.

use std::sync::Arc;

mod common;

use estop_core::scenario::{LANE_CHANGE_WAYPOINTS, lane_change};
use estop_core::sim::{LoopSettings, StopKind};
use estop_gateway_loop::{GatewayLoop, GatewayLoopSettings};
use estop_supervisor::config::Config;
use estop_supervisor::supervisor::Settings;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let trials: u64 = args.get(1).map_or(Ok(200), |s| s.parse())?;
    let speed: f64 = args.get(2).map_or(Ok(13.4), |s| s.parse())?;
    let base = match args.get(5) {
        Some(path) => Config::from_toml(&std::fs::read_to_string(path)?)?.settings()?,
        None => Settings::default(),
    };
    let settings = common::with_law_and_profile(base, &args)?;
    let w = lane_change(LANE_CHANGE_WAYPOINTS)?;
    let g = GatewayLoop::new(
        settings,
        GatewayLoopSettings::default(),
        &w,
        speed,
        LoopSettings::default(),
    )?;
    let mc = common::realistic_campaign(Arc::new(g))?;
    let ids: Vec<u64> = (0..trials).collect();
    let start = std::time::Instant::now();
    let results = mc.run(&ids, false)?;
    let wall = start.elapsed().as_secs_f64();
    let failed: Vec<_> = results.iter().filter(|r| r.failed).collect();
    let mut e: Vec<f64> = results
        .iter()
        .map(|r| r.summary.max_lateral_error)
        .collect();
    e.sort_by(f64::total_cmp);
    let q = |p: f64| {
        e.get(((e.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!(
        "{} trials at {speed} m/s: {} failed ({:.1} %), p50 {:.3} m, p99 {:.3} m, max {:.3} m, {:.1} s wall ({:.1} ms/trial/core)",
        results.len(),
        failed.len(),
        100.0 * failed.len() as f64 / results.len() as f64,
        q(0.5),
        q(0.99),
        q(1.0),
        wall,
        wall * 2e3 / results.len() as f64
    );
    let fallbacks = results
        .iter()
        .filter(|r| r.summary.stop_kind != StopKind::Planned)
        .count();
    let replans: u32 = results.iter().map(|r| r.summary.replans).sum();
    let mut reaction: Vec<f64> = results.iter().map(|r| r.summary.reaction_time).collect();
    reaction.sort_by(f64::total_cmp);
    println!(
        "fallback/handed-over stops {fallbacks}, replans {replans}, reaction p99 {:.1} ms",
        1e3 * reaction
            .get(reaction.len() * 99 / 100)
            .copied()
            .unwrap_or(f64::NAN)
    );
    // One line for tables: P(fail) with its 95 % Wilson interval.
    let (n, k) = (results.len() as f64, failed.len() as f64);
    let z = 1.959_963_984_540_054_f64;
    let p = k / n;
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    println!(
        "json: {{\"speed\": {speed}, \"law\": \"{}\", \"profile\": \"{}\", \"trials\": {}, \"failed\": {}, \"p_fail\": {p:.6}, \"wilson\": [{:.6}, {:.6}], \"p99_e1\": {:.4}, \"max_e1\": {:.4}, \"reaction_p99_ms\": {:.2}, \"fallbacks\": {fallbacks}, \"wall_s\": {wall:.1}}}",
        args.get(3).map_or("default", String::as_str),
        args.get(4).map_or("default", String::as_str),
        results.len(),
        failed.len(),
        (centre - half).max(0.0),
        (centre + half).min(1.0),
        q(0.99),
        q(1.0),
        1e3 * reaction
            .get(reaction.len() * 99 / 100)
            .copied()
            .unwrap_or(f64::NAN)
    );
    for r in failed.iter().take(12) {
        let s = &r.summary;
        println!(
            "  trial {}: e1 {:.2} m, u {:.3}, timed out {}, stop error {:.2} m, replans {}, {}",
            r.trial,
            s.max_lateral_error,
            s.max_utilization(),
            s.timed_out,
            s.stop_error,
            s.replans,
            s.stop_kind.name()
        );
    }
    Ok(())
}
