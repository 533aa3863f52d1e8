//! The quintic Hermite parameterisation of a segment: a quintic is fixed by its position,
//! velocity and acceleration at both ends, and its squared-jerk integral is a quadratic form in
//! those six end states.

use crate::planning::polynomial::{Quintic, unit_jerk_gram};

/// Number of end states (and of coefficients) per segment.
pub(crate) const NC: usize = 6;

/// Quintic Hermite basis on σ ∈ [0, 1] in ascending monomial coefficients: row j is the basis
/// function of end datum j of (p₀, T p′₀, T² p″₀, p₁, T p′₁, T² p″₁).
const HERMITE: [[f64; NC]; NC] = [
    [1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
    [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
    [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
    [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
    [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
    [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
];

/// Power of the duration in the scaling of each end datum.
pub(crate) const DATUM_POWER: [i32; NC] = [0, 1, 2, 0, 1, 2];

/// Indices of the end states in a segment's six: start (velocity, acceleration), end (velocity,
/// acceleration), and the two positions.
pub(crate) const START: [usize; 2] = [1, 2];
pub(crate) const END: [usize; 2] = [4, 5];
pub(crate) const POSITIONS: [usize; 2] = [0, 3];

/// K = Mᵀ G(1) M: the unit-interval jerk Gram matrix in the Hermite basis.
// Evaluated at compile time only (see `UNIT_GRAM`): an out-of-range index fails the build.
#[allow(clippy::indexing_slicing)]
const fn unit_gram() -> [[f64; NC]; NC] {
    let mut k = [[0.0; NC]; NC];
    let mut j = 0;
    while j < NC {
        let mut l = 0;
        while l < NC {
            let mut sum = 0.0;
            let mut p = 3;
            while p < NC {
                let mut q = 3;
                while q < NC {
                    sum += HERMITE[j][p] * unit_jerk_gram(p, q) * HERMITE[l][q];
                    q += 1;
                }
                p += 1;
            }
            k[j][l] = sum;
            l += 1;
        }
        j += 1;
    }
    k
}

/// K, evaluated at compile time.
const UNIT_GRAM: [[f64; NC]; NC] = unit_gram();

/// The squared-jerk Gram matrix of one segment of duration `t` in its end states
/// x = (p₀, p′₀, p″₀, p₁, p′₁, p″₁): ∫₀^T (p‴)² dτ = xᵀ G x with G = T⁻⁵ D K D,
/// D = diag(1, T, T², 1, T, T²).
pub(crate) fn segment_gram(t: f64) -> [[f64; NC]; NC] {
    let mut g = UNIT_GRAM;
    for (row, ej) in g.iter_mut().zip(DATUM_POWER) {
        for (entry, el) in row.iter_mut().zip(DATUM_POWER) {
            *entry *= t.powi(ej + el - 5);
        }
    }
    g
}

/// Weights w_d of the end states in the `order`-th derivative (0, 1 or 2) at σ = τ/T of a
/// segment of duration `t`: p⁽ᵒʳᵈᵉʳ⁾(τ) = Σ_d w_d e_d with e = (p₀, p′₀, p″₀, p₁, p′₁, p″₁).
pub(crate) fn derivative_weights(order: usize, sigma: f64, t: f64) -> [f64; NC] {
    let mut w = [0.0; NC];
    for ((wd, basis), power) in w.iter_mut().zip(&HERMITE).zip(DATUM_POWER) {
        // d^order/dσ^order of Σ_k basis_k σ^k.
        let mut value = 0.0;
        let mut sigma_power = 1.0;
        for (k, &c) in basis.iter().enumerate().skip(order) {
            let falling: f64 = (0..order).map(|j| (k - j) as f64).product();
            value += c * falling * sigma_power;
            sigma_power *= sigma;
        }
        *wd = value * t.powi(power - order as i32);
    }
    w
}

/// Ascending τ-coefficients of the quintic with end states `ends` = (p₀, p′₀, p″₀, p₁, p′₁, p″₁)
/// over duration `t`.
pub(crate) fn monomial(ends: &[f64; NC], t: f64) -> Quintic {
    let mut scaled = [0.0; NC];
    for ((s, e), power) in scaled.iter_mut().zip(ends).zip(DATUM_POWER) {
        *s = e * t.powi(power);
    }
    let mut c = [0.0; NC];
    let mut t_power = 1.0;
    for (k, ck) in c.iter_mut().enumerate() {
        let dk: f64 = HERMITE
            .iter()
            .zip(&scaled)
            .map(|(basis, s)| basis.get(k).copied().unwrap_or(0.0) * s)
            .sum();
        *ck = dk / t_power;
        t_power *= t;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::polynomial::{derivatives, jerk_cost};

    #[test]
    fn monomial_reproduces_the_end_states_and_gram_the_cost() {
        let ends = [0.3, -1.2, 0.7, 2.0, 0.4, -0.9];
        for t in [0.05, 1.0, 7.5] {
            let c = monomial(&ends, t);
            let (d0, d1) = (derivatives(&c, 0.0), derivatives(&c, t));
            let got = [d0[0], d0[1], d0[2], d1[0], d1[1], d1[2]];
            for (g, e) in got.iter().zip(&ends) {
                assert!(
                    (g - e).abs() < 1e-9 * (1.0 + e.abs()),
                    "{got:?} vs {ends:?} at T = {t}"
                );
            }
            let g = segment_gram(t);
            let mut quad = 0.0;
            for (j, row) in g.iter().enumerate() {
                for (l, gjl) in row.iter().enumerate() {
                    quad += ends[j] * gjl * ends[l];
                }
            }
            let exact = jerk_cost(&c, t);
            assert!((quad - exact).abs() < 1e-9 * exact, "{quad} vs {exact}");
            for sigma in [0.0, 0.3, 1.0] {
                let d = derivatives(&c, sigma * t);
                for (order, &want) in d.iter().enumerate().take(3) {
                    let w = derivative_weights(order, sigma, t);
                    let got: f64 = w.iter().zip(&ends).map(|(w, e)| w * e).sum();
                    assert!(
                        (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                        "{order}: {got} vs {want}"
                    );
                }
            }
        }
    }
}
