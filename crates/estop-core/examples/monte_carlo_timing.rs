//! Wall time of section 4.3's Monte Carlo on this machine:
//! `cargo run --release -p estop-core --example monte_carlo_timing [trials] [threads] [plant]
//! [speed] [law]` with `plant` "paper" (default: Table 3 draws, the paper's design vehicle in the
//! controller) or "realistic" (the MKZ controller on the realistic plant's draws), and `law`
//! the controller's tracking law (default: the controller's default).
//!
//! Runs the campaign (friction-aware, the paper's sensor noise, seed 1, no traces) on a rayon
//! pool of `threads` (default: all cores) and prints its wall time, its statistics and a hash
//! of every trial's summary (to compare the numbers of two builds bit for bit), then times one
//! nominal run's parts on one thread: `Controller::step`, `Plant::step`, `Plant::forces` and
//! the sensors. A measurement, not a test: the times depend on the machine and its load.

use std::hint::black_box;
use std::time::Instant;

use estop_core::Vehicle;
use estop_core::control::{Controller, ControllerConfig, GainSchedule, Law};
use estop_core::planning::{Profile, StopOptions, Waypoints};
use estop_core::sim::{
    ClosedLoop, Draws, LoopSettings, MonteCarlo, Plant, PlantInput, PlantParameters, Realistic,
    SensorNoise, Sensors,
};

fn lane_change() -> Option<Waypoints> {
    estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS).ok()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let trials: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(1000);
    let threads: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(0);
    let plant = args.next().unwrap_or_else(|| "paper".into());
    let speed: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(15.0);
    let law: Option<Law> = args.next().map(|a| a.parse()).transpose()?;
    let (vehicle, draws) = match plant.as_str() {
        "paper" => (Vehicle::paper(), Draws::Table3),
        "realistic" => (Vehicle::mkz(), Draws::Realistic(Realistic::default())),
        other => return Err(format!("unknown plant {other:?}").into()),
    };
    let waypoints = lane_change().ok_or("waypoints")?;
    let options = StopOptions {
        profile: Profile::FrictionAware,
        vehicle,
        ..StopOptions::default()
    };
    let start = Instant::now();
    let defaults = ControllerConfig::for_vehicle(&vehicle);
    let config = ControllerConfig {
        law: law.unwrap_or(defaults.law),
        mu: options.mu,
        ..defaults
    };
    let cl =
        ClosedLoop::with_controller(&waypoints, speed, &options, config, LoopSettings::default())?;
    let setup = start.elapsed().as_secs_f64();
    let nominal = PlantParameters::nominal(vehicle);
    let mc = MonteCarlo::new(cl.clone(), nominal, SensorNoise::PAPER, 1)?.with_draws(draws)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let indices: Vec<u64> = (0..trials).collect();
    let start = Instant::now();
    let results = pool.install(|| mc.run(&indices, false))?;
    let wall = start.elapsed().as_secs_f64();
    let steps: usize = results.iter().map(|r| r.summary.steps).sum();
    let worst = results
        .iter()
        .map(|r| r.summary.max_lateral_error)
        .fold(0.0, f64::max);
    let violations = results.iter().filter(|r| r.summary.violated).count();
    let failures = results.iter().filter(|r| r.failed).count();
    println!(
        "{trials} trials on {} threads: {wall:.3} s wall ({:.2} µs per control step per core; \
         plan + gain schedule {:.1} ms); worst |e1| {:.4} m, {violations} violations",
        pool.current_num_threads(),
        wall * pool.current_num_threads() as f64 / steps as f64 * 1e6,
        setup * 1e3,
        worst,
    );
    // Statistics and a hash of every trial's summary, to compare two builds' numbers.
    let mut hash: u64 = 0;
    let (mut e1, mut util, mut stop) = (0.0, 0.0f64, 0.0f64);
    for r in &results {
        let s = &r.summary;
        for v in [
            s.max_lateral_error,
            s.max_heading_error,
            s.max_front_utilization,
            s.max_rear_utilization,
            s.stop_error,
            s.stop_time,
        ] {
            hash = hash.rotate_left(7) ^ v.to_bits();
        }
        e1 += s.max_lateral_error;
        util = util.max(s.max_utilization());
        stop = stop.max(s.stop_error);
    }
    let mut peaks: Vec<f64> = results
        .iter()
        .map(|r| r.summary.max_lateral_error)
        .collect();
    peaks.sort_by(f64::total_cmp);
    let p99 = peaks
        .get((peaks.len() * 99).div_ceil(100).saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    println!(
        "{plant} plant at {speed} m/s, law {}: mean peak |e1| {:.9} m, p99 {p99:.4} m, worst \
         utilisation {util:.9}, worst stop error {stop:.9} m, {failures} failures, {steps} \
         steps, hash {hash:016x}",
        cl.controller().law.name(),
        e1 / trials.max(1) as f64,
    );

    // Parts of one nominal run, on one thread.
    let params = nominal;
    let reps = 20;
    let (mut t_ctrl, mut t_plant, mut t_forces, mut t_sense, mut n) = (0.0, 0.0, 0.0, 0.0, 0);
    for rep in 0..reps {
        let mut controller = Controller::new(
            *cl.vehicle(),
            GainSchedule::for_vehicle(cl.vehicle())?,
            cl.plan().trajectory.clone(),
            *cl.controller(),
        )?;
        let mut plant = Plant::new(params, &cl.initial_state())?;
        let mut sensors = Sensors::seeded(SensorNoise::PAPER, rep, 0)?;
        let mut k = 0;
        while !plant.is_stopped() {
            let t = k as f64 * 0.002;
            let a = Instant::now();
            let m = sensors.measure(plant.state());
            let b = Instant::now();
            let c = controller.step(t, &m);
            let d = Instant::now();
            black_box(plant.forces());
            let e = Instant::now();
            plant.step(0.002, &PlantInput::from(&c))?;
            let f = Instant::now();
            t_sense += (b - a).as_secs_f64();
            t_ctrl += (d - b).as_secs_f64();
            t_forces += (e - d).as_secs_f64();
            t_plant += (f - e).as_secs_f64();
            k += 1;
            n += 1;
        }
    }
    let per = |t: f64| t / n as f64 * 1e9;
    println!(
        "per control step (ns): controller {:.0}, plant step {:.0}, forces {:.0}, sensors {:.0} \
         ({} steps per run)",
        per(t_ctrl),
        per(t_plant),
        per(t_forces),
        per(t_sense),
        n / reps as usize
    );
    Ok(())
}
