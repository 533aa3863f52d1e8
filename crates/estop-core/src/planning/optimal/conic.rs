//! The small conic programs of the optimal profile, assembled row by row:
//!
//! ```text
//!     minimise   ½ xᵀ P x + qᵀ x
//!     subject to A x + s = b,   s ∈ K = ℝ₊ᵐ × SOC(3) × … × SOC(3)
//! ```
//!
//! Constraints are written as affine expressions e(x) = c + Σ wⱼ xⱼ: a linear inequality
//! e(x) ≤ 0 is the row s = −e(x) of the nonnegative cone, a second-order cone (r, p, q) with
//! r ≥ ‖(p, q)‖ three rows s = (r, p, q).
//!
//! **Solvers.** Each program is solved first by the structured interior-point method of
//! [`super::ipm`] (its unknowns enter rows of neighbouring unknowns only, plus a few border
//! unknowns: a banded normal-equation system, where clarabel's general sparse LDLᵀ spends more
//! on its setup than the whole solve here). Where that method does not reach clarabel's
//! tolerances (or the reduced ones below) within the iteration limit, clarabel solves the
//! program, and its status decides: infeasibility is only ever certified by clarabel.
//!
//! Every clarabel status but `Solved` is an error naming the status: a program that does not
//! converge is never taken for a solution. The one exception is `AlmostSolved` (clarabel met
//! its reduced-accuracy tolerances, 1e-4 relative, but not the full ones), taken only when the
//! point it returns is checked here to satisfy every row and cone of the program to
//! [`ALMOST_SOLVED_RESIDUAL`] (the rows are scaled to a largest coefficient of 1): a feasible
//! point is a valid profile or trajectory whose peak the caller measures itself, and only its
//! optimality is less accurate. This happens on the lane change at μ = 0.5 with the paper's
//! vehicle at 17.06 m/s, a speed the entry-speed bisection probes. A point of the structured
//! method at its reduced accuracy (gap and dual residual 10⁻⁵, the primal residual at full
//! accuracy) is taken on the same terms.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::error::{Domain, Error, Result};

#[cfg(test)]
thread_local! {
    /// Tests compare the plan with every program solved by clarabel alone.
    pub(crate) static CLARABEL_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Largest violation of a row or a cone (after scaling) with which an `AlmostSolved` point is
/// accepted.
pub(crate) const ALMOST_SOLVED_RESIDUAL: f64 = 1e-6;

/// Most variables one affine expression of these programs involves.
const TERMS: usize = 10;

/// A program that was not solved: the error, and whether clarabel certified it infeasible.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Failure {
    /// Primal infeasible (possibly at reduced accuracy).
    pub infeasible: bool,
    /// The error naming the status.
    pub error: Error,
}

/// An affine expression c + Σ wⱼ xⱼ in at most [`TERMS`] variables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Affine {
    /// Constant part c.
    pub constant: f64,
    terms: [(usize, f64); TERMS],
    len: usize,
}

impl Affine {
    /// Largest |wⱼ| (0 for a constant).
    pub fn largest_coefficient(&self) -> f64 {
        self.terms()
            .iter()
            .fold(0.0f64, |m, &(_, w)| m.max(w.abs()))
    }

    /// The constant `c`.
    pub fn constant(c: f64) -> Self {
        Affine {
            constant: c,
            terms: [(0, 0.0); TERMS],
            len: 0,
        }
    }

    /// The variable `x_index` times `weight`.
    pub fn variable(index: usize, weight: f64) -> Self {
        Affine::constant(0.0).plus_term(index, weight)
    }

    /// Adds `weight` x_index (merging a repeated variable).
    pub fn plus_term(mut self, index: usize, weight: f64) -> Self {
        if let Some(slot) = self.terms.iter_mut().take(self.len).find(|t| t.0 == index) {
            slot.1 += weight;
            return self;
        }
        match self.terms.get_mut(self.len) {
            Some(slot) => {
                *slot = (index, weight);
                self.len += 1;
            }
            // More terms than any expression of these programs has: a construction error,
            // caught by the tests; the term is dropped rather than panicking.
            None => debug_assert!(false, "affine expression with more than {TERMS} terms"),
        }
        self
    }

    /// The terms (variable index, weight).
    pub fn terms(&self) -> &[(usize, f64)] {
        self.terms.get(..self.len).unwrap_or(&[])
    }

    /// self + k · other.
    pub fn plus(self, k: f64, other: &Affine) -> Self {
        let mut out = self;
        out.constant += k * other.constant;
        for &(j, w) in other.terms() {
            out = out.plus_term(j, k * w);
        }
        out
    }

    /// k · self.
    pub fn scaled(self, k: f64) -> Self {
        Affine::constant(0.0).plus(k, &self)
    }

    /// Value at `x` (variables out of range count as zero).
    pub fn value(&self, x: &[f64]) -> f64 {
        self.terms()
            .iter()
            .map(|&(j, w)| w * x.get(j).copied().unwrap_or(0.0))
            .sum::<f64>()
            + self.constant
    }
}

/// A conic program under construction: the linear inequalities first, then the cones of
/// dimension 3 (clarabel takes the cones in row order).
#[derive(Debug, Default)]
pub(crate) struct ConicProgram {
    variables: usize,
    /// The last `border` variables may enter any row; the others enter rows and cones in
    /// narrow bands (see [`super::ipm`]).
    border: usize,
    /// Upper-triangle entries of P (row ≤ column).
    p: Vec<(usize, usize, f64)>,
    q: Vec<f64>,
    linear: Vec<Affine>,
    cones: Vec<[Affine; 3]>,
}

impl ConicProgram {
    /// An empty program in `variables` unknowns.
    pub fn new(variables: usize) -> Self {
        ConicProgram {
            variables,
            q: vec![0.0; variables],
            ..ConicProgram::default()
        }
    }

    /// An empty program in `variables` unknowns whose last `border` unknowns may enter any row
    /// (the others only rows of nearby unknowns: the structure [`super::ipm`] exploits).
    pub fn with_border(variables: usize, border: usize) -> Self {
        ConicProgram {
            border: border.min(variables),
            ..ConicProgram::new(variables)
        }
    }

    /// Adds `weight` · x_j to the objective.
    pub fn add_linear_cost(&mut self, j: usize, weight: f64) {
        if let Some(q) = self.q.get_mut(j) {
            *q += weight;
        }
    }

    /// Adds `weight` · e(x)² to the objective.
    pub fn add_square(&mut self, weight: f64, e: &Affine) {
        self.add_product(weight, e, e);
    }

    /// Adds `weight` · e₁(x) e₂(x) to the objective (the caller keeps the total convex).
    pub fn add_product(&mut self, weight: f64, e1: &Affine, e2: &Affine) {
        for &(j, wj) in e1.terms() {
            self.add_linear_cost(j, weight * e2.constant * wj);
            for &(l, wl) in e2.terms() {
                // ½ xᵀPx = weight (w₁ᵀx)(w₂ᵀx): P = weight (w₁w₂ᵀ + w₂w₁ᵀ); each product
                // w₁ⱼ w₂ₗ lands once in the upper triangle, twice on the diagonal.
                let factor = if j == l { 2.0 } else { 1.0 };
                self.p.push((j.min(l), j.max(l), factor * weight * wj * wl));
            }
        }
        for &(l, wl) in e2.terms() {
            self.add_linear_cost(l, weight * e1.constant * wl);
        }
    }

    /// Adds the constraint e(x) ≤ 0, scaled so that its largest coefficient is 1 (rows of
    /// very different sizes, a sharp turn's steering rows beside the brakes', are what make
    /// an interior-point method lose accuracy).
    pub fn add_at_most_zero(&mut self, e: Affine) {
        let scale = e.largest_coefficient();
        self.linear.push(if scale > 0.0 {
            e.scaled(1.0 / scale)
        } else {
            e
        });
    }

    /// Adds the cone r(x) ≥ ‖(p(x), q(x))‖, scaled as [`ConicProgram::add_at_most_zero`].
    pub fn add_cone(&mut self, r: Affine, p: Affine, q: Affine) {
        let scale = r
            .largest_coefficient()
            .max(p.largest_coefficient())
            .max(q.largest_coefficient());
        if scale > 0.0 {
            let k = 1.0 / scale;
            self.cones.push([r.scaled(k), p.scaled(k), q.scaled(k)]);
        } else {
            self.cones.push([r, p, q]);
        }
    }

    /// The cost ½ xᵀ P x + qᵀ x at `x`.
    #[cfg(test)]
    pub fn objective(&self, x: &[f64]) -> f64 {
        let at = |j: usize| x.get(j).copied().unwrap_or(0.0);
        let quadratic: f64 = self
            .p
            .iter()
            .map(|&(i, j, v)| {
                if i == j {
                    0.5 * v * at(i) * at(i)
                } else {
                    v * at(i) * at(j)
                }
            })
            .sum();
        quadratic
            + self
                .q
                .iter()
                .enumerate()
                .map(|(j, q)| q * at(j))
                .sum::<f64>()
    }

    /// Number of constraint rows.
    pub fn rows(&self) -> usize {
        self.linear.len() + 3 * self.cones.len()
    }

    /// Largest violation at `x` of a row e(x) ≤ 0 (its value) or a cone (‖(p, q)‖ − r), zero if
    /// `x` satisfies them all.
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        let rows = self.linear.iter().map(|e| e.value(x));
        let cones = self.cones.iter().map(|[r, p, q]| {
            let (r, p, q) = (r.value(x), p.value(x), q.value(x));
            p.hypot(q) - r
        });
        rows.chain(cones).fold(
            0.0f64,
            |m, v| {
                if v.is_nan() { f64::INFINITY } else { m.max(v) }
            },
        )
    }

    /// The program in the form G x + s = h of [`super::ipm`] (clarabel's A x + s = b).
    fn data(&self) -> super::ipm::Data {
        let m = self.rows();
        let mut terms = Vec::with_capacity(4 * m);
        let mut starts = Vec::with_capacity(m + 1);
        let mut h = Vec::with_capacity(m);
        // Nonnegative cone: s = −e(x) ≥ 0, i.e. G = w, h = −c.
        for e in &self.linear {
            starts.push(terms.len());
            terms.extend_from_slice(e.terms());
            h.push(-e.constant);
        }
        // Second-order cones: s = e(x), i.e. G = −w, h = c.
        for cone in &self.cones {
            for e in cone {
                starts.push(terms.len());
                terms.extend(e.terms().iter().map(|&(j, w)| (j, -w)));
                h.push(e.constant);
            }
        }
        starts.push(terms.len());
        super::ipm::Data {
            n: self.variables,
            border: self.border,
            p: self.p.clone(),
            q: self.q.clone(),
            terms,
            starts,
            h,
            linear: self.linear.len(),
            cones: self.cones.len(),
        }
    }

    /// Solves the program with `settings`; `what` names it in errors. Returns x.
    pub fn solve(&self, what: &'static str, settings: DefaultSettings<f64>) -> Result<Vec<f64>> {
        self.solve_or_infeasible(what, settings)
            .map_err(|f| f.error)
    }

    /// [`ConicProgram::solve`], telling an infeasible program (a certificate, possibly at
    /// reduced accuracy) from every other failure.
    pub fn solve_or_infeasible(
        &self,
        what: &'static str,
        settings: DefaultSettings<f64>,
    ) -> std::result::Result<Vec<f64>, Failure> {
        let data = self.data();
        #[cfg(test)]
        if CLARABEL_ONLY.with(std::cell::Cell::get) {
            return self.solve_clarabel(data, what, settings);
        }
        match self.solve_structured(&data, settings.max_iter) {
            Some(x) => Ok(x),
            None => self.solve_clarabel(data, what, settings),
        }
    }

    /// The structured interior-point method of [`super::ipm`]: x at full accuracy, or at
    /// reduced accuracy when x satisfies every row and cone (the terms on which clarabel's
    /// `AlmostSolved` is taken); None otherwise (clarabel then solves the program).
    fn solve_structured(&self, data: &super::ipm::Data, max_iterations: u32) -> Option<Vec<f64>> {
        match super::ipm::solve(data, max_iterations) {
            Some((x, super::ipm::Accuracy::Full)) => Some(x),
            Some((x, super::ipm::Accuracy::Reduced))
                if self.max_violation(&x) <= ALMOST_SOLVED_RESIDUAL =>
            {
                Some(x)
            }
            _ => None,
        }
    }

    /// The program solved by clarabel (every status mapped, see the module).
    fn solve_clarabel(
        &self,
        data: super::ipm::Data,
        what: &'static str,
        settings: DefaultSettings<f64>,
    ) -> std::result::Result<Vec<f64>, Failure> {
        let n = self.variables;
        let m = self.rows();
        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        for row in 0..m {
            let (start, end) = (
                data.starts.get(row).copied().unwrap_or(0),
                data.starts.get(row + 1).copied().unwrap_or(0),
            );
            for &(j, w) in data.terms.get(start..end).unwrap_or(&[]) {
                ai.push(row);
                aj.push(j);
                av.push(w);
            }
        }
        let b = data.h;
        let a = CscMatrix::new_from_triplets(m, n, ai, aj, av);
        let (pi, pj, pv) = self.p.iter().fold(
            (Vec::new(), Vec::new(), Vec::new()),
            |(mut i, mut j, mut v), &(r, c, x)| {
                i.push(r);
                j.push(c);
                v.push(x);
                (i, j, v)
            },
        );
        let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
        let mut cones = Vec::with_capacity(1 + self.cones.len());
        if !self.linear.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(self.linear.len()));
        }
        cones.extend(
            self.cones
                .iter()
                .map(|_| SupportedConeT::SecondOrderConeT(3)),
        );
        let mut solver =
            DefaultSolver::new(&p, &self.q, &a, &b, &cones, settings).map_err(|e| Failure {
                infeasible: false,
                error: Error::solver(Domain::Planning, what, e.to_string()),
            })?;
        solver.solve();
        let status = solver.solution.status;
        let iterations = solver.solution.iterations;
        let failure = |infeasible: bool| Failure {
            infeasible,
            error: Error::solver(
                Domain::Planning,
                what,
                format!("solver status {status:?} after {iterations} iterations"),
            ),
        };
        match status {
            SolverStatus::Solved => Ok(std::mem::take(&mut solver.solution.x)),
            SolverStatus::AlmostSolved
                if self.max_violation(&solver.solution.x) <= ALMOST_SOLVED_RESIDUAL =>
            {
                Ok(std::mem::take(&mut solver.solution.x))
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Err(failure(true))
            }
            SolverStatus::Unsolved
            | SolverStatus::DualInfeasible
            | SolverStatus::AlmostSolved
            | SolverStatus::AlmostDualInfeasible
            | SolverStatus::MaxIterations
            | SolverStatus::MaxTime
            | SolverStatus::NumericalError
            | SolverStatus::InsufficientProgress
            | SolverStatus::CallbackTerminated => Err(failure(false)),
        }
    }
}

/// Clarabel's settings for these programs: quiet, tolerances 1e-8 (its defaults) and at most
/// `max_iter` iterations.
pub(crate) fn settings(max_iter: u32) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(max_iter)
        .build()
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_socp_matches_its_closed_form() {
        // minimise x₀ + x₁ subject to ‖(x₀ − 1, x₁ − 2)‖ ≤ 1 and x₀ ≤ 0.5:
        // on the circle, the point nearest to (−1, −1)/√2 direction allowed by x₀ ≤ 0.5.
        let mut p = ConicProgram::new(2);
        p.add_linear_cost(0, 1.0);
        p.add_linear_cost(1, 1.0);
        p.add_cone(
            Affine::constant(1.0),
            Affine::variable(0, 1.0).plus(1.0, &Affine::constant(-1.0)),
            Affine::variable(1, 1.0).plus(1.0, &Affine::constant(-2.0)),
        );
        p.add_at_most_zero(Affine::variable(0, 1.0).plus(1.0, &Affine::constant(-0.5)));
        let x = p.solve("test SOCP", settings(50)).unwrap();
        let r = 0.5f64.sqrt();
        assert!(
            (x[0] - (1.0 - r)).abs() < 1e-5 && (x[1] - (2.0 - r)).abs() < 1e-5,
            "{x:?}"
        );
        // A least-squares term: minimise (x₀ − 3)² + (x₀ + x₁)² + x₁ subject to x₁ ≥ 0: on x₁ = 0
        // the minimum of (x₀ − 3)² + x₀² is x₀ = 1.5, and the x₁-derivative there is 2·1.5 + 1 > 0.
        let mut p = ConicProgram::new(2);
        p.add_square(
            1.0,
            &Affine::variable(0, 1.0).plus(1.0, &Affine::constant(-3.0)),
        );
        p.add_square(1.0, &Affine::variable(0, 1.0).plus_term(1, 1.0));
        p.add_linear_cost(1, 1.0);
        p.add_at_most_zero(Affine::variable(1, -1.0));
        let x = p.solve("test QP", settings(50)).unwrap();
        assert!((x[0] - 1.5).abs() < 1e-6 && x[1].abs() < 1e-6, "{x:?}");
        // An infeasible program is an error naming the status.
        let mut p = ConicProgram::new(1);
        p.add_at_most_zero(Affine::variable(0, 1.0).plus(1.0, &Affine::constant(1.0)));
        p.add_at_most_zero(Affine::variable(0, -1.0).plus(1.0, &Affine::constant(1.0)));
        let e = p.solve("test infeasible", settings(50)).unwrap_err();
        assert!(e.to_string().contains("Infeasible"), "{e}");
    }

    /// A random program of the plan's shape (rows and cones over a few neighbouring unknowns
    /// and one border unknown, a strictly convex cost of curvature at least 0.2), feasible by
    /// construction around a point x₀.
    fn random_program(seed: u64) -> ConicProgram {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let n = 4 + ((next() + 0.5) * 40.0) as usize;
        let (rows, cones) = (
            1 + ((next() + 0.5) * 3.0) as usize,
            ((next() + 0.5) * 3.0) as usize,
        );
        let border = n - 1;
        let x0: Vec<f64> = (0..n).map(|_| next()).collect();
        let local = |index: usize, next: &mut dyn FnMut() -> f64| {
            let i = index % (n - 1);
            let mut e = Affine::constant(next());
            for j in i..(i + 3).min(n - 1) {
                e = e.plus_term(j, next());
            }
            e.plus_term(border, next())
        };
        let mut program = ConicProgram::with_border(n, 1);
        for j in 0..n {
            let centre = Affine::variable(j, 1.0).plus(next(), &Affine::constant(1.0));
            program.add_square(0.1 + next().abs(), &centre);
            program.add_linear_cost(j, next());
        }
        for r in 0..rows * n {
            let e = local(r, &mut next);
            // e(x₀) ≤ −0.1: x₀ is strictly feasible.
            let shift = e.value(&x0) + 0.1 + next().abs();
            program.add_at_most_zero(e.plus(-shift, &Affine::constant(1.0)));
        }
        for k in 0..cones * n {
            let (p, q) = (local(k, &mut next), local(k + 1, &mut next));
            let radius = p.value(&x0).hypot(q.value(&x0)) + 0.1 + next().abs();
            let r = local(k + 2, &mut next);
            let r = r.plus(radius - r.value(&x0), &Affine::constant(1.0));
            program.add_cone(r, p, q);
        }
        program
    }

    #[test]
    fn the_structured_method_agrees_with_clarabel() {
        // 200 random programs: where the structured method returns a point (all but a few; the
        // rest go to clarabel), it is clarabel's optimum to the reduced tolerance (10⁻⁵ of the
        // cost, see `ipm`) and as near to its point as that allows (a cost within ε of the
        // optimum lies within √(2ε/0.2) of it).
        let mut solved = 0;
        for seed in 0..200 {
            let program = random_program(seed);
            let data = program.data();
            let reference = program
                .solve_clarabel(data.clone(), "reference", settings(200))
                .unwrap();
            let Some(x) = program.solve_structured(&data, 80) else {
                continue;
            };
            solved += 1;
            let (f, f_ref) = (program.objective(&x), program.objective(&reference));
            let epsilon = 2e-5 * (1.0 + f_ref.abs());
            assert!((f - f_ref).abs() <= epsilon, "{seed}: cost {f} vs {f_ref}");
            let error = x
                .iter()
                .zip(&reference)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(error <= (10.0 * epsilon).sqrt(), "{seed}: {error:e}");
            assert!(
                program.max_violation(&x) <= ALMOST_SOLVED_RESIDUAL,
                "{seed}"
            );
        }
        assert!(solved >= 190, "{solved} of 200");
    }

    #[test]
    fn the_violation_of_a_point_is_its_largest_excess_over_a_row_or_cone() {
        // x₀ ≤ 1 and ‖(x₀, x₁)‖ ≤ 2.
        let mut p = ConicProgram::new(2);
        p.add_at_most_zero(Affine::variable(0, 1.0).plus(1.0, &Affine::constant(-1.0)));
        p.add_cone(
            Affine::constant(2.0),
            Affine::variable(0, 1.0),
            Affine::variable(1, 1.0),
        );
        assert_eq!(p.max_violation(&[0.5, 0.5]), 0.0);
        assert!((p.max_violation(&[1.5, 0.0]) - 0.5).abs() < 1e-12);
        assert!((p.max_violation(&[0.0, 3.0]) - 1.0).abs() < 1e-12);
        assert!((p.max_violation(&[1.2, 3.0]) - (1.2f64.hypot(3.0) - 2.0)).abs() < 1e-12);
        assert_eq!(p.max_violation(&[f64::NAN, 0.0]), f64::INFINITY);
    }
}
