use proptest::prelude::*;

use super::*;
use crate::planning::Profile;
use crate::sim::ActuatorSettings;

/// The paper's single lane change (`estop.scenarios.lane_change()`).
pub(crate) fn lane_change() -> Waypoints {
    crate::scenario::lane_change(crate::scenario::LANE_CHANGE_WAYPOINTS).unwrap()
}

/// The paper's section 4 set-up: its design vehicle (brake efficiency 1.0) in the controller
/// and, for the nominal runs, in the plant.
fn closed_loop(speed: f64, profile: Profile) -> ClosedLoop {
    let options = StopOptions {
        profile,
        vehicle: Vehicle::paper(),
        ..StopOptions::default()
    };
    ClosedLoop::new(&lane_change(), speed, &options, LoopSettings::default()).unwrap()
}

fn exact(speed: f64, profile: Profile) -> (Summary, Trace) {
    let cl = closed_loop(speed, profile);
    let mut trace = cl.trace_buffer();
    let s = cl
        .simulate(
            &PlantParameters::nominal(Vehicle::paper()),
            SensorNoise::NONE,
            0,
            Some(&mut trace),
        )
        .unwrap();
    (s, trace)
}

#[test]
fn lane_change_at_15_m_s_exact_and_noiseless() {
    let (s, trace) = exact(15.0, Profile::Constant);
    eprintln!("15 m/s constant, exact, no noise: {s:?}");
    assert!(!s.timed_out && s.fallbacks == 0);
    assert!(
        s.max_lateral_error <= 0.02,
        "peak |e1| = {}",
        s.max_lateral_error
    );
    assert!(s.stop_error <= 0.5, "stop error {}", s.stop_error);
    assert!(!s.violated);
    // The trace holds every step plus the state at rest, and its stop time is the plant's.
    assert_eq!(trace.samples.len(), s.steps + 1);
    let last = trace.samples.last().unwrap();
    assert!(last.state.stopped && last.time == s.stop_time);
    assert!(
        s.stop_time > 0.0
            && s.stop_time < closed_loop(15.0, Profile::Constant).max_steps() as f64 / 500.0
    );
    // With exact measurements the true errors are the controller's.
    for x in &trace.samples[..trace.samples.len() - 1] {
        assert!((x.lateral_error - x.command.tracking.e1).abs() < 1e-12);
    }
    // The summary is the maximum over the samples.
    let peak = trace
        .samples
        .iter()
        .map(|x| x.lateral_error.abs())
        .fold(0.0, f64::max);
    assert_eq!(peak, s.max_lateral_error);
    let front = trace
        .samples
        .iter()
        .map(|x| x.forces.front.utilization)
        .fold(0.0, f64::max);
    assert_eq!(front, s.max_front_utilization);
    // Samples are a control period apart and recorded before each step.
    let dt = trace.samples[1].time - trace.samples[0].time;
    assert!((dt - 0.002).abs() < 1e-12);
    assert_eq!(trace.samples[0].state.vx, 15.0);
}

#[test]
fn friction_aware_profile_keeps_the_front_tyres_inside_at_20_m_s() {
    let (constant, _) = exact(20.0, Profile::Constant);
    let (aware, _) = exact(20.0, Profile::FrictionAware);
    eprintln!("20 m/s constant: {constant:?}\n20 m/s friction-aware: {aware:?}");
    assert!(constant.max_front_utilization > 1.0 && constant.violated);
    // The paper's Figures 10-11 show the front axle; the plan balances both axles under the
    // 70/30 brake split and load transfer, so the rear stays inside too.
    assert!(aware.max_front_utilization < 1.0);
    assert!(aware.max_rear_utilization < 1.0 && !aware.violated);
    assert!(aware.stop_error <= 0.5 && aware.fallbacks == 0);
}

#[test]
fn utilization_is_eq_20_of_the_recorded_forces() {
    let (_, trace) = exact(20.0, Profile::FrictionAware);
    for x in trace.samples.iter().step_by(97) {
        for a in [x.forces.front, x.forces.rear] {
            let u = (a.fx.hypot(a.fy)) / a.fz;
            assert!((u - a.utilization).abs() < 1e-12 * u.max(1.0));
        }
    }
}

#[test]
fn decimation_records_every_nth_step_and_the_end() {
    let options = StopOptions::default();
    let settings = LoopSettings {
        record_every: 7,
        ..LoopSettings::default()
    };
    let cl = ClosedLoop::new(&lane_change(), 10.0, &options, settings).unwrap();
    let mut trace = cl.trace_buffer();
    let capacity = trace.samples.capacity();
    let s = cl
        .simulate(
            &PlantParameters::default(),
            SensorNoise::PAPER,
            5,
            Some(&mut trace),
        )
        .unwrap();
    assert_eq!(trace.samples.len(), s.steps.div_ceil(7) + 1);
    // The pre-sized buffer was large enough: no reallocation.
    assert_eq!(trace.samples.capacity(), capacity);
    assert!((trace.samples[1].time - 7.0 * 0.002).abs() < 1e-12);
    // Recording does not change the run.
    let plain = cl
        .simulate(&PlantParameters::default(), SensorNoise::PAPER, 5, None)
        .unwrap();
    assert_eq!(plain, s);
}

#[test]
fn a_plant_that_cannot_stop_in_time_is_a_flagged_timeout() {
    let options = StopOptions::default();
    let settings = LoopSettings {
        timeout: 1.0,
        ..LoopSettings::default()
    };
    let cl = ClosedLoop::new(&lane_change(), 15.0, &options, settings).unwrap();
    let weak = PlantParameters::default().with_brake_efficiency(0.05);
    let s = cl.simulate(&weak, SensorNoise::NONE, 0, None).unwrap();
    assert!(s.timed_out);
    assert_eq!(s.steps, cl.max_steps());
    assert!((s.stop_time - cl.max_steps() as f64 * 0.002).abs() < 1e-9);
    assert!(s.stop_error > 1.0);
}

#[test]
fn actuator_lag_is_visible_but_tracked() {
    let cl = closed_loop(15.0, Profile::Constant);
    let v = crate::vehicle::Vehicle::mkz();
    let lagged = PlantParameters {
        steering: ActuatorSettings::dbw_steering(v.max_steering_rate),
        ..PlantParameters::default()
    };
    // Largest gap between the road-wheel angle and the command acting on it (the previous
    // period's command).
    let lag = |plant: &PlantParameters| {
        let mut trace = cl.trace_buffer();
        let s = cl
            .simulate(plant, SensorNoise::NONE, 0, Some(&mut trace))
            .unwrap();
        let gap = trace
            .samples
            .windows(2)
            .map(|w| (w[1].state.steering_angle - w[0].command.steering_angle).abs())
            .fold(0.0, f64::max);
        (s, gap)
    };
    let (ideal, ideal_gap) = lag(&PlantParameters::default());
    let (s, gap) = lag(&lagged);
    eprintln!("15 m/s ideal: {ideal:?}\n  with the DBW steering estimate: {s:?}");
    eprintln!("steering gap: ideal {ideal_gap}, DBW {gap}");
    assert!(ideal_gap < 1e-12);
    assert!(gap > 1e-3);
    assert!(!s.timed_out && s.stop_error <= 0.5 && s.max_lateral_error <= 0.05);
}

#[test]
fn bad_settings_are_named() {
    let options = StopOptions::default();
    for (settings, name) in [
        (
            LoopSettings {
                control_rate: f64::NAN,
                ..LoopSettings::default()
            },
            "control_rate",
        ),
        (
            LoopSettings {
                control_rate: 1.0,
                ..LoopSettings::default()
            },
            "control_rate",
        ),
        (
            LoopSettings {
                timeout: -1.0,
                ..LoopSettings::default()
            },
            "timeout",
        ),
        (
            LoopSettings {
                record_every: 0,
                ..LoopSettings::default()
            },
            "record_every",
        ),
    ] {
        let err = ClosedLoop::new(&lane_change(), 15.0, &options, settings).unwrap_err();
        assert_eq!(err.argument(), Some(name));
    }
    let err = ClosedLoop::new(&lane_change(), -1.0, &options, LoopSettings::default()).unwrap_err();
    assert_eq!(err.argument(), Some("speed"));
    let cl = closed_loop(10.0, Profile::Constant);
    let bad = PlantParameters {
        mu: 0.0,
        ..PlantParameters::default()
    };
    let err = cl.simulate(&bad, SensorNoise::NONE, 0, None).unwrap_err();
    assert_eq!(err.argument(), Some("mu"));
}

proptest! {
    #![proptest_config(estop_test_support::config(6))]

    /// Any trigger speed of the paper's range stops near the path end, tracking closely, with no
    /// fallback, whatever the noise seed, on the paper's design vehicle (brake efficiency 1.0:
    /// with 0.85 the brakes reach 4.45 m/s², and above about 19.5 m/s the friction-aware plan
    /// reaches the turn too fast for the front axle's circle).
    #[test]
    fn any_speed_stops_at_the_end(speed in 5.0f64..20.0, seed in 0u64..1000) {
        let options = StopOptions {
            profile: Profile::FrictionAware,
            vehicle: Vehicle::paper(),
            ..StopOptions::default()
        };
        let cl = ClosedLoop::new(&lane_change(), speed, &options, LoopSettings::default()).unwrap();
        let plant = PlantParameters::nominal(Vehicle::paper());
        let s = cl.simulate(&plant, SensorNoise::PAPER, seed, None).unwrap();
        prop_assert!(!s.timed_out && s.fallbacks == 0, "{:?}", s);
        prop_assert!(s.stop_error <= 0.5, "{:?}", s);
        prop_assert!(s.max_lateral_error <= 0.05, "{:?}", s);
        prop_assert!(s.max_front_utilization < 1.0, "{:?}", s);
    }
}

#[test]
fn the_friction_estimate_is_recorded_and_a_replan_follows_it_when_asked() {
    // The drive-by-wire plant on a road of μ 0.3 at 15 m/s, the stop planned for μ 1 (friction-aware,
    // MKZ): the hard braking shows the road within the first second, the trace carries the
    // interval, and with replanning on the stop plans again for the bound (off by default).
    let vehicle = Vehicle::mkz();
    let options = StopOptions {
        profile: Profile::FrictionAware,
        vehicle,
        ..StopOptions::default()
    };
    let plant = PlantParameters {
        mu: 0.3,
        ..PlantParameters::dbw(vehicle)
    };
    let run = |replan: FrictionReplan| {
        let settings = LoopSettings {
            friction_replan: replan,
            ..LoopSettings::default()
        };
        let cl = ClosedLoop::new(&lane_change(), 15.0, &options, settings).unwrap();
        let mut trace = cl.trace_buffer();
        let s = cl
            .simulate(&plant, SensorNoise::PAPER, 3, Some(&mut trace))
            .unwrap();
        (s, trace)
    };
    let (once, trace) = run(FrictionReplan::DEFAULT);
    assert_eq!(once.replans, 0);
    let bounded = trace
        .samples
        .iter()
        .find(|x| x.friction.upper.is_some())
        .expect("an upper bound");
    assert!(bounded.time < 1.0, "first bounded at {}", bounded.time);
    for x in &trace.samples {
        assert!(x.friction.lower <= 0.3 * 1.02, "{:?}", x.friction);
        assert!(
            x.friction.upper.is_none_or(|u| u >= 0.3 - 0.01),
            "{:?}",
            x.friction
        );
    }
    let (replanned, _) = run(FrictionReplan::ON);
    assert!(replanned.replans >= 1, "{replanned:?}");
    assert!(!replanned.timed_out);
    // Replanning changes the stop; planning once is the loop as it was.
    assert_ne!(replanned.stop_time, once.stop_time);
}
