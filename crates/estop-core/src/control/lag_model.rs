//! The path-tracking model of eq. (5)-(10) augmented with the steering actuator, and its
//! steady state on a curve.
//!
//! The LQR of eq. (15) commands the road-wheel angle as if it were applied at once. A
//! drive-by-wire steering system applies it after a delay τ_d and a first-order lag T (see
//! `sim::ActuatorSettings::dbw_steering`: 0.02 s and 0.05 s estimated for the MKZ), and at a
//! limited rate. The augmented model makes these part of the plant:
//!
//! ```text
//!     x = [e₁, ė₁, e₂, ė₂, δ, δ_c],   u = δ̇_c,   ψ̇_des = κ v
//!
//!         ⎡ A(v)   B₁(v)     0   ⎤       ⎡0⎤       ⎡B₂(v)⎤
//!     ẋ = ⎢  0    −1/T_e   1/T_e ⎥ x  +  ⎢0⎥ u  +  ⎢  0  ⎥ ψ̇_des
//!         ⎣  0      0        0   ⎦       ⎣1⎦       ⎣  0  ⎦
//! ```
//!
//! with A, B₁, B₂ of eq. (9)-(10) ([`mod@super::path_model`]), δ the actual (measured) road-wheel
//! angle and δ_c the commanded one, whose rate u is the input. The delay is lumped into the lag,
//! T_e = T + τ_d (the first-order approximation of e^{−τ_d s}: its phase at the loop's
//! crossover, well below 1/τ_d, is what matters). Because the input is the command's rate, the
//! rate limit of the steering acts on the input itself and the integrated state δ_c is the
//! command actually sent: a rate-limited command never winds the law up.
//!
//! # Steady state on a curve
//!
//! On a path of constant curvature κ at speed v, eq. (9)-(10) have the equilibrium with
//! e₁ = ė₁ = ė₂ = 0 and (rows 2 and 4)
//!
//! ```text
//!     a₂₃ e₂ + b₂₁ δ = −b₂₂ v κ,     a₄₃ e₂ + b₄₁ δ = −b₄₂ v κ,
//! ```
//!
//! whose solution is the Ackermann-plus-understeer angle δ_ss = (L + K_us v²) κ and the
//! heading error e₂,ss = −b κ + m a v² κ / (L C_αr) (the rear axle's slip angle). The laws of
//! [`super::lag_lqr`] and [`super::mpc`] regulate the deviation x − x_ss with
//! x_ss = [0, 0, e₂,ss, 0, δ_ss, δ_ss]: exact zero lateral error in steady cornering, whatever
//! the gains (the role eq. 18-19 play for the LQR).

use nalgebra::{SMatrix, SVector};

use super::path_model::PathModel;
use crate::error::{Domain, Result, non_negative};
use crate::vehicle::Vehicle;

/// States of the augmented model.
pub const STATES: usize = 6;
/// 6 × 6 matrix of the augmented model.
pub type Matrix6 = SMatrix<f64, STATES, STATES>;
/// State vector [e₁, ė₁, e₂, ė₂, δ, δ_c].
pub type Vector6 = SVector<f64, STATES>;

/// Shortest lumped lag the model accepts, s (a lag much faster than the control period is
/// no lag at all for the law; this keeps 1/T_e finite).
pub const MIN_LAG: f64 = 0.005;

/// What the controller assumes of the steering actuator (the plant has its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringActuatorModel {
    /// First-order time constant T, s (≥ 0).
    pub time_constant: f64,
    /// Pure delay τ_d, s (≥ 0).
    pub delay: f64,
}

impl SteeringActuatorModel {
    /// The MKZ's drive-by-wire steering estimate (`sim::ActuatorSettings::dbw_steering`):
    /// 0.05 s lag, 0.02 s delay.
    pub const fn dbw() -> Self {
        SteeringActuatorModel {
            time_constant: 0.05,
            delay: 0.02,
        }
    }

    /// The lumped lag T_e = T + τ_d, at least [`MIN_LAG`], s.
    pub fn lumped_lag(&self) -> f64 {
        (self.time_constant + self.delay).max(MIN_LAG)
    }

    /// Checks both fields (each finite, in [0, 1] s); `names` are (time constant, delay).
    pub fn validate(&self, names: [&'static str; 2]) -> Result<()> {
        let d = Domain::Control;
        for (name, value) in names.into_iter().zip([self.time_constant, self.delay]) {
            non_negative(d, name, value)?;
            if value > 1.0 {
                return Err(crate::Error::invalid(
                    d,
                    name,
                    format!("must be at most 1 s, got {value}"),
                ));
            }
        }
        Ok(())
    }
}

impl Default for SteeringActuatorModel {
    fn default() -> Self {
        Self::dbw()
    }
}

/// The augmented model at one speed (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagModel {
    /// State matrix (6 × 6).
    pub a: Matrix6,
    /// Input column (the command rate δ̇_c).
    pub b: Vector6,
    /// Disturbance column (ψ̇_des).
    pub e: Vector6,
}

impl LagModel {
    /// The augmented model of `vehicle` at `speed` (m/s, > 0; the caller checks) with the
    /// steering `actuator`.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    pub(crate) fn unchecked(
        vehicle: &Vehicle,
        speed: f64,
        actuator: &SteeringActuatorModel,
    ) -> Self {
        let path = PathModel::unchecked(vehicle, speed);
        let lag = actuator.lumped_lag();
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<4, 4>(0, 0).copy_from(&path.a);
        a.fixed_view_mut::<4, 1>(0, 4)
            .copy_from(&path.steering_input());
        a[(4, 4)] = -1.0 / lag;
        a[(4, 5)] = 1.0 / lag;
        let mut b = Vector6::zeros();
        b[5] = 1.0;
        let mut e = Vector6::zeros();
        e.fixed_view_mut::<4, 1>(0, 0)
            .copy_from(&path.yaw_rate_input());
        LagModel { a, b, e }
    }
}

/// Steady state of eq. (9)-(10) on a curve (see the module documentation): (e₂,ss, δ_ss) for
/// `vehicle` at `speed` (m/s, ≥ 0) on curvature `curvature` (1/m).
pub fn steady_state(vehicle: &Vehicle, speed: f64, curvature: f64) -> (f64, f64) {
    let l = vehicle.wheelbase();
    let v2 = speed * speed;
    let steering = (l + vehicle.understeer_gradient() * v2) * curvature;
    let heading = (-vehicle.b + vehicle.m * vehicle.a * v2 / (l * vehicle.c_ar)) * curvature;
    (heading, steering)
}

/// The steady state as the augmented state x_ss = [0, 0, e₂,ss, 0, δ_ss, δ_c,ss], with the
/// command's steady state taken on `command_curvature` (the curvature one lag ahead, for a
/// command that leads the actual angle).
pub fn steady_state_vector(
    vehicle: &Vehicle,
    speed: f64,
    curvature: f64,
    command_curvature: f64,
) -> Vector6 {
    let (heading, steering) = steady_state(vehicle, speed, curvature);
    let (_, command) = steady_state(vehicle, speed, command_curvature);
    Vector6::from_column_slice(&[0.0, 0.0, heading, 0.0, steering, command])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};
    use proptest::prelude::*;

    proptest! {
        /// The closed form is the equilibrium of eq. (9)-(10): rows 2 and 4 solved numerically.
        #[test]
        fn steady_state_is_the_equilibrium(speed in 0.5f64..40.0, curvature in -0.2f64..0.2) {
            let v = Vehicle::mkz();
            let m = PathModel::new(&v, speed).unwrap();
            let lhs = Matrix2::new(m.a[(1, 2)], m.b[(1, 0)], m.a[(3, 2)], m.b[(3, 0)]);
            let rhs = -Vector2::new(m.b[(1, 1)], m.b[(3, 1)]) * speed * curvature;
            let x = lhs.lu().solve(&rhs).unwrap();
            let (heading, steering) = steady_state(&v, speed, curvature);
            let scale = 1e-12 * (1.0 + x.norm());
            prop_assert!((x[0] - heading).abs() < scale, "{} {}", x[0], heading);
            prop_assert!((x[1] - steering).abs() < scale, "{} {}", x[1], steering);
            // And the augmented model is at rest there with u = 0.
            let model = LagModel::unchecked(&v, speed, &SteeringActuatorModel::dbw());
            let xs = steady_state_vector(&v, speed, curvature, curvature);
            let rate = model.a * xs + model.e * (speed * curvature);
            prop_assert!(rate.norm() < 1e-9 * (1.0 + speed * curvature.abs()), "{rate}");
        }
    }

    #[test]
    fn actuator_rows_and_limits() {
        let v = Vehicle::mkz();
        let model = LagModel::unchecked(&v, 15.0, &SteeringActuatorModel::dbw());
        let t = 0.07;
        assert!((model.a[(4, 4)] + 1.0 / t).abs() < 1e-12);
        assert!((model.a[(4, 5)] - 1.0 / t).abs() < 1e-12);
        assert_eq!(model.a.row(5).norm(), 0.0);
        assert_eq!(
            model.b,
            Vector6::from_column_slice(&[0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        );
        let ideal = SteeringActuatorModel {
            time_constant: 0.0,
            delay: 0.0,
        };
        assert_eq!(ideal.lumped_lag(), MIN_LAG);
        let bad = SteeringActuatorModel {
            time_constant: -0.1,
            delay: 0.0,
        };
        assert_eq!(
            bad.validate(["lag", "delay"]).unwrap_err().argument(),
            Some("lag")
        );
        let bad = SteeringActuatorModel {
            time_constant: 0.1,
            delay: 2.0,
        };
        assert_eq!(
            bad.validate(["lag", "delay"]).unwrap_err().argument(),
            Some("delay")
        );
    }
}
