//! Tyre models: slip angles (eq. 1-2), the paper's linear tyre and a saturating brush (Fiala)
//! tyre limited by the friction circle (eq. 20).
//!
//! Both models take the longitudinal force the brakes (or the drive) ask of an axle and return
//! the forces the axle actually transmits. The linear tyre transmits whatever is asked: its
//! utilisation can exceed 1, which shows a plan that leaves the friction circle without changing
//! the motion, as in the paper's Figures 10-11. The Fiala tyre cannot leave the circle: a
//! longitudinal demand above μ F_z is cut to μ F_z (no ABS: the wheel locks and slides) and the
//! lateral force is limited to what the circle leaves, F_y,max = √((μ F_z)² − F_x²), so a tyre
//! pushed past its limit loses cornering force and the vehicle runs wide or spins.

use crate::error::{Domain, Error, Result};

/// Which tyre model the plant uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TireModel {
    /// The paper's linear tyre, F_y = −C_α α: no saturation.
    #[default]
    Linear,
    /// Brush (Fiala) tyre with one friction coefficient and friction-circle combined slip.
    Fiala,
}

impl TireModel {
    /// The model's name as the Python API spells it (`"linear"` or `"fiala"`).
    pub fn name(self) -> &'static str {
        match self {
            TireModel::Linear => "linear",
            TireModel::Fiala => "fiala",
        }
    }

    /// Forces transmitted by one axle.
    ///
    /// `fx_demand` is the longitudinal force asked by the wheel torque (N, negative when
    /// braking), `alpha` the axle's slip angle (rad), `c_alpha` its cornering stiffness (N/rad),
    /// `fz` its normal load (N) and `mu` the road friction coefficient. Returns (F_x, F_y).
    pub fn forces(self, fx_demand: f64, alpha: f64, c_alpha: f64, fz: f64, mu: f64) -> (f64, f64) {
        match self {
            TireModel::Linear => (fx_demand, linear_lateral_force(alpha, c_alpha)),
            TireModel::Fiala => {
                let limit = mu * fz.max(0.0);
                let fx = fx_demand.clamp(-limit, limit);
                let fy_max = (limit * limit - fx * fx).max(0.0).sqrt();
                (fx, fiala_lateral_force(alpha, c_alpha, fy_max))
            }
        }
    }
}

impl std::str::FromStr for TireModel {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "linear" => Ok(TireModel::Linear),
            "fiala" => Ok(TireModel::Fiala),
            other => Err(Error::invalid(
                Domain::Simulation,
                "tire",
                format!("unknown tyre model {other:?}; expected \"linear\" or \"fiala\""),
            )),
        }
    }
}

/// Eq. (1): front slip angle α_f ≈ (v_y + a ψ̇)/v_x − δ, rad. `vx` must be positive.
pub fn front_slip_angle(vx: f64, vy: f64, yaw_rate: f64, a: f64, steering_angle: f64) -> f64 {
    (vy + a * yaw_rate) / vx - steering_angle
}

/// Eq. (1) in the steered wheel's frame: the ratio of the front contact point's lateral to
/// longitudinal velocity in wheel axes,
///
/// α_f ≈ ((v_y + a ψ̇) cos δ − v_x sin δ) / (v_x cos δ + (v_y + a ψ̇) sin δ),
///
/// which is eq. (1) to first order in δ and, unlike it, zero when the wheel rolls without slip
/// at any steering angle (so a steered linear tyre only dissipates energy). `sin_delta`,
/// `cos_delta` are those of δ; `vx` must be positive. The denominator is kept above 0.1 v_x so
/// that a spinning vehicle cannot divide by zero.
pub fn wheel_slip_angle(
    vx: f64,
    vy: f64,
    yaw_rate: f64,
    a: f64,
    sin_delta: f64,
    cos_delta: f64,
) -> f64 {
    let lateral = vy + a * yaw_rate;
    let across = lateral * cos_delta - vx * sin_delta;
    let along = (vx * cos_delta + lateral * sin_delta).max(0.1 * vx);
    across / along
}

/// Eq. (2): rear slip angle α_r ≈ (v_y − b ψ̇)/v_x, rad. `vx` must be positive.
pub fn rear_slip_angle(vx: f64, vy: f64, yaw_rate: f64, b: f64) -> f64 {
    (vy - b * yaw_rate) / vx
}

/// The paper's linear tyre: F_y = −C_α α, N.
pub fn linear_lateral_force(alpha: f64, c_alpha: f64) -> f64 {
    -c_alpha * alpha
}

/// Fiala's brush tyre with a single friction coefficient, N.
///
/// With the peak lateral force F_y,max (μ F_z for a free-rolling tyre, less under braking), the
/// force is the cubic
///
/// F_y = −C_α α + C_α² |α| α / (3 F_y,max) − C_α³ α³ / (27 F_y,max²)
///
/// up to the sliding angle α_sl = 3 F_y,max / C_α, and −F_y,max · sgn α beyond it (the whole
/// contact patch slides). Fiala writes tan α where this uses α: the slip angles of eq. (1-2)
/// are themselves the small-angle forms (tan α ≈ α); tan α and α differ by under 1.4 % up to
/// the sliding angle of a dry road (≈ 0.2 rad). The slope at α = 0 is −C_α, so at small slip this is
/// the linear tyre; the cubic reaches F_y,max with zero slope at α_sl, so the force is C¹.
pub fn fiala_lateral_force(alpha: f64, c_alpha: f64, fy_max: f64) -> f64 {
    if fy_max <= 0.0 {
        return 0.0;
    }
    let s = c_alpha * alpha / (3.0 * fy_max);
    if s.abs() >= 1.0 {
        return -fy_max * alpha.signum();
    }
    // −C α (1 − |s| + s²/3) with s = C α / (3 F_max) = α / α_sl: the cubic above, factored.
    -c_alpha * alpha * (1.0 - s.abs() + s * s / 3.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    const C: f64 = 120_000.0;
    const FZ: f64 = 8_500.0;

    #[test]
    fn names_round_trip() {
        for model in [TireModel::Linear, TireModel::Fiala] {
            assert_eq!(model.name().parse::<TireModel>().unwrap(), model);
        }
        assert_eq!(
            "pacejka".parse::<TireModel>().unwrap_err().argument(),
            Some("tire")
        );
    }

    #[test]
    fn slip_angles_are_eq_1_and_2() {
        assert_relative_eq!(
            front_slip_angle(10.0, 0.2, 0.1, 1.257, 0.03),
            (0.2 + 0.1257) / 10.0 - 0.03
        );
        assert_relative_eq!(
            rear_slip_angle(10.0, 0.2, 0.1, 1.593),
            (0.2 - 0.1593) / 10.0
        );
    }

    #[test]
    fn wheel_frame_slip_is_eq_1_at_small_steering_and_zero_when_rolling() {
        let (vx, vy, r, a) = (12.0, 0.3, 0.2, 1.257);
        for delta in [1e-4f64, 1e-3, 1e-2] {
            let (s, c) = delta.sin_cos();
            let exact = wheel_slip_angle(vx, vy, r, a, s, c);
            let paper = front_slip_angle(vx, vy, r, a, delta);
            // They differ at second order: ρ δ (ρ − δ) + … with ρ = (v_y + a r)/v_x ≈ 0.046.
            assert!((exact - paper).abs() < 0.1 * delta + 1e-12, "{delta}");
        }
        // A wheel rolling along its own heading has no slip, whatever δ.
        for delta in [0.1f64, 0.3, 0.55] {
            let (s, c) = delta.sin_cos();
            let lateral = vx * delta.tan();
            assert!(wheel_slip_angle(vx, lateral, 0.0, a, s, c).abs() < 1e-15);
            // Eq. (1) would report tan δ − δ.
            assert!(
                (front_slip_angle(vx, lateral, 0.0, a, delta) - (delta.tan() - delta)).abs()
                    < 1e-15
            );
        }
    }

    #[test]
    fn fiala_small_slip_slope_is_the_cornering_stiffness() {
        // Central difference at α = 0: the slope is −C_α to O(h).
        let h = 1e-7;
        let slope = (fiala_lateral_force(h, C, FZ) - fiala_lateral_force(-h, C, FZ)) / (2.0 * h);
        assert_relative_eq!(slope, -C, max_relative = 1e-5);
    }

    #[test]
    fn fiala_saturates_at_mu_fz() {
        let mu = 0.9;
        let (fx, fy) = TireModel::Fiala.forces(0.0, 0.3, C, FZ, mu);
        assert_eq!(fx, 0.0);
        assert_relative_eq!(fy, -mu * FZ, max_relative = 1e-12);
        // Exactly at the sliding angle the cubic meets the limit (C¹ join).
        let alpha_sl = 3.0 * mu * FZ / C;
        assert_relative_eq!(
            fiala_lateral_force(alpha_sl * (1.0 - 1e-9), C, mu * FZ),
            -mu * FZ,
            max_relative = 1e-6
        );
        let (_, fy) = TireModel::Fiala.forces(0.0, -0.3, C, FZ, mu);
        assert_relative_eq!(fy, mu * FZ, max_relative = 1e-12);
    }

    #[test]
    fn braking_takes_lateral_capacity_from_the_friction_circle() {
        let mu = 1.0;
        // Asked for 0.6 μ F_z of braking, the circle leaves 0.8 μ F_z of lateral force.
        let (fx, fy) = TireModel::Fiala.forces(-0.6 * FZ, 0.5, C, FZ, mu);
        assert_relative_eq!(fx, -0.6 * FZ);
        assert_relative_eq!(fy, -0.8 * FZ, max_relative = 1e-12);
        // A demand beyond the circle locks the wheel: μ F_z of braking, no cornering force.
        let (fx, fy) = TireModel::Fiala.forces(-2.0 * FZ, 0.01, C, FZ, mu);
        assert_relative_eq!(fx, -FZ);
        assert_eq!(fy, 0.0);
        // The linear tyre transmits any demand.
        let (fx, fy) = TireModel::Linear.forces(-2.0 * FZ, 0.01, C, FZ, mu);
        assert_eq!((fx, fy), (-2.0 * FZ, -C * 0.01));
    }

    proptest! {
        #[test]
        fn fiala_matches_linear_at_small_slip(alpha in -0.002f64..0.002, mu in 0.3f64..1.2) {
            // |F_fiala − F_lin| / |F_lin| ≈ C|α| / (3 μ F_z): ≤ 3.2 % here.
            let lin = linear_lateral_force(alpha, C);
            let fia = fiala_lateral_force(alpha, C, mu * FZ);
            let bound = C * alpha.abs() / (3.0 * mu * FZ) * 1.01 + 1e-12;
            prop_assert!((fia - lin).abs() <= bound * lin.abs() + 1e-9);
        }

        #[test]
        fn fiala_stays_inside_the_friction_circle(
            fx in -30_000.0f64..30_000.0, alpha in -3.0f64..3.0, mu in 0.1f64..2.0,
            fz in 0.0f64..20_000.0,
        ) {
            let (tx, ty) = TireModel::Fiala.forces(fx, alpha, C, fz, mu);
            prop_assert!(tx.is_finite() && ty.is_finite());
            prop_assert!(tx.hypot(ty) <= mu * fz * (1.0 + 1e-12) + 1e-9);
            // The lateral force opposes the slip and is monotone in |α| (no overshoot).
            prop_assert!(ty * alpha <= 0.0);
            let (_, ty2) = TireModel::Fiala.forces(fx, alpha * 1.1, C, fz, mu);
            prop_assert!(ty2.abs() >= ty.abs() * (1.0 - 1e-12));
        }
    }
}
