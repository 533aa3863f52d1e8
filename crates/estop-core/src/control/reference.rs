//! The controller's reference from the trajectory spline (section 3.3, eq. 16-17): the closest
//! point to the vehicle, the path heading and signed curvature there, and the four error states
//! of the path-tracking model.
//!
//! # Closest point
//!
//! The closest point minimises d(t) = ½‖r(t) − p‖² over a window [t_prev, t_prev + horizon] of
//! trajectory time that starts at the previous closest point, so the reference **advances
//! monotonically** along the stop and never jumps back where the path comes near itself. The
//! window is sampled at a fixed number of points (bracket), then the stationarity condition
//! g(t) = (r − p)·ṙ = 0 is solved by Newton's method safeguarded by bisection inside the
//! bracket (g′ = ‖ṙ‖² + (r − p)·r̈). Behind the start, ahead of the end or beside either, the
//! minimum is the end point itself, and the error states are measured against the tangent line
//! there (e₁ is the signed distance from the extended path; the distance along it is reported
//! as `along_track`). Bounded work per call, no allocation.
//!
//! # Tangent and curvature near the stop
//!
//! At the end of a stop the spline's velocity and acceleration vanish, so eq. (16)-(17) become
//! 0/0. Near a segment end where the velocity vanishes the velocity polynomial is re-expanded
//! about that end, v(σ) = σᵐ w(σ) with σ the local time to the end and m the number of vanishing
//! Taylor coefficients (end velocity, acceleration, …). The tangent is w/‖w‖ — the limit of the
//! direction of motion, continuous up to and at the end — and the curvature is
//! κ = ∓(w × w′)/(σᵐ‖w‖³), both without cancellation. The geometric curvature of a stop does
//! diverge at the very end in general (the path ends in a cusp-like point unless the last
//! derivatives are parallel), so κ is clamped to ±`max_curvature` (default: the tightest turn of
//! the vehicle, tan(δ_max)/L); near the stop v_x → 0 as well, so ψ̇_des = v_x κ stays small.
//!
//! The paper's eq. (16) uses atan(ẋ/ẏ) (north-referenced); here ψ_des = atan2(ẏ, ẋ),
//! counter-clockwise from +x.

use crate::angle::wrap_angle;
use crate::error::{Domain, Error, Result};
use crate::planning::polynomial::Quintic;
use crate::planning::trajectory::{Segment, cross};
use crate::planning::{Point, Trajectory};
use crate::vehicle::Vehicle;

/// Coefficients of the velocity polynomial (ascending powers, a quartic).
type Quartic = [f64; 5];

/// Taylor coefficients below this fraction of the segment's velocity scale count as zero.
const VANISHING: f64 = 1e-9;
/// Newton iterations at most when refining the closest point.
const NEWTON_ITERATIONS: usize = 30;

/// Settings of the closest-point search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceConfig {
    /// Window of trajectory time searched ahead of the previous closest point, s. Default 2 s:
    /// at 40 m/s that is 80 m of path, far more than the vehicle moves between two steps.
    pub horizon: f64,
    /// Samples bracketing the minimum in the window. Default 32 (≈ 0.9 m apart at 15 m/s).
    pub samples: usize,
    /// Largest |κ| reported, 1/m. Default tan(δ_max)/L of the vehicle (0.217 1/m for the MKZ).
    pub max_curvature: f64,
}

impl ReferenceConfig {
    /// Defaults for `vehicle` (see the fields).
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        ReferenceConfig {
            horizon: 2.0,
            samples: 32,
            max_curvature: vehicle.max_steering_angle.tan() / vehicle.wheelbase(),
        }
    }

    /// Checks the settings (argument names are the field names).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        crate::error::positive(d, "horizon", self.horizon)?;
        crate::error::positive(d, "max_curvature", self.max_curvature)?;
        if !(2..=1024).contains(&self.samples) {
            return Err(Error::invalid(
                d,
                "samples",
                format!("must lie in [2, 1024], got {}", self.samples),
            ));
        }
        Ok(())
    }
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self::for_vehicle(&Vehicle::mkz())
    }
}

/// The path at one trajectory time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Trajectory time, s.
    pub time: f64,
    /// Position, m.
    pub position: Point,
    /// Unit tangent (direction of travel).
    pub tangent: Point,
    /// ψ_des = atan2(t_y, t_x), rad (eq. 16).
    pub heading: f64,
    /// Signed curvature κ = 1/R, 1/m, positive to the left (eq. 17), clamped.
    pub curvature: f64,
    /// Planned speed ‖ṙ‖, m/s.
    pub speed: f64,
    /// Planned tangential acceleration r̈·t, m/s² (negative when braking).
    pub acceleration: f64,
    /// True when the tangent could not be formed here (a stationary trajectory) and the
    /// previous tangent was kept.
    pub tangent_held: bool,
}

/// The four error states of the path-tracking model and what they are measured from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStates {
    /// e₁ = n·(p − r), m, positive when the vehicle is left of the path (eq. 5).
    pub e1: f64,
    /// ė₁ = v_x sin e₂ + v_y cos e₂, m/s.
    pub e1_rate: f64,
    /// e₂ = ψ − ψ_des wrapped to (−π, π], rad (eq. 6).
    pub e2: f64,
    /// ė₂ = ψ̇ − ψ̇_des, rad/s.
    pub e2_rate: f64,
    /// ψ̇_des = v_x κ, rad/s.
    pub yaw_rate_des: f64,
    /// t·(p − r), m: how far ahead of the closest point along its tangent (non-zero only
    /// beyond the ends).
    pub along_track: f64,
}

/// Eq. (5)-(6) and their rates for a vehicle at `position` with `heading`, longitudinal speed
/// `speed`, lateral velocity `lateral_velocity` and `yaw_rate`, against `point`.
pub fn error_states(
    point: &PathPoint,
    position: &Point,
    heading: f64,
    speed: f64,
    lateral_velocity: f64,
    yaw_rate: f64,
) -> ErrorStates {
    let t = point.tangent;
    let normal = Point::new(-t.y, t.x);
    let offset = position - point.position;
    let e2 = wrap_angle(heading - point.heading);
    let yaw_rate_des = speed * point.curvature;
    ErrorStates {
        e1: normal.dot(&offset),
        e1_rate: speed * e2.sin() + lateral_velocity * e2.cos(),
        e2,
        e2_rate: yaw_rate - yaw_rate_des,
        yaw_rate_des,
        along_track: t.dot(&offset),
    }
}

fn velocity_coefficients(c: &Quintic) -> Quartic {
    let [_, c1, c2, c3, c4, c5] = *c;
    [c1, 2.0 * c2, 3.0 * c3, 4.0 * c4, 5.0 * c5]
}

fn horner(c: &Quartic, x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ck| acc * x + ck)
}

fn horner_derivative(c: &Quartic, x: f64) -> f64 {
    let [_, c1, c2, c3, c4] = *c;
    c1 + x * (2.0 * c2 + x * (3.0 * c3 + x * 4.0 * c4))
}

/// Coefficients of p(x₀ + u) in powers of u: b_k = Σ_{j≥k} C(j, k) c_j x₀^(j−k).
fn taylor_shift(c: &Quartic, x0: f64) -> Quartic {
    let mut out = [0.0; 5];
    for (k, o) in out.iter_mut().enumerate() {
        *o = c
            .iter()
            .enumerate()
            .skip(k)
            .map(|(j, cj)| binomial(j, k) * cj * x0.powi((j - k) as i32))
            .sum();
    }
    out
}

/// C(n, k) for the small n of a quartic.
fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// Tangent and curvature at local time `tau` of a segment, robust where the velocity vanishes
/// at a segment end (see the module documentation). None when the segment is stationary.
fn segment_geometry(s: &Segment, tau: f64, max_curvature: f64) -> Option<(Point, f64)> {
    let vx = velocity_coefficients(&s.x);
    let vy = velocity_coefficients(&s.y);
    let duration = s.duration;
    let mut scale = 0.0f64;
    let mut power = 1.0;
    for (cx, cy) in vx.iter().zip(vy.iter()) {
        scale = scale.max(cx.abs().max(cy.abs()) * power);
        power *= duration;
    }
    if scale <= 0.0 || !scale.is_finite() {
        return None;
    }
    let near_end = tau > 0.5 * duration;
    // Expansion about the nearer end, in σ ≥ 0 (σ = T − τ at the end, σ = τ at the start).
    let (sigma, dx, dy, sign) = if near_end {
        let mut dx = taylor_shift(&vx, duration);
        let mut dy = taylor_shift(&vy, duration);
        for (k, (x, y)) in dx.iter_mut().zip(dy.iter_mut()).enumerate() {
            if k % 2 == 1 {
                *x = -*x;
                *y = -*y;
            }
        }
        ((duration - tau).max(0.0), dx, dy, -1.0)
    } else {
        (tau.max(0.0), vx, vy, 1.0)
    };
    let negligible = |k: usize, x: f64, y: f64| {
        x.abs().max(y.abs()) * duration.powi(k as i32) <= VANISHING * scale
    };
    let vanishing_at_end = dx
        .first()
        .zip(dy.first())
        .is_some_and(|(&x, &y)| negligible(0, x, y));
    if !vanishing_at_end {
        // Eq. (16)-(17) directly: the velocity is bounded away from zero near this end.
        let v = Point::new(horner(&vx, tau), horner(&vy, tau));
        let a = Point::new(horner_derivative(&vx, tau), horner_derivative(&vy, tau));
        let speed = v.norm();
        if speed <= VANISHING * scale {
            return None;
        }
        return Some((
            v / speed,
            clamp_ratio(cross(&v, &a), speed.powi(3), max_curvature),
        ));
    }
    // Order of the zero: the first coefficient that does not vanish.
    let m = (1..5).find(|&k| match (dx.get(k), dy.get(k)) {
        (Some(&x), Some(&y)) => !negligible(k, x, y),
        _ => false,
    })?;
    // w(σ) = Σ_{k≥m} d_k σ^{k−m} and w′(σ).
    let mut w = Point::zeros();
    let mut w_prime = Point::zeros();
    for k in (m..5).rev() {
        let (Some(&x), Some(&y)) = (dx.get(k), dy.get(k)) else {
            continue;
        };
        w_prime = w_prime * sigma + w;
        w = w * sigma + Point::new(x, y);
    }
    let norm = w.norm();
    if norm <= 0.0 || !norm.is_finite() {
        return None;
    }
    let numerator = sign * cross(&w, &w_prime);
    let denominator = sigma.powi(m as i32) * norm.powi(3);
    Some((w / norm, clamp_ratio(numerator, denominator, max_curvature)))
}

/// n/d clamped to ±limit, without dividing when the ratio would exceed the limit (d ≥ 0).
fn clamp_ratio(n: f64, d: f64, limit: f64) -> f64 {
    if n.abs() >= limit * d {
        if n == 0.0 { 0.0 } else { limit.copysign(n) }
    } else {
        n / d
    }
}

/// The path at trajectory time `t` (clamped to the span), with `fallback_tangent` used where the
/// tangent is undefined (a stationary trajectory).
pub fn path_point(
    trajectory: &Trajectory,
    t: f64,
    max_curvature: f64,
    fallback_tangent: Point,
) -> PathPoint {
    let state = trajectory.state(t);
    let (index, tau) = trajectory.locate(state.time);
    let geometry = trajectory
        .segments()
        .get(index)
        .and_then(|s| segment_geometry(s, tau, max_curvature));
    let (tangent, curvature, held) = match geometry {
        Some((t, k)) => (t, k, false),
        None => (fallback_tangent, 0.0, true),
    };
    PathPoint {
        time: state.time,
        position: state.position,
        tangent,
        heading: tangent.y.atan2(tangent.x),
        curvature,
        speed: state.speed(),
        acceleration: state.acceleration.dot(&tangent),
        tangent_held: held,
    }
}

/// Closest-point tracking along a trajectory (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceTracker {
    config: ReferenceConfig,
    time: f64,
    tangent: Point,
}

impl ReferenceTracker {
    /// A tracker at the start of `trajectory`.
    pub fn new(trajectory: &Trajectory, config: ReferenceConfig) -> Result<Self> {
        config.validate()?;
        let start = trajectory.start_time();
        let first = path_point(
            trajectory,
            start,
            config.max_curvature,
            Point::new(1.0, 0.0),
        );
        Ok(ReferenceTracker {
            config,
            time: start,
            tangent: first.tangent,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ReferenceConfig {
        &self.config
    }

    /// Trajectory time of the last closest point, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Restarts the search on `trajectory` from its closest point to `position` over the whole
    /// span (for a replanned trajectory; the work grows with the number of segments).
    pub fn reset(&mut self, trajectory: &Trajectory, position: &Point) {
        let (t0, t1) = (trajectory.start_time(), trajectory.end_time());
        let samples = (self.config.samples * trajectory.segments().len().max(1)).min(1 << 16);
        let t = closest_in(trajectory, position, t0, t1, samples);
        self.time = t;
        let point = path_point(trajectory, t, self.config.max_curvature, self.tangent);
        self.tangent = point.tangent;
    }

    /// The closest point of `trajectory` to `position`, at or after the previous one.
    /// A non-finite position leaves the reference where it was.
    pub fn update(&mut self, trajectory: &Trajectory, position: &Point) -> PathPoint {
        let t0 = self
            .time
            .clamp(trajectory.start_time(), trajectory.end_time());
        let t = if position.iter().all(|x| x.is_finite()) {
            let t1 = (t0 + self.config.horizon).min(trajectory.end_time());
            closest_in(trajectory, position, t0, t1, self.config.samples)
        } else {
            t0
        };
        let point = path_point(trajectory, t, self.config.max_curvature, self.tangent);
        self.time = point.time.max(t0);
        self.tangent = point.tangent;
        point
    }
}

/// Trajectory time in [t0, t1] closest to `p`: `samples` uniform samples bracket the minimum,
/// safeguarded Newton refines it. The samples walk the segments forward
/// ([`Trajectory::position_from`]) and evaluate positions only: the same numbers as
/// `trajectory.state(t).position`, at a fraction of the cost (this runs at every control step).
///
/// Samples that provably cannot beat the best so far are skipped: with V ≥ ‖ṙ‖ over the window
/// ([`speed_bound`]), a sample at distance d_j bounds every later sample t by
/// ‖r(t) − p‖ ≥ d_j − V (t − t_j), so the samples with V (t − t_j) < d_j − d_best (less a
/// rounding margin) are farther than the best and are not evaluated. The bracket, and so the
/// result, is exactly that of the full scan (the tests check it bit for bit).
fn closest_in(trajectory: &Trajectory, p: &Point, t0: f64, t1: f64, samples: usize) -> f64 {
    if t1 <= t0 {
        return t0;
    }
    let h = (t1 - t0) / samples as f64;
    let at = |k: usize| if k == samples { t1 } else { t0 + h * k as f64 };
    // Inflated against rounding; NaN or infinite (no bound) skips nothing.
    let speed = speed_bound(trajectory, t0, t1) * (1.0 + 1e-9);
    let (mut best_k, mut best_d) = (0usize, f64::INFINITY);
    let mut segment = trajectory.locate(t0).0;
    let mut k = 0;
    while k <= samples {
        let t = at(k);
        let (i, position) = trajectory.position_from(segment, t);
        segment = i;
        let d = (position - p).norm_squared();
        if d < best_d {
            best_k = k;
            best_d = d;
        }
        let distance = d.sqrt();
        let slack = distance - best_d.sqrt() - 1e-9 * (1.0 + distance + p.amax());
        k += 1;
        // The last sample is always evaluated (it is also the bracket's end).
        while k < samples && speed * (at(k) - t) < slack {
            k += 1;
        }
    }
    bracket_and_refine(trajectory, p, t0, t1, samples, best_k, best_d)
}

/// An upper bound of the speed ‖ṙ‖ over [t0, t1]: per segment Σₖ k |cₖ| Tᵏ⁻¹ on each axis
/// (the derivative's coefficients at the segment's full duration), combined as a vector norm.
fn speed_bound(trajectory: &Trajectory, t0: f64, t1: f64) -> f64 {
    let (first, _) = trajectory.locate(t0);
    let (last, _) = trajectory.locate_from(first, t1);
    let axis = |c: &Quintic, duration: f64| {
        let mut power = 1.0;
        let mut sum = 0.0;
        for (k, ck) in c.iter().enumerate().skip(1) {
            sum += k as f64 * ck.abs() * power;
            power *= duration;
        }
        sum
    };
    trajectory
        .segments()
        .get(first..=last)
        .map_or(f64::INFINITY, |segments| {
            segments.iter().fold(0.0, |v: f64, s| {
                // √(x² + y²) rather than hypot: a bound, inflated by the caller, at a
                // fraction of the cost (the sums cannot overflow for a valid trajectory).
                let (bx, by) = (axis(&s.x, s.duration), axis(&s.y, s.duration));
                v.max((bx * bx + by * by).sqrt())
            })
        })
}

/// The bracket around sample `best_k` (distance² `best_d`) of a scan of [t0, t1] by `samples`,
/// refined by [`refine`]; the refined time if it is at least as close as the sample.
fn bracket_and_refine(
    trajectory: &Trajectory,
    p: &Point,
    t0: f64,
    t1: f64,
    samples: usize,
    best_k: usize,
    best_d: f64,
) -> f64 {
    let h = (t1 - t0) / samples as f64;
    let at = |k: usize| if k == samples { t1 } else { t0 + h * k as f64 };
    let best_t = at(best_k);
    let lo = if best_k == 0 { t0 } else { at(best_k - 1) };
    let hi = if best_k == samples {
        t1
    } else {
        at(best_k + 1)
    };
    let hint = trajectory.locate(lo).0;
    let refined = refine(trajectory, p, lo, hi, best_t, hint);
    let (_, position) = trajectory.position_from(hint, refined);
    if (position - p).norm_squared() <= best_d {
        refined
    } else {
        best_t
    }
}

/// [`closest_in`] with every sample evaluated: the reference the pruned scan is tested against.
#[cfg(test)]
fn closest_in_full(trajectory: &Trajectory, p: &Point, t0: f64, t1: f64, samples: usize) -> f64 {
    if t1 <= t0 {
        return t0;
    }
    let h = (t1 - t0) / samples as f64;
    let at = |k: usize| if k == samples { t1 } else { t0 + h * k as f64 };
    let (mut best_k, mut best_d) = (0usize, f64::INFINITY);
    let mut segment = trajectory.locate(t0).0;
    for k in 0..=samples {
        let (i, position) = trajectory.position_from(segment, at(k));
        segment = i;
        let d = (position - p).norm_squared();
        if d < best_d {
            best_k = k;
            best_d = d;
        }
    }
    bracket_and_refine(trajectory, p, t0, t1, samples, best_k, best_d)
}

/// Safeguarded Newton (bisection fallback) on g(t) = (r − p)·ṙ in [lo, hi], starting at `t`;
/// `hint` is a segment at or before the bracket.
fn refine(
    trajectory: &Trajectory,
    p: &Point,
    mut lo: f64,
    mut hi: f64,
    mut t: f64,
    hint: usize,
) -> f64 {
    let g = |t: f64| {
        let (_, [position, velocity, acceleration]) = trajectory.kinematics_from(hint, t);
        let offset = position - p;
        (
            offset.dot(&velocity),
            velocity.norm_squared() + offset.dot(&acceleration),
        )
    };
    let (g_lo, _) = g(lo);
    let (g_hi, _) = g(hi);
    if g_lo >= 0.0 {
        return lo; // increasing at lo: the minimum of the bracket is at lo
    }
    if g_hi <= 0.0 {
        return hi; // decreasing up to hi
    }
    for _ in 0..NEWTON_ITERATIONS {
        let (gt, dg) = g(t);
        if gt == 0.0 {
            return t;
        }
        if gt < 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        let newton = t - gt / dg;
        let next = if dg > 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - t).abs() <= 1e-13 * (1.0 + t.abs()) {
            return next;
        }
        t = next;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::{BoundaryConditions, StopOptions, Waypoints, min_jerk, plan_stop};
    use proptest::prelude::*;

    fn lane_change_waypoints() -> Waypoints {
        crate::scenario::lane_change(crate::scenario::LANE_CHANGE_WAYPOINTS).unwrap()
    }

    fn lane_change(speed: f64) -> Trajectory {
        plan_stop(&lane_change_waypoints(), speed, &StopOptions::default())
            .unwrap()
            .trajectory
    }

    fn brute_force(tr: &Trajectory, p: &Point, t0: f64, t1: f64, n: usize) -> (f64, f64) {
        (0..=n)
            .map(|k| t0 + (t1 - t0) * k as f64 / n as f64)
            .map(|t| (t, (tr.state(t).position - p).norm()))
            .fold((t0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
    }

    #[test]
    fn taylor_shift_matches_evaluation() {
        let c = [0.3, -1.0, 2.0, 0.7, -0.4];
        let s = taylor_shift(&c, 1.7);
        for u in [-0.5, 0.0, 0.3] {
            assert!((horner(&s, u) - horner(&c, 1.7 + u)).abs() < 1e-12);
        }
    }

    #[test]
    fn heading_and_curvature_are_continuous_to_the_stop() {
        let tr = lane_change(15.0);
        let cfg = ReferenceConfig::default();
        let end = tr.end_time();
        let mut previous = path_point(&tr, end - 0.5, cfg.max_curvature, Point::x());
        // Approach the end geometrically down to σ = 1e-12 s, and evaluate at the end itself.
        let mut sigma = 0.5;
        while sigma > 1e-12 {
            sigma *= 0.7;
            let p = path_point(&tr, end - sigma, cfg.max_curvature, Point::x());
            assert!(!p.tangent_held);
            let jump = wrap_angle(p.heading - previous.heading).abs();
            assert!(jump < 2e-3, "heading jumps by {jump} at σ = {sigma}");
            assert!((p.tangent.norm() - 1.0).abs() < 1e-12);
            assert!(p.curvature.abs() <= cfg.max_curvature);
            previous = p;
        }
        let at_end = path_point(&tr, end, cfg.max_curvature, Point::x());
        assert!(wrap_angle(at_end.heading - previous.heading).abs() < 1e-6);
        assert!(
            at_end.heading.abs() < 0.05,
            "the lane change ends heading +x"
        );
        assert!(at_end.speed < 1e-9 && at_end.acceleration.abs() < 1e-9);
        // Away from the end it is eq. (17) exactly.
        for t in [0.5, 2.0, 4.0, 6.0] {
            let p = path_point(&tr, t, 10.0, Point::x());
            let k = tr.state(t).curvature();
            assert!((p.curvature - k).abs() < 1e-9 * (1.0 + k.abs()), "{t}");
            let v = tr.state(t).velocity;
            assert!((p.heading - v.y.atan2(v.x)).abs() < 1e-12);
        }
    }

    #[test]
    fn straight_stop_has_zero_curvature_to_the_end() {
        let w = Waypoints::new((0..=8).map(|i| Point::new(5.0 * i as f64, 0.0)).collect()).unwrap();
        let tr = plan_stop(&w, 12.0, &StopOptions::default())
            .unwrap()
            .trajectory;
        for k in 0..=200 {
            let t = tr.end_time() * k as f64 / 200.0;
            let p = path_point(&tr, t, 0.2, Point::x());
            assert!(
                p.curvature.abs() < 1e-12 && p.heading.abs() < 1e-12,
                "{t} {p:?}"
            );
        }
    }

    #[test]
    fn beside_ahead_and_behind_the_ends() {
        let tr = lane_change(15.0);
        let cfg = ReferenceConfig::default();
        // Behind the start and to the left: reference is the start, e₁ = +1, along = −3.
        let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
        let p = Point::new(-3.0, 1.0);
        let point = tracker.update(&tr, &p);
        assert_eq!(point.time, tr.start_time());
        let e = error_states(&point, &p, 0.0, 10.0, 0.0, 0.0);
        assert!(
            (e.e1 - 1.0).abs() < 1e-9 && (e.along_track + 3.0).abs() < 1e-9,
            "{e:?}"
        );
        // Ahead of the end and to the right (the path ends at (70, 4) heading +x).
        let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
        tracker.reset(&tr, &Point::new(69.0, 4.0));
        let p = Point::new(75.0, 3.5);
        let point = tracker.update(&tr, &p);
        // The plan is at rest at its end, so times within ~1e-7 s of it are the same point.
        assert!((point.position - tr.state(tr.end_time()).position).norm() < 1e-9);
        // At rest with zero acceleration the direction of travel is the jerk's direction.
        let end = tr.state(tr.end_time());
        let t = end.jerk / end.jerk.norm();
        assert!((point.tangent - t).norm() < 1e-9, "{} {t}", point.tangent);
        let offset = p - end.position;
        let e = error_states(&point, &p, 0.0, 0.0, 0.0, 0.0);
        assert!((e.e1 - cross(&t, &offset)).abs() < 1e-8, "{e:?}");
        assert!((e.along_track - t.dot(&offset)).abs() < 1e-8, "{e:?}");
        assert!(
            (e.e1 + 0.5).abs() < 0.05 && (e.along_track - 5.0).abs() < 0.01,
            "{e:?}"
        );
        // Beside the middle: a point 1 m left of the path has e₁ = 1.
        let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
        let on = path_point(&tr, 2.0, cfg.max_curvature, Point::x());
        let beside = on.position + Point::new(-on.tangent.y, on.tangent.x);
        let mut point = tracker.update(&tr, &beside);
        for _ in 0..3 {
            point = tracker.update(&tr, &beside);
        }
        assert!((point.time - 2.0).abs() < 1e-6, "{}", point.time);
        let e = error_states(&point, &beside, on.heading + 0.1, 10.0, 0.0, 0.0);
        assert!((e.e1 - 1.0).abs() < 1e-6 && (e.e2 - 0.1).abs() < 1e-9);
    }

    #[test]
    fn monotone_along_the_stop() {
        let tr = lane_change(15.0);
        let mut tracker = ReferenceTracker::new(&tr, ReferenceConfig::default()).unwrap();
        // Drive along the path 0.4 m to its left, then go backwards: the reference never
        // moves back.
        let mut last = tracker.time();
        for k in 0..=300 {
            let t = tr.end_time() * k as f64 / 300.0;
            let on = path_point(&tr, t, 1.0, Point::x());
            let p = on.position + Point::new(-on.tangent.y, on.tangent.x) * 0.4;
            let point = tracker.update(&tr, &p);
            assert!(point.time >= last);
            last = point.time;
        }
        let behind = tracker.update(&tr, &Point::new(10.0, 0.0));
        assert_eq!(behind.time, last);
        // A NaN position holds the reference.
        let held = tracker.update(&tr, &Point::new(f64::NAN, 0.0));
        assert_eq!(held.time, last);
    }

    /// A random min-jerk spline through a random waypoint chain.
    fn random_spline(lengths: &[f64], turns: &[f64], speed: f64) -> Trajectory {
        let mut heading = 0.0;
        let mut p = Point::zeros();
        let mut pts = vec![p];
        for (l, t) in lengths.iter().zip(turns) {
            heading += t;
            p += Point::new(heading.cos(), heading.sin()) * *l;
            pts.push(p);
        }
        let w = Waypoints::new(pts).unwrap();
        let times: Vec<f64> = std::iter::once(0.0)
            .chain(lengths.iter().scan(0.0, |acc, l| {
                *acc += l / speed;
                Some(*acc)
            }))
            .collect();
        let bc = BoundaryConditions {
            start_velocity: Point::new(speed, 0.0),
            start_acceleration: Point::zeros(),
            end_velocity: Point::zeros(),
            end_acceleration: Point::zeros(),
        };
        min_jerk(&w, &times, &bc).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        /// Global closest point (reset) against brute-force sampling on random splines.
        #[test]
        fn closest_point_matches_brute_force(
            lengths in proptest::collection::vec(2.0f64..10.0, 2..8),
            turns in proptest::collection::vec(-0.5f64..0.5, 8),
            speed in 2.0f64..20.0,
            qx in -5.0f64..60.0, qy in -20.0f64..20.0,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            let q = Point::new(qx, qy);
            let mut tracker = ReferenceTracker::new(&tr, ReferenceConfig::default()).unwrap();
            tracker.reset(&tr, &q);
            let found = (tr.state(tracker.time()).position - q).norm();
            let (_, brute) = brute_force(&tr, &q, tr.start_time(), tr.end_time(), 8000);
            // Never worse than the dense sampling (up to its own resolution), and a true
            // stationary point or an end.
            prop_assert!(found <= brute + 1e-9, "found {} brute {}", found, brute);
        }

        /// Following a point that moves along the path with a lateral offset: each step's
        /// reference matches brute force over the search window.
        #[test]
        fn tracking_matches_brute_force(
            lengths in proptest::collection::vec(3.0f64..10.0, 2..8),
            turns in proptest::collection::vec(-0.3f64..0.3, 8),
            speed in 2.0f64..20.0,
            offset in -2.0f64..2.0,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            let mut tracker = ReferenceTracker::new(&tr, ReferenceConfig::default()).unwrap();
            let steps = 60;
            for k in 0..=steps {
                let t = tr.end_time() * k as f64 / steps as f64;
                let on = path_point(&tr, t, 10.0, Point::x());
                let q = on.position + Point::new(-on.tangent.y, on.tangent.x) * offset;
                let t0 = tracker.time();
                let point = tracker.update(&tr, &q);
                let found = (point.position - q).norm();
                let t1 = (t0 + tracker.config().horizon).min(tr.end_time());
                let (_, brute) = brute_force(&tr, &q, t0, t1, 2000);
                prop_assert!(found <= brute + 1e-9, "step {}: found {} brute {}", k, found, brute);
                prop_assert!(point.time >= t0);
            }
        }

        /// The pruned scan finds exactly the full scan's time (same bits), for points on,
        /// beside and far from random splines, windows anywhere, and the whole-span search.
        #[test]
        fn pruned_scan_equals_the_full_scan(
            lengths in proptest::collection::vec(0.5f64..30.0, 1..10),
            turns in proptest::collection::vec(-1.5f64..1.5, 10),
            speed in 0.5f64..40.0,
            qx in -50.0f64..150.0, qy in -80.0f64..80.0,
            start in 0.0f64..1.0, horizon in 0.01f64..5.0,
            samples in 2usize..200,
            near in proptest::bool::ANY,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            let t0 = tr.start_time() + start * tr.duration();
            let t1 = (t0 + horizon).min(tr.end_time());
            let q = if near {
                tr.state(t0 + 0.3 * (t1 - t0)).position + Point::new(qx, qy) * 0.01
            } else {
                Point::new(qx, qy)
            };
            prop_assert_eq!(
                closest_in(&tr, &q, t0, t1, samples).to_bits(),
                closest_in_full(&tr, &q, t0, t1, samples).to_bits()
            );
            let (a, b) = (tr.start_time(), tr.end_time());
            prop_assert_eq!(
                closest_in(&tr, &q, a, b, samples * 4).to_bits(),
                closest_in_full(&tr, &q, a, b, samples * 4).to_bits()
            );
        }

        /// The speed bound holds: no two samples of a random spline are farther apart than
        /// the bound times their time difference.
        #[test]
        fn speed_bound_bounds_the_motion(
            lengths in proptest::collection::vec(0.5f64..30.0, 1..10),
            turns in proptest::collection::vec(-1.5f64..1.5, 10),
            speed in 0.5f64..40.0,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            let v = speed_bound(&tr, tr.start_time(), tr.end_time());
            let n = 500;
            let dt = tr.duration() / n as f64;
            for k in 0..n {
                let t = tr.start_time() + dt * k as f64;
                let step = (tr.state(t + dt).position - tr.state(t).position).norm();
                prop_assert!(step <= v * dt * (1.0 + 1e-9), "{} > {}", step, v * dt);
                prop_assert!(tr.state(t).speed() <= v * (1.0 + 1e-12));
            }
        }
    }
}
