//! Quintic polynomial segments in local time τ ∈ [0, T], coefficients in ascending powers
//! (p(τ) = c₀ + c₁τ + … + c₅τ⁵), and the squared-jerk Hessian of eq. (13).

/// Coefficients of one quintic, ascending powers of local time.
pub type Quintic = [f64; 6];

/// Value and first four derivatives of `c` at `tau`: [p, p′, p″, p‴, p⁗].
pub fn derivatives(c: &Quintic, tau: f64) -> [f64; 5] {
    let [c0, c1, c2, c3, c4, c5] = *c;
    [
        c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))),
        c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5))),
        2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5)),
        6.0 * c3 + tau * (24.0 * c4 + tau * 60.0 * c5),
        24.0 * c4 + tau * 120.0 * c5,
    ]
}

/// Value of `c` at `tau` (the first entry of [`derivatives`], computed the same way).
pub fn value(c: &Quintic, tau: f64) -> f64 {
    let [c0, c1, c2, c3, c4, c5] = *c;
    c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
}

/// Value, first and second derivative of `c` at `tau` (the first three entries of
/// [`derivatives`], computed the same way: bit-identical).
pub fn value_rate_acceleration(c: &Quintic, tau: f64) -> [f64; 3] {
    let [c0, c1, c2, c3, c4, c5] = *c;
    [
        c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))),
        c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5))),
        2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5)),
    ]
}

/// k!/(k−3)!, the third-derivative factor of τᵏ (zero for k < 3).
const fn third_derivative_factor(k: usize) -> f64 {
    match k {
        3 => 6.0,
        4 => 24.0,
        5 => 60.0,
        _ => 0.0,
    }
}

/// Entry (k, l) of the jerk Gram matrix of a segment of unit duration (see [`jerk_gram`]).
pub const fn unit_jerk_gram(k: usize, l: usize) -> f64 {
    if k < 3 || l < 3 {
        return 0.0;
    }
    third_derivative_factor(k) * third_derivative_factor(l) / (k + l - 5) as f64
}

/// Entry (k, l) of the jerk Gram matrix G of one segment, G_kl = ∫₀^T (d³τᵏ/dτ³)(d³τˡ/dτ³) dτ
/// = k!/(k−3)! · l!/(l−3)! · T^(k+l−5)/(k+l−5) for k, l ∈ {3, 4, 5} and zero otherwise.
///
/// The squared-jerk integral of a segment is cᵀGc, so G is the per-segment block H of eq. (13)
/// (its Hessian ∇²(∫ jerk² dτ) is 2G; the factor does not change the minimiser).
pub fn jerk_gram(k: usize, l: usize, duration: f64) -> f64 {
    if k < 3 || l < 3 {
        return 0.0;
    }
    unit_jerk_gram(k, l) * duration.powi((k + l - 5) as i32)
}

/// ∫₀^T (p‴(τ))² dτ, exactly: cᵀ G c with G the jerk Gram matrix ([`jerk_gram`]).
pub fn jerk_cost(c: &Quintic, duration: f64) -> f64 {
    let mut cost = 0.0;
    for (k, ck) in c.iter().enumerate().skip(3) {
        for (l, cl) in c.iter().enumerate().skip(3) {
            cost += ck * cl * jerk_gram(k, l, duration);
        }
    }
    cost
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_evaluations_are_bit_identical_to_derivatives() {
        let c = [0.3, -1.0, 2.0, 0.7, -0.4, 0.11];
        for k in 0..200 {
            let tau = -1.0 + 0.0173 * k as f64;
            let d = derivatives(&c, tau);
            assert_eq!(value(&c, tau).to_bits(), d[0].to_bits());
            let [p, v, a] = value_rate_acceleration(&c, tau);
            assert_eq!(
                [p, v, a].map(f64::to_bits),
                [d[0], d[1], d[2]].map(f64::to_bits)
            );
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let c = [0.3, -1.0, 2.0, 0.7, -0.4, 0.11];
        let h = 1e-5;
        for tau in [0.0, 0.4, 1.3] {
            let d = derivatives(&c, tau);
            let (dp, dm) = (derivatives(&c, tau + h), derivatives(&c, tau - h));
            for order in 0..4 {
                let fd = (dp[order] - dm[order]) / (2.0 * h);
                assert!(
                    (fd - d[order + 1]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "order {order}"
                );
            }
        }
    }

    #[test]
    fn jerk_cost_matches_quadrature() {
        let c = [0.0, 1.0, -2.0, 0.5, 0.3, -0.2];
        let t = 1.7;
        let n = 20_000;
        let h = t / n as f64;
        // Simpson's rule is exact for the quartic integrand.
        let f = |tau: f64| derivatives(&c, tau)[3].powi(2);
        let mut s = f(0.0) + f(t);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
        }
        let quad = s * h / 3.0;
        assert!((jerk_cost(&c, t) - quad).abs() < 1e-9 * quad);
    }
}
