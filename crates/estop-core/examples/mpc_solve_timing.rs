//! The model-predictive law's solves in closed loop, one by one:
//! `cargo run --release -p estop-core --example mpc_solve_timing [trials] [speed] [replan_at]
//! [replan]`.
//!
//! Runs the first `trials` (default 20) trials of the realistic campaign (seed 1, the
//! friction-aware lane change from `speed`, default 15 m/s) with the model-predictive law at
//! 500 Hz on one thread and times every `Controller::step` that solves (one solve every 20 ms).
//! With `replan_at` (s) each trial's trajectory is replaced then, and the first solve after it
//! is reported apart: with `replan` "here" (default) by a replan from the vehicle's place and
//! speed, shifted onto the stop's clock (what the gateway's replanning does), with "same" by
//! the same trajectory again (a replan that changes nothing). Prints the median, p99 and largest
//! step time of the solving steps, the ADMM iterations of the first solve, the steady solves
//! and the solves after the replan, the fallbacks, and a hash of every command (two builds
//! with the same hash computed the same stops bit for bit). A measurement, not a test.

use std::time::Instant;

use estop_core::control::{Controller, ControllerConfig, GainSchedule, Law};
use estop_core::planning::{Profile, StopOptions, plan_stop};
use estop_core::sim::draws::path_from;
use estop_core::sim::{
    Draws, MonteCarlo, Plant, PlantInput, PlantParameters, Realistic, SensorNoise, Sensors, Stream,
    trial_rng,
};
use estop_core::{Vehicle, sim};

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 * q).ceil() as usize).saturating_sub(1);
    sorted.get(i).copied().unwrap_or(f64::NAN)
}

fn summary(name: &str, values: &mut [f64], unit: &str) {
    values.sort_by(f64::total_cmp);
    let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
    println!(
        "{name}: n {}, mean {mean:.1}, median {:.1}, p99 {:.1}, max {:.1} {unit}",
        values.len(),
        quantile(values, 0.5),
        quantile(values, 0.99),
        values.last().copied().unwrap_or(f64::NAN),
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let trials: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(20);
    let speed: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(15.0);
    let replan_at: Option<f64> = args.next().map(|a| a.parse()).transpose()?;
    let same = match args.next().as_deref() {
        None | Some("here") => false,
        Some("same") => true,
        Some(other) => return Err(format!("unknown replan {other:?}").into()),
    };
    let vehicle = Vehicle::mkz();
    let waypoints = estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)?;
    let options = StopOptions {
        profile: Profile::FrictionAware,
        vehicle,
        ..StopOptions::default()
    };
    let mut config = ControllerConfig {
        law: Law::Mpc,
        mu: options.mu,
        ..ControllerConfig::for_vehicle(&vehicle)
    };
    // Overrides for tuning runs: ESTOP_MPC_CHECK_EVERY=n, ESTOP_MPC_EPS=eps (both tolerances).
    if let Some(n) = std::env::var("ESTOP_MPC_CHECK_EVERY")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        config.mpc.admm.check_every = n;
    }
    if let Some(e) = std::env::var("ESTOP_MPC_EPS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        config.mpc.admm.eps_abs = e;
        config.mpc.admm.eps_rel = e;
    }
    let cl = sim::ClosedLoop::with_controller(
        &waypoints,
        speed,
        &options,
        config,
        sim::LoopSettings::default(),
    )?;
    let mc = MonteCarlo::new(
        cl.clone(),
        PlantParameters::nominal(vehicle),
        SensorNoise::PAPER,
        1,
    )?
    .with_draws(Draws::Realistic(Realistic::default()))?;
    let schedule = GainSchedule::for_vehicle(&vehicle)?;
    let dt = cl.settings().period();
    let (mut steady_us, mut steady_it, mut first_it, mut replan_it) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut fallbacks, mut hash) = (0usize, 0u64);
    for trial in 0..trials {
        let draw = mc.draw(trial)?;
        let mut sensors = Sensors::new(draw.noise, trial_rng(1, trial, Stream::Sensors))?;
        let mut controller = Controller::new(
            vehicle,
            schedule.clone(),
            cl.plan().trajectory.clone(),
            config,
        )?;
        let mut plant = Plant::new(draw.plant, &cl.initial_state())?;
        let mut k = 0usize;
        let mut replanned = false;
        let mut after_replan = false;
        let mut first = true;
        while !plant.is_stopped() && k < cl.max_steps() {
            let t = k as f64 * dt;
            if let Some(at) = replan_at
                && !replanned
                && t >= at
            {
                replanned = true;
                if same {
                    controller.replace_trajectory(controller.trajectory().clone());
                } else {
                    let s = controller.last_command().tracking.reference_time;
                    let travelled = controller.trajectory().arc_length(s);
                    let state = plant.state();
                    let path = path_from(&waypoints, travelled)?;
                    let plan = plan_stop(&path, state.vx.max(0.1), &options)?;
                    controller.replace_trajectory(plan.trajectory.shifted(t)?);
                }
                after_replan = true;
            }
            let m = sensors.measure(plant.state());
            let start = Instant::now();
            let c = controller.step(t, &m);
            let elapsed = start.elapsed().as_secs_f64() * 1e6;
            hash = hash.rotate_left(5) ^ c.steering_angle.to_bits() ^ c.wheel_torque.to_bits();
            if c.status.is_fallback() {
                fallbacks += 1;
            }
            if let Some(p) = controller.mpc_in_force()
                && p.time == t
            {
                let it = p.iterations as f64;
                if first {
                    first_it.push(it);
                    first = false;
                } else if after_replan {
                    if std::env::var("ESTOP_MPC_TRACE").is_ok() {
                        println!("trial {trial} t {t:.2} after the replan: {it} iterations");
                    }
                    replan_it.push(it);
                    after_replan = false;
                } else {
                    if std::env::var("ESTOP_MPC_TRACE").is_ok() && p.iterations > 3 {
                        println!(
                            "trial {trial} t {t:.2} iterations {} speed {:.2}",
                            p.iterations, m.speed,
                        );
                    }
                    steady_us.push(elapsed);
                    steady_it.push(it);
                }
            }
            plant.step(dt, &PlantInput::from(&c))?;
            k += 1;
        }
    }
    println!("{trials} realistic trials at {speed} m/s (seed 1), model-predictive law");
    summary("steady solving step time", &mut steady_us, "µs");
    summary("steady solve iterations", &mut steady_it, "");
    summary("first solve iterations", &mut first_it, "");
    if replan_at.is_some() {
        summary(
            "first solve after the replan, iterations",
            &mut replan_it,
            "",
        );
    }
    println!("fallback steps {fallbacks}, command hash {hash:016x}");
    Ok(())
}
