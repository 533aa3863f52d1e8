//! Planning benchmarks: eq. (13) with both solvers over 5-100 waypoints, and `plan_stop`
//! (constant and friction-aware over 10-100 waypoints; the optimal profile on the paper's lane
//! change at 13.4-20 m/s and on a 30-waypoint path 4 m apart with random turns at 15 m/s).
//!
//! Run with `cargo bench -p estop-core --bench planning` (or `make bench`).

// Benchmark inputs are constants known to be valid; a failure here is a bug in the benchmark.
#![allow(clippy::expect_used)]

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use estop_core::planning::{
    BoundaryConditions, Profile, Solver, StopOptions, Waypoints, arrival_times,
    constant_acceleration, min_jerk_with, plan_stop,
};

/// The paper's lane change resampled to `n` waypoints over the same 70 m.
fn lane_change(n: usize) -> Waypoints {
    estop_core::scenario::lane_change(n).expect("valid benchmark path")
}

fn min_jerk(c: &mut Criterion) {
    let mut group = c.benchmark_group("min_jerk");
    for n in [5, 10, 30, 100] {
        let w = lane_change(n);
        let a = constant_acceleration(15.0, w.length(), 0.0).expect("valid");
        let t = arrival_times(&w, 15.0, a).expect("valid");
        let bc = BoundaryConditions::stop(15.0, 0.0, 0.0);
        for solver in [Solver::Banded, Solver::Clarabel] {
            group.bench_with_input(BenchmarkId::new(solver.name(), n), &n, |b, _| {
                b.iter(|| min_jerk_with(black_box(&w), black_box(&t), &bc, solver))
            });
        }
    }
    group.finish();
}

fn stop(c: &mut Criterion) {
    let mut group = c.benchmark_group("plan_stop");
    for n in [10, 30, 100] {
        let w = lane_change(n);
        for profile in [Profile::Constant, Profile::FrictionAware] {
            let options = StopOptions {
                profile,
                ..StopOptions::default()
            };
            group.bench_with_input(BenchmarkId::new(profile.name(), n), &n, |b, _| {
                b.iter(|| plan_stop(black_box(&w), black_box(15.0), &options))
            });
        }
    }
    group.finish();
}

fn optimal(c: &mut Criterion) {
    let mut group = c.benchmark_group("plan_stop_optimal");
    group.sample_size(20);
    let options = StopOptions {
        profile: Profile::Optimal,
        ..StopOptions::default()
    };
    let lane = lane_change(15);
    for speed in [13.4, 15.0, 18.0, 20.0] {
        group.bench_with_input(BenchmarkId::new("lane_change", speed), &speed, |b, &v| {
            b.iter(|| plan_stop(black_box(&lane), black_box(v), &options))
        });
    }
    for seed in [1, 3] {
        let w = estop_core::scenario::winding(30, 4.0, 0.05, seed).expect("valid benchmark path");
        group.bench_with_input(BenchmarkId::new("random_30", seed), &seed, |b, _| {
            b.iter(|| plan_stop(black_box(&w), black_box(15.0), &options))
        });
    }
    group.finish();
}

criterion_group!(benches, min_jerk, stop, optimal);
criterion_main!(benches);
