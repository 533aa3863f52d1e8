use super::*;
use crate::planning::{Profile, StopOptions};
use crate::sim::closed_loop::tests::lane_change;
use crate::sim::closed_loop::{ClosedLoop, LoopSettings};
use crate::sim::draws::Realistic;
use crate::sim::parameters::RngSource;

fn campaign(draws: Draws, speed: f64) -> MonteCarlo {
    let options = StopOptions {
        profile: Profile::FrictionAware,
        ..StopOptions::default()
    };
    let closed_loop =
        ClosedLoop::new(&lane_change(), speed, &options, LoopSettings::default()).unwrap();
    MonteCarlo::new(
        closed_loop,
        PlantParameters::default(),
        SensorNoise::PAPER,
        3,
    )
    .unwrap()
    .with_draws(draws)
    .unwrap()
}

fn realistic() -> Draws {
    Draws::Realistic(Realistic::default())
}

/// The coordinates that give trial `trial`'s draw of the random stream, with its own sensor
/// stream (k = trial).
fn coordinates_of(mc: &MonteCarlo, space: &InputSpace, trial: u64) -> Vec<f64> {
    // The stream's values in draw order, read back through a recording source.
    struct Values<'a, R: rand::Rng>(RngSource<'a, R>, Vec<f64>);
    impl<R: rand::Rng> Source for Values<'_, R> {
        fn gaussian(&mut self, n: &'static str, u: &'static str, g: Gaussian) -> Result<f64> {
            let x = self.0.gaussian(n, u, g)?;
            self.1.push(x);
            Ok(x)
        }
        fn uniform(&mut self, n: &'static str, u: &'static str, i: Interval) -> Result<f64> {
            let x = self.0.uniform(n, u, i)?;
            self.1.push(x);
            Ok(x)
        }
        fn optional_uniform(
            &mut self,
            n: &'static str,
            u: &'static str,
            i: Option<Interval>,
            default: f64,
        ) -> Result<f64> {
            let x = self.0.optional_uniform(n, u, i, default)?;
            if i.is_some() {
                self.1.push(x);
            }
            Ok(x)
        }
    }
    let mut rng = trial_rng(mc.seed, trial, Stream::Parameters);
    let mut values = Values(RngSource(&mut rng), Vec::new());
    let speed = mc.closed_loop().plan().speed;
    draw_from(
        &mc.draws,
        &mc.table,
        &mc.nominal,
        &mc.noise,
        speed,
        &mut values,
    )
    .unwrap();
    let mut x = values.1;
    x.push(trial as f64);
    space
        .inputs()
        .iter()
        .zip(&x)
        .map(|(input, &x)| input.transform.coordinate(x))
        .collect()
}

#[test]
fn the_normal_quantile_inverts_the_cdf_to_rounding() {
    // Reference values (scipy.special.ndtri).
    let cases = [
        (0.975, 1.959_963_984_540_054),
        (0.5, 0.0),
        (1e-10, -6.361_340_902_404_056),
        (1e-300, -37.047_096_299_361_2),
        (0.999_999, 4.753_424_308_817_087),
        (0.02, -2.053_748_910_631_823),
    ];
    for (p, x) in cases {
        let got = normal_quantile(p);
        assert!(
            (got - x).abs() <= 1e-14 * x.abs().max(1.0),
            "{p}: {got} vs {x}"
        );
    }
    // Φ(Φ⁻¹(p)) = p over 24 decades of the lower tail and the bulk.
    for k in 1..2000 {
        let p = if k < 1000 {
            10f64.powf(-24.0 * k as f64 / 1000.0)
        } else {
            (k - 1000) as f64 / 1000.0 + 0.0005
        };
        let back = normal_cdf(normal_quantile(p));
        assert!((back / p - 1.0).abs() < 1e-13, "{p}: {back}");
    }
    assert_eq!(normal_quantile(0.0), f64::NEG_INFINITY);
    assert_eq!(normal_quantile(1.0), f64::INFINITY);
    assert!(normal_quantile(1.5).is_nan() && normal_quantile(f64::NAN).is_nan());
}

#[test]
fn the_inputs_are_the_draws_in_stream_order() {
    let paper = campaign(Draws::Table3, 10.0).inputs().unwrap();
    let names: Vec<&str> = paper.inputs().iter().map(|i| i.name).collect();
    assert_eq!(
        names,
        ["a", "b", "m", "iz", "c_af", "c_ar", "sensor_stream"]
    );
    let real = campaign(realistic(), 10.0).inputs().unwrap();
    assert_eq!(real.dimension(), 19);
    let names: Vec<&str> = real.inputs().iter().map(|i| i.name).collect();
    assert_eq!(
        names[6..],
        [
            "brake_efficiency",
            "mu",
            "steering_time_constant",
            "steering_rate_factor",
            "steering_delay",
            "torque_time_constant",
            "torque_delay",
            "position_noise_scale",
            "heading_noise_scale",
            "yaw_rate_noise_scale",
            "speed_noise_scale",
            "steering_noise_scale",
            "sensor_stream",
        ]
    );
    assert_eq!(
        real.inputs()[7].transform,
        Transform::Uniform(Interval::new(0.8, 1.0))
    );
    assert_eq!(
        real.inputs()[2].transform,
        Transform::Normal {
            mean: 1857.0,
            std_dev: 100.0,
            floor: 0.25 * 1857.0
        }
    );
    // A drawn speed and trigger point add their coordinates before the stream.
    let moving = Draws::Realistic(Realistic {
        speed: Some(Interval::new(9.0, 11.0)),
        trigger: Some(Interval::new(0.0, 5.0)),
        ..Realistic::default()
    });
    let space = campaign(moving, 10.0).inputs().unwrap();
    let names: Vec<&str> = space.inputs().iter().map(|i| i.name).collect();
    assert_eq!(names[18..], ["speed", "trigger", "sensor_stream"]);
}

#[test]
fn the_random_stream_trials_are_points_of_the_input_space() {
    let moving = Draws::Realistic(Realistic {
        speed: Some(Interval::new(9.0, 11.0)),
        trigger: Some(Interval::new(0.0, 5.0)),
        ..Realistic::default()
    });
    for draws in [Draws::Table3, realistic(), moving] {
        let mc = campaign(draws, 10.0);
        let space = mc.inputs().unwrap();
        for trial in 0..200 {
            let u = coordinates_of(&mc, &space, trial);
            let (draw, stream) = space.draw(&u).unwrap();
            let expected = mc.draw(trial).unwrap();
            assert_eq!(stream, trial);
            let close =
                |a: f64, b: f64| a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-3);
            let v = (&draw.plant.vehicle, &expected.plant.vehicle);
            for (a, b) in [
                (v.0.a, v.1.a),
                (v.0.b, v.1.b),
                (v.0.m, v.1.m),
                (v.0.iz, v.1.iz),
                (v.0.c_af, v.1.c_af),
                (v.0.c_ar, v.1.c_ar),
                (v.0.brake_efficiency, v.1.brake_efficiency),
                (draw.plant.mu, expected.plant.mu),
                (draw.plant.steering.delay, expected.plant.steering.delay),
                (
                    draw.plant.steering.rate_limit,
                    expected.plant.steering.rate_limit,
                ),
                (
                    draw.plant.torque.time_constant,
                    expected.plant.torque.time_constant,
                ),
                (draw.noise.heading, expected.noise.heading),
                (draw.noise.yaw_rate, expected.noise.yaw_rate),
                (draw.speed, expected.speed),
                (draw.trigger, expected.trigger),
            ] {
                assert!(close(a, b), "trial {trial}: {a} vs {b}");
            }
            assert_eq!(draw.plant.tire, expected.plant.tire);
        }
    }
}

#[test]
fn the_random_streams_coordinates_are_standard_normal() {
    // The law of the input space is the campaign's: the coordinates of its trials are
    // independent N(0, 1) (moments within 4 standard errors, 4000 trials).
    let mc = campaign(realistic(), 10.0);
    let space = mc.inputs().unwrap();
    let n = 4000;
    let points: Vec<Vec<f64>> = (0..n).map(|i| coordinates_of(&mc, &space, i)).collect();
    for j in 0..space.dimension() - 1 {
        let x: Vec<f64> = points.iter().map(|u| u[j]).collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let se = 1.0 / (n as f64).sqrt();
        assert!(
            mean.abs() < 4.0 * se,
            "{}: mean {mean}",
            space.inputs()[j].name
        );
        assert!(
            (var - 1.0).abs() < 4.0 * 2f64.sqrt() * se,
            "{}: var {var}",
            space.inputs()[j].name
        );
    }
}

#[test]
fn a_point_runs_the_trial_of_its_draw() {
    // The trial of the random stream and the run at its coordinates are one run, up to the
    // rounding of the transforms (10⁻¹⁶ in the parameters).
    for draws in [Draws::Table3, realistic()] {
        let mc = campaign(draws, 13.4);
        let space = mc.inputs().unwrap();
        for trial in 0..6 {
            let r = mc.trial(trial, false).unwrap();
            let p = mc
                .run_at(&space, &coordinates_of(&mc, &space, trial), false)
                .unwrap();
            let (a, b) = (&r.summary, &p.result.summary);
            assert_eq!(r.failed, p.result.failed);
            assert_eq!(a.steps, b.steps);
            for (x, y) in [
                (a.max_lateral_error, b.max_lateral_error),
                (a.max_utilization(), b.max_utilization()),
                (a.stop_error, b.stop_error),
            ] {
                assert!((x - y).abs() <= 1e-9 * x.abs().max(1e-6), "{x} vs {y}");
            }
            assert_eq!(p.margin <= 0.0, p.result.failed);
        }
    }
}

#[test]
fn runs_at_points_are_deterministic_on_any_pool() {
    let mc = campaign(realistic(), 15.0);
    let space = mc.inputs().unwrap();
    let d = space.dimension();
    let points: Vec<Vec<f64>> = (0..8)
        .map(|i| {
            (0..d)
                .map(|j| ((i * d + j) as f64 * 0.37).sin() * 2.0)
                .collect()
        })
        .collect();
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let one = pool(1).install(|| mc.run_points(&space, &points));
    let two = pool(2).install(|| mc.run_points(&space, &points));
    let one: Vec<PointResult> = one.into_iter().map(|r| r.unwrap()).collect();
    let two: Vec<PointResult> = two.into_iter().map(|r| r.unwrap()).collect();
    assert_eq!(one, two);
    for (p, u) in one.iter().zip(&points) {
        assert_eq!(p, &mc.run_at(&space, u, false).unwrap());
        assert_eq!(p.margin <= 0.0, p.result.failed);
    }
    // A trace when asked for, of the same run.
    let traced = mc.run_at(&space, &points[0], true).unwrap();
    assert!(traced.result.trace.is_some());
    assert_eq!(traced.result.summary, one[0].result.summary);
}

#[test]
fn bad_points_are_named() {
    let mc = campaign(Draws::Table3, 10.0);
    let space = mc.inputs().unwrap();
    for u in [
        vec![0.0; 6],
        vec![0.0; 8],
        vec![],
        vec![f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        vec![0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0],
        // Beyond ±MAX_COORDINATE Φ saturates and an upper tail would be infinite.
        vec![0.0, 40.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1e308],
    ] {
        assert_eq!(space.draw(&u).unwrap_err().argument(), Some("u"), "{u:?}");
    }
    // Far tails stay physical: the truncated Gaussians keep their floor, and the upper tails
    // are finite up to the bound.
    let m = MAX_COORDINATE;
    let (draw, stream) = space.draw(&[-m, m, -m, m, m, m, m]).unwrap();
    let v = draw.plant.vehicle;
    for x in [v.a, v.b, v.m, v.iz, v.c_af, v.c_ar] {
        assert!(x.is_finite() && x > 0.0, "{v:?}");
    }
    let floor = |x: f64, mean: f64| x >= 0.25 * mean && x - 0.25 * mean < 1e-12 * mean;
    assert!(
        floor(draw.plant.vehicle.a, 1.257),
        "{}",
        draw.plant.vehicle.a
    );
    assert!(draw.plant.vehicle.b > 1.593 + 8.0 * 0.2);
    assert!(
        floor(draw.plant.vehicle.m, 1857.0),
        "{}",
        draw.plant.vehicle.m
    );
    assert_eq!(stream, (STREAMS - 1.0) as u64);
}

fn summary(e1: f64, utilization: f64, stop_time: f64, timed_out: bool) -> Summary {
    Summary {
        max_lateral_error: e1,
        max_heading_error: 0.0,
        max_front_utilization: utilization,
        max_rear_utilization: 0.0,
        max_steering_angle: 0.0,
        stop_position: crate::planning::Point::new(0.0, 0.0),
        stop_error: 0.0,
        stop_time,
        violated: utilization > 1.0,
        fallbacks: 0,
        timed_out,
        time_off_path: 0.0,
        reaction_time: 0.0,
        replans: 0,
        stop_kind: crate::sim::StopKind::Planned,
        steps: 0,
    }
}

#[test]
fn the_margin_is_the_failure_criterion() {
    let (tol, horizon, timeout) = (0.3, 14.0, 10.0);
    let g = |s: &Summary| margin(s, tol, horizon, timeout);
    // Each term: 0 at its limit, and the smallest of the three; a perfect stop's margin is
    // the friction term's (the limit lies strictly inside the circle).
    assert!((g(&summary(0.0, 0.0, 4.0, false)) - UTILIZATION_LIMIT).abs() < 1e-8);
    assert!((g(&summary(0.15, 0.2, 4.0, false)) - 0.5).abs() < 1e-12);
    assert!((g(&summary(0.0, 0.7, 4.0, false)) - (UTILIZATION_LIMIT - 0.7)).abs() < 1e-15);
    assert!((g(&summary(0.0, 0.0, 12.0, false)) - 0.2).abs() < 1e-12);
    // Failure ⇔ g ≤ 0, on both sides of each limit and on the boundaries.
    let cases = [
        (summary(0.31, 0.2, 4.0, false), true),
        (summary(0.3, 0.2, 4.0, false), false),
        (summary(0.1, UTILIZATION_LIMIT, 4.0, false), true),
        (summary(0.1, 1.3, 4.0, false), true),
        (summary(0.1, 0.999, 4.0, false), true),
        (summary(0.1, 0.98, 4.0, false), false),
        (summary(0.1, 0.2, 14.002, true), true),
        (summary(0.1, 0.2, 13.9, false), false),
    ];
    for (s, fails) in cases {
        assert_eq!(failed(&s, tol), fails, "{s:?}");
        assert_eq!(g(&s) <= 0.0, fails, "{s:?}: {}", g(&s));
    }
    // Monotone in each measurement.
    let mut last = f64::INFINITY;
    for k in 0..100 {
        let m = g(&summary(k as f64 * 0.006, 0.0, 4.0, false));
        assert!(m < last);
        last = m;
    }
}
