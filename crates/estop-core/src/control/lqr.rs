//! The lateral LQR of eq. (15) on the steering input of the path-tracking model.
//!
//! J = ½ ∫ (xᵀQx + δ R δ) dt over the error model of eq. (9)-(10) with input δ only; ψ̇_des is
//! a disturbance that the feed-forward of eq. (18)-(19) cancels in steady state. The gain is
//! K = R⁻¹ B₁ᵀ P with P the stabilising solution of the CARE ([`super::riccati`]) and the
//! steering law is δ = −K x + δ_ff.
//!
//! # Default weights
//!
//! See [`LqrWeights::mkz`] for the chosen Q and R and the closed-loop behaviour behind them.

use nalgebra::{Matrix4, RowVector4, Vector4};

use super::path_model::PathModel;
use super::riccati::{CareSolution, solve_care};
use crate::error::{Domain, Error, Result};
use crate::vehicle::Vehicle;

/// The state-feedback gain K (1 × 4) on x = [e₁, ė₁, e₂, ė₂]: δ = −K x + δ_ff.
pub type Gain = RowVector4<f64>;

/// Weights of eq. (15): Q on the error state, R on the steering angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrWeights {
    /// State weight Q (4 × 4, symmetric positive semidefinite; units 1/m², s²/m², 1/rad²,
    /// s²/rad² on the diagonal).
    pub q: Matrix4<f64>,
    /// Steering weight R (> 0, 1/rad²).
    pub r: f64,
}

impl Default for LqrWeights {
    fn default() -> Self {
        Self::mkz()
    }
}

impl LqrWeights {
    /// Default weights for the MKZ: **Q = diag(30, 0, 1, 1), R = 1**.
    ///
    /// Chosen by closed-loop runs of the canonical lane change (4 m offset over 25 m, stop
    /// from 15 m/s at the last waypoint) on a single-track plant with linear tyres, the
    /// controller at 500 Hz with all of this module (feed-forward, schedule, Kalman filter,
    /// limits), and the paper's sensor noise on yaw and yaw rate except in the "exact" column.
    /// "Corners" are the ±2σ corners of the paper's Table 3 spread (oversteer / understeer)
    /// with brake efficiency 0.85; "lag" is an unmodelled first-order steering actuator.
    /// Peak |e₁| in metres; "unst." means the loop diverged (the tests in
    /// `closed_loop_check.rs` reproduce the chosen row):
    ///
    /// | Q diag, R = 1 | K at 15 m/s | exact | noise | corners | lag 0.1 s | lag 0.15 s | understeer + lag 0.1 s |
    /// |---|---|---|---|---|---|---|---|
    /// | (1, 0, 1, 0) | [1.00, 0.09, 1.88, 0.13] | 0.0038 | 0.0038 | 0.065 / 0.032 | 0.037 | unst. | unst. |
    /// | (10, 0, 1, 0) | [3.16, 0.20, 2.40, 0.14] | 0.0013 | 0.0020 | 0.042 / 0.023 | 0.016 | unst. | unst. |
    /// | (100, 0, 10, 0) | [10.0, 0.43, 2.91, 0.12] | 0.0002 | 0.0015 | 0.025 / 0.014 | unst. | unst. | unst. |
    /// | (10, 0, 1, 0.3) | [3.16, 0.21, 3.53, 0.35] | 0.0066 | 0.0067 | 0.057 / 0.031 | 0.006 | unst. | 0.038 |
    /// | (10, 0, 1, 1) | [3.16, 0.22, 5.11, 0.69] | 0.0147 | 0.0147 | 0.076 / 0.046 | 0.006 | 0.005 | 0.048 |
    /// | **(30, 0, 1, 1)** | **[5.48, 0.32, 5.44, 0.60]** | **0.0077** | **0.0078** | **0.056 / 0.031** | **0.003** | **0.004** | **0.033** |
    /// | (30, 0, 1, 3) | [5.48, 0.34, 8.43, 1.20] | 0.0160 | 0.0160 | 0.077 / 0.048 | 0.010 | 0.008 | 0.047 |
    /// | (10, 0, 1, 3) | [3.16, 0.23, 7.57, 1.33] | 0.0299 | 0.0298 | 0.101 / 0.070 | 0.020 | 0.016 | 0.068 |
    ///
    /// The feed-forward of eq. (18)-(19) does most of the work on the nominal plant, so light
    /// weights already meet the 2 cm target; the weights decide robustness. Without a weight on
    /// ė₂ every design diverges with a 0.1-0.15 s steering lag that the design model does not
    /// have, however e₁ and e₂ are weighted. Weighting ė₂ adds yaw-rate damping (k₄ ≈ 0.6) and
    /// keeps the loop stable with 0.15 s of lag, at the price of a larger transient e₁ in the
    /// lane change (k₃ grows, and the ψ̈_des term the model neglects is then amplified). Q₁₁ = 30
    /// buys back the nominal accuracy and lowers the error from parameter mismatch (the
    /// feed-forward is then wrong). Q₃₃ barely matters (0.1 to 10 changes the results by
    /// < 5 %); ė₁ is not weighted, which makes the loop noise-sensitive (RMS steering rate
    /// +25 %). Closed-loop bandwidth still grows with √(Q₁₁/R): beyond Q₁₁ ≈ 100 sensor noise
    /// and the rate limit destabilise the loop.
    pub const fn mkz() -> Self {
        LqrWeights {
            q: Matrix4::new(
                DEFAULT_Q_E1,
                0.0,
                0.0,
                0.0,
                0.0,
                DEFAULT_Q_E1_RATE,
                0.0,
                0.0,
                0.0,
                0.0,
                DEFAULT_Q_E2,
                0.0,
                0.0,
                0.0,
                0.0,
                DEFAULT_Q_E2_RATE,
            ),
            r: DEFAULT_R,
        }
    }

    /// Checked weights: `q` finite, symmetric and positive semidefinite, `r` finite and > 0.
    pub fn new(q: Matrix4<f64>, r: f64) -> Result<Self> {
        check_q(&q)?;
        check_r(r)?;
        Ok(LqrWeights { q, r })
    }

    /// Checks both weights (see [`LqrWeights::new`]).
    pub fn validate(&self) -> Result<()> {
        check_q(&self.q)?;
        check_r(self.r)
    }
}

/// Default Q₁₁ (weight on e₁), 1/m².
pub const DEFAULT_Q_E1: f64 = 30.0;
/// Default Q₂₂ (weight on ė₁), s²/m².
pub const DEFAULT_Q_E1_RATE: f64 = 0.0;
/// Default Q₃₃ (weight on e₂), 1/rad².
pub const DEFAULT_Q_E2: f64 = 1.0;
/// Default Q₄₄ (weight on ė₂), s²/rad².
pub const DEFAULT_Q_E2_RATE: f64 = 1.0;
/// Default R (weight on δ), 1/rad².
pub const DEFAULT_R: f64 = 1.0;

fn check_q(q: &Matrix4<f64>) -> Result<()> {
    let d = Domain::Control;
    if !q.iter().all(|x| x.is_finite()) {
        return Err(Error::invalid(d, "q", "must be finite"));
    }
    if q.iter().any(|x| x.abs() > crate::error::MAX_MAGNITUDE) {
        return Err(Error::invalid(
            d,
            "q",
            format!("entries must lie within ±{:e}", crate::error::MAX_MAGNITUDE),
        ));
    }
    let scale = q.norm().max(f64::MIN_POSITIVE);
    let asymmetry = (q - q.transpose()).norm();
    if asymmetry > 1e-9 * scale {
        return Err(Error::invalid(
            d,
            "q",
            format!("must be symmetric (‖q − qᵀ‖ = {asymmetry:e})"),
        ));
    }
    let sym = (q + q.transpose()) * 0.5;
    let Some(eigen) = nalgebra::SymmetricEigen::try_new(sym, f64::EPSILON, 200) else {
        return Err(Error::invalid(d, "q", "eigenvalues did not converge"));
    };
    let min = eigen.eigenvalues.min();
    if min < -1e-12 * scale {
        return Err(Error::invalid(
            d,
            "q",
            format!("must be positive semidefinite (smallest eigenvalue {min:e})"),
        ));
    }
    Ok(())
}

fn check_r(r: f64) -> Result<()> {
    crate::error::positive(Domain::Control, "r", r).map(|_| ())
}

/// An LQR design at one speed: the gain and the Riccati solution behind it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrDesign {
    /// K = R⁻¹ B₁ᵀ P.
    pub gain: Gain,
    /// The CARE solution.
    pub care: CareSolution,
    /// The model the gain was designed on.
    pub model: PathModel,
}

/// Eq. (15): the LQR design for `vehicle` at `speed` with `weights`.
pub fn lqr_design(vehicle: &Vehicle, speed: f64, weights: &LqrWeights) -> Result<LqrDesign> {
    weights.validate()?;
    let model = PathModel::new(vehicle, speed)?;
    let b1: Vector4<f64> = model.steering_input();
    let care = solve_care(&model.a, &b1, &weights.q, weights.r)?;
    let gain = (b1.transpose() * care.p) / weights.r;
    Ok(LqrDesign { gain, care, model })
}

/// Eq. (15): the LQR gain K for `vehicle` at `speed` (m/s, > 0) with `weights`.
pub fn lqr_gain(vehicle: &Vehicle, speed: f64, weights: &LqrWeights) -> Result<Gain> {
    lqr_design(vehicle, speed, weights).map(|d| d.gain)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_checked() {
        assert!(LqrWeights::mkz().validate().is_ok());
        let mut q = Matrix4::identity();
        q[(0, 1)] = 0.5;
        assert_eq!(LqrWeights::new(q, 1.0).unwrap_err().argument(), Some("q"));
        let q = Matrix4::from_diagonal(&Vector4::new(1.0, -1.0, 1.0, 0.0));
        assert_eq!(LqrWeights::new(q, 1.0).unwrap_err().argument(), Some("q"));
        let q = Matrix4::identity() * f64::NAN;
        assert_eq!(LqrWeights::new(q, 1.0).unwrap_err().argument(), Some("q"));
        for r in [0.0, -1.0, f64::NAN] {
            assert_eq!(
                LqrWeights::new(Matrix4::identity(), r)
                    .unwrap_err()
                    .argument(),
                Some("r")
            );
        }
    }

    #[test]
    fn gain_stabilises_and_has_expected_signs() {
        let v = Vehicle::mkz();
        for speed in [0.5, 1.0, 5.0, 15.0, 40.0] {
            let d = lqr_design(&v, speed, &LqrWeights::mkz()).unwrap();
            let closed = d.model.a - d.model.steering_input() * d.gain;
            assert!(closed.complex_eigenvalues().iter().all(|l| l.re < 0.0));
            // Left of the path (e₁ > 0) or heading left (e₂ > 0) steers right.
            assert!(d.gain[0] > 0.0 && d.gain[2] > 0.0, "{}", d.gain);
        }
    }
}
