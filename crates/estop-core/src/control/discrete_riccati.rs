//! The discrete algebraic Riccati equation (DARE) for fixed-size models, by doubling:
//!
//! ```text
//!     P = Aᵀ P A − Aᵀ P B (R + Bᵀ P B)⁻¹ Bᵀ P A + Q,     K = (R + Bᵀ P B)⁻¹ Bᵀ P A,
//! ```
//!
//! the infinite-horizon LQR of x_{k+1} = A x_k + B u_k with stage cost xᵀQx + uᵀRu and the
//! law u = −K x. Used for the lag-augmented steering law ([`super::lag_lqr`], designed at a
//! short period as the continuous-time law's equivalent) and the terminal cost of the
//! model-predictive law ([`super::mpc`]); both have more states than the 4-state CARE of
//! [`super::riccati`].
//!
//! # Method
//!
//! The structure-preserving doubling algorithm (Chu, Fan, Lin & Wang 2004): with
//! A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q and W_k = I + G_k H_k,
//!
//! ```text
//!     A_{k+1} = A_k W_k⁻¹ A_k,   G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,   H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k,
//! ```
//!
//! H_k → P quadratically (iteration k covers a horizon of 2ᵏ steps), for any stabilisable
//! (A, B) and detectable (A, Q). The result is checked: relative residual at most
//! [`RESIDUAL_TOLERANCE`], P symmetric positive semidefinite, A − B K Schur stable. Any failure
//! is an [`Error::SolverFailed`].

use nalgebra::{SMatrix, SVector};

use crate::error::{Domain, Error, Result};

/// Largest accepted relative residual.
pub const RESIDUAL_TOLERANCE: f64 = 1e-9;
/// Doubling steps at most (2⁶⁰ steps of horizon: far beyond any closed-loop time constant).
const MAX_DOUBLINGS: usize = 60;
/// Relative change of H at which the doubling has converged.
const DOUBLING_TOLERANCE: f64 = 1e-14;

/// The stabilising solution of the DARE and the optimal gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DareSolution<const N: usize, const M: usize> {
    /// The stabilising solution P (N × N, symmetric positive semidefinite).
    pub p: SMatrix<f64, N, N>,
    /// K = (R + BᵀPB)⁻¹BᵀPA (M × N): u = −K x.
    pub gain: SMatrix<f64, M, N>,
    /// Relative residual of P.
    pub residual: f64,
    /// Spectral radius of A − B K (< 1).
    pub spectral_radius: f64,
    /// Doubling steps used.
    pub doublings: usize,
}

fn solver_error(reason: impl Into<String>) -> Error {
    Error::solver(Domain::Control, "DARE (doubling)", reason)
}

/// Solves the DARE for `a` (N × N), `b` (N × M), `q` (N × N, symmetric positive semidefinite)
/// and `r` (M × M, symmetric positive definite). Arguments are checked (names `a`, `b`, `q`,
/// `r`).
pub fn solve_dare<const N: usize, const M: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, M>,
    q: &SMatrix<f64, N, N>,
    r: &SMatrix<f64, M, M>,
) -> Result<DareSolution<N, M>> {
    let d = Domain::Control;
    for (name, finite) in [
        ("a", a.iter().all(|x| x.is_finite())),
        ("b", b.iter().all(|x| x.is_finite())),
        ("q", q.iter().all(|x| x.is_finite())),
        ("r", r.iter().all(|x| x.is_finite())),
    ] {
        if !finite {
            return Err(Error::invalid(d, name, "must be finite"));
        }
    }
    let q = (q + q.transpose()) * 0.5;
    let r = (r + r.transpose()) * 0.5;
    if !is_positive_definite(&r, 0.0) {
        return Err(Error::invalid(
            d,
            "r",
            "must be symmetric positive definite",
        ));
    }
    if !is_positive_definite(&q, 1e-12) {
        return Err(Error::invalid(d, "q", "must be positive semidefinite"));
    }
    let Some(r_inv_bt) = solve(&r, &b.transpose()) else {
        return Err(Error::invalid(
            d,
            "r",
            "must be symmetric positive definite",
        ));
    };
    let identity = SMatrix::<f64, N, N>::identity();
    let mut ak = *a;
    let mut gk = b * r_inv_bt;
    let mut hk = q;
    let mut doublings = 0;
    let mut converged = false;
    while doublings < MAX_DOUBLINGS {
        doublings += 1;
        let w = identity + gk * hk;
        let (Some(w_inv_a), Some(w_inv_g)) = (solve(&w, &ak), solve(&w, &gk)) else {
            return Err(solver_error("singular doubling step (I + G H)"));
        };
        let next_h = hk + ak.transpose() * hk * w_inv_a;
        let next_g = gk + ak * w_inv_g * ak.transpose();
        let next_a = ak * w_inv_a;
        let change = (next_h - hk).norm();
        let scale = next_h.norm();
        hk = (next_h + next_h.transpose()) * 0.5;
        gk = (next_g + next_g.transpose()) * 0.5;
        ak = next_a;
        if !hk.iter().all(|x| x.is_finite()) {
            return Err(solver_error("the iteration diverged (not stabilisable?)"));
        }
        if change <= DOUBLING_TOLERANCE * scale.max(f64::MIN_POSITIVE) {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(solver_error(format!(
            "no convergence in {MAX_DOUBLINGS} doubling steps"
        )));
    }
    let p = hk;
    let btp = b.transpose() * p;
    let Some(gain) = solve(&(r + btp * b), &(btp * a)) else {
        return Err(solver_error("R + BᵀPB is singular"));
    };
    // Residual AᵀPA − AᵀPB K + Q − P.
    let atpa = a.transpose() * p * a;
    let cross = a.transpose() * btp.transpose() * gain;
    let residual_matrix = atpa - cross + q - p;
    let scale = atpa.norm() + cross.norm() + q.norm() + p.norm();
    let residual = if scale > 0.0 {
        residual_matrix.norm() / scale
    } else {
        residual_matrix.norm()
    };
    if residual.is_nan() || residual > RESIDUAL_TOLERANCE {
        return Err(solver_error(format!("residual {residual:e} too large")));
    }
    if !is_positive_definite(&p, 1e-9) {
        return Err(solver_error("P is not positive semidefinite"));
    }
    let spectral_radius = spectral_radius(&(a - b * gain));
    if spectral_radius.is_nan() || spectral_radius >= 1.0 {
        return Err(solver_error(format!(
            "A − BK is not Schur stable (spectral radius {spectral_radius})"
        )));
    }
    Ok(DareSolution {
        p,
        gain,
        residual,
        spectral_radius,
        doublings,
    })
}

// Every index is a constant of the model's layout or a loop variable bounded by the const
// dimensions of these fixed-size matrices: none can be out of range.
/// X = A⁻¹ B by Gaussian elimination with partial pivoting; None if A is singular (a pivot
/// below 10⁻¹⁴ of the largest entry) or the result is not finite.
#[allow(clippy::indexing_slicing)]
pub(crate) fn solve<const N: usize, const K: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, K>,
) -> Option<SMatrix<f64, N, K>> {
    let mut a = *a;
    let mut x = *b;
    let scale = a.amax();
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    for col in 0..N {
        let mut pivot = col;
        for row in col + 1..N {
            if a[(row, col)].abs() > a[(pivot, col)].abs() {
                pivot = row;
            }
        }
        if a[(pivot, col)].abs() <= 1e-14 * scale {
            return None;
        }
        a.swap_rows(col, pivot);
        x.swap_rows(col, pivot);
        let diagonal = a[(col, col)];
        for row in col + 1..N {
            let factor = a[(row, col)] / diagonal;
            if factor != 0.0 {
                for j in col..N {
                    a[(row, j)] -= factor * a[(col, j)];
                }
                for j in 0..K {
                    x[(row, j)] -= factor * x[(col, j)];
                }
            }
        }
    }
    for col in (0..N).rev() {
        let diagonal = a[(col, col)];
        for j in 0..K {
            let mut v = x[(col, j)];
            for k in col + 1..N {
                v -= a[(col, k)] * x[(k, j)];
            }
            x[(col, j)] = v / diagonal;
        }
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// True if the symmetric `m` is positive definite, or positive semidefinite up to
/// `tolerance` relative to its largest entry (an LDLᵀ factorisation whose pivots stay above
/// −tolerance · max|m|, zero pivots skipped).
// Indices are loop variables bounded by N.
#[allow(clippy::indexing_slicing)]
pub(crate) fn is_positive_definite<const N: usize>(m: &SMatrix<f64, N, N>, tolerance: f64) -> bool {
    let scale = m.amax();
    if !scale.is_finite() {
        return false;
    }
    if scale == 0.0 {
        return tolerance > 0.0;
    }
    let floor = tolerance * scale;
    let mut a = *m;
    for k in 0..N {
        let pivot = a[(k, k)];
        if tolerance == 0.0 {
            if pivot.is_nan() || pivot <= 1e-14 * scale {
                return false;
            }
        } else if pivot < -floor {
            return false;
        }
        if pivot.abs() <= floor.max(1e-14 * scale) {
            // A (numerically) zero pivot of a semidefinite matrix: its column must vanish too.
            if (k + 1..N).any(|i| a[(i, k)].abs() > (floor.max(1e-14 * scale) * scale).sqrt()) {
                return false;
            }
            continue;
        }
        for i in k + 1..N {
            let factor = a[(i, k)] / pivot;
            for j in k + 1..N {
                a[(i, j)] -= factor * a[(k, j)];
            }
        }
    }
    true
}

/// Spectral radius of `m` from the growth of its powers: ‖m^(2^j)‖^(1/2^j) after 12 squarings
/// (rescaled at each step so nothing overflows). An upper estimate that converges to ρ(m) as
/// the powers grow; for a defective matrix it errs towards instability.
pub(crate) fn spectral_radius<const N: usize>(m: &SMatrix<f64, N, N>) -> f64 {
    let mut power = *m;
    let mut log_scale = 0.0;
    let mut exponent = 1.0;
    for _ in 0..12 {
        let norm = power.norm();
        if !(norm > 0.0 && norm.is_finite()) {
            return if norm == 0.0 { 0.0 } else { f64::INFINITY };
        }
        power /= norm;
        log_scale += norm.ln() / exponent;
        power = power * power;
        exponent *= 2.0;
    }
    let norm = power.norm();
    if norm == 0.0 {
        return 0.0;
    }
    (log_scale + norm.ln() / exponent).exp()
}

/// Zero-order-hold discretisation over `h` seconds of ẋ = F x + G u: (e^{F h}, ∫₀ʰ e^{F s} ds G),
/// from the exponential of the block matrix [[F, G], [0, 0]] h. `S` must be N + M (checked:
/// None otherwise, or when the exponential cannot be formed).
pub fn zero_order_hold<const N: usize, const M: usize, const S: usize>(
    f: &SMatrix<f64, N, N>,
    g: &SMatrix<f64, N, M>,
    h: f64,
) -> Option<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)> {
    if S != N + M {
        return None;
    }
    let mut block = SMatrix::<f64, S, S>::zeros();
    block.fixed_view_mut::<N, N>(0, 0).copy_from(&(f * h));
    block.fixed_view_mut::<N, M>(0, N).copy_from(&(g * h));
    let e = crate::estimation::expm(&block).ok()?;
    Some((
        e.fixed_view::<N, N>(0, 0).into_owned(),
        e.fixed_view::<N, M>(0, N).into_owned(),
    ))
}

/// u = −K x for a single-input gain stored as a row: the dot product.
pub fn single_input<const N: usize>(gain: &SMatrix<f64, 1, N>, x: &SVector<f64, N>) -> f64 {
    -gain.dot(&x.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix2x1, Matrix3, Matrix3x1, Vector2};

    #[test]
    fn scalar_case_matches_the_closed_form() {
        // p = a² p − a² p² b² / (r + b² p) + q, solved as a quadratic in p.
        let (a, b, q, r) = (1.2_f64, 0.5_f64, 2.0_f64, 0.3_f64);
        let s = solve_dare(
            &SMatrix::<f64, 1, 1>::new(a),
            &SMatrix::<f64, 1, 1>::new(b),
            &SMatrix::<f64, 1, 1>::new(q),
            &SMatrix::<f64, 1, 1>::new(r),
        )
        .unwrap();
        // b² p² + (r − a² r − q b²) p − q r = 0.
        let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
        let p = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        assert!((s.p[(0, 0)] - p).abs() < 1e-12 * p, "{} {p}", s.p[(0, 0)]);
        let k = b * p * a / (r + b * b * p);
        assert!((s.gain[(0, 0)] - k).abs() < 1e-12 * k);
        assert!(s.spectral_radius < 1.0);
    }

    /// The double integrator: P satisfies the DARE to rounding and the loop is stable; the
    /// value function equals the cost of simulating the closed loop.
    #[test]
    fn double_integrator_value_equals_the_simulated_cost() {
        let h = 0.1;
        let a = Matrix2::new(1.0, h, 0.0, 1.0);
        let b = Matrix2x1::new(0.5 * h * h, h);
        let q = Matrix2::new(1.0, 0.0, 0.0, 0.1);
        let r = SMatrix::<f64, 1, 1>::new(0.01);
        let s = solve_dare(&a, &b, &q, &r).unwrap();
        assert!(s.residual < 1e-12);
        let mut x = Vector2::new(1.0, -0.5);
        let value = (x.transpose() * s.p * x)[(0, 0)];
        let mut cost = 0.0;
        for _ in 0..2000 {
            let u = single_input(&s.gain, &x);
            cost += (x.transpose() * q * x)[(0, 0)] + r[(0, 0)] * u * u;
            x = a * x + b * u;
        }
        assert!((cost - value).abs() < 1e-9 * value, "{cost} {value}");
    }

    #[test]
    fn unstabilisable_and_bad_arguments_are_errors() {
        // An unstable mode that the input cannot reach.
        let a = Matrix2::new(1.5, 0.0, 0.0, 0.5);
        let b = Matrix2x1::new(0.0, 1.0);
        let q = Matrix2::identity();
        let r = SMatrix::<f64, 1, 1>::new(1.0);
        assert!(matches!(
            solve_dare(&a, &b, &q, &r),
            Err(Error::SolverFailed { .. })
        ));
        let bad_r = SMatrix::<f64, 1, 1>::new(0.0);
        assert_eq!(
            solve_dare(&a, &b, &q, &bad_r).unwrap_err().argument(),
            Some("r")
        );
        let bad_q = Matrix2::new(1.0, 0.0, 0.0, -1.0);
        assert_eq!(
            solve_dare(&Matrix2::identity(), &b, &bad_q, &r)
                .unwrap_err()
                .argument(),
            Some("q")
        );
        let nan = Matrix2::identity() * f64::NAN;
        assert_eq!(
            solve_dare(&nan, &b, &q, &r).unwrap_err().argument(),
            Some("a")
        );
    }

    #[test]
    fn zero_order_hold_of_a_lag_is_the_closed_form() {
        // ẋ = (u − x)/T: x⁺ = e^{−h/T} x + (1 − e^{−h/T}) u.
        let t = 0.05;
        let f = SMatrix::<f64, 1, 1>::new(-1.0 / t);
        let g = SMatrix::<f64, 1, 1>::new(1.0 / t);
        let (phi, gamma) = zero_order_hold::<1, 1, 2>(&f, &g, 0.02).unwrap();
        let e = (-0.02_f64 / t).exp();
        assert!((phi[(0, 0)] - e).abs() < 1e-15);
        assert!((gamma[(0, 0)] - (1.0 - e)).abs() < 1e-15);
        // A wrong block size is refused.
        assert!(zero_order_hold::<1, 1, 3>(&f, &g, 0.02).is_none());
        // Three states: against a fine Euler integration.
        let f = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -1.0, -2.0, -3.0);
        let g = Matrix3x1::new(0.0, 0.0, 1.0);
        let (phi, gamma) = zero_order_hold::<3, 1, 4>(&f, &g, 0.3).unwrap();
        let mut x = nalgebra::Vector3::new(1.0, 0.0, 0.0);
        let mut y = nalgebra::Vector3::zeros();
        let n = 300_000;
        let dt = 0.3 / n as f64;
        for _ in 0..n {
            x += f * x * dt;
            y += (f * y + g) * dt;
        }
        assert!((phi.column(0) - x).norm() < 1e-5, "{phi} {x}");
        assert!((gamma - y).norm() < 1e-5);
    }
}
