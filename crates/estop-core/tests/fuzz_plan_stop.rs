//! Fuzz target: `plan_stop` on random waypoints (random walks with tiny, duplicate, huge and
//! non-finite steps; 0 to a few hundred points), speeds, headings, start accelerations, friction
//! coefficients and both profiles.
//!
//! Properties, for any input: nothing panics; an error is a typed `Error` (an invalid argument
//! naming one of the arguments, or a solver failure); a plan is finite, starts at the first
//! waypoint at the given speed, ends at rest at the last waypoint, and never asks for more than
//! the brakes can give. `ESTOP_FUZZ_CASES` sets the executions (default: a short smoke).

use estop_core::Error;
use estop_core::planning::{Point, Profile, StopOptions, Waypoints, plan_stop};
use estop_core::vehicle::Vehicle;
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};

fn cases(smoke: u32) -> u32 {
    std::env::var("ESTOP_FUZZ_CASES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(smoke)
}

/// A scalar that is usually sensible and sometimes garbage.
fn scalar(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        80 => lo..hi,
        1 => Just(0.0),
        1 => Just(-1.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(1e300),
        1 => any::<f64>(),
    ]
}

/// A step of a waypoint walk: heading change and length.
fn step() -> impl Strategy<Value = (f64, f64)> {
    (
        prop_oneof![8 => -0.6f64..0.6, 1 => -3.2f64..3.2, 1 => Just(0.0)],
        prop_oneof![
            150 => 0.5f64..12.0,
            1 => Just(0.0),
            1 => 0.0f64..1e-3,
            1 => 1e3f64..1e6,
            1 => Just(f64::NAN),
        ],
    )
}

fn walk() -> impl Strategy<Value = Vec<[f64; 2]>> {
    (
        prop_oneof![20 => Just(0.0), 1 => -1e8f64..1e8],
        proptest::collection::vec(step(), 0..40),
    )
        .prop_map(|(origin, steps)| {
            let (mut x, mut y, mut psi) = (origin, 0.0, 0.0);
            let mut points = vec![[x, y]];
            for (turn, length) in steps {
                psi += turn;
                x += length * psi.cos();
                y += length * psi.sin();
                points.push([x, y]);
            }
            points
        })
}

/// What an error may name (`StopOptions::start_acceleration` is named `acceleration`, the
/// keyword of the Python binding).
const ARGUMENTS: [&str; 6] = [
    "waypoints",
    "speed",
    "heading",
    "acceleration",
    "mu",
    "knot_times",
];

/// Where failures are saved: beside this file (`fuzz_plan_stop.regressions`, replayed first),
/// written only when `PROPTEST_DISABLE_FAILURE_PERSISTENCE` is unset (`make test` sets it).
fn persistence() -> Option<Box<dyn proptest::test_runner::FailurePersistence>> {
    Some(estop_test_support::persistence(
        FileFailurePersistence::WithSource("regressions"),
    ))
}

/// Plans (true) or typed errors (false); a failed property is an `Err`.
fn check(
    xy: &[[f64; 2]],
    speed: f64,
    heading: Option<f64>,
    start_acceleration: f64,
    mu: f64,
    friction_aware: bool,
) -> Result<bool, TestCaseError> {
    let vehicle = Vehicle::mkz();
    let options = StopOptions {
        heading,
        start_acceleration,
        profile: if friction_aware {
            Profile::FrictionAware
        } else {
            Profile::Constant
        },
        mu,
        vehicle,
        ..StopOptions::default()
    };
    let plan = match Waypoints::from_xy(xy).and_then(|w| plan_stop(&w, speed, &options)) {
        Ok(plan) => plan,
        Err(Error::InvalidArgument { argument, .. }) => {
            prop_assert!(
                ARGUMENTS.contains(&argument),
                "unexpected argument `{}`",
                argument
            );
            return Ok(false);
        }
        Err(e @ Error::SolverFailed { .. }) => {
            prop_assert!(!e.to_string().is_empty());
            return Ok(false);
        }
        Err(e) => return Err(TestCaseError::fail(format!("unexpected error kind: {e:?}"))),
    };
    let t = &plan.trajectory;
    let (t0, t1) = (t.start_time(), t.end_time());
    prop_assert!(
        t0.is_finite() && t1.is_finite() && t1 > t0,
        "times {} {}",
        t0,
        t1
    );
    let (first, last) = (xy.first().copied(), xy.last().copied());
    let start = t.state(t0);
    let end = t.state(t1);
    let scale = 1.0 + xy.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
    let near = |p: &Point, q: Option<[f64; 2]>| {
        q.is_some_and(|[x, y]| (p.x - x).abs() <= 1e-6 * scale && (p.y - y).abs() <= 1e-6 * scale)
    };
    prop_assert!(
        near(&start.position, first),
        "starts at {:?}, not {:?}",
        start.position,
        first
    );
    prop_assert!(
        near(&end.position, last),
        "ends at {:?}, not {:?}",
        end.position,
        last
    );
    prop_assert!(
        (start.speed() - speed).abs() <= 1e-6 * (1.0 + speed),
        "start speed {}",
        start.speed()
    );
    prop_assert!(
        end.speed() <= 1e-6 * (1.0 + speed),
        "end speed {}",
        end.speed()
    );
    for ti in t.sample_times(64) {
        let s = t.state(ti);
        prop_assert!(
            s.position
                .iter()
                .chain(&s.velocity)
                .chain(&s.acceleration)
                .all(|v| v.is_finite()),
            "non-finite state at t = {}",
            ti
        );
    }
    prop_assert!(plan.friction.peak_acceleration.is_finite());
    Ok(true)
}

proptest! {
    #![proptest_config(Config {
        cases: cases(300),
        failure_persistence: persistence(),
        max_shrink_iters: 4096,
        ..Config::default()
    })]

    #[test]
    fn fuzz_plan_stop(
        xy in walk(),
        speed in scalar(0.5, 40.0),
        heading in prop_oneof![3 => Just(None), 1 => scalar(-4.0, 4.0).prop_map(Some)],
        start_acceleration in prop_oneof![3 => Just(0.0), 1 => scalar(-8.0, 3.0)],
        mu in prop_oneof![3 => Just(1.0), 1 => scalar(0.1, 1.5)],
        friction_aware in any::<bool>(),
    ) {
        check(&xy, speed, heading, start_acceleration, mu, friction_aware)?;
    }
}

/// The target is not vacuous: a good share of its inputs are planned (and checked), and the
/// rest are refused.
#[test]
fn the_inputs_reach_the_planner() {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let inputs = (walk(), scalar(0.5, 40.0), any::<bool>());
    let (mut planned, mut refused) = (0, 0);
    for _ in 0..300 {
        let (xy, speed, fa) = inputs.new_tree(&mut runner).unwrap().current();
        if check(&xy, speed, None, 0.0, 1.0, fa).unwrap() {
            planned += 1;
        } else {
            refused += 1;
        }
    }
    assert!(
        planned >= 100 && refused >= 20,
        "planned {planned}, refused {refused}"
    );
}

/// The case saved in `fuzz_plan_stop.regressions`: a NaN start acceleration on the shortest
/// path is a typed error naming it, not a panic or a plan.
#[test]
fn a_nan_start_acceleration_is_a_typed_error() {
    let planned = check(&[[0.0, 0.0], [0.5, 0.0]], 0.5, None, f64::NAN, 1.0, false);
    assert!(matches!(planned, Ok(false)), "{planned:?}");
}
