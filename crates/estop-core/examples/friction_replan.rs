//! Failures of the realistic campaign with and without replanning for the road:
//! `cargo run --release -p estop-core --example friction_replan [trials] [mu_lo] [mu_hi]
//! [speeds…]`. For each speed and profile (the default law, the planner told the default μ),
//! the campaign with `FrictionReplan::DEFAULT` (planned once) and with `FrictionReplan::ON`: failures, stops
//! that replanned, and a hash of every trial's summary. A measurement, not a test.

use estop_core::Vehicle;
use estop_core::control::ControllerConfig;
use estop_core::planning::{FrictionReplan, Profile, StopOptions};
use estop_core::sim::{
    ClosedLoop, Draws, Interval, LoopSettings, MonteCarlo, PlantParameters, Realistic, SensorNoise,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let trials: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(500);
    let lo: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(0.5);
    let hi: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(1.0);
    let mut speeds: Vec<f64> = args.map(|a| a.parse()).collect::<Result<_, _>>()?;
    if speeds.is_empty() {
        speeds = vec![13.4, 15.0, 18.0];
    }
    let vehicle = Vehicle::mkz();
    let waypoints = estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)?;
    let draws = Draws::Realistic(Realistic {
        mu: Interval::new(lo, hi),
        ..Realistic::default()
    });
    let indices: Vec<u64> = (0..trials).collect();
    for speed in speeds {
        for profile in [Profile::Constant, Profile::FrictionAware, Profile::Optimal] {
            let options = StopOptions {
                profile,
                vehicle,
                ..StopOptions::default()
            };
            let config = ControllerConfig {
                mu: options.mu,
                ..ControllerConfig::for_vehicle(&vehicle)
            };
            let mut row = Vec::new();
            for replan in [FrictionReplan::DEFAULT, FrictionReplan::ON] {
                let settings = LoopSettings {
                    friction_replan: replan,
                    ..LoopSettings::default()
                };
                let cl =
                    ClosedLoop::with_controller(&waypoints, speed, &options, config, settings)?;
                let mc =
                    MonteCarlo::new(cl, PlantParameters::nominal(vehicle), SensorNoise::PAPER, 1)?
                        .with_draws(draws)?;
                let results = mc.run(&indices, false)?;
                let failures = results.iter().filter(|r| r.failed).count();
                let replanned = results.iter().filter(|r| r.summary.replans > 0).count();
                let mut hash: u64 = 0;
                for r in &results {
                    let s = &r.summary;
                    for v in [s.max_lateral_error, s.stop_error, s.stop_time] {
                        hash = hash.rotate_left(7) ^ v.to_bits();
                    }
                }
                row.push(format!(
                    "{}: {failures} failed, {replanned} replanned, hash {hash:016x}",
                    if replan.enabled { "replan" } else { "once" }
                ));
            }
            println!(
                "μ {lo}-{hi} {speed} m/s {}: {}",
                profile.name(),
                row.join(" | ")
            );
        }
    }
    Ok(())
}
