//! Benchmarks of the control loop: one `Controller::step` on the canonical lane change (the
//! LQR at 500 Hz, the model-predictive law at 50 Hz with one QP solve per step), the CARE solve
//! behind one LQR gain, a gain-schedule lookup, and the full schedule build.

// Benchmark set-up only (fixed, valid inputs); never part of the shipped code.
#![allow(clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use estop_core::Vehicle;
use estop_core::control::{
    Controller, ControllerConfig, GainSchedule, Law, LqrWeights, Measurement, lqr_gain,
};
use estop_core::planning::{Point, StopOptions, Trajectory, plan_stop};

fn lane_change() -> Trajectory {
    let w = estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)
        .expect("waypoints");
    plan_stop(&w, 15.0, &StopOptions::default())
        .expect("plan")
        .trajectory
}

fn bench(c: &mut Criterion) {
    let vehicle = Vehicle::mkz();
    let trajectory = lane_change();
    let schedule = GainSchedule::mkz().expect("schedule");
    let mut controller = Controller::new(
        vehicle,
        schedule.clone(),
        trajectory.clone(),
        ControllerConfig::default(),
    )
    .expect("controller");
    // Step along the plan, 0.2 m left of it, at 500 Hz; wrap around before the end.
    let mut k: u64 = 0;
    c.bench_function("Controller::step (lane change, 500 Hz)", |b| {
        b.iter(|| {
            let t = (k % 4000) as f64 * 0.002;
            if k.is_multiple_of(4000) {
                controller.replace_trajectory(trajectory.clone());
            }
            k += 1;
            let s = trajectory.state(t);
            let m = Measurement {
                position: s.position + Point::new(0.0, 0.2),
                heading: s.velocity.y.atan2(s.velocity.x),
                yaw_rate: 0.0,
                speed: s.speed(),
                steering_angle: 0.0,
            };
            black_box(controller.step(black_box(t), black_box(&m)))
        })
    });
    // The model-predictive law at the gateway's 50 Hz: every step is one warm-started QP solve.
    let mut mpc = Controller::new(
        vehicle,
        schedule.clone(),
        trajectory.clone(),
        ControllerConfig {
            law: Law::Mpc,
            ..ControllerConfig::default()
        },
    )
    .expect("controller");
    let steps = (trajectory.end_time() / 0.02) as u64;
    let mut k: u64 = 0;
    c.bench_function(
        "Controller::step MPC (lane change, 50 Hz, one solve)",
        |b| {
            b.iter(|| {
                if k.is_multiple_of(steps) {
                    mpc.replace_trajectory(trajectory.clone());
                }
                let t = (k % steps) as f64 * 0.02;
                k += 1;
                let s = trajectory.state(t);
                let m = Measurement {
                    position: s.position + Point::new(0.0, 0.2),
                    heading: s.velocity.y.atan2(s.velocity.x),
                    yaw_rate: 0.0,
                    speed: s.speed(),
                    steering_angle: 0.0,
                };
                black_box(mpc.step(black_box(t), black_box(&m)))
            })
        },
    );
    let weights = LqrWeights::mkz();
    c.bench_function("CARE solve / lqr_gain at 15 m/s", |b| {
        b.iter(|| lqr_gain(black_box(&vehicle), black_box(15.0), black_box(&weights)))
    });
    c.bench_function("GainSchedule::gain", |b| {
        b.iter(|| schedule.gain(black_box(12.345)))
    });
    c.bench_function("GainSchedule::mkz (24 speeds)", |b| {
        b.iter(GainSchedule::mkz)
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
