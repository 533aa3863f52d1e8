//! Exactly one stop plan and N control steps, for instruction counting (callgrind on x86-64,
//! qemu on aarch64): `one_plan_one_step MODE [N]` with MODE
//!
//! * `setup`: the 30 waypoints only (the process's fixed cost);
//! * `plan`: one friction-aware `plan_stop` of the 30-waypoint lane change from 15 m/s;
//! * `measurements N`: the plan, the nominal gain schedule, a controller and N measurements
//!   along the plan (0.2 m left of it, 500 Hz), without stepping;
//! * `steps N`: the same, then N `Controller::step` calls on those measurements;
//! * `mpc_measurements N`, `mpc_steps N`: the same with the model-predictive law at 50 Hz (N
//!   measurements 20 ms apart; each step is one warm-started QP solve);
//! * `timing N`: the knot times of the N-waypoint lane change (constant deceleration);
//! * `min_jerk N`: the same, then one banded eq. (13) solve (both axes).
//!
//! plan − setup is one plan; (steps − measurements) / N is one control step (and
//! (mpc_steps − mpc_measurements) / N one MPC step); min_jerk − timing
//! is one eq. (13) solve of N waypoints. Prints a checksum
//! so that nothing is optimised away.

use std::hint::black_box;

use estop_core::control::{Controller, ControllerConfig, GainSchedule, Law, Measurement};
use estop_core::planning::{
    BoundaryConditions, Point, Profile, Solver, StopOptions, StopPlan, Waypoints, arrival_times,
    constant_acceleration, min_jerk_with, plan_stop,
};

/// The paper's lane change resampled to `n` waypoints over the same 70 m.
fn lane_change(n: usize) -> Result<Waypoints, estop_core::Error> {
    estop_core::scenario::lane_change(n)
}

fn plan(waypoints: &Waypoints) -> Result<StopPlan, estop_core::Error> {
    let options = StopOptions {
        profile: Profile::FrictionAware,
        ..StopOptions::default()
    };
    plan_stop(black_box(waypoints), black_box(15.0), &options)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mode = args.next().unwrap_or_else(|| "plan".into());
    let n: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(1000);
    let waypoints = lane_change(30)?;
    let mut checksum = waypoints.last().x;
    match mode.as_str() {
        "setup" => {}
        "timing" | "min_jerk" => {
            let w = lane_change(n)?;
            let a = constant_acceleration(15.0, w.length(), 0.0)?;
            let t = arrival_times(&w, 15.0, a)?;
            checksum += t.len() as f64;
            if mode == "min_jerk" {
                let bc = BoundaryConditions::stop(15.0, 0.0, 0.0);
                let tr = min_jerk_with(black_box(&w), black_box(&t), &bc, Solver::Banded)?;
                checksum += tr.end_time();
            }
        }
        "plan" => checksum += plan(&waypoints)?.trajectory.end_time(),
        "measurements" | "steps" | "mpc_measurements" | "mpc_steps" => {
            let p = plan(&waypoints)?;
            let vehicle = StopOptions::default().vehicle;
            let mpc = mode.starts_with("mpc");
            let (law, period) = if mpc {
                (Law::Mpc, 0.02)
            } else {
                (Law::Lqr, 0.002)
            };
            let mut controller = Controller::new(
                vehicle,
                GainSchedule::for_vehicle(&vehicle)?,
                p.trajectory.clone(),
                ControllerConfig {
                    law,
                    ..ControllerConfig::for_vehicle(&vehicle)
                },
            )?;
            let measurements: Vec<Measurement> = (0..n)
                .map(|k| {
                    let s = p.trajectory.state(k as f64 * period);
                    Measurement {
                        position: s.position + Point::new(0.0, 0.2),
                        heading: s.velocity.y.atan2(s.velocity.x),
                        yaw_rate: 0.0,
                        speed: s.speed(),
                        steering_angle: 0.0,
                    }
                })
                .collect();
            checksum += black_box(&measurements).len() as f64;
            if mode.ends_with("steps") {
                for (k, m) in measurements.iter().enumerate() {
                    let c = controller.step(black_box(k as f64 * period), black_box(m));
                    checksum += c.steering_angle + c.wheel_torque;
                }
            }
        }
        other => return Err(format!("unknown mode {other}").into()),
    }
    println!("{mode} {n}: checksum {checksum}");
    Ok(())
}
