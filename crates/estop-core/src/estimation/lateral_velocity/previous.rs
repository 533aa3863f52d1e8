//! The filter's first implementation, on general 3×3 products (nalgebra): the reference the
//! structured implementation is checked against, bit for bit (tests only).

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

use super::{
    Discretization, FilterFault, Innovation, LateralVelocityFilter, SERIES_TERMS, SERIES_TOLERANCE,
};
use crate::angle::wrap_angle;
use crate::planning::MAX_SPEED;

impl LateralVelocityFilter {
    /// Φ, Γ and Q_d over a substep `h` with ‖[A B] h‖₁ ≤ ½, by the series of the module
    /// documentation.
    fn previous_substep(
        &self,
        a: &Matrix3<f64>,
        b: &Vector3<f64>,
        h: f64,
    ) -> (Matrix3<f64>, Vector3<f64>, Matrix3<f64>) {
        let ah = a * h;
        // S = Σ (Ah)ᵏ/(k+1)!.
        let mut term = Matrix3::identity();
        let mut s = term;
        for k in 1..SERIES_TERMS {
            term = term * ah * (1.0 / (k + 1) as f64);
            s += term;
            if term.amax() <= SERIES_TOLERANCE * s.amax() {
                break;
            }
        }
        let phi = Matrix3::identity() + ah * s;
        let gamma = s * b * h;
        // Q_d = Σ hᵏ⁺¹/(k+1)! Lᵏ(Q_c), each term L(previous)·h/(k+1); L keeps symmetry.
        let qc = Matrix3::from_diagonal(&Vector3::new(
            self.config.lateral_acceleration_noise.powi(2),
            self.config.yaw_acceleration_noise.powi(2),
            0.0,
        ));
        let mut term = qc * h;
        let mut qd = term;
        for k in 1..SERIES_TERMS {
            let at = a * term;
            term = (at + at.transpose()) * (h / (k + 1) as f64);
            qd += term;
            if term.amax() <= SERIES_TOLERANCE * qd.amax() {
                break;
            }
        }
        (phi, gamma, (qd + qd.transpose()) * 0.5)
    }

    /// The exact discrete model over `dt` seconds at `speed` (see the module documentation).
    pub(super) fn previous_discretize(
        &self,
        speed: f64,
        dt: f64,
    ) -> std::result::Result<Discretization, FilterFault> {
        if !(speed.is_finite() && (0.0..=MAX_SPEED).contains(&speed)) {
            return Err(FilterFault::InvalidInput("speed"));
        }
        if !(0.0..=10.0).contains(&dt) {
            return Err(FilterFault::InvalidInput("dt"));
        }
        let (a, b) = self.continuous_model(speed);
        // Van Loan's block exponential cancels catastrophically when ‖A Δt‖ is large (e^{−AΔt}
        // grows like e^{300} at low speed), so the step is split into 2ˢ substeps h with
        // ‖[A B] h‖₁ ≤ ½, discretised exactly there, and doubled back up without cancellation:
        //     Φ(2h) = Φ(h)²,  Γ(2h) = Γ(h) + Φ(h) Γ(h),  Q_d(2h) = Q_d(h) + Φ(h) Q_d(h) Φ(h)ᵀ.
        let norm = a
            .column_iter()
            .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
            .fold(b.iter().map(|v| v.abs()).sum::<f64>(), f64::max)
            * dt;
        let doublings = if norm > 0.5 {
            ((norm / 0.5).log2().ceil() as i32).clamp(0, 64)
        } else {
            0
        };
        let h = dt * 0.5f64.powi(doublings);
        let (mut phi, mut gamma, mut qd) = self.previous_substep(&a, &b, h);
        for _ in 0..doublings {
            qd += phi * qd * phi.transpose();
            gamma += phi * gamma;
            phi *= phi;
        }
        if !(phi
            .iter()
            .chain(gamma.iter())
            .chain(qd.iter())
            .all(|x| x.is_finite()))
        {
            return Err(FilterFault::Numerical);
        }
        Ok(Discretization {
            phi,
            gamma,
            qd: (qd + qd.transpose()) * 0.5,
        })
    }

    /// Time update over `dt` seconds at `speed` with road-wheel angle `steering` (held over the
    /// step). On error the state is unchanged.
    pub(super) fn previous_predict(
        &mut self,
        dt: f64,
        speed: f64,
        steering: f64,
    ) -> std::result::Result<(), FilterFault> {
        if !steering.is_finite() {
            return Err(FilterFault::InvalidInput("steering"));
        }
        let d = self.previous_discretize(speed, dt)?;
        let x = d.phi * self.x + d.gamma * steering;
        let p = d.phi * self.p * d.phi.transpose() + d.qd;
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return Err(FilterFault::Numerical);
        }
        self.x = Vector3::new(x.x, x.y, wrap_angle(x.z));
        self.p = (p + p.transpose()) * 0.5;
        Ok(())
    }

    /// Measurement update with yaw `yaw` (rad) and yaw rate `yaw_rate` (rad/s). The first
    /// update initialises the filter. On error the state is unchanged.
    pub(super) fn previous_update(
        &mut self,
        yaw: f64,
        yaw_rate: f64,
    ) -> std::result::Result<Innovation, FilterFault> {
        if !yaw.is_finite() {
            return Err(FilterFault::InvalidInput("yaw"));
        }
        if !yaw_rate.is_finite() {
            return Err(FilterFault::InvalidInput("yaw_rate"));
        }
        let r = Matrix2::from_diagonal(&Vector2::new(
            self.config.yaw_noise.powi(2),
            self.config.yaw_rate_noise.powi(2),
        ));
        if !self.initialized {
            self.x = Vector3::new(0.0, yaw_rate, wrap_angle(yaw));
            self.p = Matrix3::from_diagonal(&Vector3::new(
                self.config.initial_lateral_velocity_std.powi(2),
                r.m22,
                r.m11,
            ));
            self.initialized = true;
            return Ok(Innovation {
                residual: Vector2::zeros(),
                covariance: r,
                nis: 0.0,
            });
        }
        // z = H x with H selecting ψ and ψ̇.
        #[rustfmt::skip]
        let h = Matrix2x3::new(
            0.0, 0.0, 1.0,
            0.0, 1.0, 0.0,
        );
        let residual = Vector2::new(wrap_angle(yaw - self.x.z), yaw_rate - self.x.y);
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            return Err(FilterFault::Numerical);
        };
        let k = self.p * h.transpose() * s_inv;
        let x = self.x + k * residual;
        // Joseph form keeps P symmetric positive semidefinite.
        let i_kh = Matrix3::identity() - k * h;
        let p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return Err(FilterFault::Numerical);
        }
        self.x = Vector3::new(x.x, x.y, wrap_angle(x.z));
        self.p = (p + p.transpose()) * 0.5;
        let nis = (residual.transpose() * s_inv * residual).x;
        Ok(Innovation {
            residual,
            covariance: s,
            nis,
        })
    }
}
