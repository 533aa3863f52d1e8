//! The matrix exponential e^X for small fixed-size matrices, without allocation.
//!
//! Scaling and squaring with the diagonal [6/6] Padé approximant: X is scaled by 2⁻ˢ so that
//! ‖X/2ˢ‖₁ ≤ ½, where the Padé truncation error is below 10⁻¹⁶ relative
//! ((6!)²/(12!·13!)·(½)¹³ ≈ 2·10⁻¹⁷), then squared s times. The Padé denominator is solved by
//! Gaussian elimination with partial pivoting. (The paper's implementation used a truncated
//! power series; Padé with scaling is accurate for the stiff low-speed model too.)
//!
//! Tested against closed forms here and against `scipy.linalg.expm` from Python (through the
//! filter's discretisation).

use nalgebra::SMatrix;

/// Why e^X could not be formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExpmError {
    /// X has a NaN or infinite entry.
    NonFinite,
    /// ‖X‖ is so large that e^X would overflow (more than 1000 squarings).
    TooLarge,
    /// The Padé denominator is singular (cannot happen for ‖X‖ ≤ ½; reported, not assumed).
    Singular,
}

impl std::fmt::Display for ExpmError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ExpmError::NonFinite => "the matrix has non-finite entries",
            ExpmError::TooLarge => "the matrix norm is too large for the exponential",
            ExpmError::Singular => "the Padé denominator is singular",
        })
    }
}

/// Padé order.
const ORDER: usize = 6;
/// Norm bound after scaling.
const THETA: f64 = 0.5;

/// Induced 1-norm (largest absolute column sum).
fn norm1<const N: usize>(x: &SMatrix<f64, N, N>) -> f64 {
    x.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// e^X.
pub fn expm<const N: usize>(x: &SMatrix<f64, N, N>) -> Result<SMatrix<f64, N, N>, ExpmError> {
    if !x.iter().all(|v| v.is_finite()) {
        return Err(ExpmError::NonFinite);
    }
    let norm = norm1(x);
    let mut squarings: i32 = 0;
    if norm > THETA {
        squarings = (norm / THETA).log2().ceil() as i32;
    }
    if squarings > 1000 {
        return Err(ExpmError::TooLarge);
    }
    let scaled = x * 0.5f64.powi(squarings);
    // Padé coefficients c_k = c_{k−1} (p − k + 1) / (k (2p − k + 1)).
    let identity = SMatrix::<f64, N, N>::identity();
    let mut numerator = identity;
    let mut denominator = identity;
    let mut power = identity;
    let mut c = 1.0;
    for k in 1..=ORDER {
        c *= (ORDER - k + 1) as f64 / (k * (2 * ORDER - k + 1)) as f64;
        power *= scaled;
        numerator += power * c;
        if k % 2 == 0 {
            denominator += power * c;
        } else {
            denominator -= power * c;
        }
    }
    let mut e = solve(denominator, numerator).ok_or(ExpmError::Singular)?;
    for _ in 0..squarings {
        e = e * e;
    }
    if e.iter().all(|v| v.is_finite()) {
        Ok(e)
    } else {
        Err(ExpmError::TooLarge)
    }
}

/// Solves A X = B by Gaussian elimination with partial pivoting; None if A is singular.
// Every index below is a loop variable bounded by the const dimension N of the N × N
// matrices (r, c, k, col, pivot ∈ 0..N), so no indexing can be out of range.
#[allow(clippy::indexing_slicing)]
fn solve<const N: usize>(
    mut a: SMatrix<f64, N, N>,
    mut b: SMatrix<f64, N, N>,
) -> Option<SMatrix<f64, N, N>> {
    let scale = norm1(&a);
    for col in 0..N {
        // Pivot: the largest |a[(r, col)]| for r ≥ col.
        let mut pivot = col;
        let mut largest = 0.0;
        for r in col..N {
            let v = a[(r, col)].abs();
            if v > largest {
                largest = v;
                pivot = r;
            }
        }
        if largest <= f64::EPSILON * scale || largest == 0.0 {
            return None;
        }
        a.swap_rows(col, pivot);
        b.swap_rows(col, pivot);
        let diagonal = a[(col, col)];
        for r in (col + 1)..N {
            let factor = a[(r, col)] / diagonal;
            if factor != 0.0 {
                for c in col..N {
                    a[(r, c)] -= factor * a[(col, c)];
                }
                for c in 0..N {
                    b[(r, c)] -= factor * b[(col, c)];
                }
            }
        }
    }
    // Back substitution.
    for col in (0..N).rev() {
        let diagonal = a[(col, col)];
        for c in 0..N {
            let mut v = b[(col, c)];
            for k in (col + 1)..N {
                v -= a[(col, k)] * b[(k, c)];
            }
            b[(col, c)] = v / diagonal;
        }
    }
    Some(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix3, Matrix4};
    use proptest::prelude::*;

    #[test]
    fn closed_forms() {
        // Rotation generator: e^{[[0, −θ], [θ, 0]]} is the rotation by θ.
        for theta in [0.0, 0.3, 2.0, 40.0] {
            let e = expm(&Matrix2::new(0.0, -theta, theta, 0.0)).unwrap();
            let r = Matrix2::new(theta.cos(), -theta.sin(), theta.sin(), theta.cos());
            assert!((e - r).norm() < 1e-13 * (1.0 + theta), "{theta}");
        }
        // Nilpotent: e^N = I + N + N²/2.
        let n = Matrix3::new(0.0, 2.0, 3.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0);
        let exact = Matrix3::identity() + n + n * n / 2.0;
        assert!((expm(&n).unwrap() - exact).norm() < 1e-13 * exact.norm());
        // Diagonal, including a stiff decay.
        let d = Matrix4::from_diagonal(&nalgebra::Vector4::new(-300.0, -1.0, 0.0, 2.5));
        let e = expm(&d).unwrap();
        for (i, l) in [-300.0f64, -1.0, 0.0, 2.5].iter().enumerate() {
            // 2⁻ˢ scaling then s squarings: relative error grows like 2ˢ ε (s = 10 here).
            assert!((e[(i, i)] - l.exp()).abs() <= 1e-12 * l.exp());
        }
        assert_eq!(
            expm(&Matrix2::new(f64::NAN, 0.0, 0.0, 0.0)),
            Err(ExpmError::NonFinite)
        );
        assert_eq!(
            expm(&(Matrix2::identity() * 1e308)),
            Err(ExpmError::TooLarge)
        );
    }

    proptest! {
        /// e^X e^{−X} = I and e^{X} = (e^{X/2})² for random 4 × 4 matrices.
        #[test]
        fn group_properties(entries in proptest::collection::vec(-2.0f64..2.0, 16)) {
            let x = Matrix4::from_iterator(entries.iter().copied());
            let e = expm(&x).unwrap();
            let inv = expm(&(-x)).unwrap();
            let cond = e.norm() * inv.norm();
            prop_assert!((e * inv - Matrix4::identity()).norm() < 1e-13 * cond);
            let half = expm(&(x * 0.5)).unwrap();
            prop_assert!((half * half - e).norm() < 1e-13 * e.norm().max(1.0));
            // Commutes with X.
            prop_assert!((e * x - x * e).norm() < 1e-12 * e.norm() * x.norm().max(1.0));
        }
    }
}
