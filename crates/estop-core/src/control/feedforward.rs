//! Steering feed-forward of eq. (18)-(19), written in the curvature κ = 1/R:
//!
//! ```text
//!     η    = b/C_αf − a/C_αr + (a/C_αr) k₃                                  (18)
//!     δ_ff = κ · (m v_x² η / L + L − b k₃)                                   (19)
//! ```
//!
//! It is the steady-state steering that, with δ = −K x + δ_ff, makes the steady-state lateral
//! error zero on a path of constant curvature (the heading error settles at a non-zero value).
//! Written in κ, a straight (κ = 0) gives exactly zero without dividing by R = ∞.

use crate::error::{Domain, Result, finite, non_negative};
use crate::vehicle::Vehicle;

/// Eq. (18)-(19): the feed-forward road-wheel angle, rad, for longitudinal speed `speed` (m/s),
/// path curvature `curvature` (1/m, positive left) and the heading-error gain `k3` (the third
/// entry of K). No checks: the controller calls it every step with validated values.
pub fn steering_feedforward(vehicle: &Vehicle, speed: f64, curvature: f64, k3: f64) -> f64 {
    let Vehicle {
        a,
        b,
        m,
        c_af,
        c_ar,
        ..
    } = *vehicle;
    let l = vehicle.wheelbase();
    let eta = b / c_af - a / c_ar + a / c_ar * k3;
    curvature * (m * speed * speed * eta / l + l - b * k3)
}

/// [`steering_feedforward`] with checked arguments: a valid vehicle, `speed` finite and ≥ 0
/// (the feed-forward is well defined at standstill: δ_ff = κ (L − b k₃)), `curvature` and `k3`
/// finite.
pub fn steering_feedforward_checked(
    vehicle: &Vehicle,
    speed: f64,
    curvature: f64,
    k3: f64,
) -> Result<f64> {
    vehicle.validate()?;
    let d = Domain::Control;
    non_negative(d, "speed", speed)?;
    finite(d, "curvature", curvature)?;
    finite(d, "k3", k3)?;
    Ok(steering_feedforward(vehicle, speed, curvature, k3))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{LqrWeights, lqr_design};
    use nalgebra::{Matrix4, Vector4};
    use proptest::prelude::*;

    #[test]
    fn straight_is_exactly_zero() {
        let v = Vehicle::mkz();
        for speed in [0.0, 1.0, 15.0, 40.0] {
            assert_eq!(steering_feedforward(&v, speed, 0.0, 0.7), 0.0);
        }
        assert_eq!(
            steering_feedforward_checked(&v, f64::NAN, 0.0, 1.0)
                .unwrap_err()
                .argument(),
            Some("speed")
        );
        assert_eq!(
            steering_feedforward_checked(&v, 1.0, f64::INFINITY, 1.0)
                .unwrap_err()
                .argument(),
            Some("curvature")
        );
    }

    #[test]
    fn kinematic_limit_at_standstill_without_feedback() {
        // k₃ = 0, v = 0: the Ackermann angle L κ.
        let v = Vehicle::mkz();
        assert!((steering_feedforward(&v, 0.0, 0.01, 0.0) - 0.0285).abs() < 1e-12);
        // k₃ = 0 at speed: L κ + K_us a_y (the understeer gradient).
        let (s, k) = (20.0, 0.01);
        let expected = v.wheelbase() * k + v.understeer_gradient() * s * s * k;
        assert!((steering_feedforward(&v, s, k, 0.0) - expected).abs() < 1e-12);
    }

    proptest! {
        /// With δ = −K x + δ_ff and ψ̇_des = v κ, the steady state of the error model has
        /// e₁ = 0 (the property eq. 18-19 are derived from), for any speed and curvature.
        #[test]
        fn steady_state_lateral_error_is_zero(speed in 1.0f64..40.0, curvature in -0.1f64..0.1) {
            let v = Vehicle::mkz();
            let d = lqr_design(&v, speed, &LqrWeights::mkz()).unwrap();
            let b1 = d.model.steering_input();
            let b2 = d.model.yaw_rate_input();
            let closed: Matrix4<f64> = d.model.a - b1 * d.gain;
            let ff = steering_feedforward(&v, speed, curvature, d.gain[2]);
            let forcing: Vector4<f64> = b1 * ff + b2 * (speed * curvature);
            let x = closed.lu().solve(&(-forcing)).unwrap();
            let scale = 1.0 + x.norm();
            prop_assert!(x[0].abs() < 1e-9 * scale, "e1 = {}", x[0]);
            prop_assert!(x[1].abs() < 1e-9 * scale && x[3].abs() < 1e-9 * scale);
        }
    }
}
