//! Heap use of the e-stop's two real-time paths, by a counting global allocator (this test
//! binary's own, `peak_alloc`): the peak heap of one friction-aware plan of 30 waypoints must
//! fit the 256 KB of the microcontroller boards the paper ruled out, and `Controller::step`
//! must not allocate. The counters are process-wide, so everything is measured in one test
//! function (nothing else runs in this binary). Exact, deterministic bounds, not timings.

// Test set-up only (fixed, valid inputs).
#![allow(clippy::unwrap_used)]

use estop_core::control::{Controller, ControllerConfig, GainSchedule, Law, Measurement};
use estop_core::planning::{Point, Profile, StopOptions, Waypoints, plan_stop};
use peak_alloc::PeakAlloc;

#[global_allocator]
static HEAP: PeakAlloc = PeakAlloc;

/// `f`'s result and its peak heap above the heap in use when it starts, bytes. Any allocation
/// raises the peak by at least its size, so a peak of 0 means `f` allocated nothing.
fn heap_of<T>(f: impl FnOnce() -> T) -> (T, usize) {
    HEAP.reset_peak_usage();
    let base = HEAP.current_usage();
    let out = f();
    (out, HEAP.peak_usage() - base)
}

/// The paper's lane change resampled to `n` waypoints over the same 70 m.
fn lane_change(n: usize) -> Waypoints {
    estop_core::scenario::lane_change(n).unwrap()
}

fn friction_aware() -> StopOptions {
    StopOptions {
        profile: Profile::FrictionAware,
        ..StopOptions::default()
    }
}

/// Budget: one 30-waypoint friction-aware plan peaks at ≤ 256 KB of heap.
const PLAN_HEAP_BUDGET: usize = 256 * 1024;

#[test]
fn plan_heap_peak_and_allocation_free_control_step() {
    // One 30-waypoint plan fits the budget, and the same plan always peaks at the same bytes.
    let waypoints = lane_change(30);
    let (plan, peak) = heap_of(|| plan_stop(&waypoints, 15.0, &friction_aware()).unwrap());
    println!("plan_stop, 30 waypoints, friction-aware: peak heap {peak} B");
    assert!(plan.trajectory.end_time() > 0.0);
    assert!(
        peak <= PLAN_HEAP_BUDGET,
        "peak heap {peak} B exceeds {PLAN_HEAP_BUDGET} B"
    );
    let (_, again) = heap_of(|| plan_stop(&waypoints, 15.0, &friction_aware()).unwrap());
    assert_eq!(again, peak);
    // The counter is live: a plan holds its trajectory, and more waypoints need more heap.
    let small = heap_of(|| plan_stop(&lane_change(10), 15.0, &friction_aware()).unwrap()).1;
    let large = heap_of(|| plan_stop(&lane_change(100), 15.0, &friction_aware()).unwrap()).1;
    assert!(
        0 < small && small < peak && peak < large,
        "{small} B, {peak} B, {large} B"
    );

    // Controller::step over the whole stop (and one second at rest after it), then a bad
    // measurement that takes the fallback path: not one byte allocated, whatever the law (the
    // model-predictive law's QP, tables and warm start are allocated at construction).
    let vehicle = StopOptions::default().vehicle;
    let end = plan.trajectory.end_time();
    let measurements: Vec<Measurement> = (0..)
        .map(|k| f64::from(k) * 0.002)
        .take_while(|&t| t <= end + 1.0)
        .map(|t| {
            let s = plan.trajectory.state(t);
            Measurement {
                position: s.position + Point::new(0.0, 0.2),
                heading: s.velocity.y.atan2(s.velocity.x),
                yaw_rate: 0.01,
                speed: s.speed(),
                steering_angle: 0.0,
            }
        })
        .collect();
    let bad = Measurement {
        speed: f64::NAN,
        ..measurements[0]
    };
    for law in Law::ALL {
        // The model-predictive law solves a QP every 20 ms: half a second of it at 50 Hz (25
        // warm-started solves, the steady state) keeps this debug-build test short.
        let (period, steps) = match law {
            Law::Mpc => (0.02, 25),
            _ => (0.002, measurements.len()),
        };
        let mut controller = Controller::new(
            vehicle,
            GainSchedule::for_vehicle(&vehicle).unwrap(),
            plan.trajectory.clone(),
            ControllerConfig {
                law,
                ..ControllerConfig::for_vehicle(&vehicle)
            },
        )
        .unwrap();
        let stride = (period / 0.002f64).round() as usize;
        let (checked, step_peak) = heap_of(|| {
            let mut n = 0;
            for (k, m) in measurements.iter().step_by(stride).take(steps).enumerate() {
                let c = controller.step(k as f64 * period, m);
                n += usize::from(c.steering_angle.is_finite());
            }
            let c = controller.step(steps as f64 * period, &bad);
            n + usize::from(c.status.is_fallback())
        });
        assert_eq!(checked, steps + 1, "{law:?}");
        assert_eq!(step_peak, 0, "Controller::step allocated ({law:?})");
    }
}
