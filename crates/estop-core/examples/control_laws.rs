//! The path-tracking laws side by side on the canonical lane change:
//! `cargo run --release -p estop-core --example control_laws -- <mode> [law] [args]`.
//!
//! * `cases [law]`: the hard single runs (no sensor noise): 15 m/s with a 0.15 s steering lag,
//!   and 18 / 20 m/s with the drive-by-wire actuators, constant and friction-aware plans, on
//!   linear and Fiala tyres: peak |e₁|, stop error, peak utilisation, stopped or not.
//! * `mc [law] [trials] [lag]`: the Monte Carlo table (seed 1, friction-aware, Table 3 plants,
//!   the paper's noise) at 13.4 and 15 m/s on the paper's plant and both drive-by-wire plants;
//!   `lag` overrides the steering time constant of the drive-by-wire plants (s).
//! * `grid [law]`: the robustness grid (Fiala tyres, steering lag 0-0.2 s, delay 0-0.05 s,
//!   ±2σ cornering stiffness, μ 1 and 0.8) over the plans whose worse-axle peak is at most 0.8,
//!   at 13.4, 15 and 18 m/s; prints the worst runs.
//!
//! `law` is `lqr` (default), `lag_lqr` or `mpc`. A measurement tool, not a test.

use estop_core::control::{ControllerConfig, GainSchedule, Law};
use estop_core::planning::{Profile, StopOptions, Waypoints, plan_stop};
use estop_core::sim::{
    ActuatorSettings, ClosedLoop, LoopSettings, MonteCarlo, PlantParameters, SensorNoise, Summary,
    TireModel, Trace,
};
use estop_core::{Result, Vehicle};

fn lane_change() -> Result<Waypoints> {
    estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)
}

/// The LQR gains of `law`: the core's, or with `lqr_gateway` the gateway's softer weights
/// diag(0.3, 0, 1, 0.5) (crates/estop-gateway/src/stop/tracking.rs).
fn schedule(law: &str, vehicle: &Vehicle) -> estop_core::Result<GainSchedule> {
    if law == "lqr_gateway" {
        let q = nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(0.3, 0.0, 1.0, 0.5));
        let w = estop_core::control::LqrWeights { q, r: 1.0 };
        GainSchedule::with_weights(vehicle, &estop_core::control::default_speeds(), &w)
    } else {
        GainSchedule::for_vehicle(vehicle)
    }
}

/// The controller settings of `law` for a plan at `mu`.
fn config(law: &str, vehicle: &Vehicle, mu: f64) -> std::result::Result<ControllerConfig, String> {
    let law: Law = law
        .trim_end_matches("_gateway")
        .parse()
        .map_err(|e| format!("{e}"))?;
    let mut config = ControllerConfig {
        mu,
        law,
        ..ControllerConfig::for_vehicle(vehicle)
    };
    // Overrides for tuning runs: ESTOP_LAG_Q="q1,q2,q3,q4,q5,q6" ESTOP_LAG_R=r ESTOP_LAG_T=T.
    if let Ok(q) = std::env::var("ESTOP_LAG_Q") {
        let v: Vec<f64> = q.split(',').filter_map(|x| x.trim().parse().ok()).collect();
        if let Ok(q) = <[f64; 6]>::try_from(v) {
            config.lag_lqr.q = q;
        }
    }
    if let Some(r) = std::env::var("ESTOP_LAG_R")
        .ok()
        .and_then(|r| r.parse().ok())
    {
        config.lag_lqr.r = r;
    }
    if let Some(t) = std::env::var("ESTOP_LAG_T")
        .ok()
        .and_then(|r| r.parse().ok())
    {
        config.steering_actuator.time_constant = t;
    }
    if let Some(t) = std::env::var("ESTOP_LAG_D")
        .ok()
        .and_then(|r| r.parse().ok())
    {
        config.steering_actuator.delay = t;
    }
    let env = |name: &str| std::env::var(name).ok().and_then(|v| v.parse::<f64>().ok());
    let m = &mut config.mpc;
    if let Some(e) = env("ESTOP_MPC_EPS") {
        m.admm.eps_abs = e;
        m.admm.eps_rel = e;
    }
    if let Some(i) = env("ESTOP_MPC_ITER") {
        m.admm.max_iterations = i as usize;
    }
    if let Some(r) = env("ESTOP_MPC_RHO") {
        m.admm.rho = r;
    }
    if let Some(x) = env("ESTOP_MPC_STAGES") {
        m.stages = x as usize;
    }
    if let Some(x) = env("ESTOP_MPC_H") {
        m.stage_length = x;
    }
    if let Some(x) = env("ESTOP_MPC_PERIOD") {
        m.period = x;
    }
    if let Ok(w) = std::env::var("ESTOP_MPC_W") {
        // e1,e1_rate,e2,e2_rate,steering,command,speed,steering_rate,deceleration,terminal
        let v: Vec<f64> = w.split(',').filter_map(|x| x.trim().parse().ok()).collect();
        if let [e1, e1r, e2, e2r, st, cmd, sp, rate, dec, term] = v[..] {
            m.weights = estop_core::control::mpc::MpcWeights {
                e1,
                e1_rate: e1r,
                e2,
                e2_rate: e2r,
                steering: st,
                command: cmd,
                speed: sp,
                steering_rate: rate,
                deceleration: dec,
                terminal: term,
            };
        }
    }
    if let Some(x) = env("ESTOP_MPC_PENALTY") {
        m.friction_penalty = x;
    }
    if let Some(x) = env("ESTOP_MPC_MAXIT") {
        m.admm.max_iterations = x as usize;
    }
    if let Some(x) = env("ESTOP_MPC_SHARE") {
        m.friction_share = x;
    }
    Ok(config)
}

fn closed_loop(
    law: &str,
    speed: f64,
    profile: Profile,
    mu: f64,
) -> std::result::Result<ClosedLoop, Box<dyn std::error::Error>> {
    closed_loop_with(law, speed, profile, mu, LoopSettings::default())
}

fn closed_loop_with(
    law: &str,
    speed: f64,
    profile: Profile,
    mu: f64,
    settings: LoopSettings,
) -> std::result::Result<ClosedLoop, Box<dyn std::error::Error>> {
    let vehicle = Vehicle::mkz();
    let waypoints = lane_change()?;
    let options = StopOptions {
        profile,
        mu,
        vehicle,
        ..StopOptions::default()
    };
    let plan = plan_stop(&waypoints, speed, &options)?;
    Ok(ClosedLoop::from_parts(
        plan,
        vehicle,
        schedule(law, &vehicle)?,
        config(law, &vehicle, mu)?,
        &waypoints,
        settings,
    )?)
}

fn dbw(tire: TireModel) -> PlantParameters {
    let v = Vehicle::mkz();
    PlantParameters {
        tire,
        steering: ActuatorSettings::dbw_steering(v.max_steering_rate),
        torque: ActuatorSettings::DBW_BRAKE,
        ..PlantParameters::default()
    }
}

fn row(name: &str, s: &Summary, trace: &Trace) {
    let count = |f: &dyn Fn(&estop_core::control::Status) -> bool| {
        trace
            .samples
            .iter()
            .filter(|x| f(&x.command.status))
            .count()
    };
    let solver = count(&|s| s.name() == "solver_fallback");
    let lost = count(&|s| s.is_tracking_lost()) > 0;
    println!(
        "| {name} | {:.4} | {:.2} | {:.2} / {:.2} | {}{}{} |",
        s.max_lateral_error,
        s.stop_error,
        s.max_front_utilization,
        s.max_rear_utilization,
        if s.timed_out {
            "not stopped"
        } else {
            "stopped"
        },
        if lost { ", tracking lost" } else { "" },
        if solver > 0 {
            format!(", {solver} solver fallbacks")
        } else {
            String::new()
        },
    );
}

fn simulate(
    cl: &ClosedLoop,
    plant: &PlantParameters,
) -> std::result::Result<(Summary, Trace), Box<dyn std::error::Error>> {
    let mut trace = cl.trace_buffer();
    let s = cl.simulate(plant, SensorNoise::NONE, 0, Some(&mut trace))?;
    Ok((s, trace))
}

fn cases(law: &str) -> std::result::Result<(), Box<dyn std::error::Error>> {
    println!("| case ({law}) | peak abs(e1) m | stop error m | peak util. front / rear | end |");
    println!("|---|---|---|---|---|");
    let lagged = |tire| PlantParameters {
        tire,
        steering: ActuatorSettings {
            time_constant: 0.15,
            ..ActuatorSettings::IDEAL
        },
        ..PlantParameters::default()
    };
    for (name, tire) in [("linear", TireModel::Linear), ("fiala", TireModel::Fiala)] {
        let cl = closed_loop(law, 15.0, Profile::Constant, 1.0)?;
        let (s, t) = simulate(&cl, &lagged(tire))?;
        row(&format!("15 m/s constant, {name}, lag 0.15 s"), &s, &t);
    }
    for speed in [13.4, 15.0, 18.0, 20.0] {
        for (pname, profile) in [
            ("constant", Profile::Constant),
            ("friction_aware", Profile::FrictionAware),
        ] {
            for (name, tire) in [("linear", TireModel::Linear), ("fiala", TireModel::Fiala)] {
                let cl = closed_loop(law, speed, profile, 1.0)?;
                let (s, t) = simulate(&cl, &dbw(tire))?;
                row(&format!("{speed} m/s {pname}, dbw {name}"), &s, &t);
            }
        }
    }
    Ok(())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted.get(i).copied().unwrap_or(f64::NAN)
}

fn monte_carlo(
    law: &str,
    trials: u64,
    lag: Option<f64>,
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    println!(
        "| speed | plant ({law}) | off > 0.3 m | not stopped | tracking lost | p50 / p90 peak abs(e1) | worst | violations |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let with_lag = |p: PlantParameters| match lag {
        Some(t) => PlantParameters {
            steering: ActuatorSettings {
                time_constant: t,
                ..p.steering
            },
            ..p
        },
        None => p,
    };
    let plants = [
        ("paper", PlantParameters::default()),
        ("dbw linear", with_lag(dbw(TireModel::Linear))),
        ("dbw fiala", with_lag(dbw(TireModel::Fiala))),
    ];
    let indices: Vec<u64> = (0..trials).collect();
    for speed in [13.4, 15.0] {
        for (name, plant) in plants {
            let settings = LoopSettings {
                record_every: 25,
                ..LoopSettings::default()
            };
            let cl = closed_loop_with(law, speed, Profile::FrictionAware, 1.0, settings)?;
            let mc = MonteCarlo::new(cl, plant, SensorNoise::PAPER, 1)?;
            // Traces every 25th step: enough to see a lost-tracking stop (it lasts to the end).
            let results = mc.run(&indices, true)?;
            let mut e: Vec<f64> = results
                .iter()
                .map(|r| r.summary.max_lateral_error)
                .collect();
            e.sort_by(f64::total_cmp);
            let off = e.iter().filter(|&&x| x > 0.3).count();
            let timed_out = results.iter().filter(|r| r.summary.timed_out).count();
            let lost = results
                .iter()
                .filter(|r| {
                    r.trace.as_ref().is_some_and(|t| {
                        t.samples
                            .iter()
                            .any(|x| x.command.status.is_tracking_lost())
                    })
                })
                .count();
            let violated = results.iter().filter(|r| r.summary.violated).count();
            println!(
                "| {speed} | {name} | {off} / {trials} | {timed_out} | {lost} | {:.2} / {:.2} cm | {:.3} m | {violated} |",
                100.0 * percentile(&e, 0.5),
                100.0 * percentile(&e, 0.9),
                e.last().copied().unwrap_or(f64::NAN),
            );
        }
    }
    Ok(())
}

fn grid(law: &str) -> std::result::Result<(), Box<dyn std::error::Error>> {
    use rayon::prelude::*;
    let nominal = Vehicle::mkz();
    let oracle = std::env::var("ESTOP_ORACLE").is_ok();
    let mut tasks = Vec::new();
    for mu in [1.0, 0.8] {
        for speed in [13.4, 15.0, 18.0] {
            for profile in [Profile::Constant, Profile::FrictionAware] {
                let cl = closed_loop(law, speed, profile, mu)?;
                let loaded = cl.plan().friction.peak_axle_loaded;
                let peak = loaded.front.max(loaded.rear);
                if peak > 0.8 {
                    continue;
                }
                for lag in [0.0, 0.05, 0.1, 0.15, 0.2] {
                    for delay in [0.0, 0.02, 0.05] {
                        for stiffness in [
                            (0.0, 0.0),
                            (-2.0, 2.0),
                            (2.0, -2.0),
                            (-2.0, -2.0),
                            (2.0, 2.0),
                        ] {
                            tasks.push((mu, speed, profile, peak, lag, delay, stiffness));
                        }
                    }
                }
            }
        }
    }
    let results: Vec<std::result::Result<(f64, String), String>> = tasks
        .par_iter()
        .map(|&(mu, speed, profile, peak, lag, delay, (cf, cr))| {
            let mut cl = closed_loop(law, speed, profile, mu).map_err(|e| e.to_string())?;
            if oracle {
                cl = closed_loop_actuator(law, speed, profile, mu, lag, delay)
                    .map_err(|e| e.to_string())?;
            }
            let vehicle = Vehicle {
                c_af: nominal.c_af + cf * 12_000.0,
                c_ar: nominal.c_ar + cr * 18_500.0,
                ..nominal
            };
            let plant = PlantParameters {
                vehicle,
                mu,
                tire: TireModel::Fiala,
                steering: ActuatorSettings {
                    time_constant: lag,
                    rate_limit: nominal.max_steering_rate,
                    delay,
                },
                torque: ActuatorSettings::DBW_BRAKE,
                ..PlantParameters::default()
            };
            let s = cl
                .simulate(&plant, SensorNoise::PAPER, 0, None)
                .map_err(|e| e.to_string())?;
            Ok((
                s.max_lateral_error,
                format!(
                    "mu {mu} {speed} m/s {profile:?} (peak {peak:.2}) lag {lag} delay {delay} C_af {cf:+}σ C_ar {cr:+}σ: e1 {:.4} m, stop {:.2} m{}",
                    s.max_lateral_error,
                    s.stop_error,
                    if s.timed_out { ", NOT STOPPED" } else { "" }
                ),
            ))
        })
        .collect();
    let mut worst = Vec::new();
    for r in results {
        worst.push(r?);
    }
    worst.sort_by(|a, b| b.0.total_cmp(&a.0));
    let over = worst.iter().filter(|w| w.0 > 0.15).count();
    println!("{law}: {} runs, {over} above 0.15 m; worst:", worst.len());
    let shown: usize = std::env::var("ESTOP_GRID_SHOW")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(15);
    for (_, name) in worst.iter().take(shown) {
        println!("  {name}");
    }
    Ok(())
}

/// A closed loop whose controller assumes the steering actuator (`lag`, `delay`).
fn closed_loop_actuator(
    law: &str,
    speed: f64,
    profile: Profile,
    mu: f64,
    lag: f64,
    delay: f64,
) -> std::result::Result<ClosedLoop, Box<dyn std::error::Error>> {
    let vehicle = Vehicle::mkz();
    let waypoints = lane_change()?;
    let options = StopOptions {
        profile,
        mu,
        vehicle,
        ..StopOptions::default()
    };
    let plan = plan_stop(&waypoints, speed, &options)?;
    let schedule = schedule(law, &vehicle)?;
    let mut c = config(law, &vehicle, mu)?;
    c.steering_actuator.time_constant = lag;
    c.steering_actuator.delay = delay;
    Ok(ClosedLoop::from_parts(
        plan,
        vehicle,
        schedule,
        c,
        &waypoints,
        LoopSettings::default(),
    )?)
}

/// A fixed set of hard cases on one line (paper's noise, seed 0): for tuning.
fn tune(law: &str) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let v = Vehicle::mkz();
    let steering = |t: f64, d: f64| ActuatorSettings {
        time_constant: t,
        rate_limit: v.max_steering_rate,
        delay: d,
    };
    let plant = |tire, t, d, cf: f64, cr: f64| PlantParameters {
        vehicle: Vehicle {
            c_af: v.c_af + cf * 12_000.0,
            c_ar: v.c_ar + cr * 18_500.0,
            ..v
        },
        tire,
        steering: steering(t, d),
        torque: ActuatorSettings::DBW_BRAKE,
        ..PlantParameters::default()
    };
    let cases = [
        (
            "13c-dbwF",
            13.4,
            Profile::Constant,
            plant(TireModel::Fiala, 0.05, 0.02, 0.0, 0.0),
        ),
        (
            "15c-dbwF",
            15.0,
            Profile::Constant,
            plant(TireModel::Fiala, 0.05, 0.02, 0.0, 0.0),
        ),
        (
            "15c-F.15",
            15.0,
            Profile::Constant,
            plant(TireModel::Fiala, 0.15, 0.0, 0.0, 0.0),
        ),
        (
            "15f-F.2/.05",
            15.0,
            Profile::FrictionAware,
            plant(TireModel::Fiala, 0.2, 0.05, 0.0, 0.0),
        ),
        (
            "15c-F.2/.05",
            15.0,
            Profile::Constant,
            plant(TireModel::Fiala, 0.2, 0.05, 0.0, 0.0),
        ),
        (
            "15c-F0/0",
            15.0,
            Profile::Constant,
            plant(TireModel::Fiala, 0.0, 0.0, 0.0, 0.0),
        ),
        (
            "18f-dbwF",
            18.0,
            Profile::FrictionAware,
            plant(TireModel::Fiala, 0.05, 0.02, 0.0, 0.0),
        ),
        (
            "18f-F.2/.05",
            18.0,
            Profile::FrictionAware,
            plant(TireModel::Fiala, 0.2, 0.05, 0.0, 0.0),
        ),
        (
            "18f-F0/0",
            18.0,
            Profile::FrictionAware,
            plant(TireModel::Fiala, 0.0, 0.0, 0.0, 0.0),
        ),
        (
            "18f-us",
            18.0,
            Profile::FrictionAware,
            plant(TireModel::Fiala, 0.2, 0.05, -2.0, 2.0),
        ),
        (
            "18f-os",
            18.0,
            Profile::FrictionAware,
            plant(TireModel::Fiala, 0.2, 0.05, 2.0, -2.0),
        ),
        (
            "18c-dbwL",
            18.0,
            Profile::Constant,
            plant(TireModel::Linear, 0.05, 0.02, 0.0, 0.0),
        ),
        (
            "20f-dbwL",
            20.0,
            Profile::FrictionAware,
            plant(TireModel::Linear, 0.05, 0.02, 0.0, 0.0),
        ),
        (
            "20f-dbwF",
            20.0,
            Profile::FrictionAware,
            plant(TireModel::Fiala, 0.05, 0.02, 0.0, 0.0),
        ),
    ];
    let mut line = String::new();
    let mut worst: f64 = 0.0;
    for (name, speed, profile, p) in cases {
        let cl = closed_loop(law, speed, profile, 1.0)?;
        let mut trace = cl.trace_buffer();
        let s = cl.simulate(&p, SensorNoise::PAPER, 0, Some(&mut trace))?;
        let fallbacks = trace
            .samples
            .iter()
            .filter(|x| x.command.status.name() == "solver_fallback")
            .count();
        let lost = trace
            .samples
            .iter()
            .any(|x| x.command.status.is_tracking_lost());
        worst = worst.max(s.max_lateral_error);
        line += &format!(
            "{name} {:.3}{}{}  ",
            s.max_lateral_error,
            if lost { "!" } else { "" },
            if fallbacks > 0 {
                format!("*{fallbacks}")
            } else {
                String::new()
            }
        );
    }
    line += &format!("| worst {worst:.3}");
    println!("{line}");
    Ok(())
}

/// One run's time series every 50 ms: `trace <law> <speed> <constant|friction_aware> <linear|fiala> [lag] [delay]`.
fn trace(law: &str, args: &[String]) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let speed: f64 = args.first().map(|a| a.parse()).transpose()?.unwrap_or(15.0);
    let profile = match args.get(1).map(String::as_str) {
        Some("constant") => Profile::Constant,
        _ => Profile::FrictionAware,
    };
    let tire = match args.get(2).map(String::as_str) {
        Some("fiala") => TireModel::Fiala,
        _ => TireModel::Linear,
    };
    let mut plant = dbw(tire);
    if let Some(t) = args.get(3).map(|a| a.parse()).transpose()? {
        plant.steering.time_constant = t;
    }
    if let Some(d) = args.get(4).map(|a| a.parse()).transpose()? {
        plant.steering.delay = d;
    }
    if let Some(cf) = args.get(5).map(|a| a.parse::<f64>()).transpose()? {
        plant.vehicle.c_af += cf * 12_000.0;
    }
    if let Some(cr) = args.get(6).map(|a| a.parse::<f64>()).transpose()? {
        plant.vehicle.c_ar += cr * 18_500.0;
    }
    let cl = closed_loop(law, speed, profile, 1.0)?;
    let (s, t) = simulate(&cl, &plant)?;
    println!("t e1 e2 delta_cmd delta vx ref_speed brake util_f util_r status");
    for x in t.samples.iter().step_by(25) {
        println!(
            "{:.2} {:+.4} {:+.4} {:+.4} {:+.4} {:.2} {:.2} {:.0} {:.2} {:.2} {}",
            x.time,
            x.lateral_error,
            x.heading_error,
            x.command.steering_angle,
            x.state.steering_angle,
            x.state.vx,
            x.command.tracking.reference_speed,
            x.command.brake_torque,
            x.forces.front.utilization,
            x.forces.rear.utilization,
            x.command.status.name()
        );
    }
    println!("{s:?}");
    Ok(())
}

/// Time per MPC step (a solve at every step, 50 Hz along the plan, 0.2 m left of it).
fn timing(law: &str) -> std::result::Result<(), Box<dyn std::error::Error>> {
    use estop_core::control::{Controller, Measurement};
    use estop_core::planning::Point;
    let cl = closed_loop(law, 15.0, Profile::FrictionAware, 1.0)?;
    let vehicle = Vehicle::mkz();
    let trajectory = cl.plan().trajectory.clone();
    let mut controller = Controller::new(
        vehicle,
        GainSchedule::for_vehicle(&vehicle)?,
        trajectory.clone(),
        config(law, &vehicle, 1.0)?,
    )?;
    let n = (trajectory.end_time() / 0.02) as usize;
    let measurements: Vec<Measurement> = (0..n)
        .map(|k| {
            let s = trajectory.state(k as f64 * 0.02);
            Measurement {
                position: s.position + Point::new(0.0, 0.2),
                heading: s.velocity.y.atan2(s.velocity.x),
                yaw_rate: 0.0,
                speed: s.speed(),
                steering_angle: 0.0,
            }
        })
        .collect();
    let mut times = Vec::with_capacity(n);
    let mut fallbacks = 0;
    for (k, m) in measurements.iter().enumerate() {
        let start = std::time::Instant::now();
        let c = controller.step(k as f64 * 0.02, m);
        let us = start.elapsed().as_secs_f64() * 1e6;
        if us > 1000.0 {
            eprintln!("step {k}: {us:.0} µs");
        }
        times.push(us);
        if c.status.name() == "solver_fallback" {
            fallbacks += 1;
        }
    }
    times.sort_by(f64::total_cmp);
    let at = |q: f64| {
        times
            .get(((n as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!(
        "{law}: {n} steps at 50 Hz: median {:.1} µs, p90 {:.1} µs, max {:.1} µs; {fallbacks} solver fallbacks",
        at(0.5),
        at(0.9),
        at(1.0)
    );
    Ok(())
}

/// The gateway's loop: 50 Hz, 1 cm position noise and the paper's heading noise, the lane change
/// at 13.4 m/s on Fiala tyres with the DBW actuators and two slower steering systems (the runs
/// behind the gateway's LQR weights). `law` may also be `lqr_gateway`: the LQR with the
/// gateway's softer weights diag(0.3, 0, 1, 0.5).
fn gateway(law: &str) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let vehicle = Vehicle::mkz();
    let waypoints = lane_change()?;
    let noise = SensorNoise {
        position: 0.01,
        ..SensorNoise::PAPER
    };
    let settings = LoopSettings {
        control_rate: 50.0,
        ..LoopSettings::default()
    };
    let schedule = schedule(law, &vehicle)?;
    println!(
        "| {law} at 50 Hz | nominal DBW | lag 0.15 s + delay 0.04 s | lag 0.1 s + delay 0.06 s |"
    );
    println!("|---|---|---|---|");
    for profile in [Profile::Constant, Profile::FrictionAware] {
        let options = StopOptions {
            profile,
            vehicle,
            ..StopOptions::default()
        };
        let plan = plan_stop(&waypoints, 13.4, &options)?;
        let cl = ClosedLoop::from_parts(
            plan,
            vehicle,
            schedule.clone(),
            config(law, &vehicle, 1.0)?,
            &waypoints,
            settings,
        )?;
        let mut row = format!("| {profile:?} |");
        for (t, d) in [(0.05, 0.02), (0.15, 0.04), (0.1, 0.06)] {
            let mut plant = dbw(TireModel::Fiala);
            plant.steering.time_constant = t;
            plant.steering.delay = d;
            let mut worst: f64 = 0.0;
            let mut stopped = true;
            for seed in 0..5 {
                let s = cl.simulate(&plant, noise, seed, None)?;
                worst = worst.max(s.max_lateral_error);
                stopped &= !s.timed_out;
            }
            row += &format!(
                " {worst:.3} m{} |",
                if stopped { "" } else { " (not stopped)" }
            );
        }
        println!("{row}");
    }
    Ok(())
}

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mode = args.first().map_or("cases", String::as_str);
    let law = args.get(1).map_or("lqr", String::as_str);
    match mode {
        "cases" => cases(law),
        "mc" => {
            let trials = args.get(2).map(|a| a.parse()).transpose()?.unwrap_or(1000);
            let lag = args.get(3).map(|a| a.parse()).transpose()?;
            monte_carlo(law, trials, lag)
        }
        "grid" => grid(law),
        "tune" => tune(law),
        "timing" => timing(law),
        "gateway" => gateway(law),
        "table" => {
            let v = Vehicle::mkz();
            let start = std::time::Instant::now();
            for _ in 0..20 {
                let _ = estop_core::control::mpc::model::LateralTable::new(
                    &v,
                    &estop_core::control::SteeringActuatorModel::dbw(),
                    0.05,
                )?;
            }
            println!(
                "LateralTable::new: {:.2} ms",
                start.elapsed().as_secs_f64() * 1e3 / 20.0
            );
            Ok(())
        }
        "trace" => trace(law, args.get(2..).unwrap_or(&[])),
        other => Err(format!("unknown mode {other:?}").into()),
    }
}
