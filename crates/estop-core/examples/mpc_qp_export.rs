//! One stage QP of the model-predictive law, written out for the peer solvers
//! (`bench/peers_mpc.py`): `cargo run --release -p estop-core --example mpc_qp_export [time]
//! [speed]`.
//!
//! Tracks the friction-aware lane change from `speed` (default 15 m/s) at 50 Hz on the
//! drive-by-wire plant (Fiala tyres, the DBW actuators, brake efficiency 0.85) up to `time`
//! (default 1.0 s, in the lane change) and prints, as JSON, the QP the law solved then (every
//! stage's data in the QP's scaled variables, x₀) with its solution, and the time of estop's
//! own solve of that QP: cold (zero iterates, the settings' ρ, what the peers are given) and as
//! it ran in the loop (warm). A measurement, not a test.

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::Instant;

use estop_core::Vehicle;
use estop_core::control::mpc::stage_qp::{SolveOutcome, StageQp};
use estop_core::control::{Controller, ControllerConfig, GainSchedule, Law, Measurement};
use estop_core::planning::{Profile, StopOptions, plan_stop};
use estop_core::sim::{
    ActuatorSettings, Plant, PlantInput, PlantParameters, PlantState, TireModel,
};
use nalgebra::{Dim, Matrix, RawStorage};

/// A number as JSON (Python's `json` reads `Infinity`).
fn number(v: f64) -> String {
    if v.is_finite() {
        format!("{v:e}")
    } else if v > 0.0 {
        "Infinity".into()
    } else {
        "-Infinity".into()
    }
}

/// A matrix as nested rows.
fn matrix<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(m: &Matrix<f64, R, C, S>) -> String {
    let rows: Vec<String> = m
        .row_iter()
        .map(|r| {
            let v: Vec<String> = r.iter().map(|&x| number(x)).collect();
            format!("[{}]", v.join(","))
        })
        .collect();
    format!("[{}]", rows.join(","))
}

/// A vector as a list.
fn vector<R: Dim, S: RawStorage<f64, R>>(v: &Matrix<f64, R, nalgebra::U1, S>) -> String {
    let v: Vec<String> = v.iter().map(|&x| number(x)).collect();
    format!("[{}]", v.join(","))
}

/// Median seconds of `f` over `samples` samples of `calls` calls each.
fn median_time(samples: usize, calls: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..samples)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..calls {
                f();
            }
            start.elapsed().as_secs_f64() / calls as f64
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times.get(samples / 2).copied().unwrap_or(f64::NAN)
}

fn iterations(outcome: SolveOutcome) -> Result<usize, String> {
    match outcome {
        SolveOutcome::Solved { iterations } => Ok(iterations),
        other => Err(format!("estop's solve failed: {other:?}")),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let at: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(1.0);
    let speed: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(15.0);
    let vehicle = Vehicle::mkz();
    let options = StopOptions {
        profile: Profile::FrictionAware,
        ..StopOptions::default()
    };
    let w = estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)?;
    let plan = plan_stop(&w, speed, &options)?;
    let config = ControllerConfig {
        law: Law::Mpc,
        ..ControllerConfig::default()
    };
    let mut controller = Controller::new(
        vehicle,
        GainSchedule::mkz()?,
        plan.trajectory.clone(),
        config,
    )?;
    let parameters = PlantParameters {
        tire: TireModel::Fiala,
        steering: ActuatorSettings::dbw_steering(vehicle.max_steering_rate),
        torque: ActuatorSettings::DBW_BRAKE,
        ..PlantParameters::nominal(vehicle).with_brake_efficiency(0.85)
    };
    let mut plant = Plant::new(
        parameters,
        &PlantState::moving(w.first(), plan.heading, plan.speed),
    )?;
    let steps = (at / 0.02).round() as usize;
    // Up to the step before `at`, then the step at `at`, timed below from the same state.
    let mut measurement = None;
    for k in 0..=steps {
        let s = *plant.state();
        let m = Measurement {
            position: s.position,
            heading: s.heading,
            yaw_rate: s.yaw_rate,
            speed: s.vx,
            steering_angle: s.steering_angle,
        };
        if k == steps {
            measurement = Some((k as f64 * 0.02, m));
            break;
        }
        let command = controller.step(k as f64 * 0.02, &m);
        plant.step(0.02, &PlantInput::from(&command))?;
    }
    let (t, m) = measurement.ok_or("no step")?;
    // The step at `at` as it ran in the loop (warm), timed on copies of the controller.
    let warm = median_time(15, 50, || {
        let mut c = controller.clone();
        black_box(c.step(black_box(t), black_box(&m)));
    });
    let copy = median_time(15, 50, || {
        black_box(controller.clone());
    });
    controller.step(t, &m);
    let mpc = controller.mpc().ok_or("no model-predictive law")?;
    let in_loop = controller
        .mpc_in_force()
        .ok_or("the solve at `time` failed")?
        .iterations;
    let solved: StageQp<8, 2, 7> = mpc.qp().clone();
    let settings = mpc.settings().admm;
    // Cold: zero iterates from x₀, the settings' ρ.
    let cold_start = || {
        let mut qp = solved.clone();
        for (k, s) in qp.stages.iter_mut().enumerate() {
            if k > 0 {
                s.x.fill(0.0);
            }
            s.u.fill(0.0);
            s.z.fill(0.0);
            s.y.fill(0.0);
        }
        qp.keep_rho(false);
        qp
    };
    let cold_iterations = iterations(cold_start().solve(&settings))?;
    let cold = median_time(15, 20, || {
        let mut qp = cold_start();
        black_box(qp.solve(&settings));
    });
    let clone = median_time(15, 20, || {
        black_box(cold_start());
    });
    let mut out = String::new();
    write!(
        out,
        "{{\"time\":{t},\"speed\":{speed},\"horizon\":{},\"stage_length\":{},",
        solved.horizon(),
        mpc.settings().stage_length
    )?;
    write!(
        out,
        "\"admm\":{{\"rho\":{},\"sigma\":{},\"alpha\":{},\"eps_abs\":{},\"eps_rel\":{},\"max_iterations\":{}}},",
        settings.rho,
        settings.sigma,
        settings.alpha,
        settings.eps_abs,
        settings.eps_rel,
        settings.max_iterations
    )?;
    write!(
        out,
        "\"estop\":{{\"objective\":{},\"warm_iterations\":{in_loop},\"warm_step_s\":{},\"cold_iterations\":{cold_iterations},\"cold_solve_s\":{}}},",
        number(solved.objective()),
        number((warm - copy).max(0.0)),
        number((cold - clone).max(0.0)),
    )?;
    out.push_str("\"stages\":[");
    for (k, s) in solved.stages.iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        write!(
            out,
            "{{\"a\":{},\"b\":{},\"c\":{},\"q\":{},\"q_lin\":{},\"r\":{},\"r_lin\":{},\"gx\":{},\"gu\":{},\"lo\":{},\"hi\":{},\"soft\":{},\"x\":{},\"u\":{}}}",
            matrix(&s.a),
            matrix(&s.b),
            vector(&s.c),
            matrix(&s.q),
            vector(&s.q_lin),
            matrix(&s.r),
            vector(&s.r_lin),
            matrix(&s.gx),
            matrix(&s.gu),
            vector(&s.lo),
            vector(&s.hi),
            vector(&s.soft),
            vector(&s.x),
            vector(&s.u),
        )?;
    }
    out.push_str("]}");
    println!("{out}");
    Ok(())
}
