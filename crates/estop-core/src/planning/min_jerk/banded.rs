//! Eq. (13) solved directly through its structure, in O(n).
//!
//! Sharing each interior knot's velocity and acceleration between its two segments satisfies the
//! interpolation, C² and boundary constraints by construction; what remains of the QP is an
//! unconstrained quadratic in u_k = (p′_k, p″_k) at the interior knots. Its stationarity
//! condition is a symmetric positive-definite block-tridiagonal system with 2×2 blocks,
//!
//! ```text
//!     E_{k−1}ᵀ u_{k−1} + D_k u_k + E_k u_{k+1} = r_k,
//!     D_k = G_{k−1}[end, end] + G_k[start, start],   E_k = G_k[start, end],
//! ```
//!
//! with G_i the Hermite jerk Gram matrix of segment i and r_k collecting the known positions and
//! boundary states. Both axes share the matrix. It is solved by block Cholesky (Thomas)
//! elimination after symmetric Jacobi scaling, followed by one step of iterative refinement.

use nalgebra::{Matrix2, Vector2};

use super::hermite::{END, NC, POSITIONS, START, segment_gram};
use super::{AxisProblem, EndStates};
use crate::error::{Domain, Error, Result};

type Block = [[f64; NC]; NC];

/// The 2×2 sub-block of `g` with the given rows and columns.
fn sub(g: &Block, rows: [usize; 2], cols: [usize; 2]) -> Matrix2<f64> {
    let at = |r: usize, c: usize| g.get(r).and_then(|row| row.get(c)).copied().unwrap_or(0.0);
    Matrix2::new(
        at(rows[0], cols[0]),
        at(rows[0], cols[1]),
        at(rows[1], cols[0]),
        at(rows[1], cols[1]),
    )
}

/// Factored block-tridiagonal system (after Jacobi scaling).
struct Factored {
    /// Inverses of the Schur-complement pivots F_k.
    pivot_inverse: Vec<Matrix2<f64>>,
    /// Multipliers L_k = Ê_{k−1}ᵀ F_{k−1}⁻¹ (L_0 unused).
    multiplier: Vec<Matrix2<f64>>,
    /// Scaled off-diagonal blocks Ê_k.
    upper: Vec<Matrix2<f64>>,
    /// Scaled diagonal blocks D̂_k.
    diagonal: Vec<Matrix2<f64>>,
}

impl Factored {
    fn new(diagonal: Vec<Matrix2<f64>>, upper: Vec<Matrix2<f64>>) -> Result<Self> {
        let m = diagonal.len();
        let mut pivot_inverse = Vec::with_capacity(m);
        let mut multiplier = Vec::with_capacity(m);
        let mut previous: Option<Matrix2<f64>> = None;
        for (k, d) in diagonal.iter().enumerate() {
            let (l, f) = match (previous, k.checked_sub(1).and_then(|j| upper.get(j))) {
                (Some(prev_inv), Some(e)) => {
                    let l = e.transpose() * prev_inv;
                    (l, d - l * e)
                }
                _ => (Matrix2::zeros(), *d),
            };
            // A positive-definite 2×2 pivot has a positive leading entry and determinant; both
            // are O(1) after Jacobi scaling, so a tiny one means the system is singular.
            let det = f.determinant();
            if !(f.m11 > 1e-14 && det > 1e-14 * f.norm_squared()) {
                return Err(Error::solver(
                    Domain::Planning,
                    "minimum-jerk direct solve",
                    format!("pivot {k} is not positive definite (determinant {det:e})"),
                ));
            }
            let inv = Matrix2::new(f.m22, -f.m12, -f.m21, f.m11) / det;
            pivot_inverse.push(inv);
            multiplier.push(l);
            previous = Some(inv);
        }
        Ok(Factored {
            pivot_inverse,
            multiplier,
            upper,
            diagonal,
        })
    }

    /// Solves for the right-hand sides `r` (columns: x and y).
    fn solve(&self, r: &[Matrix2<f64>]) -> Vec<Matrix2<f64>> {
        let mut y: Vec<Matrix2<f64>> = Vec::with_capacity(r.len());
        for (k, rk) in r.iter().enumerate() {
            let lk = self
                .multiplier
                .get(k)
                .copied()
                .unwrap_or_else(Matrix2::zeros);
            let prev = y.last().copied().unwrap_or_else(Matrix2::zeros);
            y.push(rk - lk * prev);
        }
        let mut u = vec![Matrix2::zeros(); r.len()];
        let mut next: Option<Matrix2<f64>> = None;
        for k in (0..r.len()).rev() {
            let yk = y.get(k).copied().unwrap_or_else(Matrix2::zeros);
            let coupled = match (next, self.upper.get(k)) {
                (Some(n), Some(e)) => yk - e * n,
                _ => yk,
            };
            let inv = self
                .pivot_inverse
                .get(k)
                .copied()
                .unwrap_or_else(Matrix2::zeros);
            let uk = inv * coupled;
            if let Some(slot) = u.get_mut(k) {
                *slot = uk;
            }
            next = Some(uk);
        }
        u
    }

    /// r − T u for the scaled tridiagonal T.
    fn residual(&self, r: &[Matrix2<f64>], u: &[Matrix2<f64>]) -> Vec<Matrix2<f64>> {
        let zero = Matrix2::zeros();
        (0..r.len())
            .map(|k| {
                let at = |v: &[Matrix2<f64>], i: Option<usize>| {
                    i.and_then(|i| v.get(i)).copied().unwrap_or(zero)
                };
                let mut t = at(&self.diagonal, Some(k)) * at(u, Some(k));
                if k > 0 {
                    t += at(&self.upper, k.checked_sub(1)).transpose() * at(u, k.checked_sub(1));
                }
                t += at(&self.upper, Some(k)) * at(u, Some(k + 1));
                at(r, Some(k)) - t
            })
            .collect()
    }
}

/// Solves both axes; returns each segment's end states in SI units, x then y.
pub(crate) fn solve(durations: &[f64], axes: [&AxisProblem<'_>; 2]) -> Result<[Vec<EndStates>; 2]> {
    let ns = durations.len();
    // Time unit: the geometric mean of the durations, so that scaled durations are O(1).
    let unit = (durations.iter().map(|t| t.ln()).sum::<f64>() / ns.max(1) as f64).exp();
    let grams: Vec<Block> = durations.iter().map(|t| segment_gram(t / unit)).collect();
    // Boundary states in the scaled unit, columns x and y.
    let scale_state = |s: [(f64, f64); 2]| {
        Matrix2::new(
            s[0].0 * unit,
            s[1].0 * unit,
            s[0].1 * unit * unit,
            s[1].1 * unit * unit,
        )
    };
    let u_start = scale_state([axes[0].start, axes[1].start]);
    let u_end = scale_state([axes[0].end, axes[1].end]);
    let knot_positions = |k: usize| {
        let p = |a: &AxisProblem<'_>| a.positions.get(k).copied().unwrap_or(0.0);
        Vector2::new(p(axes[0]), p(axes[1])).transpose()
    };
    // Interior knot k + 1 for k in 0..m.
    let m = ns.saturating_sub(1);
    let mut diagonal = Vec::with_capacity(m);
    let mut upper = Vec::with_capacity(m.saturating_sub(1));
    let mut rhs = Vec::with_capacity(m);
    for k in 0..m {
        let (left, right) = match (grams.get(k), grams.get(k + 1)) {
            (Some(l), Some(r)) => (l, r),
            _ => break,
        };
        diagonal.push(sub(left, END, END) + sub(right, START, START));
        if k + 1 < m {
            upper.push(sub(right, START, END));
        }
        // Positions of knots k, k+1, k+2 as rows (x, y).
        let (p0, p1, p2) = (
            knot_positions(k),
            knot_positions(k + 1),
            knot_positions(k + 2),
        );
        let left_pos = sub(left, END, POSITIONS) * Matrix2::from_rows(&[p0, p1]);
        let right_pos = sub(right, START, POSITIONS) * Matrix2::from_rows(&[p1, p2]);
        let mut r = -(left_pos + right_pos);
        if k == 0 {
            r -= sub(left, END, START) * u_start;
        }
        if k + 1 == m {
            r -= sub(right, START, END) * u_end;
        }
        rhs.push(r);
    }
    // Symmetric Jacobi scaling: S_k = diag(√D_k).
    let mut scale = Vec::with_capacity(m);
    for (k, d) in diagonal.iter().enumerate() {
        let s = Vector2::new(d[(0, 0)].sqrt(), d[(1, 1)].sqrt());
        if !(s.x.is_finite() && s.y.is_finite() && s.x > 0.0 && s.y > 0.0) {
            return Err(Error::solver(
                Domain::Planning,
                "minimum-jerk direct solve",
                format!("knot {} has a degenerate cost block", k + 1),
            ));
        }
        scale.push(Matrix2::from_diagonal(&s.map(|v| 1.0 / v)));
    }
    let s_at = |k: usize| scale.get(k).copied().unwrap_or_else(Matrix2::identity);
    let d_hat: Vec<_> = diagonal
        .iter()
        .enumerate()
        .map(|(k, d)| s_at(k) * d * s_at(k))
        .collect();
    let e_hat: Vec<_> = upper
        .iter()
        .enumerate()
        .map(|(k, e)| s_at(k) * e * s_at(k + 1))
        .collect();
    let r_hat: Vec<_> = rhs.iter().enumerate().map(|(k, r)| s_at(k) * r).collect();
    let factored = Factored::new(d_hat, e_hat)?;
    let mut u = factored.solve(&r_hat);
    let correction = factored.solve(&factored.residual(&r_hat, &u));
    for (uk, ck) in u.iter_mut().zip(&correction) {
        *uk += ck;
    }
    // Knot states in SI units: rows (velocity, acceleration), columns (x, y).
    let to_si = Matrix2::new(1.0 / unit, 0.0, 0.0, 1.0 / (unit * unit));
    let mut knots: Vec<Matrix2<f64>> = Vec::with_capacity(ns + 1);
    knots.push(to_si * u_start);
    knots.extend(u.iter().enumerate().map(|(k, uk)| to_si * (s_at(k) * uk)));
    knots.push(to_si * u_end);
    let mut out: [Vec<EndStates>; 2] = [Vec::with_capacity(ns), Vec::with_capacity(ns)];
    for (axis, segments) in out.iter_mut().enumerate() {
        let positions = axes.get(axis).map_or(&[][..], |a| a.positions);
        for (i, pair) in knots.windows(2).enumerate() {
            if let ([k0, k1], [p0, p1, ..]) = (pair, positions.get(i..).unwrap_or(&[])) {
                segments.push([
                    *p0,
                    k0[(0, axis)],
                    k0[(1, axis)],
                    *p1,
                    k1[(0, axis)],
                    k1[(1, axis)],
                ]);
            }
        }
    }
    Ok(out)
}
