//! The geometry of a planned path on a uniform arc-length grid: curvature κ(s), its rate
//! κ′(s) = dκ/ds, and the arc length at every waypoint.
//!
//! The path is that of a trajectory through the waypoints (its shape, not its timing). Each
//! segment is sampled at [`SAMPLES_PER_SEGMENT`] + 1 evenly spaced times; arc length accumulates
//! by the trapezoidal rule on the speed, and κ = (v × a)/|v|³ is interpolated linearly onto the
//! grid. Where the trajectory is nearly at rest (the last centimetres of a stop) the direction
//! of motion, and with it κ, is not defined by the derivatives: samples slower than
//! [`SLOW_FRACTION`] of the fastest hold the curvature of the last faster sample. κ′ is the
//! central difference of κ on the grid.

use crate::planning::trajectory::{Trajectory, signed_curvature};

/// Samples per segment of the reference trajectory.
pub(crate) const SAMPLES_PER_SEGMENT: usize = 16;

/// Below this fraction of the fastest sample's speed the curvature is held (see the module).
pub(crate) const SLOW_FRACTION: f64 = 0.05;

/// A path on a uniform arc-length grid of N intervals (N + 1 nodes).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PathGrid {
    /// Node spacing Δ, m.
    pub spacing: f64,
    /// Signed curvature at each node, 1/m.
    pub curvature: Vec<f64>,
    /// dκ/ds at each node, 1/m².
    pub curvature_rate: Vec<f64>,
    /// Arc length at each waypoint (knot of the trajectory), m; the last is the path length.
    pub knot_distance: Vec<f64>,
}

impl PathGrid {
    /// The path of `trajectory` on `intervals` (≥ 2) uniform intervals.
    pub fn of(trajectory: &Trajectory, intervals: usize) -> Self {
        Self::sampled(trajectory, intervals, SAMPLES_PER_SEGMENT)
    }

    /// [`PathGrid::of`] with `per_segment` samples of each trajectory segment.
    pub fn sampled(trajectory: &Trajectory, intervals: usize, per_segment: usize) -> Self {
        let intervals = intervals.max(2);
        let (distance, curvature, knot_distance) = samples(trajectory, per_segment.max(2));
        let length = knot_distance.last().copied().unwrap_or(0.0);
        let spacing = length / intervals as f64;
        let mut on_grid = Vec::with_capacity(intervals + 1);
        let mut k = 0;
        for i in 0..=intervals {
            let s = spacing * i as f64;
            while k + 2 < distance.len() && distance.get(k + 1).is_some_and(|&d| d < s) {
                k += 1;
            }
            on_grid.push(interpolate(&distance, &curvature, k, s));
        }
        let curvature_rate = (0..=intervals)
            .map(|i| {
                let at = |j: usize| on_grid.get(j).copied().unwrap_or(0.0);
                let (lo, hi) = (i.saturating_sub(1), (i + 1).min(intervals));
                (at(hi) - at(lo)) / (spacing * (hi - lo) as f64)
            })
            .collect();
        PathGrid {
            spacing,
            curvature: on_grid,
            curvature_rate,
            knot_distance,
        }
    }

    /// Number of intervals N.
    pub fn intervals(&self) -> usize {
        self.curvature.len().saturating_sub(1)
    }

    /// Path length, m.
    pub fn length(&self) -> f64 {
        self.knot_distance.last().copied().unwrap_or(0.0)
    }

    /// Arc length of node `i`, m.
    pub fn distance(&self, i: usize) -> f64 {
        self.spacing * i as f64
    }
}

/// Cumulative arc length and curvature at every sample, and the arc length at every knot.
fn samples(trajectory: &Trajectory, per_segment: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let segments = trajectory.segments().len();
    let count = segments * per_segment + 1;
    // (speed, raw curvature, time since the previous sample)
    let mut raw: Vec<(f64, f64, f64)> = Vec::with_capacity(count);
    let mut knot_sample = Vec::with_capacity(segments + 1);
    for (i, segment) in trajectory.segments().iter().enumerate() {
        knot_sample.push(raw.len().saturating_sub(1));
        let h = segment.duration / per_segment as f64;
        let first = if i == 0 { 0 } else { 1 };
        for k in first..=per_segment {
            if let Some(s) = trajectory.segment_state(i, h * k as f64) {
                let v = s.speed();
                // Eq. (17) at every moving sample, however slow: the slow ones are held below.
                let kappa = if v > 0.0 {
                    signed_curvature(&s.velocity, &s.acceleration, v, f64::INFINITY)
                } else {
                    0.0
                };
                raw.push((v, kappa, if k == 0 { 0.0 } else { h }));
            }
        }
    }
    knot_sample.push(raw.len().saturating_sub(1));
    let fastest = raw.iter().map(|r| r.0).fold(0.0, f64::max);
    let (mut distance, mut curvature) =
        (Vec::with_capacity(raw.len()), Vec::with_capacity(raw.len()));
    let (mut s, mut held, mut previous_speed) = (0.0, 0.0, 0.0);
    for &(v, kappa, dt) in &raw {
        s += 0.5 * (previous_speed + v) * dt;
        previous_speed = v;
        if v > SLOW_FRACTION * fastest {
            held = kappa;
        }
        distance.push(s);
        curvature.push(held);
    }
    let knot_distance = knot_sample
        .iter()
        .map(|&k| distance.get(k).copied().unwrap_or(s))
        .collect();
    (distance, curvature, knot_distance)
}

/// Linear interpolation of `y` over `x` at `s`, from the bracket starting at `k`.
fn interpolate(x: &[f64], y: &[f64], k: usize, s: f64) -> f64 {
    match (x.get(k), x.get(k + 1), y.get(k), y.get(k + 1)) {
        (Some(&x0), Some(&x1), Some(&y0), Some(&y1)) if x1 > x0 => {
            let w = ((s - x0) / (x1 - x0)).clamp(0.0, 1.0);
            y0 + w * (y1 - y0)
        }
        (_, _, Some(&y0), _) => y0,
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::{BoundaryConditions, arrival_times, min_jerk};

    #[test]
    fn a_circle_has_constant_curvature_and_its_length() {
        // Waypoints on a circle of radius 50 m, travelled at constant speed: the minimum-jerk
        // path is close to the circle.
        let r = 50.0;
        let n = 13;
        let pts: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let th = 0.6 * i as f64 / (n - 1) as f64;
                [r * th.sin(), r * (1.0 - th.cos())]
            })
            .collect();
        let w = crate::planning::Waypoints::from_xy(&pts).unwrap();
        let t = arrival_times(&w, 10.0, 0.0).unwrap();
        let v = |th: f64| crate::planning::Point::new(th.cos(), th.sin()) * 10.0;
        let a = |th: f64| crate::planning::Point::new(-th.sin(), th.cos()) * (100.0 / r);
        let bc = BoundaryConditions {
            start_velocity: v(0.0),
            start_acceleration: a(0.0),
            end_velocity: v(0.6),
            end_acceleration: a(0.6),
        };
        let tr = min_jerk(&w, &t, &bc).unwrap();
        let g = PathGrid::of(&tr, 30);
        assert!((g.length() - r * 0.6).abs() < 1e-3 * r, "{}", g.length());
        assert!((g.length() - tr.length()).abs() < 1e-4 * g.length());
        for k in &g.curvature {
            assert!((k - 1.0 / r).abs() < 2e-3 / r, "{k}");
        }
        for k in &g.curvature_rate {
            assert!(k.abs() < 1e-3 / r, "{k}");
        }
        assert_eq!(g.knot_distance.len(), n);
        assert!(g.knot_distance.windows(2).all(|p| p[1] > p[0]));
    }
}
