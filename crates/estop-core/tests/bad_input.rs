//! Bad input at every public Rust entry point of estop-core: NaN, ±inf, empty, duplicate,
//! non-monotone, absurd and huge inputs give an `Error` naming the argument, never a panic.
//! The controller, which must always answer, gives a finite safe command instead.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use estop_core::control::{
    Controller, ControllerConfig, GainSchedule, LqrWeights, Measurement, lqr_gain,
};
use estop_core::planning::{
    BoundaryConditions, Point, StopOptions, Waypoints, arrival_times, constant_acceleration,
    cubic_spline, min_jerk, plan_stop,
};
use estop_core::sim::{ClosedLoop, LoopSettings, MonteCarlo, PlantParameters, SensorNoise};
use estop_core::{Error, Result, Vehicle};
use nalgebra::Matrix4;

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;
/// Finite but absurd (beyond any physical input; see `estop_core::error::MAX_MAGNITUDE`).
const HUGE: f64 = 1e300;

/// The error of `r`, which must name `argument`.
#[track_caller]
fn names<T: std::fmt::Debug>(r: Result<T>, argument: &str) {
    match r {
        Err(e @ Error::InvalidArgument { .. }) => {
            assert_eq!(e.argument(), Some(argument), "{e}");
            assert!(e.to_string().contains(&format!("`{argument}`")), "{e}");
        }
        other => panic!("expected an error naming `{argument}`, got {other:?}"),
    }
}

fn lane() -> Waypoints {
    let xy: Vec<[f64; 2]> = (0..15)
        .map(|i| {
            let x = 5.0 * f64::from(i);
            [x, 4.0 * (x / 70.0).clamp(0.0, 1.0)]
        })
        .collect();
    Waypoints::from_xy(&xy).unwrap()
}

fn points(xy: &[[f64; 2]]) -> Vec<Point> {
    xy.iter().map(|&[x, y]| Point::new(x, y)).collect()
}

#[test]
fn waypoints_reject_non_finite_empty_duplicate_and_absurd_points() {
    for xy in [
        vec![],
        vec![[0.0, 0.0]],
        vec![[0.0, 0.0], [NAN, 1.0]],
        vec![[0.0, 0.0], [1.0, INF]],
        vec![[0.0, 0.0], [0.0, 0.0]],
        vec![[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
        vec![[0.0, 0.0], [HUGE, 0.0]],
        vec![[0.0, 0.0]; 50],
    ] {
        names(Waypoints::from_xy(&xy), "waypoints");
        names(Waypoints::new(points(&xy)), "waypoints");
    }
}

#[test]
fn a_million_waypoints_is_a_clear_error_at_once() {
    let xy: Vec<[f64; 2]> = (0..1_000_000).map(|i| [f64::from(i), 0.0]).collect();
    let start = std::time::Instant::now();
    names(Waypoints::from_xy(&xy), "waypoints");
    names(
        Waypoints::new_dropping_duplicates(points(&xy)).map(|(w, _)| w),
        "waypoints",
    );
    // Rejected on its length before any per-point work (a bound far above any run's noise).
    assert!(start.elapsed().as_secs() < 10);
}

#[test]
fn plan_stop_names_every_bad_argument() {
    let w = lane();
    let ok = StopOptions::default();
    // 1e-112 m/s: positive and finite, but the stop would take 1e114 s (found by hypothesis at
    // the Python boundary, where the error named the internal `knot_times`).
    for speed in [
        NAN,
        INF,
        -INF,
        0.0,
        -1.0,
        HUGE,
        3.728_504_007_281_644_3e-112,
        1e-5,
    ] {
        names(plan_stop(&w, speed, &ok), "speed");
    }
    let fa = StopOptions {
        profile: estop_core::planning::Profile::FrictionAware,
        ..ok
    };
    names(plan_stop(&w, 1e-9, &fa), "speed");
    for heading in [NAN, INF, HUGE] {
        let o = StopOptions {
            heading: Some(heading),
            ..ok
        };
        names(plan_stop(&w, 15.0, &o), "heading");
    }
    for a in [NAN, -INF, HUGE] {
        let o = StopOptions {
            start_acceleration: a,
            ..ok
        };
        // Named as the Python keyword.
        names(plan_stop(&w, 15.0, &o), "acceleration");
    }
    for mu in [NAN, INF, 0.0, -0.5, 3.0] {
        let o = StopOptions { mu, ..ok };
        names(plan_stop(&w, 15.0, &o), "mu");
    }
    let o = StopOptions {
        vehicle: Vehicle {
            m: NAN,
            ..Vehicle::mkz()
        },
        ..ok
    };
    names(plan_stop(&w, 15.0, &o), "m");
}

#[test]
fn min_jerk_and_the_cubic_spline_name_bad_knot_times() {
    let w = lane();
    let n = w.len();
    let good: Vec<f64> = (0..n).map(|i| 0.4 * i as f64).collect();
    let bc = BoundaryConditions::stop(15.0, 0.0, 0.0);
    assert!(min_jerk(&w, &good, &bc).is_ok());
    let mut bad_sets = vec![vec![], good[..n - 1].to_vec(), vec![0.0; n]];
    for (i, v) in [(3, NAN), (5, INF), (2, -1.0), (n - 1, HUGE)] {
        let mut t = good.clone();
        t[i] = v;
        bad_sets.push(t);
    }
    let mut reversed = good.clone();
    reversed.reverse();
    bad_sets.push(reversed);
    for t in &bad_sets {
        names(min_jerk(&w, t, &bc), "knot_times");
        names(cubic_spline(&w, t), "knot_times");
    }
    let bad_bc = BoundaryConditions {
        start_velocity: Point::new(NAN, 0.0),
        ..bc
    };
    let e = min_jerk(&w, &good, &bad_bc).unwrap_err();
    assert!(e.argument().is_some(), "{e}");
}

#[test]
fn timing_names_bad_speeds_distances_and_accelerations() {
    names(constant_acceleration(NAN, 10.0, 0.0), "speed");
    names(constant_acceleration(10.0, -1.0, 0.0), "distance");
    names(constant_acceleration(10.0, INF, 0.0), "distance");
    let w = lane();
    names(arrival_times(&w, NAN, -1.0), "speed");
    names(arrival_times(&w, 10.0, NAN), "acceleration");
}

#[test]
fn vehicle_validation_names_every_field() {
    type Field = fn(&mut Vehicle) -> &mut f64;
    let fields: [(&str, Field); 13] = [
        ("a", |v| &mut v.a),
        ("b", |v| &mut v.b),
        ("m", |v| &mut v.m),
        ("iz", |v| &mut v.iz),
        ("c_af", |v| &mut v.c_af),
        ("c_ar", |v| &mut v.c_ar),
        ("wheel_radius", |v| &mut v.wheel_radius),
        ("steering_ratio", |v| &mut v.steering_ratio),
        ("cg_height", |v| &mut v.cg_height),
        ("max_steering_angle", |v| &mut v.max_steering_angle),
        ("max_steering_rate", |v| &mut v.max_steering_rate),
        ("front_brake_share", |v| &mut v.front_brake_share),
        ("max_brake_torque", |v| &mut v.max_brake_torque),
    ];
    for (name, field) in fields {
        for bad in [NAN, INF, -INF, -1.0, HUGE] {
            let mut v = Vehicle::mkz();
            *field(&mut v) = bad;
            names(v.validate(), name);
        }
    }
}

#[test]
fn lqr_names_bad_weights_and_speeds() {
    let v = Vehicle::mkz();
    let w = LqrWeights::mkz();
    for speed in [NAN, INF, -1.0, HUGE] {
        names(lqr_gain(&v, speed, &w), "speed");
    }
    let mut q = Matrix4::identity();
    q[(1, 1)] = NAN;
    names(LqrWeights::new(q, 1.0), "q");
    q[(1, 1)] = HUGE;
    names(LqrWeights::new(q, 1.0), "q");
    let mut q = Matrix4::identity();
    q[(0, 1)] = 1.0; // not symmetric
    names(LqrWeights::new(q, 1.0), "q");
    names(LqrWeights::new(-Matrix4::identity(), 1.0), "q");
    for r in [NAN, 0.0, -1.0, INF] {
        names(LqrWeights::new(Matrix4::identity(), r), "r");
    }
    names(
        GainSchedule::new(&v, &[], Matrix4::identity(), 1.0),
        "speeds",
    );
    names(
        GainSchedule::new(&v, &[5.0, NAN], Matrix4::identity(), 1.0),
        "speeds",
    );
    names(
        GainSchedule::new(&v, &[5.0, 5.0], Matrix4::identity(), 1.0),
        "speeds",
    );
    names(
        GainSchedule::new(&v, &[10.0, 5.0], Matrix4::identity(), 1.0),
        "speeds",
    );
}

#[test]
fn the_controller_answers_garbage_with_a_finite_safe_command() {
    let v = Vehicle::mkz();
    let plan = plan_stop(&lane(), 15.0, &StopOptions::default()).unwrap();
    let mut c = Controller::new(
        v,
        GainSchedule::for_vehicle(&v).unwrap(),
        plan.trajectory,
        ControllerConfig::for_vehicle(&v),
    )
    .unwrap();
    let good = Measurement {
        position: Point::zeros(),
        heading: 0.0,
        yaw_rate: 0.0,
        speed: 15.0,
        steering_angle: 0.0,
    };
    let bad = [
        Measurement {
            position: Point::new(NAN, 0.0),
            ..good
        },
        Measurement {
            heading: INF,
            ..good
        },
        Measurement {
            yaw_rate: NAN,
            ..good
        },
        Measurement {
            speed: -INF,
            ..good
        },
        Measurement {
            speed: HUGE,
            ..good
        },
        Measurement {
            steering_angle: NAN,
            ..good
        },
        Measurement {
            position: Point::new(1e12, -1e12),
            ..good
        },
    ];
    let mut now = 0.0;
    for m in bad.iter().chain([&good]).cycle().take(200) {
        now += 0.002;
        let cmd = c.step(now, m);
        for x in [
            cmd.steering_angle,
            cmd.steering_wheel_angle,
            cmd.wheel_torque,
            cmd.brake_torque,
            cmd.throttle,
        ] {
            assert!(x.is_finite(), "{cmd:?} for {m:?}");
        }
        assert!(cmd.brake_torque >= 0.0 && cmd.throttle == 0.0, "{cmd:?}");
        if m != &good {
            assert!(cmd.status.is_fallback(), "{:?} for {m:?}", cmd.status);
        }
    }
    // Time that stands still, runs backwards or is not a number: still a safe command.
    for t in [now, now - 1.0, NAN, INF, -INF] {
        let cmd = c.step(t, &good);
        assert!(
            cmd.brake_torque.is_finite() && cmd.steering_angle.is_finite(),
            "{cmd:?}"
        );
    }
}

#[test]
fn the_closed_loop_and_monte_carlo_name_bad_settings() {
    let w = lane();
    let o = StopOptions::default();
    for control_rate in [NAN, 0.0, -1.0, INF] {
        let s = LoopSettings {
            control_rate,
            ..LoopSettings::default()
        };
        names(ClosedLoop::new(&w, 15.0, &o, s), "control_rate");
    }
    for timeout in [NAN, 0.0, -1.0, INF] {
        let s = LoopSettings {
            timeout,
            ..LoopSettings::default()
        };
        names(ClosedLoop::new(&w, 15.0, &o, s), "timeout");
    }
    let s = LoopSettings {
        record_every: 0,
        ..LoopSettings::default()
    };
    names(ClosedLoop::new(&w, 15.0, &o, s), "record_every");
    names(
        ClosedLoop::new(&w, NAN, &o, LoopSettings::default()),
        "speed",
    );
    let cl = ClosedLoop::new(&w, 15.0, &o, LoopSettings::default()).unwrap();
    let nominal = PlantParameters::nominal(Vehicle::mkz());
    let bad_plant = PlantParameters { mu: NAN, ..nominal };
    names(
        MonteCarlo::new(cl.clone(), bad_plant, SensorNoise::default(), 0),
        "mu",
    );
    let noisy = SensorNoise {
        position: -1.0,
        ..SensorNoise::default()
    };
    let e = MonteCarlo::new(cl.clone(), nominal, noisy, 0).unwrap_err();
    assert!(e.argument().is_some(), "{e}");
    let bad_vehicle = PlantParameters {
        vehicle: Vehicle {
            c_af: INF,
            ..Vehicle::mkz()
        },
        ..nominal
    };
    let mut sensors = estop_core::sim::Sensors::seeded(SensorNoise::default(), 0, 0).unwrap();
    names(cl.run(&bad_vehicle, &mut sensors, None), "c_af");
}

#[test]
fn campaigns_name_bad_draws_selections_and_tolerances() {
    use estop_core::sim::{Draws, Interval, Realistic, Selection};
    let w = lane();
    let o = StopOptions::default();
    for path_tolerance in [NAN, 0.0, -1.0, INF, 1e3] {
        let s = LoopSettings {
            path_tolerance,
            ..LoopSettings::default()
        };
        names(ClosedLoop::new(&w, 15.0, &o, s), "path_tolerance");
    }
    let cl = ClosedLoop::new(&w, 15.0, &o, LoopSettings::default()).unwrap();
    let mc = MonteCarlo::new(cl, PlantParameters::default(), SensorNoise::default(), 0).unwrap();
    let base = Realistic::default();
    let cases: [(Realistic, &str); 7] = [
        (
            Realistic {
                mu: Interval::new(NAN, 1.0),
                ..base
            },
            "mu_range",
        ),
        (
            Realistic {
                mu: Interval::new(0.5, INF),
                ..base
            },
            "mu_range",
        ),
        (
            Realistic {
                brake_efficiency_spread: NAN,
                ..base
            },
            "brake_efficiency_spread",
        ),
        (
            Realistic {
                brake_efficiency: HUGE,
                ..base
            },
            "brake_efficiency",
        ),
        (
            Realistic {
                torque_delay: Interval::new(-1.0, 0.0),
                ..base
            },
            "torque_delay_range",
        ),
        (
            Realistic {
                speed: Some(Interval::new(10.0, HUGE)),
                ..base
            },
            "speed_range",
        ),
        (
            Realistic {
                trigger: Some(Interval::new(NAN, 1.0)),
                ..base
            },
            "trigger_range",
        ),
    ];
    for (r, name) in cases {
        names(mc.clone().with_draws(Draws::Realistic(r)), name);
    }
    // A trigger beyond the path is an error of the trial naming `trigger_range`.
    let far = Realistic {
        trigger: Some(Interval::new(500.0, 600.0)),
        ..base
    };
    let mc = mc.with_draws(Draws::Realistic(far)).unwrap();
    names(mc.trial(0, false), "trigger_range");
    let too_many = Selection {
        worst: usize::MAX,
        ..Selection::NONE
    };
    names(mc.run_selected(&[0], too_many), "worst");
}

#[test]
fn scenarios_name_bad_lengths() {
    use estop_core::scenario::{LaneChange, straight};
    for (bad, name) in [
        (
            LaneChange {
                offset: NAN,
                ..LaneChange::default()
            },
            "offset",
        ),
        (
            LaneChange {
                start: INF,
                ..LaneChange::default()
            },
            "start",
        ),
        (
            LaneChange {
                length: -1.0,
                ..LaneChange::default()
            },
            "length",
        ),
        (
            LaneChange {
                end: HUGE,
                ..LaneChange::default()
            },
            "end",
        ),
        (
            LaneChange {
                spacing: 1e-12,
                ..LaneChange::default()
            },
            "spacing",
        ),
    ] {
        names(bad.waypoints(), name);
    }
    names(straight(NAN, 5.0), "length");
    names(straight(70.0, 0.0), "spacing");
}
