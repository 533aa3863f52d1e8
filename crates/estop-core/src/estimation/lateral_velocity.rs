//! The linear Kalman filter for the lateral velocity v_y.
//!
//! # Model
//!
//! State x = [v_y, ψ̇, ψ]ᵀ (lateral velocity at the CG, yaw rate, yaw), input δ (measured
//! road-wheel angle), parameter v_x (measured speed). The single-track model of eq. (1)-(4)
//! with linear tyres gives ẋ = A(v_x) x + B δ + w:
//!
//! ```text
//!         ⎡ −(C_f+C_r)/(m v)        −v − (aC_f − bC_r)/(m v)    0 ⎤        ⎡ C_f/m   ⎤
//!     A = ⎢ −(aC_f − bC_r)/(I_z v)  −(a²C_f + b²C_r)/(I_z v)    0 ⎥    B = ⎢ aC_f/I_z⎥
//!         ⎣  0                        1                         0 ⎦        ⎣ 0       ⎦
//! ```
//!
//! with w white noise of spectral density Q_c = diag(q_vy, q_r, 0): unmodelled lateral force
//! and yaw moment (tyre non-linearity, road bank, parameter error). The measurements are
//! z = [ψ, ψ̇] + ν with the paper's noise σ_ψ = 0.004 rad and σ_ψ̇ = 0.000192 rad/s.
//!
//! # Discretisation
//!
//! At every prediction, at the current speed, exactly (to rounding): on a substep h = Δt/2ˢ
//! with ‖[A B] h‖₁ ≤ ½, by the convergent series of the zero-order hold and of the process
//! noise integral,
//!
//! ```text
//! S = Σₖ (Ah)ᵏ/(k+1)!,   Φ(h) = e^{Ah} = I + Ah·S,   Γ(h) = ∫₀ʰ e^{As} ds B = h S B,
//! Q_d(h) = ∫₀ʰ e^{As} Q_c e^{Aᵀs} ds = Σₖ hᵏ⁺¹/(k+1)! Lᵏ(Q_c),   L(X) = AX + XAᵀ,
//! ```
//!
//! each summed until its terms fall below 10⁻¹⁷ of the sum (at most [`SERIES_TERMS`]; with
//! ‖Ah‖₁ ≤ ½ the terms shrink faster than 1/(k+1)!, so about 15 terms in the worst case and 7
//! at 15 m/s and 500 Hz), then doubled back to Δt exactly: Φ(2h) = Φ(h)², Γ(2h) = Γ(h) +
//! Φ(h)Γ(h), Q_d(2h) = Q_d(h) + Φ(h) Q_d(h) Φ(h)ᵀ. These are the blocks of e^{[[A, B], [0, 0]] h}
//! and of Van Loan's e^{[[−A, Q_c], [0, Aᵀ]] h} (the tests check them against the general
//! matrix exponential and scipy), at a few 3×3 products per term instead of a 4×4 and a 6×6
//! Padé exponential: this runs at every control step.
//!
//! # Observability and assumptions
//!
//! With z = [ψ, ψ̇], v_y is observable through the yaw dynamics: ψ̈ depends on v_y through
//! a₂₁ = −(aC_f − bC_r)/(I_z v_x), which is non-zero unless the vehicle is exactly neutral
//! steer (aC_f = bC_r; for the MKZ aC_f − bC_r = −1.43·10⁵ N). Observability weakens as
//! 1/v_x at speed, and the yaw measurement adds nothing about v_y (it only smooths ψ). The
//! filter assumes: linear tyres and the vehicle's nominal parameters, v_x and δ known exactly
//! (they are measured far more accurately than v_y matters), a bias-free gyro, and a flat road.
//! Below `min_model_speed` (default 1 m/s) the model's 1/v_x terms are held at that speed:
//! the single-track model is not valid near standstill, where v_y → 0 anyway.
//!
//! The yaw innovation is wrapped to (−π, π] and the yaw estimate kept wrapped, so headings that
//! cross ±π are handled.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::angle::wrap_angle;
use crate::error::{Domain, Error, Result, positive};
use crate::planning::MAX_SPEED;
use crate::vehicle::Vehicle;

/// Most terms summed by each series of the discretisation (see the module documentation). With
/// ‖Ah‖₁ ≤ ½ the 30th term is below 10⁻³⁰ of the first.
pub const SERIES_TERMS: usize = 30;

/// A series stops once its last term is below this fraction of its sum (max-abs entries).
const SERIES_TOLERANCE: f64 = 1e-17;

/// Settings of the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanConfig {
    /// √q_vy: density of the unmodelled lateral acceleration, m/s² per √Hz. Default 0.5.
    pub lateral_acceleration_noise: f64,
    /// √q_r: density of the unmodelled yaw acceleration, rad/s² per √Hz. Default 0.2.
    pub yaw_acceleration_noise: f64,
    /// σ_ψ, rad (paper: 0.004).
    pub yaw_noise: f64,
    /// σ_ψ̇, rad/s (paper: 0.000192).
    pub yaw_rate_noise: f64,
    /// Speed below which the model is evaluated at this speed, m/s. Default 1.
    pub min_model_speed: f64,
    /// Standard deviation of v_y at initialisation, m/s. Default 0.5.
    pub initial_lateral_velocity_std: f64,
}

impl KalmanConfig {
    /// The defaults (see the fields).
    pub const fn mkz() -> Self {
        KalmanConfig {
            lateral_acceleration_noise: 0.5,
            yaw_acceleration_noise: 0.2,
            yaw_noise: 0.004,
            yaw_rate_noise: 0.000_192,
            min_model_speed: 1.0,
            initial_lateral_velocity_std: 0.5,
        }
    }

    /// Checks the settings (names are the field names).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Estimation;
        positive(
            d,
            "lateral_acceleration_noise",
            self.lateral_acceleration_noise,
        )?;
        positive(d, "yaw_acceleration_noise", self.yaw_acceleration_noise)?;
        positive(d, "yaw_noise", self.yaw_noise)?;
        positive(d, "yaw_rate_noise", self.yaw_rate_noise)?;
        positive(d, "min_model_speed", self.min_model_speed)?;
        // Above the filter's speed range the model speed's clamp would have no range.
        if self.min_model_speed > MAX_SPEED {
            return Err(Error::invalid(
                d,
                "min_model_speed",
                format!(
                    "must be at most {MAX_SPEED} m/s, got {}",
                    self.min_model_speed
                ),
            ));
        }
        positive(
            d,
            "initial_lateral_velocity_std",
            self.initial_lateral_velocity_std,
        )?;
        Ok(())
    }
}

impl Default for KalmanConfig {
    fn default() -> Self {
        Self::mkz()
    }
}

/// Why a filter step was refused (no allocation; the state is left unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterFault {
    /// An input is NaN, infinite or out of range; names the argument.
    InvalidInput(&'static str),
    /// The discretisation or the innovation covariance failed numerically.
    Numerical,
}

impl From<FilterFault> for Error {
    fn from(f: FilterFault) -> Self {
        match f {
            FilterFault::InvalidInput(argument) => Error::invalid(
                Domain::Estimation,
                argument,
                "must be finite (and dt >= 0, speed in [0, 100] m/s)",
            ),
            FilterFault::Numerical => Error::solver(
                Domain::Estimation,
                "Kalman filter",
                "discretisation or innovation covariance failed",
            ),
        }
    }
}

/// The discrete model over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretization {
    /// State transition Φ = e^{AΔt}.
    pub phi: Matrix3<f64>,
    /// Zero-order-hold input Γ = ∫₀^Δt e^{As} ds B.
    pub gamma: Vector3<f64>,
    /// Process noise covariance Q_d = ∫₀^Δt e^{As} Q_c e^{Aᵀs} ds.
    pub qd: Matrix3<f64>,
}

/// A measurement update's innovation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation {
    /// ν = [wrap_angle(ψ_m − ψ̂), ψ̇_m − ψ̂̇].
    pub residual: Vector2<f64>,
    /// Its covariance S = H P Hᵀ + R.
    pub covariance: Matrix2<f64>,
    /// Normalised innovation squared νᵀ S⁻¹ ν.
    pub nis: f64,
}

/// The lateral-velocity Kalman filter (see the module documentation).
#[derive(Debug, Clone, Copy)]
pub struct LateralVelocityFilter {
    vehicle: Vehicle,
    config: KalmanConfig,
    x: Vector3<f64>,
    p: Matrix3<f64>,
    initialized: bool,
    /// The last discretisation and the model speed and step it is for: below
    /// `min_model_speed` every prediction uses the same model (the end of a stop), and a
    /// repeated (speed, step) needs no new series.
    last: Option<(f64, f64, Structured)>,
}

/// Filters are equal when their vehicle, settings, state and covariance are (the kept
/// discretisation is a cache of them).
impl PartialEq for LateralVelocityFilter {
    fn eq(&self, other: &Self) -> bool {
        self.vehicle == other.vehicle
            && self.config == other.config
            && self.x == other.x
            && self.p == other.p
            && self.initialized == other.initialized
    }
}

impl LateralVelocityFilter {
    /// A filter for `vehicle`; it initialises itself from the first measurement update (v_y = 0
    /// with `initial_lateral_velocity_std`, yaw and yaw rate from the measurement).
    pub fn new(vehicle: &Vehicle, config: KalmanConfig) -> Result<Self> {
        vehicle.validate()?;
        config.validate()?;
        Ok(LateralVelocityFilter {
            vehicle: *vehicle,
            config,
            x: Vector3::zeros(),
            p: Matrix3::from_diagonal(&Vector3::new(
                config.initial_lateral_velocity_std.powi(2),
                1.0,
                1.0,
            )),
            initialized: false,
            last: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &KalmanConfig {
        &self.config
    }

    /// Sets the state and covariance (for tests and restarts): `state` finite, `covariance`
    /// finite, symmetric and positive semidefinite.
    pub fn reset(&mut self, state: Vector3<f64>, covariance: Matrix3<f64>) -> Result<()> {
        let d = Domain::Estimation;
        if !state.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid(d, "state", "must be finite"));
        }
        if !covariance.iter().all(|v| v.is_finite())
            || (covariance - covariance.transpose()).norm() > 1e-9 * covariance.norm()
        {
            return Err(Error::invalid(
                d,
                "covariance",
                "must be finite and symmetric",
            ));
        }
        let min = nalgebra::SymmetricEigen::try_new(covariance, f64::EPSILON, 200)
            .map(|e| e.eigenvalues.min());
        if min.is_none_or(|m| m < -1e-12 * covariance.norm()) {
            return Err(Error::invalid(
                d,
                "covariance",
                "must be positive semidefinite",
            ));
        }
        self.x = Vector3::new(state.x, state.y, wrap_angle(state.z));
        self.p = covariance;
        self.initialized = true;
        Ok(())
    }

    /// Whether the first measurement has been taken.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// The estimate [v_y, ψ̇, ψ].
    pub fn state(&self) -> Vector3<f64> {
        self.x
    }

    /// The estimate's covariance.
    pub fn covariance(&self) -> Matrix3<f64> {
        self.p
    }

    /// Estimated lateral velocity v_y, m/s.
    pub fn lateral_velocity(&self) -> f64 {
        self.x.x
    }

    /// A(v_x) and B of the module documentation (v_x clamped to
    /// [`KalmanConfig::min_model_speed`, 100 m/s]).
    pub fn continuous_model(&self, speed: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let v = speed.clamp(self.config.min_model_speed, MAX_SPEED);
        let st = self.vehicle.single_track(v);
        #[rustfmt::skip]
        let a_matrix = Matrix3::new(
            st.vy_vy, st.vy_yaw_rate - v, 0.0,
            st.yaw_vy, st.yaw_yaw_rate, 0.0,
            0.0, 1.0, 0.0,
        );
        (a_matrix, Vector3::new(st.vy_steering, st.yaw_steering, 0.0))
    }

    /// Φ, Γ and Q_d over a substep `h` with ‖[A B] h‖₁ ≤ ½, by the series of the module
    /// documentation, on the non-zero entries of A only (see [`Structured`]).
    fn substep(&self, a: &Matrix3<f64>, b: &Vector3<f64>, h: f64) -> Structured {
        let (p, q, u, w) = (a.m11, a.m12, a.m21, a.m22);
        let (ph, qh, uh, wh) = (p * h, q * h, u * h, w * h);
        // S = Σ (Ah)ᵏ/(k+1)!. Every term from the first on has a zero third column (so does
        // Ah); the first is Ah/2 (the identity times Ah is Ah exactly).
        let c1 = 1.0 / 2.0;
        let mut t = [[ph * c1, qh * c1], [uh * c1, wh * c1], [0.0, h * c1]];
        let mut s = [[1.0 + t[0][0], t[0][1]], [t[1][0], 1.0 + t[1][1]], t[2]];
        let mut k = 1;
        while !converged(&t, &s, 1.0) && k + 1 < SERIES_TERMS {
            k += 1;
            let c = 1.0 / (k + 1) as f64;
            for (row, sum) in t.iter_mut().zip(s.iter_mut()) {
                let [r0, r1] = *row;
                *row = [(r0 * ph + r1 * uh) * c, (r0 * qh + r1 * wh) * c];
                sum[0] += row[0];
                sum[1] += row[1];
            }
        }
        // Φ = I + Ah·S (third column [0, 0, 1]), Γ = S B h (b₃ = 0).
        let [[s00, s01], [s10, s11], [s20, s21]] = s;
        let phi = [
            [1.0 + (ph * s00 + qh * s10), ph * s01 + qh * s11],
            [uh * s00 + wh * s10, 1.0 + (uh * s01 + wh * s11)],
            [h * s10, h * s11],
        ];
        let gamma = [
            (s00 * b.x + s01 * b.y) * h,
            (s10 * b.x + s11 * b.y) * h,
            (s20 * b.x + s21 * b.y) * h,
        ];
        // Q_d = Σ hᵏ⁺¹/(k+1)! Lᵏ(Q_c), each term L(previous)·h/(k+1); every term is exactly
        // symmetric, so its upper triangle [x₀₀, x₀₁, x₀₂, x₁₁, x₁₂, x₂₂] carries it.
        let mut x = [
            self.config.lateral_acceleration_noise.powi(2) * h,
            0.0,
            0.0,
            self.config.yaw_acceleration_noise.powi(2) * h,
            0.0,
            0.0,
        ];
        let mut qd = x;
        for k in 1..SERIES_TERMS {
            let [x00, x01, x02, x11, x12, _] = x;
            // A X, rows 0 and 1 (row 2 of A X is row 1 of X).
            let (m00, m01, m02) = (p * x00 + q * x01, p * x01 + q * x11, p * x02 + q * x12);
            let (m10, m11, m12) = (u * x00 + w * x01, u * x01 + w * x11, u * x02 + w * x12);
            let (m20, m21, m22) = (x01, x11, x12);
            let c = h / (k + 1) as f64;
            x = [
                (m00 + m00) * c,
                (m01 + m10) * c,
                (m02 + m20) * c,
                (m11 + m11) * c,
                (m12 + m21) * c,
                (m22 + m22) * c,
            ];
            for (sum, term) in qd.iter_mut().zip(&x) {
                *sum += term;
            }
            if amax(&x) <= SERIES_TOLERANCE * amax(&qd) {
                break;
            }
        }
        Structured { phi, gamma, qd }
    }

    /// The exact discrete model over `dt` seconds at `speed` (see the module documentation).
    pub fn discretize(
        &self,
        speed: f64,
        dt: f64,
    ) -> std::result::Result<Discretization, FilterFault> {
        self.structured(speed, dt).map(|d| d.full())
    }

    /// [`Self::structured`], kept for the model speed and step it was computed for.
    fn discretized(&mut self, speed: f64, dt: f64) -> std::result::Result<Structured, FilterFault> {
        if !(speed.is_finite() && (0.0..=MAX_SPEED).contains(&speed)) {
            return Err(FilterFault::InvalidInput("speed"));
        }
        let v = speed.clamp(self.config.min_model_speed, MAX_SPEED);
        if let Some((v_last, dt_last, d)) = self.last
            && v_last.to_bits() == v.to_bits()
            && dt_last.to_bits() == dt.to_bits()
        {
            return Ok(d);
        }
        let d = self.structured(speed, dt)?;
        self.last = Some((v, dt, d));
        Ok(d)
    }

    /// [`Self::discretize`] in the structured form the filter steps with.
    fn structured(&self, speed: f64, dt: f64) -> std::result::Result<Structured, FilterFault> {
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
        // ‖[A B]‖₁: the largest absolute column sum (the fold of `f64::max`, by comparisons).
        let mut norm = b.iter().map(|v| v.abs()).sum::<f64>();
        for column in a.column_iter() {
            let sum = column.iter().map(|v| v.abs()).sum::<f64>();
            if sum > norm {
                norm = sum;
            }
        }
        let norm = norm * dt;
        let doublings = if norm > 0.5 {
            ((norm / 0.5).log2().ceil() as i32).clamp(0, 64)
        } else {
            0
        };
        // 0.5⁰ = 1 exactly: no power to take on the usual path.
        let h = if doublings == 0 {
            dt
        } else {
            dt * 0.5f64.powi(doublings)
        };
        let mut d = self.substep(&a, &b, h);
        if doublings > 0 {
            // Rare (steps longer than the control period at low speed): general products.
            let Discretization {
                mut phi,
                mut gamma,
                mut qd,
            } = d.full();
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
            let qd = (qd + qd.transpose()) * 0.5;
            d = Structured {
                phi: [[phi.m11, phi.m12], [phi.m21, phi.m22], [phi.m31, phi.m32]],
                gamma: [gamma.x, gamma.y, gamma.z],
                qd: [qd.m11, qd.m12, qd.m13, qd.m22, qd.m23, qd.m33],
            };
        }
        let finite = d.phi.iter().flatten().all(|v| v.is_finite())
            && d.gamma.iter().all(|v| v.is_finite())
            && d.qd.iter().all(|v| v.is_finite());
        if !finite {
            return Err(FilterFault::Numerical);
        }
        Ok(d)
    }

    /// Time update over `dt` seconds at `speed` with road-wheel angle `steering` (held over the
    /// step). On error the state is unchanged.
    pub fn predict(
        &mut self,
        dt: f64,
        speed: f64,
        steering: f64,
    ) -> std::result::Result<(), FilterFault> {
        if !(steering.is_finite() && steering.abs() <= crate::error::MAX_MAGNITUDE) {
            return Err(FilterFault::InvalidInput("steering"));
        }
        let d = self.discretized(speed, dt)?;
        let [[f00, f01], [f10, f11], [f20, f21]] = d.phi;
        let [g0, g1, g2] = d.gamma;
        let (x0, x1, x2) = (self.x.x, self.x.y, self.x.z);
        // x ← Φ x + Γ δ, with Φ's third column [0, 0, 1].
        let x = [
            (f00 * x0 + f01 * x1) + g0 * steering,
            (f10 * x0 + f11 * x1) + g1 * steering,
            (f20 * x0 + f21 * x1 + x2) + g2 * steering,
        ];
        // P ← Φ P Φᵀ + Q_d: M = Φ P (column by column), then M Φᵀ (row by row).
        let pm = &self.p;
        let phi_col = |p0: f64, p1: f64, p2: f64| {
            [
                f00 * p0 + f01 * p1,
                f10 * p0 + f11 * p1,
                f20 * p0 + f21 * p1 + p2,
            ]
        };
        let [m00, m10, m20] = phi_col(pm.m11, pm.m21, pm.m31);
        let [m01, m11, m21] = phi_col(pm.m12, pm.m22, pm.m32);
        let [m02, m12, m22] = phi_col(pm.m13, pm.m23, pm.m33);
        let [q00, q01, q02, q11, q12, q22] = d.qd;
        let row_phi_t = |m0: f64, m1: f64, m2: f64, q0: f64, q1: f64, q2: f64| {
            [
                (m0 * f00 + m1 * f01) + q0,
                (m0 * f10 + m1 * f11) + q1,
                (m0 * f20 + m1 * f21 + m2) + q2,
            ]
        };
        let p = [
            row_phi_t(m00, m01, m02, q00, q01, q02),
            row_phi_t(m10, m11, m12, q01, q11, q12),
            row_phi_t(m20, m21, m22, q02, q12, q22),
        ];
        if !(x.iter().all(|v| v.is_finite()) && p.iter().flatten().all(|v| v.is_finite())) {
            return Err(FilterFault::Numerical);
        }
        self.x = Vector3::new(x[0], x[1], wrap_angle(x[2]));
        self.p = symmetric_part(&p);
        Ok(())
    }

    /// Measurement update with yaw `yaw` (rad) and yaw rate `yaw_rate` (rad/s). The first
    /// update initialises the filter. On error the state is unchanged.
    pub fn update(
        &mut self,
        yaw: f64,
        yaw_rate: f64,
    ) -> std::result::Result<Innovation, FilterFault> {
        if !yaw.is_finite() {
            return Err(FilterFault::InvalidInput("yaw"));
        }
        if !(yaw_rate.is_finite() && yaw_rate.abs() <= crate::error::MAX_MAGNITUDE) {
            return Err(FilterFault::InvalidInput("yaw_rate"));
        }
        let (r0, r1) = (
            self.config.yaw_noise.powi(2),
            self.config.yaw_rate_noise.powi(2),
        );
        let r = Matrix2::from_diagonal(&Vector2::new(r0, r1));
        if !self.initialized {
            self.x = Vector3::new(0.0, yaw_rate, wrap_angle(yaw));
            self.p = Matrix3::from_diagonal(&Vector3::new(
                self.config.initial_lateral_velocity_std.powi(2),
                r1,
                r0,
            ));
            self.initialized = true;
            return Ok(Innovation {
                residual: Vector2::zeros(),
                covariance: r,
                nis: 0.0,
            });
        }
        // z = H x with H = [[0, 0, 1], [0, 1, 0]] selecting ψ and ψ̇: H P Hᵀ and P Hᵀ are
        // entries of P (columns 2 and 1).
        let p = &self.p;
        let residual = Vector2::new(wrap_angle(yaw - self.x.z), yaw_rate - self.x.y);
        let s = Matrix2::new(p.m33 + r0, p.m32, p.m23, p.m22 + r1);
        let Some(s_inv) = s.try_inverse() else {
            return Err(FilterFault::Numerical);
        };
        // K = P Hᵀ S⁻¹ (3×2), row i from P's entries (i, 2) and (i, 1).
        let gain_row = |pi2: f64, pi1: f64| {
            [
                pi2 * s_inv.m11 + pi1 * s_inv.m21,
                pi2 * s_inv.m12 + pi1 * s_inv.m22,
            ]
        };
        let k = [
            gain_row(p.m13, p.m12),
            gain_row(p.m23, p.m22),
            gain_row(p.m33, p.m32),
        ];
        let [[k00, k01], [k10, k11], [k20, k21]] = k;
        let (e0, e1) = (residual.x, residual.y);
        let x = [
            self.x.x + (k00 * e0 + k01 * e1),
            self.x.y + (k10 * e0 + k11 * e1),
            self.x.z + (k20 * e0 + k21 * e1),
        ];
        // Joseph form keeps P symmetric positive semidefinite: G P Gᵀ + K R Kᵀ with
        // G = I − K H, whose first column is [1, 0, 0]ᵀ (the zeros are written out as in
        // I − K H so that the bits match the general product).
        let (g01, g02) = (0.0 - k01, 0.0 - k00);
        let (g11, g12) = (1.0 - k11, 0.0 - k10);
        let (g21, g22) = (0.0 - k21, 1.0 - k20);
        // M = G P, column by column (P's column j is (p0, p1, p2)).
        let g_col = |p0: f64, p1: f64, p2: f64| {
            [
                (p0 + g01 * p1) + g02 * p2,
                g11 * p1 + g12 * p2,
                g21 * p1 + g22 * p2,
            ]
        };
        let [m00, m10, m20] = g_col(p.m11, p.m21, p.m31);
        let [m01, m11, m21] = g_col(p.m12, p.m22, p.m32);
        let [m02, m12, m22] = g_col(p.m13, p.m23, p.m33);
        // Row i of M Gᵀ + K R Kᵀ from row i of M and of K.
        let joseph_row = |m0: f64, m1: f64, m2: f64, ki0: f64, ki1: f64| {
            let (kr0, kr1) = (ki0 * r0, ki1 * r1);
            [
                ((m0 + m1 * g01) + m2 * g02) + (kr0 * k00 + kr1 * k01),
                (m1 * g11 + m2 * g12) + (kr0 * k10 + kr1 * k11),
                (m1 * g21 + m2 * g22) + (kr0 * k20 + kr1 * k21),
            ]
        };
        let joseph = [
            joseph_row(m00, m01, m02, k00, k01),
            joseph_row(m10, m11, m12, k10, k11),
            joseph_row(m20, m21, m22, k20, k21),
        ];
        if !(x.iter().all(|v| v.is_finite()) && joseph.iter().flatten().all(|v| v.is_finite())) {
            return Err(FilterFault::Numerical);
        }
        self.x = Vector3::new(x[0], x[1], wrap_angle(x[2]));
        self.p = symmetric_part(&joseph);
        let nis = (e0 * s_inv.m11 + e1 * s_inv.m21) * e0 + (e0 * s_inv.m12 + e1 * s_inv.m22) * e1;
        Ok(Innovation {
            residual,
            covariance: s,
            nis,
        })
    }
}

/// The discrete model by its free entries: Φ = [[φ₀₀, φ₀₁, 0], [φ₁₀, φ₁₁, 0], [φ₂₀, φ₂₁, 1]]
/// (the yaw integrates the yaw rate and feeds back into nothing), Γ, and the upper triangle
/// [q₀₀, q₀₁, q₀₂, q₁₁, q₁₂, q₂₂] of the symmetric Q_d. The products on it are those of the
/// general 3×3 matrices with the terms that are exactly zero left out, in the same order, so
/// the results are the same bits (the tests check this against the general implementation).
#[derive(Debug, Clone, Copy)]
struct Structured {
    phi: [[f64; 2]; 3],
    gamma: [f64; 3],
    qd: [f64; 6],
}

impl Structured {
    fn full(&self) -> Discretization {
        let [[f00, f01], [f10, f11], [f20, f21]] = self.phi;
        let [g0, g1, g2] = self.gamma;
        let [q00, q01, q02, q11, q12, q22] = self.qd;
        #[rustfmt::skip]
        let d = Discretization {
            phi: Matrix3::new(
                f00, f01, 0.0,
                f10, f11, 0.0,
                f20, f21, 1.0,
            ),
            gamma: Vector3::new(g0, g1, g2),
            qd: Matrix3::new(
                q00, q01, q02,
                q01, q11, q12,
                q02, q12, q22,
            ),
        };
        d
    }
}

/// Largest |entry|: `fold(0, f64::max)` of the absolute values, by plain comparisons (the same
/// result for every input, a NaN included, which `f64::max` skips as `>` does; at a fraction of
/// the cost: this runs on every term of the series at every control step).
fn amax(values: &[f64]) -> f64 {
    let mut m = 0.0f64;
    for v in values {
        let a = v.abs();
        if a > m {
            m = a;
        }
    }
    m
}

/// The series' stopping rule on a term `t` and sum `s` of S (max-abs entries, the sum's
/// constant third column contributing `corner`, a number).
fn converged(t: &[[f64; 2]; 3], s: &[[f64; 2]; 3], corner: f64) -> bool {
    let term = amax(t.as_flattened());
    let sum = amax(s.as_flattened());
    let sum = if corner > sum { corner } else { sum };
    term <= SERIES_TOLERANCE * sum
}

/// (M + Mᵀ)/2 of a row-major 3×3 array.
fn symmetric_part(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| {
        let (a, b) = (
            m.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0),
            m.get(j).and_then(|r| r.get(i)).copied().unwrap_or(0.0),
        );
        (a + b) * 0.5
    })
}

#[cfg(test)]
mod previous;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::expm;
    use nalgebra::SMatrix;
    use proptest::prelude::*;

    /// The discretisation by the general matrix exponential: Φ, Γ from e^{[[A, B], [0, 0]] h}
    /// and Van Loan's Q_d = Φ (e^{[[−A, Q_c], [0, Aᵀ]] h})₁₂, with the same substeps and
    /// doubling.
    fn by_expm(f: &LateralVelocityFilter, speed: f64, dt: f64) -> Discretization {
        let (a, b) = f.continuous_model(speed);
        // ‖[A B]‖₁: the largest absolute column sum (the fold of `f64::max`, by comparisons).
        let mut norm = b.iter().map(|v| v.abs()).sum::<f64>();
        for column in a.column_iter() {
            let sum = column.iter().map(|v| v.abs()).sum::<f64>();
            if sum > norm {
                norm = sum;
            }
        }
        let norm = norm * dt;
        let doublings = if norm > 0.5 {
            ((norm / 0.5).log2().ceil() as i32).clamp(0, 64)
        } else {
            0
        };
        let h = dt * 0.5f64.powi(doublings);
        let mut m = SMatrix::<f64, 4, 4>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a * h));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(b * h));
        let e = expm(&m).unwrap();
        let mut phi = e.fixed_view::<3, 3>(0, 0).into_owned();
        let mut gamma = e.fixed_view::<3, 1>(0, 3).into_owned();
        let c = f.config();
        let qc = Matrix3::from_diagonal(&Vector3::new(
            c.lateral_acceleration_noise.powi(2),
            c.yaw_acceleration_noise.powi(2),
            0.0,
        ));
        let mut v = SMatrix::<f64, 6, 6>::zeros();
        v.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-a * h));
        v.fixed_view_mut::<3, 3>(0, 3).copy_from(&(qc * h));
        v.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(a.transpose() * h));
        let ev = expm(&v).unwrap();
        let mut qd = phi * ev.fixed_view::<3, 3>(0, 3).into_owned();
        qd = (qd + qd.transpose()) * 0.5;
        for _ in 0..doublings {
            qd += phi * qd * phi.transpose();
            gamma += phi * gamma;
            phi *= phi;
        }
        Discretization { phi, gamma, qd }
    }

    #[test]
    fn a_model_speed_beyond_the_range_is_named_and_repeated_steps_reuse_the_model() {
        let bad = KalmanConfig {
            min_model_speed: 2.0 * MAX_SPEED,
            ..KalmanConfig::mkz()
        };
        let e = LateralVelocityFilter::new(&Vehicle::mkz(), bad).unwrap_err();
        assert_eq!(e.argument(), Some("min_model_speed"));
        // Below min_model_speed the model is the same: the kept discretisation gives the bits
        // of a fresh one.
        let mut kept = LateralVelocityFilter::new(&Vehicle::mkz(), KalmanConfig::mkz()).unwrap();
        kept.update(0.1, 0.01).unwrap();
        let mut fresh = kept;
        for speed in [0.3, 0.2, 0.9, 0.0, 5.0, 5.0, 0.5] {
            kept.predict(0.002, speed, 0.01).unwrap();
            fresh.last = None;
            fresh.predict(0.002, speed, 0.01).unwrap();
            assert_eq!(kept, fresh);
            assert_eq!(kept.x.map(f64::to_bits), fresh.x.map(f64::to_bits));
            assert_eq!(kept.p.map(f64::to_bits), fresh.p.map(f64::to_bits));
        }
    }

    fn close(x: &Matrix3<f64>, y: &Matrix3<f64>, tol: f64) -> bool {
        (x - y).amax() <= tol * y.amax().max(f64::MIN_POSITIVE)
    }

    proptest! {
        /// The series equal the general matrix exponential (itself checked against scipy in
        /// the Python tests) to rounding, over the filter's whole speed range and steps from
        /// 0.1 ms to 1 s.
        #[test]
        fn series_discretisation_equals_the_matrix_exponential(
            speed in 0.0f64..100.0,
            log_dt in -4.0f64..0.0,
        ) {
            let f = LateralVelocityFilter::new(&Vehicle::mkz(), KalmanConfig::mkz()).unwrap();
            let dt = 10f64.powf(log_dt);
            let d = f.discretize(speed, dt).unwrap();
            let r = by_expm(&f, speed, dt);
            prop_assert!(close(&d.phi, &r.phi, 1e-13), "{:?} {:?}", d.phi, r.phi);
            prop_assert!((d.gamma - r.gamma).amax() <= 1e-13 * r.gamma.amax());
            prop_assert!(close(&d.qd, &r.qd, 1e-12), "{:?} {:?}", d.qd, r.qd);
        }
    }

    proptest! {
        /// The structured products give the same bits as the general 3×3 implementation they
        /// replaced ([`previous`]), for the discretisation (with and without doublings) and
        /// for any sequence of predictions and updates.
        #[test]
        fn structured_filter_is_bit_identical_to_the_general_products(
            speed in 0.0f64..100.0,
            dt in prop_oneof![Just(0.002), 0.0f64..0.3],
            steps in proptest::collection::vec(
                (0.0f64..40.0, -0.5f64..0.5, -4.0f64..4.0, -1.0f64..1.0, 0.0f64..0.05),
                1..30,
            ),
        ) {
            let f = LateralVelocityFilter::new(&Vehicle::mkz(), KalmanConfig::mkz()).unwrap();
            prop_assert_eq!(f.discretize(speed, dt), f.previous_discretize(speed, dt));
            let (mut new, mut old) = (f, f);
            for (v, delta, yaw, rate, step) in steps {
                prop_assert_eq!(new.update(yaw, rate), old.previous_update(yaw, rate));
                prop_assert_eq!(new.predict(step, v, delta), old.previous_predict(step, v, delta));
                prop_assert_eq!(new.state(), old.state());
                prop_assert_eq!(new.covariance(), old.covariance());
            }
        }
    }

    #[test]
    fn discretisation_limits() {
        let f = LateralVelocityFilter::new(&Vehicle::mkz(), KalmanConfig::mkz()).unwrap();
        // Δt = 0: identity, no input, no noise.
        let d = f.discretize(10.0, 0.0).unwrap();
        assert!((d.phi - Matrix3::identity()).norm() < 1e-15);
        assert!(d.gamma.norm() < 1e-15 && d.qd.norm() < 1e-15);
        // Small Δt: Φ ≈ I + AΔt, Γ ≈ BΔt, Q_d ≈ Q_c Δt.
        let dt = 1e-6;
        let (a, b) = f.continuous_model(10.0);
        let d = f.discretize(10.0, dt).unwrap();
        assert!((d.phi - Matrix3::identity() - a * dt).norm() < 1e-9);
        assert!((d.gamma - b * dt - a * b * (dt * dt / 2.0)).norm() < 1e-10 * b.norm() * dt);
        assert!((d.qd[(0, 0)] - 0.25 * dt).abs() < 1e-3 * 0.25 * dt);
        // Φ from the augmented exponential equals e^{AΔt} directly.
        let phi = expm(&(a * 0.02)).unwrap();
        assert!((f.discretize(10.0, 0.02).unwrap().phi - phi).norm() < 1e-14);
        assert_eq!(
            f.discretize(f64::NAN, 0.1),
            Err(FilterFault::InvalidInput("speed"))
        );
        assert_eq!(
            f.discretize(1.0, -0.1),
            Err(FilterFault::InvalidInput("dt"))
        );
    }

    #[test]
    fn converges_to_the_lateral_velocity_of_a_steady_turn() {
        // Noise-free steady turn of the same model: the estimate converges to its v_y.
        let v = Vehicle::mkz();
        let mut f = LateralVelocityFilter::new(&v, KalmanConfig::mkz()).unwrap();
        let (speed, delta) = (15.0, 0.03);
        let (a, b) = f.continuous_model(speed);
        // Steady state of the (v_y, r) block: A₂ x = −B₂ δ.
        let a2 = a.fixed_view::<2, 2>(0, 0).into_owned();
        let b2 = b.fixed_rows::<2>(0).into_owned();
        let steady = a2.try_inverse().unwrap() * (-b2 * delta);
        let dt = 0.01;
        let mut yaw = 0.0;
        for _ in 0..500 {
            yaw = wrap_angle(yaw + steady.y * dt);
            f.predict(dt, speed, delta).unwrap();
            f.update(yaw, steady.y).unwrap();
        }
        assert!(
            (f.lateral_velocity() - steady.x).abs() < 1e-3,
            "{} vs {}",
            f.lateral_velocity(),
            steady.x
        );
        let p = f.covariance();
        assert!(p.symmetric_eigenvalues().min() > 0.0);
        // Bad inputs leave the state unchanged.
        let before = f.state();
        assert_eq!(
            f.update(f64::NAN, 0.0),
            Err(FilterFault::InvalidInput("yaw"))
        );
        assert_eq!(
            f.predict(0.01, 15.0, f64::INFINITY),
            Err(FilterFault::InvalidInput("steering"))
        );
        assert_eq!(f.state(), before);
    }
}
