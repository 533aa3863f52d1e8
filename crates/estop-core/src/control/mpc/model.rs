//! The prediction model of the model-predictive law: eq. (5)-(10) with the steering actuator
//! ([`crate::control::lag_model`]) plus the speed and the brake actuator, discretised per stage
//! and linearised about a predicted trajectory.
//!
//! ```text
//!     x = [e₁, ė₁, e₂, ė₂, δ, δ_c, v, a],     u = [δ̇_c, d_c]
//!
//!     lateral (first six):  ẋ₆ = A₆(v) x₆ + b δ̇_c + E₆(v) κ v − e₄ ψ̈_des   (lag model, ψ̇_des = κ v)
//!     speed, deceleration:  v̇ = −a,   ȧ = (d_c − a)/T_b
//! ```
//!
//! (ψ̈_des, which the paper's eq. (9)-(10) drop from eq. (8), is known along the previewed
//! path and kept: in a lane change it is what the heading error's dynamics lag behind), a
//! being the actual deceleration, which follows the commanded one d_c through the brake's
//! lumped lag T_b (time constant plus delay). The coupling of speed into the lateral motion is
//! linearised about the predicted speed v̄ and state x̄₆ of each stage:
//!
//! ```text
//!     ẋ₆ ≈ A₆(v̄) x₆ + b δ̇_c + E₆(v̄) κ v̄ + g (v − v̄),    g = ∂A₆/∂v · x̄₆ − [0, 2 v̄ κ, 0, 0, 0, 0]ᵀ,
//! ```
//!
//! the second term of g being the centripetal demand v²κ of eq. (8): braking lowers the lateral
//! force a curve needs, and the QP sees it. Each stage of length h holds u and v − v̄ constant
//! and uses the exact discretisation Φ = e^{A₆ h}, Γ = ∫₀ʰ e^{A₆ s} ds (tabulated over speed
//! at construction, interpolated linearly in log speed), the brake's in closed form.
//!
//! # Axle forces
//!
//! What each axle must transmit for the motion, whatever its tyre: the lateral acceleration
//! a_y = v ψ̇ with ψ̇ = ė₂ + κ v (linearised about the predicted ė₂ and v̄), split between the
//! axles by the steady-state moment balance, F_y,f = m a_y b / L and F_y,r = m a_y a / L (the
//! planner's per-axle model, `planning::friction`); braking split by the front share s,
//! F_x,f = −s m a, F_x,r = −(1 − s) m a; the normal loads with the longitudinal transfer,
//! F_z,f = m (g b + h a)/L, F_z,r = m (g a − h a)/L. (The force of a linear tyre at the
//! measured slip would overstate what a saturating tyre transmits, and so the circle's use.)
//! All are affine in x, so each facet of a polygon inscribed in an axle's friction circle,
//! cos θ F_x + sin θ F_y ≤ c μ F_z, is one linear row; lowering v lowers a_y, which is how the
//! QP sees that braking earlier frees lateral force.

use nalgebra::{SMatrix, SVector};

use crate::GRAVITY;
use crate::control::discrete_riccati::zero_order_hold;
use crate::control::lag_model::{self, LagModel, SteeringActuatorModel};
use crate::control::path_model::PathModel;
use crate::error::{Domain, Error, Result};
use crate::vehicle::Vehicle;

/// States of the prediction model.
pub const STATES: usize = 8;
/// Inputs (command rate, commanded deceleration).
pub const INPUTS: usize = 2;
/// Index of the speed in the state.
pub const SPEED: usize = 6;
/// Index of the actual deceleration in the state.
pub const DECELERATION: usize = 7;
/// Index of the actual road-wheel angle.
pub const STEERING: usize = 4;
/// Index of the commanded road-wheel angle.
pub const COMMAND: usize = 5;

/// Lowest speed of the tabulated lateral model, m/s (the law hands over below its
/// `min_speed`, which is higher).
pub const TABLE_MIN_SPEED: f64 = 1.0;
/// Highest speed of the tabulated lateral model, m/s.
pub const TABLE_MAX_SPEED: f64 = 40.0;
/// Speeds in the table (geometric, ratio ≈ 1.12).
pub const TABLE_SPEEDS: usize = 32;

/// 8 × 8.
pub type Matrix8 = SMatrix<f64, STATES, STATES>;
/// 8 × 2.
pub type Matrix8x2 = SMatrix<f64, STATES, INPUTS>;
/// State vector.
pub type Vector8 = SVector<f64, STATES>;
type Matrix6 = lag_model::Matrix6;
type Vector6 = lag_model::Vector6;

/// Φ(v), Γ(v) of the lateral block over the speed grid.
#[derive(Debug, Clone)]
pub struct LateralTable {
    log_speeds: [f64; TABLE_SPEEDS],
    phi: Vec<Matrix6>,
    gamma: Vec<Matrix6>,
}

impl LateralTable {
    /// Tabulates the exact discretisation over `stage_length` s (the allocation of the
    /// controller's construction; nothing after).
    pub fn new(
        vehicle: &Vehicle,
        actuator: &SteeringActuatorModel,
        stage_length: f64,
    ) -> Result<Self> {
        let mut log_speeds = [0.0; TABLE_SPEEDS];
        let mut phi = Vec::with_capacity(TABLE_SPEEDS);
        let mut gamma = Vec::with_capacity(TABLE_SPEEDS);
        let ratio = (TABLE_MAX_SPEED / TABLE_MIN_SPEED).ln() / (TABLE_SPEEDS - 1) as f64;
        for (i, log_speed) in log_speeds.iter_mut().enumerate() {
            let speed = TABLE_MIN_SPEED * (ratio * i as f64).exp();
            *log_speed = speed.ln();
            let model = LagModel::unchecked(vehicle, speed, actuator);
            let Some((p, g)) =
                zero_order_hold::<6, 6, 12>(&model.a, &Matrix6::identity(), stage_length)
            else {
                return Err(Error::solver(
                    Domain::Control,
                    "model-predictive law",
                    format!("could not discretise the model at {speed} m/s"),
                ));
            };
            phi.push(p);
            gamma.push(g);
        }
        Ok(LateralTable {
            log_speeds,
            phi,
            gamma,
        })
    }

    /// (Φ, Γ) at `speed`, linear in log speed, held outside the grid.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    pub fn at(&self, speed: f64) -> (Matrix6, Matrix6) {
        let last = TABLE_SPEEDS - 1;
        let x = if speed.is_finite() && speed > 0.0 {
            speed.ln()
        } else {
            self.log_speeds[0]
        };
        let x = x.clamp(self.log_speeds[0], self.log_speeds[last]);
        let step = (self.log_speeds[last] - self.log_speeds[0]) / last as f64;
        let i = (((x - self.log_speeds[0]) / step) as usize).min(last - 1);
        let w = ((x - self.log_speeds[i]) / step).clamp(0.0, 1.0);
        let pick = |m: &[Matrix6], j: usize| m.get(j).copied().unwrap_or_else(Matrix6::zeros);
        (
            pick(&self.phi, i) * (1.0 - w) + pick(&self.phi, i + 1) * w,
            pick(&self.gamma, i) * (1.0 - w) + pick(&self.gamma, i + 1) * w,
        )
    }
}

/// One linearised stage: x⁺ = A x + B u + c.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageModel {
    /// A.
    pub a: Matrix8,
    /// B.
    pub b: Matrix8x2,
    /// c.
    pub c: Vector8,
}

/// The brake's lumped lag over one stage: (e^{−h/T_b}, T_b (1 − e^{−h/T_b})).
pub fn brake_decay(brake_lag: f64, h: f64) -> (f64, f64) {
    let e = (-h / brake_lag).exp();
    (e, brake_lag * (1.0 - e))
}

/// The stage of length `h` about the predicted state `bar` (its speed clamped to the table)
/// on curvature `curvature` (see the module documentation).
// Every index is a constant of the model's layout or a loop variable bounded by the const
// dimensions of these fixed-size matrices: none can be out of range.
#[allow(clippy::indexing_slicing)]
pub fn stage(
    vehicle: &Vehicle,
    table: &LateralTable,
    bar: &Vector8,
    curvature: f64,
    yaw_acceleration: f64,
    h: f64,
    brake_lag: f64,
) -> StageModel {
    let v = bar[SPEED].clamp(TABLE_MIN_SPEED, TABLE_MAX_SPEED);
    let (phi, gamma) = table.at(v);
    let path = PathModel::unchecked(vehicle, v);
    let dadv = PathModel::a_speed_derivative(vehicle, v);
    let lateral = bar.fixed_rows::<4>(0).into_owned();
    let mut g = Vector6::zeros();
    g.fixed_rows_mut::<4>(0).copy_from(&(dadv * lateral));
    g[1] -= 2.0 * v * curvature;
    let mut e = Vector6::zeros();
    e.fixed_rows_mut::<4>(0).copy_from(&path.yaw_rate_input());
    // Eq. (8)'s ψ̈_des term, which eq. (9)-(10) neglect: known along the previewed path.
    let mut yaw = Vector6::zeros();
    yaw[3] = -yaw_acceleration;
    let (decay, lag_term) = brake_decay(brake_lag, h);
    let mut a = Matrix8::zeros();
    a.fixed_view_mut::<6, 6>(0, 0).copy_from(&phi);
    a.fixed_view_mut::<6, 1>(0, SPEED).copy_from(&(gamma * g));
    a[(SPEED, SPEED)] = 1.0;
    a[(SPEED, DECELERATION)] = -lag_term;
    a[(DECELERATION, DECELERATION)] = decay;
    let mut b = Matrix8x2::zeros();
    b.fixed_view_mut::<6, 1>(0, 0)
        .copy_from(&gamma.column(COMMAND));
    b[(SPEED, 1)] = -(h - lag_term);
    b[(DECELERATION, 1)] = 1.0 - decay;
    let mut c = Vector8::zeros();
    c.fixed_rows_mut::<6>(0)
        .copy_from(&(gamma * (e * (curvature * v) - g * v + yaw)));
    StageModel { a, b, c }
}

/// An axle of the single-track model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axle {
    /// Front.
    Front,
    /// Rear.
    Rear,
}

/// The axle's forces as affine functions of the state: F = coefficients · x + constant for
/// F_x, F_y and F_z, N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxleForces {
    /// F_x.
    pub fx: (Vector8, f64),
    /// F_y.
    pub fy: (Vector8, f64),
    /// F_z.
    pub fz: (Vector8, f64),
}

impl AxleForces {
    /// The forces of `axle` about the predicted state `bar` on curvature `curvature`.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    pub fn of(vehicle: &Vehicle, axle: Axle, bar: &Vector8, curvature: f64) -> Self {
        let Vehicle {
            a,
            b,
            m,
            cg_height,
            front_brake_share,
            ..
        } = *vehicle;
        let l = vehicle.wheelbase();
        let v_bar = bar[SPEED].max(0.0);
        // ψ̇ = ė₂ + κ v about (ė₂, v̄):  a_y = v ψ̇ ≈ v̄ ė₂ + (2 κ v̄ + ė₂,bar) v − v̄ (ė₂,bar + κ v̄).
        let r_bar = bar[3] + curvature * v_bar;
        let mut ay = Vector8::zeros();
        ay[3] = v_bar;
        ay[SPEED] = curvature * v_bar + r_bar;
        let ay_constant = -v_bar * r_bar;
        let mut fx = Vector8::zeros();
        let mut fz = Vector8::zeros();
        let (lateral_share, fz_constant) = match axle {
            Axle::Front => {
                fx[DECELERATION] = -front_brake_share * m;
                fz[DECELERATION] = m * cg_height / l;
                (m * b / l, m * GRAVITY * b / l)
            }
            Axle::Rear => {
                fx[DECELERATION] = -(1.0 - front_brake_share) * m;
                fz[DECELERATION] = -m * cg_height / l;
                (m * a / l, m * GRAVITY * a / l)
            }
        };
        AxleForces {
            fx: (fx, 0.0),
            fy: (ay * lateral_share, ay_constant * lateral_share),
            fz: (fz, fz_constant),
        }
    }

    /// (F_x, F_y, F_z) at the state `x`.
    pub fn at(&self, x: &Vector8) -> (f64, f64, f64) {
        let f = |(k, c): &(Vector8, f64)| k.dot(x) + c;
        (f(&self.fx), f(&self.fy), f(&self.fz))
    }

    /// The facet cos θ F_x + sin θ F_y − share μ F_z ≤ 0 as (row, bound): row · x ≤ bound.
    pub fn facet(&self, theta: f64, share: f64, mu: f64) -> (Vector8, f64) {
        let (s, c) = theta.sin_cos();
        let row = self.fx.0 * c + self.fy.0 * s - self.fz.0 * (share * mu);
        let bound = share * mu * self.fz.1 - c * self.fx.1 - s * self.fy.1;
        (row, bound)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::lag_model::steady_state_vector;

    fn vehicle() -> Vehicle {
        Vehicle::mkz()
    }

    /// The stage map against a fine explicit integration of the continuous model (with the
    /// v-coupling evaluated exactly, so only the linearisation differs).
    #[test]
    fn stage_matches_a_fine_integration_near_the_linearisation_point() {
        let v = vehicle();
        let actuator = SteeringActuatorModel::dbw();
        let h = 0.05;
        let table = LateralTable::new(&v, &actuator, h).unwrap();
        let kappa = 0.02;
        let bar = Vector8::from_column_slice(&[0.05, 0.1, 0.01, -0.02, 0.03, 0.04, 14.0, 2.0]);
        let stage_model = stage(&v, &table, &bar, kappa, 0.0, h, 0.12);
        let x0 =
            bar + Vector8::from_column_slice(&[0.01, -0.02, 0.002, 0.01, 0.005, -0.004, 0.2, 0.3]);
        let u = SVector::<f64, 2>::new(0.1, 3.0);
        let predicted = stage_model.a * x0 + stage_model.b * u + stage_model.c;
        // Continuous nonlinear-in-v model integrated with tiny Euler steps.
        let mut x = x0;
        let n = 50_000;
        let dt = h / n as f64;
        for _ in 0..n {
            let speed = x[SPEED];
            let lag = LagModel::unchecked(&v, speed, &actuator);
            let x6 = x.fixed_rows::<6>(0).into_owned();
            let dx6 = lag.a * x6 + lag.b * u[0] + lag.e * (kappa * speed);
            let mut dx = Vector8::zeros();
            dx.fixed_rows_mut::<6>(0).copy_from(&dx6);
            dx[SPEED] = -x[DECELERATION];
            dx[DECELERATION] = (u[1] - x[DECELERATION]) / 0.12;
            x += dx * dt;
        }
        let error = (predicted - x).abs();
        // Lateral: first-order in the speed deviation over the stage (0.2 m/s, 0.15 m/s drift).
        assert!(error.fixed_rows::<6>(0).amax() < 2e-3, "{error}");
        // Speed and brake: exact up to the Euler reference's own O(dt) error.
        assert!(error[SPEED] < 1e-6 && error[DECELERATION] < 1e-5, "{error}");
    }

    #[test]
    fn table_interpolates_the_exact_discretisation() {
        let v = vehicle();
        let actuator = SteeringActuatorModel::dbw();
        let table = LateralTable::new(&v, &actuator, 0.05).unwrap();
        for speed in [1.0, 3.3, 12.7, 18.0, 39.0] {
            let model = LagModel::unchecked(&v, speed, &actuator);
            let (phi, gamma) =
                zero_order_hold::<6, 6, 12>(&model.a, &Matrix6::identity(), 0.05).unwrap();
            let (p, g) = table.at(speed);
            assert!(
                (p - phi).amax() < 5e-3 * phi.amax(),
                "{speed}: {}",
                (p - phi).amax()
            );
            assert!((g - gamma).amax() < 5e-3 * gamma.amax(), "{speed}");
        }
    }

    /// In steady cornering the axle forces are the steady-state ones: F_y,f = m a_y b/L.
    #[test]
    fn axle_forces_in_steady_cornering() {
        let v = vehicle();
        let (speed, kappa) = (15.0, 0.02);
        let xs = steady_state_vector(&v, speed, kappa, kappa);
        let mut x = Vector8::zeros();
        x.fixed_rows_mut::<6>(0).copy_from(&xs);
        x[SPEED] = speed;
        let ay = speed * speed * kappa;
        let l = v.wheelbase();
        let (_, fyf, fzf) = AxleForces::of(&v, Axle::Front, &x, kappa).at(&x);
        let (_, fyr, fzr) = AxleForces::of(&v, Axle::Rear, &x, kappa).at(&x);
        assert!((fyf - v.m * ay * v.b / l).abs() < 1e-6 * fyf.abs(), "{fyf}");
        assert!((fyr - v.m * ay * v.a / l).abs() < 1e-6 * fyr.abs(), "{fyr}");
        assert!((fzf + fzr - v.m * GRAVITY).abs() < 1e-9);
        // Braking at 3 m/s² moves load forward and brakes by the share.
        x[DECELERATION] = 3.0;
        let (fx, _, fz) = AxleForces::of(&v, Axle::Front, &x, kappa).at(&x);
        assert!((fx + 0.7 * v.m * 3.0).abs() < 1e-9);
        assert!((fz - fzf - v.m * v.cg_height * 3.0 / l).abs() < 1e-9);
        // The linearisation in v is the tangent of a_y = v (ė₂ + κ v).
        let forces = AxleForces::of(&v, Axle::Front, &x, kappa);
        let mut y = x;
        y[SPEED] += 0.1;
        let (_, fy_linear, _) = forces.at(&y);
        let exact = v.m * v.b / l * (speed + 0.1) * (speed + 0.1) * kappa;
        assert!(
            (fy_linear - exact).abs() < 1e-3 * exact + v.m * 0.01 * kappa,
            "{fy_linear} {exact}"
        );
        // A facet is tight on the circle at its own angle.
        let (fx, fy, fz) = forces.at(&x);
        let theta = fy.atan2(fx);
        let mu = (fx * fx + fy * fy).sqrt() / fz;
        let (row, bound) = forces.facet(theta, 1.0, mu);
        assert!((row.dot(&x) - bound).abs() < 1e-6 * fz);
    }
}
