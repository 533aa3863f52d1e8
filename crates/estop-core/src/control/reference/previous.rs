//! The tangent, curvature and path point as computed before the tracker kept what depends on
//! the segment only: a test-only reference that the cached computation must match bit for bit.

use super::{PathPoint, VANISHING, clamp_ratio, horner, horner_derivative};
use super::{taylor_shift, velocity_coefficients};
use crate::planning::trajectory::{Segment, cross};
use crate::planning::{Point, Trajectory};

/// Tangent and curvature at local time `tau` of a segment, robust where the velocity vanishes
/// at a segment end (see the module documentation). None when the segment is stationary.
pub(super) fn segment_geometry(s: &Segment, tau: f64, max_curvature: f64) -> Option<(Point, f64)> {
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

/// The path at trajectory time `t` (clamped to the span), with `fallback_tangent` used where the
/// tangent is undefined (a stationary trajectory).
pub(super) fn path_point(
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
