//! A stage-wise (banded) quadratic program solved by ADMM with a Riccati recursion: the
//! optimal-control QP of the model-predictive law ([`super`]).
//!
//! ```text
//!   minimise   Σ_{k<N} ½ x_kᵀ Q_k x_k + q_kᵀ x_k + ½ u_kᵀ R_k u_k + r_kᵀ u_k + ½ x_Nᵀ Q_N x_N + q_Nᵀ x_N
//!   subject to x_{k+1} = A_k x_k + B_k u_k + c_k   (k < N),   x_0 given,
//!              lo_k ≤ G_k [x_k; u_k] ≤ hi_k        (k ≤ N; u_N absent),
//! ```
//!
//! a row of `G_k` being either hard or *soft*: a soft row's violation costs w·max(0, ·) (an
//! exact L1 penalty), so the problem is feasible whatever the data (the friction circle of a
//! plan that is too hard, for instance).
//!
//! # Method
//!
//! OSQP's splitting (Stellato et al. 2020) applied to the inequality rows only, with the
//! dynamics kept as equalities of every sub-problem. One iteration, with step sizes σ, ρ
//! (per row) and relaxation α:
//!
//! 1. (x̃, ũ) = argmin ½wᵀPw + qᵀw + σ/2 ‖w − wⁱ‖² + ρ/2 ‖Gw − zⁱ + yⁱ/ρ‖² over the dynamics:
//!    an equality-constrained linear-quadratic problem, solved exactly by the Riccati
//!    recursion. Its matrices (P + σI + Gᵀ ρ G stage by stage) do not change between
//!    iterations, so the recursion is factorised once per ρ and each iteration is one backward
//!    pass on the linear terms and one forward pass: O(N (n² + n m)) per iteration instead of a
//!    sparse factorisation of the whole KKT system.
//! 2. z̃ = G w̃;  wⁱ⁺¹ = α w̃ + (1 − α) wⁱ.
//! 3. zⁱ⁺¹ = prox(α z̃ + (1 − α) zⁱ + yⁱ/ρ): the projection on [lo, hi] for a hard row; for a
//!    soft row with weight w the proximal map of w·dist(·, [lo, hi])/ρ (move to the bound, but
//!    by at most w/ρ).
//! 4. yⁱ⁺¹ = yⁱ + ρ (α z̃ + (1 − α) zⁱ − zⁱ⁺¹).
//!
//! It stops when the primal residual ‖Gw − z‖∞ and the dual residual ‖ρ Gᵀ(zⁱ⁺¹ − zⁱ)‖∞ are
//! below ε_abs + ε_rel × (their scale), checked every [`AdmmSettings::check_every`]
//! iterations; ρ is rescaled by OSQP's rule √(primal/dual relative residuals) (a new
//! factorisation) at most [`AdmmSettings::max_refactorisations`] times. Iterations are bounded
//! by [`AdmmSettings::max_iterations`]: a solve that does not converge in them says so and is
//! never used (the caller falls back).
//!
//! A warm start is the caller's: the iterates (w, z, y) stay in the workspace from one solve to
//! the next, and the caller may shift them. Every buffer is allocated once, in [`StageQp::new`]:
//! a solve allocates nothing.

use nalgebra::{SMatrix, SVector};

use crate::control::discrete_riccati::solve;

/// Settings of the ADMM iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmmSettings {
    /// Initial step size ρ of the inequality rows.
    pub rho: f64,
    /// Regularisation σ of the primal step.
    pub sigma: f64,
    /// Over-relaxation α in (0, 2).
    pub alpha: f64,
    /// Absolute tolerance ε_abs.
    pub eps_abs: f64,
    /// Relative tolerance ε_rel.
    pub eps_rel: f64,
    /// Most iterations of one solve.
    pub max_iterations: usize,
    /// Residuals are checked (and ρ possibly adapted) every this many iterations.
    pub check_every: usize,
    /// Most ρ updates (each a new Riccati factorisation) in one solve.
    pub max_refactorisations: usize,
}

impl Default for AdmmSettings {
    fn default() -> Self {
        AdmmSettings {
            rho: 0.1,
            sigma: 1e-6,
            alpha: 1.6,
            eps_abs: 1e-4,
            eps_rel: 1e-3,
            max_iterations: 400,
            check_every: 5,
            max_refactorisations: 3,
        }
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveOutcome {
    /// Both residuals within tolerance after this many iterations.
    Solved {
        /// Iterations used.
        iterations: usize,
    },
    /// Not converged within `max_iterations`.
    IterationLimit,
    /// A factorisation was singular or an iterate not finite.
    Numerical,
}

/// One stage's data and iterates (x_k, u_k; u of the last stage unused).
#[derive(Debug, Clone)]
pub struct Stage<const NX: usize, const NU: usize, const NC: usize> {
    /// A_k.
    pub a: SMatrix<f64, NX, NX>,
    /// B_k.
    pub b: SMatrix<f64, NX, NU>,
    /// c_k.
    pub c: SVector<f64, NX>,
    /// Q_k (on x_k; ignored for k = 0, where x_0 is given).
    pub q: SMatrix<f64, NX, NX>,
    /// q_k.
    pub q_lin: SVector<f64, NX>,
    /// R_k (ignored at the last stage).
    pub r: SMatrix<f64, NU, NU>,
    /// r_k.
    pub r_lin: SVector<f64, NU>,
    /// The x_k part of G_k.
    pub gx: SMatrix<f64, NC, NX>,
    /// The u_k part of G_k (ignored at the last stage).
    pub gu: SMatrix<f64, NC, NU>,
    /// Lower bounds (−∞ for none).
    pub lo: SVector<f64, NC>,
    /// Upper bounds (+∞ for none).
    pub hi: SVector<f64, NC>,
    /// Penalty weight of each row's violation: +∞ for a hard row.
    pub soft: SVector<f64, NC>,
    /// State iterate x_k (x_0: the given initial state).
    pub x: SVector<f64, NX>,
    /// Input iterate u_k.
    pub u: SVector<f64, NU>,
    /// Constraint iterate z_k.
    pub z: SVector<f64, NC>,
    /// Dual iterate y_k.
    pub y: SVector<f64, NC>,
    // Workspace. The transposes are the data in the layout of the products that need them
    // (every product below is a sum of contiguous columns: no strided access, no copies).
    rho: SVector<f64, NC>,
    rho_inv: SVector<f64, NC>,
    at: SMatrix<f64, NX, NX>,
    bt: SMatrix<f64, NU, NX>,
    gxt: SMatrix<f64, NX, NC>,
    gut: SMatrix<f64, NU, NC>,
    gain: SMatrix<f64, NU, NX>,
    m_uu_inv: SMatrix<f64, NU, NU>,
    /// M_uxᵀ = H_xu + Aᵀ P B.
    m_uxt: SMatrix<f64, NX, NU>,
    p_next_c: SVector<f64, NX>,
    p_lin: SVector<f64, NX>,
    feedforward: SVector<f64, NU>,
    x_tilde: SVector<f64, NX>,
    u_tilde: SVector<f64, NU>,
    /// G [x; u] of the iterate.
    gw: SVector<f64, NC>,
}

impl<const NX: usize, const NU: usize, const NC: usize> Stage<NX, NU, NC> {
    fn zeros() -> Self {
        Stage {
            a: SMatrix::zeros(),
            b: SMatrix::zeros(),
            c: SVector::zeros(),
            q: SMatrix::zeros(),
            q_lin: SVector::zeros(),
            r: SMatrix::zeros(),
            r_lin: SVector::zeros(),
            gx: SMatrix::zeros(),
            gu: SMatrix::zeros(),
            lo: SVector::repeat(f64::NEG_INFINITY),
            hi: SVector::repeat(f64::INFINITY),
            soft: SVector::repeat(f64::INFINITY),
            x: SVector::zeros(),
            u: SVector::zeros(),
            z: SVector::zeros(),
            y: SVector::zeros(),
            rho: SVector::zeros(),
            rho_inv: SVector::zeros(),
            at: SMatrix::zeros(),
            bt: SMatrix::zeros(),
            gxt: SMatrix::zeros(),
            gut: SMatrix::zeros(),
            gain: SMatrix::zeros(),
            m_uu_inv: SMatrix::zeros(),
            m_uxt: SMatrix::zeros(),
            p_next_c: SVector::zeros(),
            p_lin: SVector::zeros(),
            feedforward: SVector::zeros(),
            x_tilde: SVector::zeros(),
            u_tilde: SVector::zeros(),
            gw: SVector::zeros(),
        }
    }

    /// G_k [x; u] (the u part only where `with_input`).
    fn rows(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        with_input: bool,
    ) -> SVector<f64, NC> {
        let mut g = SVector::zeros();
        mul_add(&mut g, &self.gx, x);
        if with_input {
            mul_add(&mut g, &self.gu, u);
        }
        g
    }

    /// Gᵀ v on x and u.
    fn rows_transposed(&self, v: &SVector<f64, NC>) -> (SVector<f64, NX>, SVector<f64, NU>) {
        let mut gx = SVector::zeros();
        let mut gu = SVector::zeros();
        mul_add(&mut gx, &self.gxt, v);
        mul_add(&mut gu, &self.gut, v);
        (gx, gu)
    }
}

/// Smallest ρ of a row (a free row's).
const RHO_MIN: f64 = 1e-6;
/// Largest ρ.
const RHO_MAX: f64 = 1e6;
/// Rows with bounds closer than this are equalities (ρ × 10³, as OSQP).
const EQUALITY_GAP: f64 = 1e-9;

/// The QP of N stages (see the module documentation) with its ADMM workspace.
#[derive(Debug, Clone)]
pub struct StageQp<const NX: usize, const NU: usize, const NC: usize> {
    /// Stages 0..=N (the last one is the terminal stage: x_N, Q_N, its rows).
    pub stages: Vec<Stage<NX, NU, NC>>,
    rho: f64,
    /// ρ of the last solve, the next solve's start (None: the settings').
    warm_rho: Option<f64>,
}

impl<const NX: usize, const NU: usize, const NC: usize> StageQp<NX, NU, NC> {
    /// A QP of `horizon` ≥ 1 stages (so `horizon + 1` stage records), all data zero, no
    /// constraints. The only allocation of the solver.
    pub fn new(horizon: usize) -> Self {
        let n = horizon.max(1) + 1;
        StageQp {
            stages: (0..n).map(|_| Stage::zeros()).collect(),
            rho: AdmmSettings::default().rho,
            warm_rho: None,
        }
    }

    /// N, the number of stages with an input.
    pub fn horizon(&self) -> usize {
        self.stages.len() - 1
    }

    /// Per-row ρ for the current base ρ.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    fn set_rho(&mut self, rho: f64) {
        self.rho = rho.clamp(RHO_MIN, RHO_MAX);
        for s in &mut self.stages {
            for i in 0..NC {
                let (lo, hi) = (s.lo[i], s.hi[i]);
                s.rho[i] = if lo == f64::NEG_INFINITY && hi == f64::INFINITY {
                    RHO_MIN
                } else if hi - lo < EQUALITY_GAP {
                    (self.rho * 1e3).min(RHO_MAX)
                } else {
                    self.rho
                };
                s.rho_inv[i] = 1.0 / s.rho[i];
            }
        }
    }

    /// The transposes of the data the recursion multiplies by (once per solve: the data do
    /// not change between its factorisations).
    fn transpose_data(&mut self) {
        for s in &mut self.stages {
            s.at = s.a.transpose();
            s.bt = s.b.transpose();
            s.gxt = s.gx.transpose();
            s.gut = s.gu.transpose();
        }
    }

    /// Riccati factorisation of the x-update's matrices (P + σI + Gᵀ ρ G stage by stage).
    /// False if a stage's input Hessian is singular.
    ///
    /// The products with the dynamics skip their zeros (a stage model is sparse): P A and
    /// P B, then Aᵀ P A = (P A)ᵀ A, Aᵀ P B = (P A)ᵀ B and Bᵀ P B = (P B)ᵀ B (P is symmetric).
    fn factorise(&mut self, sigma: f64) -> bool {
        let n = self.horizon();
        let Some((last, rest)) = self.stages.split_last_mut() else {
            return false;
        };
        let mut p_next = last.q;
        add_diagonal(&mut p_next, sigma);
        add_weighted_gram(&mut p_next, &last.gxt, &last.rho, &last.gx);
        for k in (0..n).rev() {
            let Some(s) = rest.get_mut(k) else {
                return false;
            };
            let mut p_a = SMatrix::<f64, NX, NX>::zeros();
            mul_add_sparse(&mut p_a, &p_next, &s.a);
            let p_a_t = p_a.transpose();
            let mut p_b = SMatrix::<f64, NX, NU>::zeros();
            mul_add_sparse(&mut p_b, &p_next, &s.b);
            // M_uu = R + σI + Guᵀ ρ Gu + Bᵀ P B.
            let mut m_uu = s.r;
            add_diagonal(&mut m_uu, sigma);
            add_weighted_gram(&mut m_uu, &s.gut, &s.rho, &s.gu);
            mul_add_sparse(&mut m_uu, &p_b.transpose(), &s.b);
            // M_uxᵀ = Gxᵀ ρ Gu + Aᵀ P B.
            let mut m_uxt = SMatrix::<f64, NX, NU>::zeros();
            add_weighted_gram(&mut m_uxt, &s.gxt, &s.rho, &s.gu);
            mul_add_sparse(&mut m_uxt, &p_a_t, &s.b);
            let Some(m_uu_inv) = solve(&m_uu, &SMatrix::<f64, NU, NU>::identity()) else {
                return false;
            };
            // K = −M_uu⁻¹ M_ux.
            let gain = -(m_uu_inv * m_uxt.transpose());
            // P = Q + σI + Gxᵀ ρ Gx + Aᵀ P A + M_uxᵀ K.
            let mut p = s.q;
            add_diagonal(&mut p, sigma);
            add_weighted_gram(&mut p, &s.gxt, &s.rho, &s.gx);
            mul_add_sparse(&mut p, &p_a_t, &s.a);
            mul_add_matrix(&mut p, &m_uxt, &gain);
            let mut p_next_c = SVector::zeros();
            mul_add(&mut p_next_c, &p_next, &s.c);
            s.p_next_c = p_next_c;
            s.m_uu_inv = m_uu_inv;
            s.m_uxt = m_uxt;
            s.gain = gain;
            p_next = (p + p.transpose()) * 0.5;
        }
        true
    }

    /// Step 1: the equality-constrained x-update, into x̃, ũ.
    fn x_update(&mut self, sigma: f64) {
        let n = self.horizon();
        // Backward pass on the linear terms.
        let Some((last, rest)) = self.stages.split_last_mut() else {
            return;
        };
        let target = last.rho.component_mul(&last.z) - last.y;
        let mut p_lin_next = last.q_lin - last.x * sigma;
        mul_sub(&mut p_lin_next, &last.gxt, &target);
        last.p_lin = p_lin_next;
        for s in rest.iter_mut().rev() {
            let target = s.rho.component_mul(&s.z) - s.y;
            let mut h_x = s.q_lin - s.x * sigma;
            mul_sub(&mut h_x, &s.gxt, &target);
            let mut m_u = s.r_lin - s.u * sigma;
            mul_sub(&mut m_u, &s.gut, &target);
            let next = s.p_next_c + p_lin_next;
            mul_add(&mut m_u, &s.bt, &next);
            let mut feedforward = SVector::zeros();
            mul_sub(&mut feedforward, &s.m_uu_inv, &m_u);
            mul_add(&mut h_x, &s.at, &next);
            mul_add(&mut h_x, &s.m_uxt, &feedforward);
            s.p_lin = h_x;
            s.feedforward = feedforward;
            p_lin_next = h_x;
        }
        // Forward pass from the given x₀.
        let mut x = self.stages.first().map_or(SVector::zeros(), |s| s.x);
        for s in self.stages.iter_mut().take(n) {
            s.x_tilde = x;
            let mut u = s.feedforward;
            mul_add(&mut u, &s.gain, &x);
            s.u_tilde = u;
            let mut next = s.c;
            mul_add(&mut next, &s.a, &x);
            mul_add(&mut next, &s.b, &u);
            x = next;
        }
        if let Some(last) = self.stages.last_mut() {
            last.x_tilde = x;
            last.u_tilde = SVector::zeros();
        }
    }

    /// Solves the QP from the iterates in the stages (a warm start; zeros for a cold one).
    /// `stages[0].x` must hold x₀.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing, clippy::needless_range_loop)]
    pub fn solve(&mut self, settings: &AdmmSettings) -> SolveOutcome {
        let n = self.horizon();
        let alpha = settings.alpha;
        let sigma = settings.sigma;
        self.transpose_data();
        self.set_rho(self.warm_rho.unwrap_or(settings.rho));
        if !self.factorise(sigma) {
            return SolveOutcome::Numerical;
        }
        // z starts as the current iterate's rows, projected (the rows may have changed since
        // the iterates were computed: a warm start from another problem).
        for (k, s) in self.stages.iter_mut().enumerate() {
            s.gw = s.rows(&s.x, &s.u, k < n);
            for i in 0..NC {
                s.z[i] = s.gw[i].clamp(s.lo[i], s.hi[i]);
            }
        }
        let mut refactorisations = 0;
        let mut iteration = 0;
        let check_every = settings.check_every.max(1);
        while iteration < settings.max_iterations {
            iteration += 1;
            self.x_update(sigma);
            let check = iteration % check_every == 0;
            let mut primal: f64 = 0.0;
            let mut dual: f64 = 0.0;
            let (mut gw_scale, mut z_scale, mut y_scale): (f64, f64, f64) = (0.0, 0.0, 0.0);
            for (k, s) in self.stages.iter_mut().enumerate() {
                let with_input = k < n;
                let z_tilde = s.rows(&s.x_tilde, &s.u_tilde, with_input);
                if k > 0 {
                    s.x = s.x_tilde * alpha + s.x * (1.0 - alpha);
                }
                if with_input {
                    s.u = s.u_tilde * alpha + s.u * (1.0 - alpha);
                }
                // G w of the relaxed iterate (G is linear: no new product).
                s.gw = z_tilde * alpha + s.gw * (1.0 - alpha);
                let mut dz = SVector::<f64, NC>::zeros();
                for i in 0..NC {
                    let relaxed = alpha * z_tilde[i] + (1.0 - alpha) * s.z[i];
                    let rho = s.rho[i];
                    let target = relaxed + s.y[i] * s.rho_inv[i];
                    let z = prox(target, s.lo[i], s.hi[i], s.soft[i] * s.rho_inv[i]);
                    s.y[i] += rho * (relaxed - z);
                    dz[i] = rho * (z - s.z[i]);
                    s.z[i] = z;
                }
                if check {
                    primal = primal.max((s.gw - s.z).amax());
                    gw_scale = gw_scale.max(s.gw.amax());
                    z_scale = z_scale.max(s.z.amax());
                    // Dual: ρ Gᵀ Δz against the scale of the cost's gradient and Gᵀ y.
                    let (dual_x, dual_u) = s.rows_transposed(&dz);
                    let (y_x, y_u) = s.rows_transposed(&s.y);
                    dual = dual.max(dual_x.amax());
                    y_scale = y_scale.max(y_x.amax());
                    if k > 0 {
                        let mut gradient = s.q_lin;
                        mul_add(&mut gradient, &s.q, &s.x);
                        y_scale = y_scale.max(gradient.amax());
                    }
                    if with_input {
                        dual = dual.max(dual_u.amax());
                        y_scale = y_scale.max(y_u.amax());
                        let mut gradient = s.r_lin;
                        mul_add(&mut gradient, &s.r, &s.u);
                        y_scale = y_scale.max(gradient.amax());
                    }
                }
            }
            if !check {
                continue;
            }
            if !(primal.is_finite() && dual.is_finite()) {
                return SolveOutcome::Numerical;
            }
            let eps_primal = settings.eps_abs + settings.eps_rel * gw_scale.max(z_scale);
            let eps_dual = settings.eps_abs + settings.eps_rel * y_scale;
            if primal <= eps_primal && dual <= eps_dual {
                // The x-update's iterate satisfies the dynamics exactly: it is the solution.
                for s in &mut self.stages {
                    s.x = s.x_tilde;
                    s.u = s.u_tilde;
                }
                return SolveOutcome::Solved {
                    iterations: iteration,
                };
            }
            // OSQP's ρ rule on the relative residuals, when it moves ρ by more than 5×.
            if refactorisations < settings.max_refactorisations {
                let relative_primal = primal / gw_scale.max(z_scale).max(1e-10);
                let relative_dual = dual / y_scale.max(1e-10);
                let proposed = self.rho * (relative_primal / relative_dual.max(1e-10)).sqrt();
                if proposed.is_finite() && (proposed > 5.0 * self.rho || proposed < 0.2 * self.rho)
                {
                    // y are the multipliers and z the rows: both carry over.
                    self.set_rho(proposed);
                    refactorisations += 1;
                    if !self.factorise(sigma) {
                        return SolveOutcome::Numerical;
                    }
                }
            }
        }
        SolveOutcome::IterationLimit
    }

    /// The base ρ of the last solve (after adaptation).
    pub fn rho(&self) -> f64 {
        self.rho
    }

    /// Starts the next solves from the ρ the last one ended with (a warm start of the step
    /// size, with `keep`), or from the settings' (without).
    pub fn keep_rho(&mut self, keep: bool) {
        self.warm_rho = keep.then_some(self.rho);
    }

    /// The objective at the iterate, with the soft rows' penalties.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing, clippy::needless_range_loop)]
    pub fn objective(&self) -> f64 {
        let n = self.horizon();
        let mut total = 0.0;
        for (k, s) in self.stages.iter().enumerate() {
            if k > 0 {
                total += 0.5 * (s.x.transpose() * s.q * s.x)[(0, 0)] + s.q_lin.dot(&s.x);
            }
            if k < n {
                total += 0.5 * (s.u.transpose() * s.r * s.u)[(0, 0)] + s.r_lin.dot(&s.u);
            }
            let g = s.rows(&s.x, &s.u, k < n);
            for i in 0..NC {
                if s.soft[i].is_finite() {
                    let excess = (g[i] - s.hi[i]).max(s.lo[i] - g[i]).max(0.0);
                    total += s.soft[i] * excess;
                }
            }
        }
        total
    }
}

// Fixed-size products as sums of a column-major matrix's contiguous columns: each column is
// scaled and added to the result (vectorisable, no transposed copies), the result held in a
// local array (registers) while the columns are added.

/// y += M x.
fn mul_add<const R: usize, const C: usize>(
    y: &mut SVector<f64, R>,
    m: &SMatrix<f64, R, C>,
    x: &SVector<f64, C>,
) {
    let [y] = &mut y.data.0;
    let [x] = &x.data.0;
    add_columns(y, &m.data.0, x);
}

/// y −= M x.
fn mul_sub<const R: usize, const C: usize>(
    y: &mut SVector<f64, R>,
    m: &SMatrix<f64, R, C>,
    x: &SVector<f64, C>,
) {
    let [y] = &mut y.data.0;
    let [x] = &x.data.0;
    let mut acc = [0.0; R];
    add_columns(&mut acc, &m.data.0, x);
    for (yi, ai) in y.iter_mut().zip(acc) {
        *yi -= ai;
    }
}

/// Y += M N, column by column.
fn mul_add_matrix<const R: usize, const K: usize, const C: usize>(
    y: &mut SMatrix<f64, R, C>,
    m: &SMatrix<f64, R, K>,
    n: &SMatrix<f64, K, C>,
) {
    for (y, n) in y.data.0.iter_mut().zip(n.data.0.iter()) {
        add_columns(y, &m.data.0, n);
    }
}

/// y += Σ_k x_k (column k of M).
#[inline(always)]
fn add_columns<const R: usize, const K: usize>(y: &mut [f64; R], m: &[[f64; R]; K], x: &[f64; K]) {
    let mut acc = *y;
    for (column, &xk) in m.iter().zip(x) {
        for (a, &mik) in acc.iter_mut().zip(column) {
            *a += mik * xk;
        }
    }
    *y = acc;
}

/// Y += M N, skipping N's zeros.
fn mul_add_sparse<const R: usize, const K: usize, const C: usize>(
    y: &mut SMatrix<f64, R, C>,
    m: &SMatrix<f64, R, K>,
    n: &SMatrix<f64, K, C>,
) {
    for (y, n) in y.data.0.iter_mut().zip(n.data.0.iter()) {
        let mut acc = *y;
        for (column, &nkj) in m.data.0.iter().zip(n) {
            if nkj != 0.0 {
                for (a, &mik) in acc.iter_mut().zip(column) {
                    *a += mik * nkj;
                }
            }
        }
        *y = acc;
    }
}

/// Y += Mᵀ diag(ρ) N with `mt` = Mᵀ (R × K), N (K × C): Σ_k ρ_k (column k of Mᵀ) (row k of N),
/// skipping N's zeros (the constraint rows are sparse: a bound touches one variable, a
/// friction facet three).
fn add_weighted_gram<const R: usize, const K: usize, const C: usize>(
    y: &mut SMatrix<f64, R, C>,
    mt: &SMatrix<f64, R, K>,
    rho: &SVector<f64, K>,
    n: &SMatrix<f64, K, C>,
) {
    for (y, n) in y.data.0.iter_mut().zip(n.data.0.iter()) {
        let mut acc = *y;
        for ((column, &rk), &nkj) in mt.data.0.iter().zip(rho.data.0[0].iter()).zip(n) {
            if nkj != 0.0 {
                let w = rk * nkj;
                for (a, &mik) in acc.iter_mut().zip(column) {
                    *a += mik * w;
                }
            }
        }
        *y = acc;
    }
}

/// M += σ I.
fn add_diagonal<const D: usize>(m: &mut SMatrix<f64, D, D>, sigma: f64) {
    for (j, column) in m.data.0.iter_mut().enumerate() {
        if let Some(v) = column.get_mut(j) {
            *v += sigma;
        }
    }
}

/// The z-update of one row: projection on [lo, hi] (`step` = ∞, a hard row) or the proximal
/// map of step·dist(·, [lo, hi]) (a soft row: moves towards the interval by at most `step`).
fn prox(v: f64, lo: f64, hi: f64, step: f64) -> f64 {
    if v > hi {
        if v - hi <= step { hi } else { v - step }
    } else if v < lo {
        if lo - v <= step { lo } else { v + step }
    } else {
        v
    }
}

#[cfg(test)]
mod tests;
