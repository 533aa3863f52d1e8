//! Failures of the realistic campaign with and without replanning for the road:
//! `cargo run --release -p estop-core --example friction_replan [trials] [mu_lo] [mu_hi]
//! [speeds…]`. For each speed and profile (the default law, the planner told the default μ),
//! the campaign with `FrictionReplan::DEFAULT` (planned once) and with `FrictionReplan::ON`: failures, stops
//! that replanned, and a hash of every trial's summary. A measurement, not a test.
//!
//! `… --example friction_replan trace OUT.csv [mu] [speed]` writes one stop of the nominal MKZ
//! on the drive-by-wire plant on a road of `mu` (default 0.3) at `speed` (default 15 m/s),
//! planned once and with replanning, as columns `replan,t,vx,utilization,mu_lower,mu_upper,
//! lateral_error` (the worse axle's utilisation; NaN where the interval has no bound), for
//! `bench/friction_example.py`'s figure.

use estop_core::Vehicle;
use estop_core::control::ControllerConfig;
use estop_core::planning::{FrictionReplan, Profile, StopOptions};
use estop_core::sim::{
    ClosedLoop, Draws, Interval, LoopSettings, MonteCarlo, PlantParameters, Realistic, SensorNoise,
};

fn trace(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let out = args.next().ok_or("trace OUT.csv [mu] [speed]")?;
    let mu: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(0.3);
    let speed: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(15.0);
    let vehicle = Vehicle::mkz();
    let waypoints = estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)?;
    let options = StopOptions {
        profile: Profile::FrictionAware,
        vehicle,
        ..StopOptions::default()
    };
    let plant = PlantParameters {
        mu,
        ..PlantParameters::dbw(vehicle)
    };
    let mut csv = String::from("replan,t,vx,utilization,mu_lower,mu_upper,lateral_error\n");
    for replan in [FrictionReplan::DEFAULT, FrictionReplan::ON] {
        let settings = LoopSettings {
            friction_replan: replan,
            record_every: 5,
            ..LoopSettings::default()
        };
        let cl = ClosedLoop::new(&waypoints, speed, &options, settings)?;
        let mut trace = cl.trace_buffer();
        let s = cl.simulate(&plant, SensorNoise::PAPER, 1, Some(&mut trace))?;
        eprintln!(
            "{}: {} replans, peak |e1| {:.2} m, stop error {:.2} m",
            if replan.enabled { "replan" } else { "once" },
            s.replans,
            s.max_lateral_error,
            s.stop_error
        );
        for x in &trace.samples {
            csv.push_str(&format!(
                "{},{},{},{},{},{},{}\n",
                u8::from(replan.enabled),
                x.time,
                x.state.vx,
                x.forces.front.utilization.max(x.forces.rear.utilization),
                x.friction.lower,
                x.friction.upper.unwrap_or(f64::NAN),
                x.lateral_error
            ));
        }
    }
    std::fs::write(out, csv)?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1).peekable();
    if args.peek().map(String::as_str) == Some("trace") {
        args.next();
        return trace(args);
    }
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
