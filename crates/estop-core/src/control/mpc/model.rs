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
//! F_x,f = −s m a, F_x,r = −(1 − s) m a; the normal loads with the longitudinal transfer
//! ([`Vehicle::static_axle_loads`], [`Vehicle::load_transfer`]), F_z,f = m (g b + h a)/L,
//! F_z,r = m (g a − h a)/L. (The force of a linear tyre at the measured slip would overstate
//! what a saturating tyre transmits, and so the circle's use.)
//! All are affine in x, so each facet of a polygon inscribed in an axle's friction circle,
//! cos θ F_x + sin θ F_y ≤ c μ F_z, is one linear row; lowering v lowers a_y, which is how the
//! QP sees that braking earlier frees lateral force.

use nalgebra::{SMatrix, SVector};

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

/// Scales of the state in the QP: the solver works on x̂ = x / scale (each variable of order
/// one over a stop).
pub const STATE_SCALE: [f64; STATES] = [0.1, 0.5, 0.05, 0.2, 0.05, 0.05, 1.0, 1.0];
/// Scales of the input in the QP (û = u / scale).
pub const INPUT_SCALE: [f64; INPUTS] = [0.3, 1.0];
/// 1 / [`STATE_SCALE`].
const INVERSE_STATE_SCALE: [f64; STATES] = reciprocals(STATE_SCALE);

// Every index is a constant of the model's layout or a loop variable bounded by the const
// dimensions of these fixed-size matrices: none can be out of range.
#[allow(clippy::indexing_slicing)]
const fn reciprocals<const N: usize>(x: [f64; N]) -> [f64; N] {
    let mut out = [0.0; N];
    let mut i = 0;
    while i < N {
        out[i] = 1.0 / x[i];
        i += 1;
    }
    out
}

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
    pub fn at(&self, speed: f64) -> (Matrix6, Matrix6) {
        match self.bracket(speed) {
            Some(([(phi0, gamma0), (phi1, gamma1)], w)) => {
                (phi0 * (1.0 - w) + phi1 * w, gamma0 * (1.0 - w) + gamma1 * w)
            }
            None => (Matrix6::zeros(), Matrix6::zeros()),
        }
    }

    /// The tables' (Φ, Γ) at the two tabulated speeds about `speed` and the weight of the
    /// upper one, in [0, 1] ([`LateralTable::at`] interpolates between them). None only for a
    /// table without entries, which [`LateralTable::new`] does not build.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing, clippy::type_complexity)]
    fn bracket(&self, speed: f64) -> Option<([(&Matrix6, &Matrix6); 2], f64)> {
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
        let lower = (self.phi.get(i)?, self.gamma.get(i)?);
        let upper = (self.phi.get(i + 1)?, self.gamma.get(i + 1)?);
        Some(([lower, upper], w))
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

/// The brake's lumped lag over one stage: its decay e^{−h/T_b} and T_b (1 − e^{−h/T_b})
/// ([`brake_decay`]), the same for every stage of a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakeStage {
    /// Stage length h, s.
    pub h: f64,
    /// e^{−h/T_b}.
    pub decay: f64,
    /// T_b (1 − e^{−h/T_b}), s.
    pub lag_term: f64,
}

impl BrakeStage {
    /// The brake of lumped lag `brake_lag` over stages of `h` s.
    pub fn new(brake_lag: f64, h: f64) -> Self {
        let (decay, lag_term) = brake_decay(brake_lag, h);
        BrakeStage { h, decay, lag_term }
    }
}

/// [`stage`] in the QP's scaled variables x̂ = x / [`STATE_SCALE`], û = u / [`INPUT_SCALE`]:
/// Â = S⁻¹ A S, B̂ = S⁻¹ B S_u, ĉ = S⁻¹ c, into `a`, `b`, `c`. The same model, computed from
/// its structure: of g (the speed coupling), of the yaw-rate input E₆ and of the ψ̈_des term only
/// the ė₁ and ė₂ rows are non-zero (every speed-dependent entry of eq. (9)-(10) is a
/// coefficient over v), so only Γ's columns 1, 3 and the command's are interpolated.
// Every index is a constant of the model's layout or a loop variable bounded by the const
// dimensions of these fixed-size matrices: none can be out of range.
#[allow(clippy::indexing_slicing, clippy::too_many_arguments)]
pub fn scaled_stage(
    vehicle: &Vehicle,
    table: &LateralTable,
    bar: &Vector8,
    curvature: f64,
    yaw_acceleration: f64,
    brake: &BrakeStage,
    a: &mut Matrix8,
    b: &mut Matrix8x2,
    c: &mut Vector8,
) {
    let s = &STATE_SCALE;
    let inv = &INVERSE_STATE_SCALE;
    let v = bar[SPEED].clamp(TABLE_MIN_SPEED, TABLE_MAX_SPEED);
    *a = Matrix8::zeros();
    *b = Matrix8x2::zeros();
    *c = Vector8::zeros();
    let Some(([(phi0, gamma0), (phi1, gamma1)], w)) = table.bracket(v) else {
        return;
    };
    let st = vehicle.single_track(v);
    // g = ∂A₆/∂v · x̄₆ − [0, 2 v κ, 0, 0, 0, 0] (rows 1 and 3), E₆ = [0, a₂₄ − v, 0, a₄₄, 0, 0].
    let (e1_rate, e2_rate) = (bar[1], bar[3]);
    let g1 = -st.vy_vy / v * e1_rate - st.vy_yaw_rate / v * e2_rate - 2.0 * v * curvature;
    let g3 = -st.yaw_vy / v * e1_rate - st.yaw_yaw_rate / v * e2_rate;
    let yaw_rate_input = (st.vy_yaw_rate - v, st.yaw_yaw_rate);
    let w1 = yaw_rate_input.0 * (curvature * v) - g1 * v;
    let w3 = yaw_rate_input.1 * (curvature * v) - g3 * v - yaw_acceleration;
    let gamma = |i: usize, j: usize| gamma0[(i, j)] * (1.0 - w) + gamma1[(i, j)] * w;
    for i in 0..6 {
        for j in 0..6 {
            a[(i, j)] = (phi0[(i, j)] * (1.0 - w) + phi1[(i, j)] * w) * (s[j] * inv[i]);
        }
        let (gamma1_i, gamma3_i) = (gamma(i, 1), gamma(i, 3));
        a[(i, SPEED)] = (gamma1_i * g1 + gamma3_i * g3) * (s[SPEED] * inv[i]);
        b[(i, 0)] = gamma(i, COMMAND) * (INPUT_SCALE[0] * inv[i]);
        c[i] = (gamma1_i * w1 + gamma3_i * w3) * inv[i];
    }
    a[(SPEED, SPEED)] = 1.0;
    a[(SPEED, DECELERATION)] = -brake.lag_term * (s[DECELERATION] * inv[SPEED]);
    a[(DECELERATION, DECELERATION)] = brake.decay;
    b[(SPEED, 1)] = -(brake.h - brake.lag_term) * (INPUT_SCALE[1] * inv[SPEED]);
    b[(DECELERATION, 1)] = (1.0 - brake.decay) * (INPUT_SCALE[1] * inv[DECELERATION]);
}

/// An axle of the single-track model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axle {
    /// Front.
    Front,
    /// Rear.
    Rear,
}

/// The axle's forces as affine functions of the state, on the only states they depend on
/// (F_x and F_z on the deceleration a, F_y on ė₂ and v), N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxleForces {
    /// ∂F_x/∂a (F_x has no constant term).
    pub fx_deceleration: f64,
    /// ∂F_y/∂ė₂.
    pub fy_heading_rate: f64,
    /// ∂F_y/∂v.
    pub fy_speed: f64,
    /// F_y's constant term.
    pub fy_constant: f64,
    /// ∂F_z/∂a.
    pub fz_deceleration: f64,
    /// F_z's constant term (the static load).
    pub fz_constant: f64,
}

/// One facet cos θ F_x + sin θ F_y − share μ F_z ≤ 0 of an axle's polygon as a row on the
/// states it involves: ė₂ · `heading_rate` + v · `speed` + a · `deceleration` ≤ `bound`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facet {
    /// Coefficient of ė₂.
    pub heading_rate: f64,
    /// Coefficient of v.
    pub speed: f64,
    /// Coefficient of a.
    pub deceleration: f64,
    /// Right-hand side.
    pub bound: f64,
}

impl Facet {
    /// The row as a full state vector (row · x ≤ bound).
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    pub fn row(&self) -> Vector8 {
        let mut row = Vector8::zeros();
        row[3] = self.heading_rate;
        row[SPEED] = self.speed;
        row[DECELERATION] = self.deceleration;
        row
    }
}

impl AxleForces {
    /// The forces of `axle` about the predicted state `bar` on curvature `curvature`.
    pub fn of(vehicle: &Vehicle, axle: Axle, bar: &Vector8, curvature: f64) -> Self {
        let Vehicle {
            a,
            b,
            m,
            front_brake_share,
            ..
        } = *vehicle;
        let l = vehicle.wheelbase();
        let v_bar = bar[SPEED].max(0.0);
        // ψ̇ = ė₂ + κ v about (ė₂, v̄):  a_y = v ψ̇ ≈ v̄ ė₂ + (2 κ v̄ + ė₂,bar) v − v̄ (ė₂,bar + κ v̄).
        let r_bar = bar[3] + curvature * v_bar;
        let (fz_front, fz_rear) = vehicle.static_axle_loads();
        // The deceleration a is −a_x: per unit of it the front gains what the rear gains per
        // unit of a_x.
        let transfer = vehicle.load_transfer(1.0);
        let (brake_share, lateral_share, fz_deceleration, fz_constant) = match axle {
            Axle::Front => (front_brake_share, m * b / l, transfer, fz_front),
            Axle::Rear => (1.0 - front_brake_share, m * a / l, -transfer, fz_rear),
        };
        AxleForces {
            fx_deceleration: -brake_share * m,
            fy_heading_rate: v_bar * lateral_share,
            fy_speed: (curvature * v_bar + r_bar) * lateral_share,
            fy_constant: -v_bar * r_bar * lateral_share,
            fz_deceleration,
            fz_constant,
        }
    }

    /// (F_x, F_y, F_z) at the state `x`.
    pub fn at(&self, x: &Vector8) -> (f64, f64, f64) {
        let (heading_rate, speed, deceleration) = (x[3], x[SPEED], x[DECELERATION]);
        (
            self.fx_deceleration * deceleration,
            self.fy_heading_rate * heading_rate + self.fy_speed * speed + self.fy_constant,
            self.fz_deceleration * deceleration + self.fz_constant,
        )
    }

    /// The facet cos θ F_x + sin θ F_y − share μ F_z ≤ 0.
    pub fn facet(&self, theta: f64, share: f64, mu: f64) -> Facet {
        let (s, c) = theta.sin_cos();
        self.facet_towards(c, s, share, mu)
    }

    /// [`AxleForces::facet`] with the normal (cos θ, sin θ) given.
    pub fn facet_towards(&self, cos: f64, sin: f64, share: f64, mu: f64) -> Facet {
        let limit = share * mu;
        Facet {
            heading_rate: sin * self.fy_heading_rate,
            speed: sin * self.fy_speed,
            deceleration: cos * self.fx_deceleration - limit * self.fz_deceleration,
            bound: limit * self.fz_constant - sin * self.fy_constant,
        }
    }

    /// The two facets whose normals lie `spread` = (sin, cos) of the spread angle either side
    /// of the force's direction at `bar` (θ = atan2(F_y, F_x), or π, pure braking, where the
    /// force vanishes), at θ − spread and θ + spread: [`AxleForces::facet`] at those angles, by
    /// the angle-sum formulas; and F_z at `bar`.
    pub fn facet_pair(
        &self,
        bar: &Vector8,
        spread: (f64, f64),
        share: f64,
        mu: f64,
    ) -> ([Facet; 2], f64) {
        let (fx, fy, fz) = self.at(bar);
        let magnitude = (fx * fx + fy * fy).sqrt();
        let (cos, sin) = if magnitude > 1e-3 * fz.abs() {
            (fx / magnitude, fy / magnitude)
        } else {
            (-1.0, 0.0)
        };
        let (sin_s, cos_s) = spread;
        let facets = [
            self.facet_towards(
                cos * cos_s + sin * sin_s,
                sin * cos_s - cos * sin_s,
                share,
                mu,
            ),
            self.facet_towards(
                cos * cos_s - sin * sin_s,
                sin * cos_s + cos * sin_s,
                share,
                mu,
            ),
        ];
        (facets, fz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GRAVITY;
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

    /// The scaled stage is S⁻¹ A S, S⁻¹ B S_u, S⁻¹ c of the stage model, over speeds, states,
    /// curvatures and yaw accelerations.
    #[test]
    fn scaled_stage_is_the_stage_model_scaled() {
        let v = vehicle();
        let actuator = SteeringActuatorModel::dbw();
        let h = 0.05;
        let table = LateralTable::new(&v, &actuator, h).unwrap();
        let brake = BrakeStage::new(0.12, h);
        let s = Matrix8::from_diagonal(&Vector8::from_column_slice(&STATE_SCALE));
        let s_inv = s.try_inverse().unwrap();
        let s_u = SMatrix::<f64, 2, 2>::from_diagonal(&SVector::<f64, 2>::from(INPUT_SCALE));
        for (speed, kappa, yaw) in [
            (0.5, 0.0, 0.0),
            (3.0, -0.05, 0.4),
            (14.0, 0.02, -0.1),
            (45.0, 0.01, 0.0),
        ] {
            let bar = Vector8::from_column_slice(&[0.05, 0.1, 0.01, -0.02, 0.03, 0.04, speed, 2.0]);
            let model = stage(&v, &table, &bar, kappa, yaw, h, 0.12);
            let (mut a, mut b, mut c) = (Matrix8::zeros(), Matrix8x2::zeros(), Vector8::zeros());
            scaled_stage(&v, &table, &bar, kappa, yaw, &brake, &mut a, &mut b, &mut c);
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * (1.0 + y.abs());
            let a_ref = s_inv * model.a * s;
            let b_ref = s_inv * model.b * s_u;
            let c_ref = s_inv * model.c;
            assert!(
                a.iter().zip(a_ref.iter()).all(|(x, y)| close(*x, *y)),
                "{speed}: {a} {a_ref}"
            );
            assert!(
                b.iter().zip(b_ref.iter()).all(|(x, y)| close(*x, *y)),
                "{speed}"
            );
            assert!(
                c.iter().zip(c_ref.iter()).all(|(x, y)| close(*x, *y)),
                "{speed}"
            );
        }
    }

    /// The facet pair is the facets at the force's angle ∓ the spread (π where the force
    /// vanishes), and the facet's row is the affine forms' combination.
    #[test]
    fn facet_pair_is_the_facets_either_side_of_the_force() {
        let v = vehicle();
        let spread = 0.2618_f64;
        for (heading_rate, speed, deceleration, kappa) in [
            (0.02, 15.0, 2.0, 0.02),
            (-0.1, 8.0, 0.0, -0.05),
            (0.0, 10.0, 0.0, 0.0),
        ] {
            let bar = Vector8::from_column_slice(&[
                0.0,
                0.0,
                0.0,
                heading_rate,
                0.0,
                0.0,
                speed,
                deceleration,
            ]);
            for axle in [Axle::Front, Axle::Rear] {
                let forces = AxleForces::of(&v, axle, &bar, kappa);
                let (fx, fy, fz) = forces.at(&bar);
                let theta = if fx.hypot(fy) > 1e-3 * fz.abs() {
                    fy.atan2(fx)
                } else {
                    std::f64::consts::PI
                };
                let (pair, load) = forces.facet_pair(&bar, spread.sin_cos(), 0.9, 0.8);
                assert_eq!(load, fz);
                for (facet, side) in pair.iter().zip([-1.0, 1.0]) {
                    let reference = forces.facet(theta + side * spread, 0.9, 0.8);
                    let scale = fz.abs();
                    assert!(
                        (facet.row() - reference.row()).amax() < 1e-12 * scale * speed.max(1.0)
                    );
                    assert!((facet.bound - reference.bound).abs() < 1e-12 * scale * speed * speed);
                    // The row at a state is cos θ F_x + sin θ F_y − share μ F_z minus its constant.
                    let x = bar
                        + Vector8::from_column_slice(&[0.0, 0.0, 0.0, 0.01, 0.0, 0.0, -0.3, 0.5]);
                    let (gx, gy, gz) = forces.at(&x);
                    let angle = theta + side * spread;
                    let direct = angle.cos() * gx + angle.sin() * gy - 0.9 * 0.8 * gz;
                    assert!(
                        (reference.row().dot(&x) - reference.bound - direct).abs() < 1e-9 * scale
                    );
                }
            }
        }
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
        let facet = forces.facet(theta, 1.0, mu);
        assert!((facet.row().dot(&x) - facet.bound).abs() < 1e-6 * fz);
    }
}
