//! The paper's baseline (Figure 5): a natural cubic spline through the waypoints at the same knot
//! times as the minimum-jerk trajectory, each axis independently.

use super::trajectory::{Segment, Trajectory, check_knot_times};
use super::waypoints::Waypoints;
use crate::error::Result;

/// Natural cubic spline (zero second derivative at both ends) through `waypoints` at
/// `knot_times`, as a [`Trajectory`] whose quartic and quintic coefficients are zero.
pub fn cubic_spline(waypoints: &Waypoints, knot_times: &[f64]) -> Result<Trajectory> {
    check_knot_times(knot_times, waypoints.len())?;
    let h: Vec<f64> = knot_times
        .windows(2)
        .map(|w| match w {
            [a, b] => b - a,
            _ => 0.0,
        })
        .collect();
    let xs: Vec<f64> = waypoints.points().iter().map(|p| p.x).collect();
    let ys: Vec<f64> = waypoints.points().iter().map(|p| p.y).collect();
    let cx = natural_cubic(&h, &xs);
    let cy = natural_cubic(&h, &ys);
    let segments = h
        .iter()
        .zip(cx.into_iter().zip(cy))
        .map(|(&duration, (x, y))| Segment { duration, x, y })
        .collect();
    Trajectory::new(knot_times.to_vec(), segments)
}

/// Coefficients [y, y′, y″/2, y‴/6, 0, 0] of each interval of the natural cubic spline with
/// interval lengths `h` through values `y`.
///
/// The second derivatives M at the knots solve the symmetric, strictly diagonally dominant
/// tridiagonal system hᵢ₋₁Mᵢ₋₁ + 2(hᵢ₋₁ + hᵢ)Mᵢ + hᵢMᵢ₊₁ = 6(Δᵢ − Δᵢ₋₁), M₀ = Mₙ = 0, with
/// Δᵢ = (yᵢ₊₁ − yᵢ)/hᵢ; the Thomas algorithm is stable for it without pivoting.
fn natural_cubic(h: &[f64], y: &[f64]) -> Vec<[f64; 6]> {
    let slopes: Vec<f64> = y
        .windows(2)
        .zip(h)
        .map(|(w, hi)| match w {
            [a, b] => (b - a) / hi,
            _ => 0.0,
        })
        .collect();
    let interior = h.len().saturating_sub(1);
    // Forward sweep over the interior knots 1..n−1.
    let mut c_prime = Vec::with_capacity(interior);
    let mut d_prime = Vec::with_capacity(interior);
    for (k, (hw, sw)) in h.windows(2).zip(slopes.windows(2)).enumerate() {
        if let ([hl, hr], [sl, sr]) = (hw, sw) {
            let diag = 2.0 * (hl + hr);
            let rhs = 6.0 * (sr - sl);
            let (cp_prev, dp_prev) = if k == 0 {
                (0.0, 0.0)
            } else {
                (
                    c_prime.last().copied().unwrap_or(0.0),
                    d_prime.last().copied().unwrap_or(0.0),
                )
            };
            let sub = if k == 0 { 0.0 } else { *hl };
            let denom = diag - sub * cp_prev;
            c_prime.push(hr / denom);
            d_prime.push((rhs - sub * dp_prev) / denom);
        }
    }
    // Back substitution; M has the natural end values 0.
    let mut m = vec![0.0; h.len() + 1];
    let mut next = 0.0;
    for k in (0..interior).rev() {
        let value =
            d_prime.get(k).copied().unwrap_or(0.0) - c_prime.get(k).copied().unwrap_or(0.0) * next;
        if let Some(slot) = m.get_mut(k + 1) {
            *slot = value;
        }
        next = value;
    }
    h.iter()
        .zip(y.iter().zip(slopes.iter()))
        .zip(m.windows(2))
        .map(|((hi, (yi, si)), mw)| match mw {
            [m0, m1] => [
                *yi,
                si - hi * (2.0 * m0 + m1) / 6.0,
                m0 / 2.0,
                (m1 - m0) / (6.0 * hi),
                0.0,
                0.0,
            ],
            _ => [*yi, *si, 0.0, 0.0, 0.0, 0.0],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::polynomial::derivatives;

    #[test]
    fn interpolates_is_c2_and_natural() {
        let w = Waypoints::from_xy(&[[0.0, 0.0], [1.0, 2.0], [3.0, 1.0], [4.0, 4.0], [6.0, 3.0]])
            .unwrap();
        let t = [0.0, 0.4, 1.3, 1.7, 3.0];
        let tr = cubic_spline(&w, &t).unwrap();
        for (tk, wk) in t.iter().zip(w.points()) {
            assert!((tr.state(*tk).position - wk).norm() < 1e-12);
        }
        for pair in tr.segments().windows(2) {
            for (cl, cr) in [(&pair[0].x, &pair[1].x), (&pair[0].y, &pair[1].y)] {
                let (l, r) = (derivatives(cl, pair[0].duration), derivatives(cr, 0.0));
                assert!((l[1] - r[1]).abs() < 1e-10 && (l[2] - r[2]).abs() < 1e-10);
            }
        }
        assert!(tr.state(0.0).acceleration.norm() < 1e-12);
        assert!(tr.state(3.0).acceleration.norm() < 1e-12);
    }

    #[test]
    fn two_points_give_a_straight_line() {
        let w = Waypoints::from_xy(&[[0.0, 0.0], [2.0, 1.0]]).unwrap();
        let tr = cubic_spline(&w, &[0.0, 1.0]).unwrap();
        let s = tr.state(0.5);
        assert!((s.position - crate::planning::Point::new(1.0, 0.5)).norm() < 1e-15);
        assert!(s.acceleration.norm() == 0.0);
    }
}
