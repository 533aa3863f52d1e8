//! Time and instruction counts of the optimal profile's `plan_stop`:
//! `optimal_timing MODE [CASE] [N]` with MODE
//!
//! * `time [N]`: every case below, N plans each (default 50): median, p99 and the peak
//!   worse-axle utilisation of the plan, one line per case;
//! * `setup CASE`: the waypoints of CASE only (the process's fixed cost);
//! * `plan CASE`: the same, then one optimal `plan_stop` (plan − setup is one plan, for
//!   callgrind).
//!
//! CASE is `lane_change/V` (the paper's 15-waypoint lane change from V m/s) or `random/SEED` (30
//! waypoints 4 m apart whose heading turns by a uniform ±0.05 rad at each, from 15 m/s). Both on
//! the default vehicle (the MKZ, brake efficiency 0.85) at μ = 1.

use std::hint::black_box;
use std::time::Instant;

use estop_core::planning::{Profile, StopOptions, StopPlan, Waypoints, plan_stop};

/// The lane change speeds and the random paths' seeds.
const SPEEDS: [f64; 4] = [13.4, 15.0, 18.0, 20.0];
const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

fn case(name: &str) -> Result<(Waypoints, f64), Box<dyn std::error::Error>> {
    match name.split_once('/') {
        Some(("lane_change", v)) => Ok((estop_core::scenario::lane_change(15)?, v.parse()?)),
        Some(("random", seed)) => Ok((
            estop_core::scenario::winding(30, 4.0, 0.05, seed.parse()?)?,
            15.0,
        )),
        _ => Err(format!("unknown case {name:?}").into()),
    }
}

fn plan(waypoints: &Waypoints, speed: f64) -> Result<StopPlan, estop_core::Error> {
    let options = StopOptions {
        profile: Profile::Optimal,
        ..StopOptions::default()
    };
    plan_stop(black_box(waypoints), black_box(speed), &options)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mode = args.next().unwrap_or_else(|| "time".into());
    match mode.as_str() {
        "time" => {
            let n: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(50);
            let cases = SPEEDS
                .iter()
                .map(|v| format!("lane_change/{v}"))
                .chain(SEEDS.iter().map(|s| format!("random/{s}")));
            for name in cases {
                let (w, speed) = case(&name)?;
                let mut times = Vec::with_capacity(n);
                let mut last = None;
                for _ in 0..n {
                    let start = Instant::now();
                    let p = plan(&w, speed)?;
                    times.push(start.elapsed().as_secs_f64() * 1e3);
                    last = Some(p);
                }
                times.sort_by(f64::total_cmp);
                let at = |q: f64| {
                    let i = ((q * (n - 1) as f64).round() as usize).min(n - 1);
                    times.get(i).copied().unwrap_or(f64::NAN)
                };
                let Some(p) = last else { continue };
                let d = p.optimal.ok_or("no optimal details")?;
                println!(
                    "{name:<18} median {:8.3} ms  p99 {:8.3} ms  peak {:.6}  profile {:.6}  \
                     iterations {}  converged {}  verdict {:?}",
                    at(0.5),
                    at(0.99),
                    p.friction.worse_axle_loaded(),
                    d.profile_peak,
                    d.iterations,
                    d.converged,
                    p.verdict,
                );
            }
        }
        "setup" | "plan" => {
            let name = args.next().unwrap_or_else(|| "lane_change/15".into());
            let (w, speed) = case(&name)?;
            let mut checksum = w.length();
            if mode == "plan" {
                checksum += plan(&w, speed)?.trajectory.end_time();
            }
            println!("{checksum}");
        }
        other => return Err(format!("unknown mode {other:?}").into()),
    }
    Ok(())
}
