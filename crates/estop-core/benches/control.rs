//! Benchmarks of the control loop: one `Controller::step` on the canonical lane change (the
//! LQR at 500 Hz), one solve of the model-predictive law (a `Controller::step` at 50 Hz in
//! closed loop with the drive-by-wire plant), the CARE solve behind one LQR gain, a
//! gain-schedule lookup, and the full schedule build.

// Benchmark set-up only (fixed, valid inputs); never part of the shipped code.
#![allow(clippy::expect_used)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use estop_core::Vehicle;
use estop_core::control::{
    Controller, ControllerConfig, GainSchedule, Law, LqrWeights, Measurement, MpcTables, lqr_gain,
};
use estop_core::planning::{Point, Profile, StopOptions, Trajectory, plan_stop};
use estop_core::sim::{
    ActuatorSettings, Plant, PlantInput, PlantParameters, PlantState, TireModel,
};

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
    // One solve of the model-predictive law: the friction-aware lane change from 15 m/s tracked
    // at the gateway's 50 Hz on the drive-by-wire plant (Fiala tyres, the DBW actuators, brake
    // efficiency 0.85), so that every step is one warm-started solve on the states the law
    // itself produced. Only `Controller::step` is timed; the stop restarts at its end.
    let options = StopOptions {
        profile: Profile::FrictionAware,
        ..StopOptions::default()
    };
    let w = estop_core::scenario::lane_change(estop_core::scenario::LANE_CHANGE_WAYPOINTS)
        .expect("waypoints");
    let plan = plan_stop(&w, 15.0, &options).expect("plan");
    let config = ControllerConfig {
        law: Law::Mpc,
        ..ControllerConfig::default()
    };
    let tables = MpcTables::new(&config.mpc, &vehicle, &config.steering_actuator).expect("tables");
    let plant_parameters = PlantParameters {
        tire: TireModel::Fiala,
        steering: ActuatorSettings::dbw_steering(vehicle.max_steering_rate),
        torque: ActuatorSettings::DBW_BRAKE,
        ..PlantParameters::nominal(vehicle).with_brake_efficiency(0.85)
    };
    let start = PlantState::moving(w.first(), plan.heading, plan.speed);
    let fresh = || {
        let controller = Controller::with_mpc_tables(
            vehicle,
            schedule.clone(),
            plan.trajectory.clone(),
            config,
            &tables,
        )
        .expect("controller");
        let plant = Plant::new(plant_parameters, &start).expect("plant");
        (controller, plant, 0u64)
    };
    let mut run = fresh();
    c.bench_function(
        "MPC solve (friction-aware lane change, 15 m/s, DBW plant, 50 Hz)",
        |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let (controller, plant, k) = &mut run;
                    let state = *plant.state();
                    let t = *k as f64 * 0.02;
                    let m = Measurement {
                        position: state.position,
                        heading: state.heading,
                        yaw_rate: state.yaw_rate,
                        speed: state.vx,
                        steering_angle: state.steering_angle,
                    };
                    let timer = Instant::now();
                    let command = black_box(controller.step(black_box(t), black_box(&m)));
                    total += timer.elapsed();
                    *k += 1;
                    let moving = plant.step(0.02, &PlantInput::from(&command)).is_ok()
                        && !plant.is_stopped()
                        && state.vx > config.mpc.min_speed;
                    if !moving {
                        run = fresh();
                    }
                }
                total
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
