//! One trial of the realistic gateway-loop campaign, traced (development):
//! `cargo run --release -p estop-gateway-loop --example gateway_trial -- TRIAL SPEED [law] [profile]`

mod common;

use estop_core::scenario::{LANE_CHANGE_WAYPOINTS, lane_change};
use estop_core::sim::{LoopSettings, Sensors, Stream, Trace, trial_rng};
use estop_gateway_loop::{GatewayLoop, GatewayLoopSettings, Journal, JournalEntry};
use estop_supervisor::supervisor::Settings;
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let trial: u64 = args.get(1).map_or(Ok(2), |s| s.parse())?;
    let speed: f64 = args.get(2).map_or(Ok(13.4), |s| s.parse())?;
    let settings = common::with_law_and_profile(Settings::default(), &args)?;
    let w = lane_change(LANE_CHANGE_WAYPOINTS)?;
    let g = GatewayLoop::new(
        settings,
        GatewayLoopSettings::default(),
        &w,
        speed,
        LoopSettings::default(),
    )?;
    let mc = common::realistic_campaign(Arc::new(g.clone()))?;
    let draw = mc.draw(trial)?;
    println!("draw: {:?}", draw);
    let mut sensors = Sensors::new(draw.noise, trial_rng(1, trial, Stream::Sensors))?;
    let mut trace = Trace::default();
    let mut journal = Journal::default();
    let r = g.run(&draw, &mut sensors, Some(&mut trace), Some(&mut journal))?;
    println!("{:?}", r);
    let mut last = -1.0;
    for s in &trace.samples {
        if s.time - last >= 0.1 {
            last = s.time;
            println!(
                "t {:6.2} x {:6.2} y {:6.2} e1 {:7.3} e2 {:6.3} v {:5.2} delta {:6.3} cmd {:6.3} brake {:6.0} ref t {:5.2} e1c {:6.3} {:?}",
                s.time,
                s.state.position.x,
                s.state.position.y,
                s.lateral_error,
                s.heading_error,
                s.state.vx,
                s.state.steering_angle,
                s.command.steering_angle,
                s.command.brake_torque,
                s.command.tracking.reference_time,
                s.command.tracking.e1,
                s.command.status
            );
        }
    }
    let plans = journal
        .entries
        .iter()
        .filter(|e| matches!(e, JournalEntry::Plan { .. }))
        .count();
    println!("plans delivered {plans}");
    Ok(())
}
