//! Cost of one plant step at 500 Hz: `cargo run --release -p estop-core --example plant_timing`.
//!
//! Simulates straight-line braking stops with a gentle steering input from 15 m/s, repeatedly,
//! and prints nanoseconds per `Plant::step` (with and without `Plant::forces`) and per sensor
//! measurement. A measurement, not a test: the numbers depend on the machine and its load.

use estop_core::planning::Point;
use estop_core::sim::{
    Plant, PlantInput, PlantParameters, PlantState, SensorNoise, Sensors, TireModel,
};
use std::hint::black_box;
use std::time::Instant;

const DT: f64 = 0.002;

fn run(params: PlantParameters, forces: bool, sensors: Option<&mut Sensors>) -> (usize, f64) {
    let mut steps = 0;
    let mut sink = 0.0;
    let start = Instant::now();
    let mut sensors = sensors;
    for _ in 0..200 {
        let Ok(mut plant) = Plant::new(params, &PlantState::moving(Point::zeros(), 0.0, 15.0))
        else {
            return (0, 0.0);
        };
        while !plant.is_stopped() {
            let t = plant.state().time;
            let input = PlantInput {
                steering_angle: 0.02 * (1.5 * t).sin(),
                wheel_torque: -2500.0,
            };
            if let Ok(s) = plant.step(DT, black_box(&input)) {
                sink += s.vx;
            }
            if forces {
                sink += plant.forces().front.utilization;
            }
            if let Some(s) = sensors.as_deref_mut() {
                sink += s.measure(plant.state()).heading;
            }
            steps += 1;
        }
    }
    black_box(sink);
    (steps, start.elapsed().as_secs_f64() * 1e9 / steps as f64)
}

fn main() {
    for tire in [TireModel::Linear, TireModel::Fiala] {
        let params = PlantParameters {
            tire,
            ..PlantParameters::default()
        };
        let (steps, step_ns) = run(params, false, None);
        let (_, forces_ns) = run(params, true, None);
        let Ok(mut sensors) = Sensors::seeded(SensorNoise::PAPER, 0, 0) else {
            return;
        };
        let (_, all_ns) = run(params, true, Some(&mut sensors));
        println!(
            "{:>6}: {steps} steps; step {step_ns:.0} ns, step + forces {forces_ns:.0} ns, \
             step + forces + sensors {all_ns:.0} ns",
            tire.name()
        );
    }
}
