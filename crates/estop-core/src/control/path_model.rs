//! The path-tracking error model of section 2.2: eq. (5)-(10) with the coefficients of Table 2.
//!
//! State x = [e₁, ė₁, e₂, ė₂]ᵀ (lateral error, its rate, heading error, its rate), input
//! u = [δ, ψ̇_des]ᵀ (road-wheel angle, desired yaw rate):
//!
//! ```text
//!         ⎡0   1    0    0  ⎤        ⎡ 0    0  ⎤
//!     A = ⎢0  a₂₂  a₂₃  a₂₄ ⎥    B = ⎢b₂₁  b₂₂ ⎥      ẋ = A x + B u      (eq. 9-10)
//!         ⎢0   0    0    1  ⎥        ⎢ 0    0  ⎥
//!         ⎣0  a₄₂  a₄₃  a₄₄ ⎦        ⎣b₄₁  b₄₂ ⎦
//! ```
//!
//! C_αf and C_αr are the axle cornering stiffnesses of the vehicle (Table 3), so no factor 2
//! appears. The ψ̈_des term of eq. (8) is neglected, as in the paper.

use nalgebra::{Matrix4, Matrix4x2, Vector4};

use crate::error::{Domain, Error, Result};
use crate::planning::MAX_SPEED;
use crate::vehicle::Vehicle;

/// A(v) and B(v) of eq. (9)-(10) at one longitudinal speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathModel {
    /// State matrix A (4 × 4).
    pub a: Matrix4<f64>,
    /// Input matrix B (4 × 2): column 0 is δ, column 1 is ψ̇_des.
    pub b: Matrix4x2<f64>,
}

/// Checks a speed for the error model: finite, > 0 (A has 1/v terms) and at most
/// [`MAX_SPEED`].
pub(crate) fn check_speed(domain: Domain, argument: &'static str, speed: f64) -> Result<f64> {
    if speed.is_finite() && speed > 0.0 && speed <= MAX_SPEED {
        Ok(speed)
    } else {
        Err(Error::invalid(
            domain,
            argument,
            format!("must be finite, > 0 and <= {MAX_SPEED} m/s, got {speed}"),
        ))
    }
}

impl PathModel {
    /// Eq. (9)-(10) for `vehicle` at longitudinal speed `speed` (m/s, > 0).
    pub fn new(vehicle: &Vehicle, speed: f64) -> Result<Self> {
        vehicle.validate()?;
        check_speed(Domain::Control, "speed", speed)?;
        Ok(Self::unchecked(vehicle, speed))
    }

    /// Table 2 without argument checks (the caller guarantees a valid vehicle and speed > 0).
    pub(crate) fn unchecked(vehicle: &Vehicle, speed: f64) -> Self {
        let st = vehicle.single_track(speed);
        // Table 2.
        let a22 = st.vy_vy;
        let a23 = st.lateral_stiffness;
        let a24 = st.vy_yaw_rate;
        let a42 = st.yaw_vy;
        let a43 = st.yaw_coupling;
        let a44 = st.yaw_yaw_rate;
        let b21 = st.vy_steering;
        let b22 = a24 - speed;
        let b41 = st.yaw_steering;
        let b42 = a44;
        #[rustfmt::skip]
        let a_matrix = Matrix4::new(
            0.0, 1.0, 0.0, 0.0,
            0.0, a22, a23, a24,
            0.0, 0.0, 0.0, 1.0,
            0.0, a42, a43, a44,
        );
        #[rustfmt::skip]
        let b_matrix = Matrix4x2::new(
            0.0, 0.0,
            b21, b22,
            0.0, 0.0,
            b41, b42,
        );
        PathModel {
            a: a_matrix,
            b: b_matrix,
        }
    }

    /// dA/dv: the derivative of A with respect to the speed (every speed-dependent entry of
    /// Table 2 in A is c/v, so dA/dv = −(A − A(∞))/v). Used for the exact slope of the gain
    /// schedule.
    pub(crate) fn a_speed_derivative(vehicle: &Vehicle, speed: f64) -> Matrix4<f64> {
        let m = Self::unchecked(vehicle, speed).a;
        let v = speed;
        // Entries (1,1), (1,3), (3,1), (3,3) carry 1/v; (1,2), (3,2) do not.
        #[rustfmt::skip]
        let d = Matrix4::new(
            0.0, 0.0, 0.0, 0.0,
            0.0, -m.m22 / v, 0.0, -m.m24 / v,
            0.0, 0.0, 0.0, 0.0,
            0.0, -m.m42 / v, 0.0, -m.m44 / v,
        );
        d
    }

    /// The steering column B₁ of B (the input the LQR acts on).
    pub fn steering_input(&self) -> Vector4<f64> {
        self.b.column(0).into_owned()
    }

    /// The desired-yaw-rate column B₂ of B (a disturbance to the LQR, cancelled in steady state
    /// by the feed-forward of eq. 18-19).
    pub fn yaw_rate_input(&self) -> Vector4<f64> {
        self.b.column(1).into_owned()
    }
}

/// Eq. (9)-(10): the path-tracking error model of `vehicle` at `speed` (m/s, > 0).
pub fn path_model(vehicle: &Vehicle, speed: f64) -> Result<PathModel> {
    PathModel::new(vehicle, speed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn structure_and_speed_dependence() {
        let v = Vehicle::mkz();
        let m = path_model(&v, 10.0).unwrap();
        // Rows 0 and 2 are the kinematic integrators.
        assert_eq!(m.a.row(0), Matrix4::<f64>::identity().row(1));
        assert_eq!(m.a.row(2), Matrix4::<f64>::identity().row(3));
        assert_eq!(m.b.row(0).norm() + m.b.row(2).norm(), 0.0);
        // a₂₃ = −v a₂₂ and a₄₃ = −v a₄₂ (the e₂ coupling is v times the ė₁ one).
        assert!((m.a[(1, 2)] + 10.0 * m.a[(1, 1)]).abs() < 1e-9);
        assert!((m.a[(3, 2)] + 10.0 * m.a[(3, 1)]).abs() < 1e-9);
        // The derivative matches a central difference.
        let h = 1e-5;
        let fd =
            (path_model(&v, 10.0 + h).unwrap().a - path_model(&v, 10.0 - h).unwrap().a) / (2.0 * h);
        let d = PathModel::a_speed_derivative(&v, 10.0);
        assert!((fd - d).norm() < 1e-6 * d.norm(), "{fd} {d}");
    }

    #[test]
    fn rejects_bad_speed_and_vehicle() {
        let v = Vehicle::mkz();
        for s in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e3] {
            assert_eq!(path_model(&v, s).unwrap_err().argument(), Some("speed"));
        }
        let bad = Vehicle { iz: -1.0, ..v };
        assert_eq!(path_model(&bad, 5.0).unwrap_err().argument(), Some("iz"));
    }
}
