//! The continuous algebraic Riccati equation (CARE) of the LQR of eq. (15):
//!
//! ```text
//!     Aᵀ P + P A − P G P + Q = 0,        G = B R⁻¹ Bᵀ,
//! ```
//!
//! for the 4-state path-tracking model with the single steering input.
//!
//! # Method
//!
//! 1. **Matrix sign function of the Hamiltonian** H = [[A, −G], [−Q, −Aᵀ]] (8 × 8) by Newton's
//!    iteration Z ← (Z/c + c Z⁻¹)/2 with determinant scaling c = |det Z|^(1/8) (Byers 1987).
//!    The stabilising solution spans the stable invariant subspace of H, the null space of
//!    sign(H) + I, so with W = sign(H) partitioned in 4 × 4 blocks P solves the overdetermined
//!    system [W₁₂; W₂₂ + I] P = −[W₁₁ + I; W₂₁] (least squares by QR).
//! 2. **Newton-Kleinman refinement** in defect-correction form: with A_c = A − G P and the
//!    residual 𝓡(P), solve the Lyapunov equation A_cᵀ Δ + Δ A_c = −𝓡(P) (16 × 16 Kronecker
//!    system) and update P ← P + Δ while the residual decreases. This recovers the digits the
//!    sign iteration loses to rounding.
//! 3. **Checks**: relative residual ‖𝓡(P)‖_F / (‖AᵀP‖_F + ‖PA‖_F + ‖PGP‖_F + ‖Q‖_F) at most
//!    [`RESIDUAL_TOLERANCE`], P symmetric positive semidefinite, A − G P Hurwitz (Routh-Hurwitz
//!    on its characteristic polynomial). Any failure is an [`Error::SolverFailed`] — a bad gain
//!    is never returned.
//!
//! The sign iteration fails (a singular iterate, or no convergence) exactly when H has
//! eigenvalues on or near the imaginary axis, i.e. when (A, B) is not stabilisable or (Q, A) not
//! detectable; that is reported, not hidden.

use nalgebra::{Matrix4, SMatrix, SVector, Vector4};

use crate::error::{Domain, Error, Result};

/// Largest accepted relative residual of the returned solution.
pub const RESIDUAL_TOLERANCE: f64 = 1e-10;
/// Iteration cap of the sign function (quadratic convergence needs ~10-20 with scaling).
const SIGN_MAX_ITERATIONS: usize = 100;
/// Relative change of the sign iterate at which it has converged.
const SIGN_TOLERANCE: f64 = 1e-13;
/// Newton-Kleinman refinement steps at most.
const REFINEMENT_STEPS: usize = 4;

type Matrix8 = SMatrix<f64, 8, 8>;
type Matrix16 = SMatrix<f64, 16, 16>;

/// The stabilising solution of the CARE and how good it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CareSolution {
    /// The stabilising solution P (symmetric positive semidefinite).
    pub p: Matrix4<f64>,
    /// Relative residual of P (see the module documentation).
    pub residual: f64,
    /// Sign-function iterations used.
    pub sign_iterations: usize,
    /// Newton-Kleinman refinement steps applied.
    pub refinement_steps: usize,
}

fn solver_error(reason: impl Into<String>) -> Error {
    Error::solver(Domain::Control, "CARE (matrix sign function)", reason)
}

/// Residual 𝓡(P) = AᵀP + PA − PGP + Q and the scale it is measured against.
fn residual(
    a: &Matrix4<f64>,
    g: &Matrix4<f64>,
    q: &Matrix4<f64>,
    p: &Matrix4<f64>,
) -> (Matrix4<f64>, f64) {
    let atp = a.transpose() * p;
    let pa = p * a;
    let pgp = p * g * p;
    let r = atp + pa - pgp + q;
    let scale = atp.norm() + pa.norm() + pgp.norm() + q.norm();
    (r, scale)
}

fn relative(r: &Matrix4<f64>, scale: f64) -> f64 {
    if scale > 0.0 {
        r.norm() / scale
    } else {
        r.norm()
    }
}

/// Solves the CARE AᵀP + PA − P b r⁻¹ bᵀ P + Q = 0 for a single input `b` with weight `r > 0`.
///
/// The arguments must be finite, `q` symmetric positive semidefinite and `r > 0`; these are
/// checked by the callers in [`crate::control::lqr`] and again here (argument names `a`, `b`,
/// `q`, `r`).
pub fn solve_care(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    q: &Matrix4<f64>,
    r: f64,
) -> Result<CareSolution> {
    let d = Domain::Control;
    if !a.iter().all(|x| x.is_finite()) {
        return Err(Error::invalid(d, "a", "must be finite"));
    }
    if !b.iter().all(|x| x.is_finite()) {
        return Err(Error::invalid(d, "b", "must be finite"));
    }
    if !q.iter().all(|x| x.is_finite()) {
        return Err(Error::invalid(d, "q", "must be finite"));
    }
    if !(r.is_finite() && r > 0.0) {
        return Err(Error::invalid(
            d,
            "r",
            format!("must be finite and > 0, got {r}"),
        ));
    }
    let q = (q + q.transpose()) * 0.5;
    let g = b * b.transpose() / r;

    // 1. Sign function of the Hamiltonian.
    let mut z = Matrix8::zeros();
    z.fixed_view_mut::<4, 4>(0, 0).copy_from(a);
    z.fixed_view_mut::<4, 4>(0, 4).copy_from(&(-g));
    z.fixed_view_mut::<4, 4>(4, 0).copy_from(&(-q));
    z.fixed_view_mut::<4, 4>(4, 4).copy_from(&(-a.transpose()));
    let mut iterations = 0;
    let mut converged = false;
    let mut scaling = true;
    while iterations < SIGN_MAX_ITERATIONS {
        iterations += 1;
        let lu = z.lu();
        let det = lu.determinant();
        let Some(inverse) = lu.try_inverse() else {
            return Err(solver_error(
                "singular Hamiltonian iterate: an eigenvalue on the imaginary axis \
                 ((A, B) not stabilisable or (Q, A) not detectable)",
            ));
        };
        let c = if scaling && det.is_finite() && det != 0.0 {
            det.abs().powf(1.0 / 8.0)
        } else {
            1.0
        };
        let next = (z / c + inverse * c) * 0.5;
        if !next.iter().all(|x| x.is_finite()) {
            return Err(solver_error(
                "the sign iteration diverged (non-finite iterate)",
            ));
        }
        let change = (next - z).lp_norm(1);
        let size = next.lp_norm(1);
        z = next;
        // Scaling only helps far from convergence; near it, it would slow the quadratic phase.
        if change < 1e-2 * size {
            scaling = false;
        }
        if change <= SIGN_TOLERANCE * size {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(solver_error(format!(
            "the sign iteration did not converge in {SIGN_MAX_ITERATIONS} iterations \
             (Hamiltonian eigenvalues near the imaginary axis)"
        )));
    }
    let w11 = z.fixed_view::<4, 4>(0, 0).into_owned();
    let w12 = z.fixed_view::<4, 4>(0, 4).into_owned();
    let w21 = z.fixed_view::<4, 4>(4, 0).into_owned();
    let w22 = z.fixed_view::<4, 4>(4, 4).into_owned();
    let identity = Matrix4::<f64>::identity();
    let mut lhs = SMatrix::<f64, 8, 4>::zeros();
    lhs.fixed_view_mut::<4, 4>(0, 0).copy_from(&w12);
    lhs.fixed_view_mut::<4, 4>(4, 0)
        .copy_from(&(w22 + identity));
    let mut rhs = SMatrix::<f64, 8, 4>::zeros();
    rhs.fixed_view_mut::<4, 4>(0, 0)
        .copy_from(&(-(w11 + identity)));
    rhs.fixed_view_mut::<4, 4>(4, 0).copy_from(&(-w21));
    let qr = lhs.qr();
    let qtb = qr.q().transpose() * rhs;
    let Some(p) = qr.r().solve_upper_triangular(&qtb) else {
        return Err(solver_error(
            "rank-deficient invariant subspace (no stabilising solution)",
        ));
    };
    let mut p = (p + p.transpose()) * 0.5;

    // 2. Newton-Kleinman refinement in defect-correction form.
    let (res, scale) = residual(a, &g, &q, &p);
    let mut rel = relative(&res, scale);
    let mut steps = 0;
    for _ in 0..REFINEMENT_STEPS {
        if rel <= f64::EPSILON {
            break;
        }
        let (res, _) = residual(a, &g, &q, &p);
        let closed = a - g * p;
        let Some(delta) = solve_lyapunov(&closed, &res) else {
            break;
        };
        let candidate = p + (delta + delta.transpose()) * 0.5;
        let (cres, cscale) = residual(a, &g, &q, &candidate);
        let crel = relative(&cres, cscale);
        if crel.is_finite() && crel < rel {
            p = candidate;
            rel = crel;
            steps += 1;
        } else {
            break;
        }
    }

    // 3. Checks.
    if !(rel.is_finite() && rel <= RESIDUAL_TOLERANCE) {
        return Err(solver_error(format!(
            "relative residual {rel:e} exceeds {RESIDUAL_TOLERANCE:e}"
        )));
    }
    let Some(eigen) = nalgebra::SymmetricEigen::try_new(p, f64::EPSILON, 200) else {
        return Err(solver_error("eigenvalues of P did not converge"));
    };
    let min_eigenvalue = eigen.eigenvalues.min();
    if min_eigenvalue < -1e-9 * p.norm().max(1.0) {
        return Err(solver_error(format!(
            "P is not positive semidefinite (smallest eigenvalue {min_eigenvalue:e})"
        )));
    }
    if !is_hurwitz(&(a - g * p)) {
        return Err(solver_error("the closed loop A − B K is not Hurwitz"));
    }
    Ok(CareSolution {
        p,
        residual: rel,
        sign_iterations: iterations,
        refinement_steps: steps,
    })
}

/// Solves the Lyapunov equation A_cᵀ X + X A_c = −R through its 16 × 16 Kronecker form
/// (I ⊗ A_cᵀ + A_cᵀ ⊗ I) vec X = −vec R; None if singular.
// Indices: i, j, l ∈ 0..4 index the 4 × 4 matrices, and 4 j + i, 4 j + l, 4 l + i ∈ 0..16 the
// 16 × 16 one, so every index is in range.
#[allow(clippy::indexing_slicing)]
pub(crate) fn solve_lyapunov(closed: &Matrix4<f64>, r: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    let at = closed.transpose();
    let mut k = Matrix16::zeros();
    // vec is column-major: X[(i, j)] ↦ index 4 j + i. (AᵀX)[(i,j)] = Σ_l Aᵀ[(i,l)] X[(l,j)],
    // (X A)[(i,j)] = Σ_l X[(i,l)] A[(l,j)] = Σ_l Aᵀ[(j,l)] X[(i,l)].
    for i in 0..4 {
        for j in 0..4 {
            let row = 4 * j + i;
            for l in 0..4 {
                k[(row, 4 * j + l)] += at[(i, l)];
                k[(row, 4 * l + i)] += at[(j, l)];
            }
        }
    }
    let rhs: SVector<f64, 16> = SVector::from_iterator(r.iter().map(|x| -x));
    let x = k.lu().solve(&rhs)?;
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(Matrix4::from_iterator(x.iter().copied()))
}

/// Coefficients c₁…c₄ of the characteristic polynomial s⁴ + c₁s³ + c₂s² + c₃s + c₄ of a 4 × 4
/// matrix (Faddeev-LeVerrier).
pub(crate) fn characteristic_polynomial(m: &Matrix4<f64>) -> [f64; 4] {
    let identity = Matrix4::<f64>::identity();
    let mut c = [0.0; 4];
    let mut mk = Matrix4::<f64>::zeros();
    let mut previous = 1.0;
    for (k, ck) in c.iter_mut().enumerate() {
        mk = m * (mk + identity * previous);
        let kf = (k + 1) as f64;
        *ck = -mk.trace() / kf;
        previous = *ck;
    }
    c
}

/// Routh-Hurwitz for a quartic: every root of s⁴ + c₁s³ + c₂s² + c₃s + c₄ has a negative real
/// part iff all cᵢ > 0, c₁c₂ − c₃ > 0 and c₁c₂c₃ − c₃² − c₁²c₄ > 0.
pub(crate) fn is_hurwitz(m: &Matrix4<f64>) -> bool {
    let [c1, c2, c3, c4] = characteristic_polynomial(m);
    c1 > 0.0
        && c2 > 0.0
        && c3 > 0.0
        && c4 > 0.0
        && c1 * c2 - c3 > 0.0
        && c1 * c2 * c3 - c3 * c3 - c1 * c1 * c4 > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::path_model::path_model;
    use crate::vehicle::Vehicle;
    use proptest::prelude::*;

    fn check(a: &Matrix4<f64>, b: &Vector4<f64>, q: &Matrix4<f64>, r: f64) -> CareSolution {
        let s = solve_care(a, b, q, r).unwrap();
        let g = b * b.transpose() / r;
        let (res, scale) = residual(a, &g, q, &s.p);
        assert!(relative(&res, scale) <= 1e-9, "residual {}", s.residual);
        assert!(s.residual <= 1e-9);
        // Independent Hurwitz check through the eigenvalues.
        let eig = (a - g * s.p).complex_eigenvalues();
        assert!(eig.iter().all(|l| l.re < 0.0), "{eig}");
        s
    }

    #[test]
    fn scalar_closed_form() {
        // Decoupled diagonal system: each block is a scalar CARE 2 a p − p² b²/r + q = 0 with
        // p = r (a + √(a² + b² q / r)) / b². Only the first state is actuated, so use a
        // diagonal A with stable unactuated states and q on the first only.
        let a = Matrix4::from_diagonal(&Vector4::new(0.7, -1.0, -2.0, -3.0));
        let b = Vector4::new(2.0, 0.0, 0.0, 0.0);
        let q = Matrix4::from_diagonal(&Vector4::new(3.0, 0.0, 0.0, 0.0));
        let r = 0.5;
        let s = check(&a, &b, &q, r);
        let exact = r * (0.7 + (0.49 + 4.0 * 3.0 / r).sqrt()) / 4.0;
        assert!((s.p[(0, 0)] - exact).abs() < 1e-12 * exact);
        assert!(s.p.fixed_view::<3, 3>(1, 1).norm() < 1e-12);
    }

    #[test]
    fn double_integrator_closed_form() {
        // ẍ = u, q = diag(1, 0), r = 1 → K = [1, √2]; embed in the 4-state form twice is not
        // possible with one input, so pad with two stable unactuated unweighted states.
        #[rustfmt::skip]
        let a = Matrix4::new(
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, -1.0, 0.0,
            0.0, 0.0, 0.0, -2.0,
        );
        let b = Vector4::new(0.0, 1.0, 0.0, 0.0);
        let q = Matrix4::from_diagonal(&Vector4::new(1.0, 0.0, 0.0, 0.0));
        let s = check(&a, &b, &q, 1.0);
        let k = b.transpose() * s.p;
        assert!(
            (k[0] - 1.0).abs() < 1e-12 && (k[1] - 2f64.sqrt()).abs() < 1e-12,
            "{k}"
        );
    }

    #[test]
    fn undetectable_is_an_error() {
        // Q does not see the integrators of the path model: no stabilising solution.
        let m = path_model(&Vehicle::mkz(), 10.0).unwrap();
        let q = Matrix4::from_diagonal(&Vector4::new(0.0, 1.0, 0.0, 1.0));
        let err = solve_care(&m.a, &m.steering_input(), &q, 1.0).unwrap_err();
        assert!(matches!(err, Error::SolverFailed { .. }), "{err}");
        // Unstabilisable: an unstable mode the input cannot reach.
        let a = Matrix4::from_diagonal(&Vector4::new(1.0, -1.0, -1.0, -1.0));
        let b = Vector4::new(0.0, 1.0, 0.0, 0.0);
        let err = solve_care(&a, &b, &Matrix4::identity(), 1.0).unwrap_err();
        assert!(matches!(err, Error::SolverFailed { .. }), "{err}");
        assert_eq!(
            solve_care(&a, &b, &Matrix4::identity(), 0.0)
                .unwrap_err()
                .argument(),
            Some("r")
        );
    }

    #[test]
    fn routh_hurwitz_matches_eigenvalues() {
        let stable = Matrix4::from_diagonal(&Vector4::new(-1.0, -2.0, -0.1, -5.0));
        assert!(is_hurwitz(&stable));
        let m = path_model(&Vehicle::mkz(), 10.0).unwrap();
        assert!(!is_hurwitz(&m.a), "A has two integrators");
        let c = characteristic_polynomial(&stable);
        // (s+1)(s+2)(s+0.1)(s+5): c₄ = 1.
        assert!(
            (c[3] - 1.0).abs() < 1e-12 && (c[0] - 8.1).abs() < 1e-12,
            "{c:?}"
        );
    }

    proptest! {
        #![proptest_config(estop_test_support::config(200))]

        /// The path model over the speed range with random diagonal weights: residual ≤ 1e-9
        /// relative and a Hurwitz closed loop.
        #[test]
        fn path_model_residual(
            speed in 0.5f64..40.0,
            q1 in 1e-2f64..1e3, q2 in 0.0f64..10.0, q3 in 1e-2f64..1e3, q4 in 0.0f64..10.0,
            r in 1e-2f64..1e2,
        ) {
            let m = path_model(&Vehicle::mkz(), speed).unwrap();
            let q = Matrix4::from_diagonal(&Vector4::new(q1, q2, q3, q4));
            let s = check(&m.a, &m.steering_input(), &q, r);
            prop_assert!(s.residual <= 1e-9);
        }

        /// Random stabilisable systems with positive definite Q.
        #[test]
        fn random_systems(entries in proptest::collection::vec(-3.0f64..3.0, 20), r in 0.1f64..10.0) {
            let a = Matrix4::from_iterator(entries.iter().take(16).copied());
            let b = Vector4::from_iterator(entries.iter().skip(16).copied());
            prop_assume!(b.norm() > 0.5);
            // Controllability: the Krylov matrix must be well conditioned enough.
            let krylov = nalgebra::Matrix4::from_columns(&[b, a * b, a * a * b, a * a * a * b]);
            let sv = krylov.singular_values();
            prop_assume!(sv.min() > 1e-3 * sv.max());
            let q = Matrix4::identity();
            let s = check(&a, &b, &q, r);
            prop_assert!(s.residual <= 1e-9);
        }
    }
}
