//! The stage-wise ADMM against clarabel on the same QP written out in full (dynamics as
//! equalities, soft rows with explicit slacks), and its properties.

use super::*;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use proptest::prelude::*;
use rand::SeedableRng;

use rand_chacha::ChaCha8Rng;

const NX: usize = 3;
const NU: usize = 2;
const NC: usize = 4;

fn random_qp(seed: u64, horizon: usize) -> StageQp<NX, NU, NC> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
    let mut qp = StageQp::<NX, NU, NC>::new(horizon);
    let n = qp.horizon();
    for k in 0..=n {
        let s = &mut qp.stages[k];
        for v in s.a.iter_mut() {
            *v = u(-0.4, 0.4);
        }
        for i in 0..NX {
            s.a[(i, i)] += 0.9;
        }
        for v in s.b.iter_mut() {
            *v = u(-1.0, 1.0);
        }
        for v in s.c.iter_mut() {
            *v = u(-0.2, 0.2);
        }
        let mut l = SMatrix::<f64, NX, NX>::zeros();
        for v in l.iter_mut() {
            *v = u(-1.0, 1.0);
        }
        s.q = l * l.transpose() + SMatrix::identity() * 0.1;
        for v in s.q_lin.iter_mut() {
            *v = u(-1.0, 1.0);
        }
        let mut m = SMatrix::<f64, NU, NU>::zeros();
        for v in m.iter_mut() {
            *v = u(-1.0, 1.0);
        }
        s.r = m * m.transpose() + SMatrix::identity() * 0.2;
        for v in s.r_lin.iter_mut() {
            *v = u(-0.5, 0.5);
        }
        // Rows: two input boxes (hard), a state row (hard), a mixed row (soft).
        s.gu[(0, 0)] = 1.0;
        s.gu[(1, 1)] = 1.0;
        for j in 0..NX {
            s.gx[(2, j)] = u(-1.0, 1.0);
            s.gx[(3, j)] = u(-1.0, 1.0);
        }
        s.gu[(3, 0)] = u(-1.0, 1.0);
        s.lo = SVector::from([-0.3, -0.5, -0.8, f64::NEG_INFINITY]);
        s.hi = SVector::from([0.3, 0.5, 0.8, u(-0.2, 0.2)]);
        s.soft = SVector::from([f64::INFINITY, f64::INFINITY, f64::INFINITY, u(0.5, 5.0)]);
        if k == 0 {
            // Rows on x₀ alone are constants: leave them free.
            s.lo[2] = f64::NEG_INFINITY;
            s.hi[2] = f64::INFINITY;
        }
    }
    let x0 = SVector::<f64, NX>::from([u(-0.3, 0.3), u(-0.3, 0.3), u(-0.3, 0.3)]);
    qp.stages[0].x = x0;
    qp
}

/// The same problem for clarabel: variables [x₁ … x_N, u₀ … u_{N−1}, slacks of soft rows].
/// Returns (objective, x, u) at clarabel's solution.
fn clarabel_reference(
    qp: &StageQp<NX, NU, NC>,
) -> (f64, Vec<SVector<f64, NX>>, Vec<SVector<f64, NU>>) {
    let n = qp.horizon();
    let nx = NX * n;
    let nu = NU * n;
    let soft_rows: Vec<(usize, usize)> = (0..=n)
        .flat_map(|k| (0..NC).map(move |i| (k, i)))
        .filter(|&(k, i)| qp.stages[k].soft[i].is_finite())
        .collect();
    let nv = nx + nu + 2 * soft_rows.len();
    let xi = |k: usize, j: usize| (k - 1) * NX + j; // k ≥ 1
    let ui = |k: usize, j: usize| nx + k * NU + j;
    let mut p = nalgebra::DMatrix::<f64>::zeros(nv, nv);
    let mut q = vec![0.0; nv];
    for k in 0..=n {
        let s = &qp.stages[k];
        if k > 0 {
            for a in 0..NX {
                q[xi(k, a)] += s.q_lin[a];
                for b in 0..NX {
                    p[(xi(k, a), xi(k, b))] += s.q[(a, b)];
                }
            }
        }
        if k < n {
            for a in 0..NU {
                q[ui(k, a)] += s.r_lin[a];
                for b in 0..NU {
                    p[(ui(k, a), ui(k, b))] += s.r[(a, b)];
                }
            }
        }
    }
    for (j, &(k, i)) in soft_rows.iter().enumerate() {
        q[nx + nu + 2 * j] = qp.stages[k].soft[i];
        q[nx + nu + 2 * j + 1] = qp.stages[k].soft[i];
    }
    // Constraints: rows of A w + s = b.
    let mut rows: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    // Dynamics: x_{k+1} − A x_k − B u_k = c (+ A x₀ at k = 0).
    for k in 0..n {
        let s = &qp.stages[k];
        for a in 0..NX {
            let mut row = vec![(xi(k + 1, a), 1.0)];
            let mut rhs = s.c[a];
            for b in 0..NX {
                if k == 0 {
                    rhs += s.a[(a, b)] * qp.stages[0].x[b];
                } else {
                    row.push((xi(k, b), -s.a[(a, b)]));
                }
            }
            for b in 0..NU {
                row.push((ui(k, b), -s.b[(a, b)]));
            }
            rows.push((row, rhs));
        }
    }
    let equalities = rows.len();
    let mut soft_index = 0;
    for k in 0..=n {
        let s = &qp.stages[k];
        for i in 0..NC {
            let mut g: Vec<(usize, f64)> = Vec::new();
            let mut constant = 0.0;
            for b in 0..NX {
                if k == 0 {
                    constant += s.gx[(i, b)] * s.x[b];
                } else {
                    g.push((xi(k, b), s.gx[(i, b)]));
                }
            }
            if k < n {
                for b in 0..NU {
                    g.push((ui(k, b), s.gu[(i, b)]));
                }
            }
            let soft = s.soft[i].is_finite();
            let (s_hi, s_lo) = (nx + nu + 2 * soft_index, nx + nu + 2 * soft_index + 1);
            if soft {
                soft_index += 1;
            }
            if s.hi[i].is_finite() {
                // g − s_hi ≤ hi − constant
                let mut row = g.clone();
                if soft {
                    row.push((s_hi, -1.0));
                }
                rows.push((row, s.hi[i] - constant));
            }
            if s.lo[i].is_finite() {
                // −g − s_lo ≤ −lo + constant
                let mut row: Vec<(usize, f64)> = g.iter().map(|&(c, v)| (c, -v)).collect();
                if soft {
                    row.push((s_lo, -1.0));
                }
                rows.push((row, -s.lo[i] + constant));
            }
        }
    }
    for j in 0..soft_rows.len() {
        rows.push((vec![(nx + nu + 2 * j, -1.0)], 0.0));
        rows.push((vec![(nx + nu + 2 * j + 1, -1.0)], 0.0));
    }
    let (mut ti, mut tj, mut tv) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    for (r, (row, rhs)) in rows.iter().enumerate() {
        for &(c, v) in row {
            ti.push(r);
            tj.push(c);
            tv.push(v);
        }
        b.push(*rhs);
    }
    let a = CscMatrix::new_from_triplets(rows.len(), nv, ti, tj, tv);
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for c in 0..nv {
        for r in 0..=c {
            let v = 0.5 * (p[(r, c)] + p[(c, r)]);
            if v != 0.0 {
                pi.push(r);
                pj.push(c);
                pv.push(v);
            }
        }
    }
    let p = CscMatrix::new_from_triplets(nv, nv, pi, pj, pv);
    let cones = [
        SupportedConeT::ZeroConeT(equalities),
        SupportedConeT::NonnegativeConeT(rows.len() - equalities),
    ];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    let w = &solver.solution.x;
    let xs = (1..=n)
        .map(|k| SVector::<f64, NX>::from_fn(|j, _| w[xi(k, j)]))
        .collect();
    let us = (0..n)
        .map(|k| SVector::<f64, NU>::from_fn(|j, _| w[ui(k, j)]))
        .collect();
    (solver.solution.obj_val, xs, us)
}

fn tight() -> AdmmSettings {
    AdmmSettings {
        eps_abs: 1e-9,
        eps_rel: 1e-9,
        max_iterations: 200_000,
        max_refactorisations: 20,
        ..AdmmSettings::default()
    }
}

#[test]
fn matches_clarabel_on_random_problems() {
    for seed in 0..12 {
        let mut qp = random_qp(seed, 8);
        let (objective, xs, us) = clarabel_reference(&qp);
        let outcome = qp.solve(&tight());
        assert!(
            matches!(outcome, SolveOutcome::Solved { .. }),
            "seed {seed}: {outcome:?}"
        );
        let scale = 1.0 + objective.abs();
        assert!(
            (qp.objective() - objective).abs() < 1e-5 * scale,
            "seed {seed}: {} vs {objective}",
            qp.objective()
        );
        for (k, x) in xs.iter().enumerate() {
            assert!(
                (qp.stages[k + 1].x - x).amax() < 1e-4,
                "seed {seed} x{}",
                k + 1
            );
        }
        for (k, u) in us.iter().enumerate() {
            assert!((qp.stages[k].u - u).amax() < 1e-4, "seed {seed} u{k}");
        }
    }
}

#[test]
fn dynamics_hold_exactly_and_hard_rows_within_tolerance() {
    let mut qp = random_qp(99, 10);
    let settings = AdmmSettings::default();
    let outcome = qp.solve(&settings);
    assert!(
        matches!(outcome, SolveOutcome::Solved { .. }),
        "{outcome:?}"
    );
    // The x-update enforces the dynamics exactly; relaxation mixes two dynamics-consistent
    // iterates, which stay consistent (the constraints are affine).
    let n = qp.horizon();
    for k in 0..n {
        let s = &qp.stages[k];
        let next = s.a * s.x + s.b * s.u + s.c;
        assert!((next - qp.stages[k + 1].x).amax() < 1e-9, "stage {k}");
    }
    for (k, s) in qp.stages.iter().enumerate() {
        let g = s.rows(&s.x, &s.u, k < n);
        for i in 0..NC {
            if s.soft[i].is_infinite() {
                let tolerance = 10.0 * (settings.eps_abs + settings.eps_rel);
                assert!(g[i] <= s.hi[i] + tolerance && g[i] >= s.lo[i] - tolerance);
            }
        }
    }
}

#[test]
fn a_warm_start_converges_faster() {
    let mut qp = random_qp(5, 12);
    let cold = match qp.solve(&AdmmSettings::default()) {
        SolveOutcome::Solved { iterations } => iterations,
        other => panic!("{other:?}"),
    };
    // Slightly different data, same iterates.
    for s in qp.stages.iter_mut() {
        s.q_lin *= 1.01;
    }
    let warm = match qp.solve(&AdmmSettings::default()) {
        SolveOutcome::Solved { iterations } => iterations,
        other => panic!("{other:?}"),
    };
    assert!(warm < cold, "warm {warm}, cold {cold}");
}

#[test]
fn bounded_iterations_and_bad_data_are_reported() {
    let mut qp = random_qp(3, 8);
    let few = AdmmSettings {
        max_iterations: 2,
        eps_abs: 1e-12,
        eps_rel: 1e-12,
        ..AdmmSettings::default()
    };
    assert_eq!(qp.solve(&few), SolveOutcome::IterationLimit);
    let mut qp = random_qp(3, 8);
    qp.stages[2].b[(0, 0)] = f64::NAN;
    assert_eq!(qp.solve(&AdmmSettings::default()), SolveOutcome::Numerical);
}

#[test]
fn prox_is_the_projection_or_the_soft_step() {
    assert_eq!(prox(2.0, -1.0, 1.0, f64::INFINITY), 1.0);
    assert_eq!(prox(-3.0, -1.0, 1.0, f64::INFINITY), -1.0);
    assert_eq!(prox(0.5, -1.0, 1.0, 0.1), 0.5);
    assert_eq!(prox(1.05, -1.0, 1.0, 0.1), 1.0);
    assert!((prox(2.0, -1.0, 1.0, 0.1) - 1.9).abs() < 1e-15);
    assert!((prox(-2.0, -1.0, 1.0, 0.1) + 1.9).abs() < 1e-15);
}

proptest! {
    #![proptest_config(estop_test_support::config(16))]

    /// The solution is optimal against the clarabel reference for any seed and horizon.
    #[test]
    fn optimal_for_any_seed(seed in 100u64..10_000, horizon in 1usize..12) {
        let mut qp = random_qp(seed, horizon);
        let (objective, _, _) = clarabel_reference(&qp);
        let outcome = qp.solve(&tight());
        prop_assert!(matches!(outcome, SolveOutcome::Solved { .. }), "{:?}", outcome);
        prop_assert!((qp.objective() - objective).abs() < 1e-5 * (1.0 + objective.abs()),
            "{} vs {}", qp.objective(), objective);
    }
}
