//! The lag-augmented LQR: eq. (15)'s optimal state feedback designed on the path-tracking model
//! with the steering actuator ([`super::lag_model`]), commanding the steering *rate*.
//!
//! ```text
//!     u = δ̇_c = −K(v) (x − x_ss),    x = [e₁, ė₁, e₂, ė₂, δ, δ_c],
//! ```
//!
//! with δ the measured road-wheel angle, δ_c the command last sent and x_ss the steady state on
//! the path's curvature (the command's on the curvature one lumped lag T_e ahead along the plan,
//! so that it leads the actual angle as the actuator needs). The rate is clamped to the
//! vehicle's limit and integrated into the command, which is clamped to the angle limit: the
//! integrator state *is* the command sent, so a saturated actuator never winds the law up
//! (steering-rate anti-windup by construction).
//!
//! # Design
//!
//! K(v) minimises ∫ (x̃ᵀ Q x̃ + R u²) dt on the augmented model at speed v. It is computed as
//! the discrete LQR of the model held over a short period h = [`DESIGN_PERIOD`] with Q h and
//! R h ([`super::discrete_riccati`]), which converges to the continuous-time gain as h → 0
//! (at 2 ms the difference is far below the model's accuracy), on a geometric speed grid
//! ([`SCHEDULE_SPEEDS`] speeds from 0.5 to 40 m/s), interpolated linearly in log speed and held
//! outside it. The default weights are [`LagLqrWeights::mkz`].

use nalgebra::{SMatrix, SVector};

use super::discrete_riccati::{solve_dare, zero_order_hold};
use super::gain_schedule::{DEFAULT_MAX_SPEED, DEFAULT_MIN_SPEED};
use super::lag_model::{LagModel, STATES, SteeringActuatorModel, Vector6};
use crate::error::{Domain, Error, Result, non_negative, positive};
use crate::vehicle::Vehicle;

/// The gain row on [e₁, ė₁, e₂, ė₂, δ, δ_c].
pub type LagGain = SMatrix<f64, 1, STATES>;

/// Period of the discrete design that stands for the continuous-time LQR, s.
pub const DESIGN_PERIOD: f64 = 0.002;
/// Speeds of the schedule (geometric from 0.5 to 40 m/s, ratio ≈ 1.15).
pub const SCHEDULE_SPEEDS: usize = 32;

/// Weights of the lag-augmented LQR: Q diagonal on [e₁, ė₁, e₂, ė₂, δ, δ_c] (deviations from
/// the steady state) and R on the command rate δ̇_c.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagLqrWeights {
    /// Diagonal of Q (1/m², s²/m², 1/rad², s²/rad², 1/rad², 1/rad²), each ≥ 0.
    pub q: [f64; STATES],
    /// R, s²/rad² (> 0).
    pub r: f64,
}

impl LagLqrWeights {
    /// Default weights for the MKZ (see the module documentation of [`super::law`] for the
    /// runs behind them).
    pub const fn mkz() -> Self {
        LagLqrWeights {
            q: [30.0, 0.0, 1.0, 1.0, 0.0, 1.0],
            r: 0.01,
        }
    }

    /// Checks the weights (names `lag_lqr.q`, `lag_lqr.r`).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        for w in self.q {
            non_negative(d, "lag_lqr.q", w)?;
        }
        positive(d, "lag_lqr.r", self.r)?;
        Ok(())
    }
}

impl Default for LagLqrWeights {
    fn default() -> Self {
        Self::mkz()
    }
}

/// K(v) of the lag-augmented LQR over the speed grid (fixed size: no allocation, cheap to
/// copy into a controller).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagLqrSchedule {
    log_speeds: [f64; SCHEDULE_SPEEDS],
    gains: [LagGain; SCHEDULE_SPEEDS],
    actuator: SteeringActuatorModel,
}

/// Speed of grid node `i` (geometric from the schedule's lowest to its highest speed).
fn grid_speed(i: usize) -> f64 {
    let ratio = (DEFAULT_MAX_SPEED / DEFAULT_MIN_SPEED).ln() / (SCHEDULE_SPEEDS - 1) as f64;
    DEFAULT_MIN_SPEED * (ratio * i as f64).exp()
}

/// The discrete LQR gain of the augmented model at one speed (see the module documentation).
pub fn lag_lqr_gain(
    vehicle: &Vehicle,
    speed: f64,
    actuator: &SteeringActuatorModel,
    weights: &LagLqrWeights,
) -> Result<LagGain> {
    vehicle.validate()?;
    super::path_model::check_speed(Domain::Control, "speed", speed)?;
    actuator.validate(["steering_time_constant", "steering_delay"])?;
    weights.validate()?;
    let model = LagModel::unchecked(vehicle, speed, actuator);
    let h = DESIGN_PERIOD;
    let Some((phi, gamma)) = zero_order_hold::<STATES, 1, { STATES + 1 }>(
        &model.a,
        &SMatrix::<f64, STATES, 1>::from_column_slice(model.b.as_slice()),
        h,
    ) else {
        return Err(Error::solver(
            Domain::Control,
            "lag-augmented LQR",
            format!("could not discretise the model at {speed} m/s"),
        ));
    };
    let q = SMatrix::<f64, STATES, STATES>::from_diagonal(&SVector::from(weights.q)) * h;
    let r = SMatrix::<f64, 1, 1>::new(weights.r * h);
    Ok(solve_dare(&phi, &gamma, &q, &r)?.gain)
}

impl LagLqrSchedule {
    /// Designs the gains for `vehicle` with the assumed steering `actuator` and `weights`
    /// ([`SCHEDULE_SPEEDS`] discrete Riccati solves).
    pub fn new(
        vehicle: &Vehicle,
        actuator: &SteeringActuatorModel,
        weights: &LagLqrWeights,
    ) -> Result<Self> {
        let mut log_speeds = [0.0; SCHEDULE_SPEEDS];
        let mut gains = [LagGain::zeros(); SCHEDULE_SPEEDS];
        for (i, (s, g)) in log_speeds.iter_mut().zip(gains.iter_mut()).enumerate() {
            let speed = grid_speed(i);
            *s = speed.ln();
            *g = lag_lqr_gain(vehicle, speed, actuator, weights)?;
        }
        Ok(LagLqrSchedule {
            log_speeds,
            gains,
            actuator: *actuator,
        })
    }

    /// The actuator the gains were designed for.
    pub fn actuator(&self) -> &SteeringActuatorModel {
        &self.actuator
    }

    /// K at `speed`: linear in log speed between grid nodes, held outside (and for a
    /// non-finite or non-positive speed, the lowest node's).
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    pub fn gain(&self, speed: f64) -> LagGain {
        let first = self.gains[0];
        if !(speed.is_finite() && speed > 0.0) {
            return first;
        }
        let x = speed.ln();
        let last = SCHEDULE_SPEEDS - 1;
        if x <= self.log_speeds[0] {
            return first;
        }
        if x >= self.log_speeds[last] {
            return self.gains[last];
        }
        // Uniform grid in log speed: the node index is direct.
        let step = (self.log_speeds[last] - self.log_speeds[0]) / last as f64;
        let i = (((x - self.log_speeds[0]) / step) as usize).min(last - 1);
        let (x0, x1) = (self.log_speeds[i], self.log_speeds[i + 1]);
        let w = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
        self.gains[i] * (1.0 - w) + self.gains[i + 1] * w
    }

    /// The command rate of the law for the error state `x` and steady state `steady`, rad/s
    /// (before the rate limit).
    pub fn rate(&self, speed: f64, x: &Vector6, steady: &Vector6) -> f64 {
        -self.gain(speed).dot(&(x - steady).transpose())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::lag_model::steady_state_vector;

    #[test]
    fn gains_stabilise_the_continuous_model_and_steer_back() {
        let v = Vehicle::mkz();
        let actuator = SteeringActuatorModel::dbw();
        let s = LagLqrSchedule::new(&v, &actuator, &LagLqrWeights::mkz()).unwrap();
        for speed in [0.5, 2.0, 8.0, 15.0, 25.0, 40.0] {
            let k = s.gain(speed);
            let model = LagModel::unchecked(&v, speed, &actuator);
            let closed = model.a - model.b * k;
            // Hurwitz: e^{A_c h} is Schur for every h > 0.
            let (phi, _) = zero_order_hold::<STATES, 1, { STATES + 1 }>(
                &closed,
                &SMatrix::<f64, STATES, 1>::zeros(),
                0.01,
            )
            .unwrap();
            let rho = super::super::discrete_riccati::spectral_radius(&phi);
            assert!(rho < 1.0, "{speed} m/s: {rho}");
            // Left of the path: the command rate steers right.
            let x = Vector6::from_column_slice(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
            let zero = steady_state_vector(&v, speed, 0.0, 0.0);
            assert!(s.rate(speed, &x, &zero) < 0.0);
        }
    }

    #[test]
    fn interpolation_hits_the_nodes_and_holds_outside() {
        let v = Vehicle::mkz();
        let actuator = SteeringActuatorModel::dbw();
        let w = LagLqrWeights::mkz();
        let s = LagLqrSchedule::new(&v, &actuator, &w).unwrap();
        let node = grid_speed(10);
        let direct = lag_lqr_gain(&v, node, &actuator, &w).unwrap();
        assert!((s.gain(node) - direct).norm() < 1e-9 * direct.norm());
        // Between nodes: within 1 % of a direct design.
        let mid = (grid_speed(12) * grid_speed(13)).sqrt();
        let direct = lag_lqr_gain(&v, mid, &actuator, &w).unwrap();
        assert!((s.gain(mid) - direct).norm() < 1e-2 * direct.norm());
        assert_eq!(s.gain(0.1), s.gain(DEFAULT_MIN_SPEED));
        assert_eq!(s.gain(f64::NAN), s.gain(DEFAULT_MIN_SPEED));
        assert_eq!(s.gain(80.0), s.gain(DEFAULT_MAX_SPEED));
    }

    #[test]
    fn bad_weights_are_named() {
        let v = Vehicle::mkz();
        let a = SteeringActuatorModel::dbw();
        let bad = LagLqrWeights {
            r: 0.0,
            ..LagLqrWeights::mkz()
        };
        assert_eq!(
            LagLqrSchedule::new(&v, &a, &bad).unwrap_err().argument(),
            Some("lag_lqr.r")
        );
        let mut q = LagLqrWeights::mkz().q;
        q[2] = -1.0;
        let bad = LagLqrWeights { q, r: 1.0 };
        assert_eq!(
            LagLqrSchedule::new(&v, &a, &bad).unwrap_err().argument(),
            Some("lag_lqr.q")
        );
    }
}
