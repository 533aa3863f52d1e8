//! Eq. (13) as the paper poses it, a QP solved with clarabel: block-diagonal jerk Hessian, and
//! equality constraints for interpolation, C² continuity at interior waypoints and the boundary
//! states.
//!
//! Each segment's six unknowns are its physical end states x = (p(0), p′(0), p″(0), p(T), p′(T),
//! p″(T)) — a quintic Hermite parameterisation of the same piecewise quintic — so that every
//! constraint row is a single ±1 entry (or a ±1 pair); time is measured in the geometric mean of
//! the durations so that scaled durations are O(1). Even so, when durations differ by more than
//! an order of magnitude (the last segments of a slow stop) clarabel may stop at `AlmostSolved`;
//! that is reported as an error, never accepted.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::hermite::{DATUM_POWER, NC, segment_gram};
use super::{AxisProblem, EndStates};
use crate::error::{Domain, Error, Result};

/// The QP data of one axis (shared by both axes: only b differs).
pub(crate) struct MinJerkQp {
    /// Number of segments.
    segments: usize,
    /// Time unit of the QP, s: the geometric mean of the durations.
    time_unit: f64,
    /// Cost, upper triangle (P = 2 H).
    p: CscMatrix<f64>,
    /// Equality constraints.
    a: CscMatrix<f64>,
}

impl MinJerkQp {
    /// Builds P and A for the given segment durations.
    pub(crate) fn new(durations: &[f64]) -> Self {
        let ns = durations.len();
        let n = NC * ns;
        let time_unit = (durations.iter().map(|t| t.ln()).sum::<f64>() / ns.max(1) as f64).exp();
        let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        for (s, &t) in durations.iter().enumerate() {
            let g = segment_gram(t / time_unit);
            for (j, row) in g.iter().enumerate() {
                for (l, gjl) in row.iter().enumerate().skip(j) {
                    if *gjl != 0.0 {
                        pi.push(NC * s + j);
                        pj.push(NC * s + l);
                        pv.push(2.0 * gjl);
                    }
                }
            }
        }
        let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);

        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut row = 0;
        let mut push = |r: usize, c: usize, v: f64| {
            ai.push(r);
            aj.push(c);
            av.push(v);
        };
        // Interpolation: pᵢ(0) = wᵢ and pᵢ(Tᵢ) = wᵢ₊₁.
        for s in 0..ns {
            push(row, NC * s, 1.0);
            push(row + 1, NC * s + 3, 1.0);
            row += 2;
        }
        // C¹ and C² at interior knots: p′ᵢ(Tᵢ) = p′ᵢ₊₁(0), p″ᵢ(Tᵢ) = p″ᵢ₊₁(0).
        for s in 0..ns.saturating_sub(1) {
            for order in 1..3 {
                push(row, NC * s + 3 + order, 1.0);
                push(row, NC * (s + 1) + order, -1.0);
                row += 1;
            }
        }
        // Boundary velocity and acceleration.
        let last = NC * ns.saturating_sub(1);
        push(row, 1, 1.0);
        push(row + 1, 2, 1.0);
        push(row + 2, last + 4, 1.0);
        push(row + 3, last + 5, 1.0);
        row += 4;
        let a = CscMatrix::new_from_triplets(row, n, ai, aj, av);
        MinJerkQp {
            segments: ns,
            time_unit,
            p,
            a,
        }
    }

    /// Right-hand side b of one axis, in the row order of [`MinJerkQp::new`] and the QP's units.
    pub(crate) fn rhs(&self, axis: &AxisProblem<'_>) -> Vec<f64> {
        let mut b = Vec::with_capacity(self.a.m);
        for pair in axis.positions.windows(2) {
            b.extend_from_slice(pair);
        }
        b.resize(b.len() + 2 * self.segments.saturating_sub(1), 0.0);
        let (u, u2) = (self.time_unit, self.time_unit * self.time_unit);
        b.extend_from_slice(&[
            axis.start.0 * u,
            axis.start.1 * u2,
            axis.end.0 * u,
            axis.end.1 * u2,
        ]);
        b
    }

    /// Solves one axis; returns every segment's end states in SI units.
    pub(crate) fn solve(&self, axis: &AxisProblem<'_>) -> Result<Vec<EndStates>> {
        let x = self.solve_scaled(&self.rhs(axis))?;
        let (u, u2) = (self.time_unit, self.time_unit * self.time_unit);
        Ok(x.chunks_exact(NC)
            .map(|chunk| {
                let mut ends = [0.0; NC];
                for ((e, x), power) in ends.iter_mut().zip(chunk).zip(DATUM_POWER) {
                    *e = match power {
                        1 => x / u,
                        2 => x / u2,
                        _ => *x,
                    };
                }
                ends
            })
            .collect())
    }

    /// Solves the QP as posed; every status but `Solved` is an error.
    pub(crate) fn solve_scaled(&self, b: &[f64]) -> Result<Vec<f64>> {
        let q = vec![0.0; self.p.n];
        let cones = [SupportedConeT::ZeroConeT(b.len())];
        let mut solver = DefaultSolver::new(&self.p, &q, &self.a, b, &cones, settings())
            .map_err(|e| Error::solver(Domain::Planning, "clarabel", e.to_string()))?;
        solver.solve();
        let status = solver.solution.status;
        match status {
            SolverStatus::Solved => Ok(std::mem::take(&mut solver.solution.x)),
            SolverStatus::Unsolved
            | SolverStatus::PrimalInfeasible
            | SolverStatus::DualInfeasible
            | SolverStatus::AlmostSolved
            | SolverStatus::AlmostPrimalInfeasible
            | SolverStatus::AlmostDualInfeasible
            | SolverStatus::MaxIterations
            | SolverStatus::MaxTime
            | SolverStatus::NumericalError
            | SolverStatus::InsufficientProgress
            | SolverStatus::CallbackTerminated => Err(Error::solver(
                Domain::Planning,
                "minimum-jerk QP (clarabel)",
                format!("solver status {status:?}"),
            )),
        }
    }

    /// The QP's time unit, s.
    #[cfg(test)]
    pub(crate) fn time_unit(&self) -> f64 {
        self.time_unit
    }

    /// Dense P (full, symmetric) and A, for tests.
    #[cfg(test)]
    pub(crate) fn dense(&self) -> (nalgebra::DMatrix<f64>, nalgebra::DMatrix<f64>) {
        let to_dense = |m: &CscMatrix<f64>| {
            let mut d = nalgebra::DMatrix::zeros(m.m, m.n);
            for col in 0..m.n {
                for idx in m.colptr[col]..m.colptr[col + 1] {
                    d[(m.rowval[idx], col)] += m.nzval[idx];
                }
            }
            d
        };
        let p = to_dense(&self.p);
        let full = &p + p.transpose() - nalgebra::DMatrix::from_diagonal(&p.diagonal());
        (full, to_dense(&self.a))
    }
}

/// Clarabel's defaults (tolerance 1e-8) with quiet output and extra equilibration passes, which
/// help the widely scaled cost of slow stops.
fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .equilibrate_max_iter(50)
        .build()
        .unwrap_or_default()
}
