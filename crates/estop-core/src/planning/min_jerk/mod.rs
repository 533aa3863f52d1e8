//! Eq. (13): the minimum-jerk trajectory through the waypoints, one QP per axis with shared
//! segment times.
//!
//! Each axis is a piecewise quintic over the n − 1 segments. The QP is
//!
//! ```text
//!     minimise   Σᵢ ∫₀^{Tᵢ} (p‴ᵢ(τ))² dτ            (block-diagonal jerk Hessian)
//!     subject to pᵢ(0) = wᵢ,  pᵢ(Tᵢ) = wᵢ₊₁          (interpolation)
//!                p′ᵢ(Tᵢ) = p′ᵢ₊₁(0), p″ᵢ(Tᵢ) = p″ᵢ₊₁(0)  (C² at interior waypoints)
//!                p′(0), p″(0), p′(T), p″(T) prescribed   (boundary states)
//! ```
//!
//! Two solvers give the same minimiser:
//!
//! * [`Solver::Banded`] (the default): the constraints eliminated exactly and the remaining
//!   block-tridiagonal system solved in O(n) ([`banded`]);
//! * [`Solver::Clarabel`]: the QP as posed, with the clarabel interior-point solver
//!   ([`clarabel_qp`]); any status but `Solved` is an error.
//!
//! Whichever solved it, the trajectory is checked against every constraint of the QP before it
//! is returned.

mod banded;
mod clarabel_qp;
pub(crate) mod hermite;

use std::fmt;
use std::str::FromStr;

use super::polynomial::derivatives;
use super::trajectory::{Segment, Trajectory, check_knot_times};
use super::waypoints::{Point, Waypoints};
use crate::error::{Domain, Error, Result};

#[cfg(test)]
pub(crate) use clarabel_qp::MinJerkQp;

/// End states of one segment: (p(0), p′(0), p″(0), p(T), p′(T), p″(T)).
pub(crate) type EndStates = [f64; hermite::NC];

/// One axis of the problem: waypoint coordinates and boundary (velocity, acceleration).
pub(crate) struct AxisProblem<'a> {
    /// Coordinate of every waypoint on this axis.
    pub positions: &'a [f64],
    /// Velocity and acceleration at the first waypoint.
    pub start: (f64, f64),
    /// Velocity and acceleration at the last waypoint.
    pub end: (f64, f64),
}

/// Which solver computes eq. (13).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Solver {
    /// Exact elimination of the constraints and an O(n) block-tridiagonal solve.
    #[default]
    Banded,
    /// The QP as posed, solved by clarabel.
    Clarabel,
}

impl Solver {
    /// The name used by the Python API.
    pub fn name(&self) -> &'static str {
        match self {
            Solver::Banded => "banded",
            Solver::Clarabel => "clarabel",
        }
    }
}

impl fmt::Display for Solver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Solver {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "banded" => Ok(Solver::Banded),
            "clarabel" => Ok(Solver::Clarabel),
            other => Err(Error::invalid(
                Domain::Planning,
                "solver",
                format!("unknown solver {other:?}; expected \"banded\" or \"clarabel\""),
            )),
        }
    }
}

/// Prescribed velocity and acceleration at both ends of the trajectory (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryConditions {
    /// Velocity at the first waypoint, m/s.
    pub start_velocity: Point,
    /// Acceleration at the first waypoint, m/s².
    pub start_acceleration: Point,
    /// Velocity at the last waypoint, m/s (zero for a stop).
    pub end_velocity: Point,
    /// Acceleration at the last waypoint, m/s² (zero for a stop).
    pub end_acceleration: Point,
}

impl BoundaryConditions {
    /// A stop: start at `speed` along `heading` with acceleration `start_acceleration` along it,
    /// end at rest with zero acceleration.
    pub fn stop(speed: f64, heading: f64, start_acceleration: f64) -> Self {
        let dir = Point::new(heading.cos(), heading.sin());
        BoundaryConditions {
            start_velocity: dir * speed,
            start_acceleration: dir * start_acceleration,
            end_velocity: Point::zeros(),
            end_acceleration: Point::zeros(),
        }
    }

    fn validate(&self) -> Result<()> {
        let named = [
            ("start_velocity", self.start_velocity, super::MAX_SPEED),
            (
                "start_acceleration",
                self.start_acceleration,
                MAX_ACCELERATION,
            ),
            ("end_velocity", self.end_velocity, super::MAX_SPEED),
            ("end_acceleration", self.end_acceleration, MAX_ACCELERATION),
        ];
        for (argument, v, limit) in named {
            if !(v.x.is_finite() && v.y.is_finite()) {
                return Err(Error::invalid(
                    Domain::Planning,
                    argument,
                    format!("must be finite, got ({}, {})", v.x, v.y),
                ));
            }
            if v.norm() > limit {
                return Err(Error::invalid(
                    Domain::Planning,
                    argument,
                    format!("magnitude {} is above the limit {limit}", v.norm()),
                ));
            }
        }
        Ok(())
    }
}

/// Largest boundary acceleration accepted, m/s² (ten times what any tyre can give).
pub const MAX_ACCELERATION: f64 = 100.0;

/// Relative tolerance on every constraint of the QP, checked after solving.
pub const CONSTRAINT_TOLERANCE: f64 = 1e-9;

/// Eq. (13): the minimum-jerk trajectory through `waypoints` at `knot_times` with the given
/// boundary states, with the default solver.
pub fn min_jerk(
    waypoints: &Waypoints,
    knot_times: &[f64],
    boundary: &BoundaryConditions,
) -> Result<Trajectory> {
    min_jerk_with(waypoints, knot_times, boundary, Solver::default())
}

/// Eq. (13) with an explicit choice of solver.
pub fn min_jerk_with(
    waypoints: &Waypoints,
    knot_times: &[f64],
    boundary: &BoundaryConditions,
    solver: Solver,
) -> Result<Trajectory> {
    check_knot_times(knot_times, waypoints.len())?;
    boundary.validate()?;
    let durations: Vec<f64> = knot_times
        .windows(2)
        .map(|w| match w {
            [t0, t1] => t1 - t0,
            _ => 0.0,
        })
        .collect();
    let xs: Vec<f64> = waypoints.points().iter().map(|p| p.x).collect();
    let ys: Vec<f64> = waypoints.points().iter().map(|p| p.y).collect();
    let b = boundary;
    let x = AxisProblem {
        positions: &xs,
        start: (b.start_velocity.x, b.start_acceleration.x),
        end: (b.end_velocity.x, b.end_acceleration.x),
    };
    let y = AxisProblem {
        positions: &ys,
        start: (b.start_velocity.y, b.start_acceleration.y),
        end: (b.end_velocity.y, b.end_acceleration.y),
    };
    let [ex, ey] = match solver {
        Solver::Banded => banded::solve(&durations, [&x, &y])?,
        Solver::Clarabel => {
            let qp = clarabel_qp::MinJerkQp::new(&durations);
            [qp.solve(&x)?, qp.solve(&y)?]
        }
    };
    assemble(waypoints, knot_times, boundary, &ex, &ey)
}

/// The trajectory with every segment's end states `ex`, `ey` (x and y), checked against every
/// equality constraint of eq. (13).
pub(crate) fn assemble(
    waypoints: &Waypoints,
    knot_times: &[f64],
    boundary: &BoundaryConditions,
    ex: &[EndStates],
    ey: &[EndStates],
) -> Result<Trajectory> {
    let segments: Vec<Segment> = knot_times
        .windows(2)
        .zip(ex.iter().zip(ey.iter()))
        .map(|(pair, (x, y))| {
            let duration = match pair {
                [t0, t1] => t1 - t0,
                _ => 0.0,
            };
            Segment {
                duration,
                x: hermite::monomial(x, duration),
                y: hermite::monomial(y, duration),
            }
        })
        .collect();
    let trajectory = Trajectory::new(knot_times.to_vec(), segments)?;
    verify(&trajectory, waypoints, boundary)?;
    Ok(trajectory)
}

/// Checks the solved trajectory against every constraint of eq. (13) in the original time.
fn verify(
    trajectory: &Trajectory,
    waypoints: &Waypoints,
    boundary: &BoundaryConditions,
) -> Result<()> {
    let segments = trajectory.segments();
    let pos_scale = waypoints
        .points()
        .iter()
        .fold(1.0_f64, |m, p| m.max(p.x.abs()).max(p.y.abs()));
    let mut worst: (f64, String) = (0.0, String::new());
    let mut check = |what: &dyn Fn() -> String, residual: f64, scale: f64| {
        let r = residual.abs() / scale;
        // A NaN residual counts as the worst.
        if r.is_nan() || r > worst.0 {
            worst = (r, what());
        }
    };
    for (i, (s, pair)) in segments
        .iter()
        .zip(waypoints.points().windows(2))
        .enumerate()
    {
        if let [w0, w1] = pair {
            let (x0, y0) = (derivatives(&s.x, 0.0), derivatives(&s.y, 0.0));
            let (x1, y1) = (derivatives(&s.x, s.duration), derivatives(&s.y, s.duration));
            check(
                &|| format!("segment {i} start"),
                (x0[0] - w0.x).hypot(y0[0] - w0.y),
                pos_scale,
            );
            check(
                &|| format!("segment {i} end"),
                (x1[0] - w1.x).hypot(y1[0] - w1.y),
                pos_scale,
            );
        }
    }
    for (i, pair) in segments.windows(2).enumerate() {
        if let [l, r] = pair {
            let (lx, ly) = (derivatives(&l.x, l.duration), derivatives(&l.y, l.duration));
            let (rx, ry) = (derivatives(&r.x, 0.0), derivatives(&r.y, 0.0));
            let orders = lx.iter().zip(&rx).zip(ly.iter().zip(&ry)).enumerate();
            for (order, ((lxo, rxo), (lyo, ryo))) in orders.skip(1).take(2) {
                let scale = pos_scale / l.duration.min(r.duration).powi(order as i32);
                check(
                    &|| format!("continuity of derivative {order} at waypoint {}", i + 1),
                    (lxo - rxo).hypot(lyo - ryo),
                    scale,
                );
            }
        }
    }
    if let (Some(first), Some(last)) = (segments.first(), segments.last()) {
        let s0 = (derivatives(&first.x, 0.0), derivatives(&first.y, 0.0));
        let s1 = (
            derivatives(&last.x, last.duration),
            derivatives(&last.y, last.duration),
        );
        let ends = [
            (
                "start velocity",
                s0.0[1],
                s0.1[1],
                boundary.start_velocity,
                first.duration,
                1,
            ),
            (
                "start acceleration",
                s0.0[2],
                s0.1[2],
                boundary.start_acceleration,
                first.duration,
                2,
            ),
            (
                "end velocity",
                s1.0[1],
                s1.1[1],
                boundary.end_velocity,
                last.duration,
                1,
            ),
            (
                "end acceleration",
                s1.0[2],
                s1.1[2],
                boundary.end_acceleration,
                last.duration,
                2,
            ),
        ];
        for (what, x, y, want, t, order) in ends {
            check(
                &|| what.to_string(),
                (x - want.x).hypot(y - want.y),
                pos_scale / t.powi(order),
            );
        }
    }
    if worst.0 > CONSTRAINT_TOLERANCE {
        return Err(Error::solver(
            Domain::Planning,
            "minimum-jerk QP (clarabel)",
            format!(
                "constraint residual {:.3e} (relative) at {} exceeds {CONSTRAINT_TOLERANCE:e}",
                worst.0, worst.1
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::timing::{arrival_times, constant_acceleration};
    use nalgebra::{DMatrix, DVector};
    use proptest::prelude::*;

    fn lane_change() -> Waypoints {
        crate::scenario::lane_change(crate::scenario::LANE_CHANGE_WAYPOINTS).unwrap()
    }

    fn stop_times(w: &Waypoints, v0: f64) -> Vec<f64> {
        let a = constant_acceleration(v0, w.length(), 0.0).unwrap();
        arrival_times(w, v0, a).unwrap()
    }

    /// The QP's variables (end states of every segment) of one axis.
    fn variables(tr: &Trajectory, axis: usize) -> DVector<f64> {
        let mut x = Vec::new();
        for s in tr.segments() {
            let c = if axis == 0 { s.x } else { s.y };
            let (d0, d1) = (derivatives(&c, 0.0), derivatives(&c, s.duration));
            x.extend_from_slice(&[d0[0], d0[1], d0[2], d1[0], d1[1], d1[2]]);
        }
        DVector::from_vec(x)
    }

    fn durations(t: &[f64]) -> Vec<f64> {
        t.windows(2).map(|w| w[1] - w[0]).collect()
    }

    #[test]
    fn meets_every_constraint_and_is_stationary_on_the_null_space() {
        let w = lane_change();
        let t = stop_times(&w, 15.0);
        let bc = BoundaryConditions::stop(15.0, 0.0, 0.0);
        let tr = min_jerk(&w, &t, &bc).unwrap();
        let qp = MinJerkQp::new(&durations(&t));
        let (p, a) = qp.dense();
        assert_eq!(a.nrows(), 4 * w.len() - 2);
        let svd = a.clone().svd(false, true);
        let vt = svd.v_t.unwrap();
        let rank = svd.singular_values.iter().filter(|s| **s > 1e-10).count();
        assert_eq!(rank, a.nrows(), "constraints are independent");
        // Null space of A: the rows of Vᵀ beyond the rank.
        let null: DMatrix<f64> = vt.rows(rank, vt.nrows() - rank).transpose().into_owned();
        for (axis, coords) in [(0, [0usize]), (1, [1usize])] {
            // In the QP's own units: velocities × unit, accelerations × unit².
            let u = qp.time_unit();
            let d = DVector::from_iterator(
                6 * (w.len() - 1),
                variables(&tr, axis)
                    .iter()
                    .enumerate()
                    .map(|(i, x)| x * u.powi(hermite::DATUM_POWER[i % 6])),
            );
            let pts: Vec<f64> = w.points().iter().map(|p| p[coords[0]]).collect();
            let (v0, a0) = if axis == 0 {
                (bc.start_velocity.x, bc.start_acceleration.x)
            } else {
                (bc.start_velocity.y, bc.start_acceleration.y)
            };
            let axis_problem = AxisProblem {
                positions: &pts,
                start: (v0, a0),
                end: (0.0, 0.0),
            };
            let b = DVector::from_vec(qp.rhs(&axis_problem));
            let residual = (&a * &d - &b).amax() / b.amax().max(1.0);
            assert!(
                residual < 1e-9,
                "axis {axis}: constraint residual {residual:e}"
            );
            let cost = |x: &DVector<f64>| 0.5 * (x.transpose() * &p * x)[(0, 0)];
            let c0 = cost(&d);
            // The gradient has no component along the null space ...
            let g = &p * &d;
            let projected = (null.transpose() * &g).amax() / g.amax().max(1e-300);
            assert!(
                projected < 1e-7,
                "axis {axis}: projected gradient {projected:e}"
            );
            // ... so no feasible perturbation lowers the cost.
            for k in 0..null.ncols() {
                for eps in [1e-3, -1e-3, 1e-1] {
                    let z = null.column(k) * eps * d.amax();
                    let dc = cost(&(&d + &z)) - c0;
                    assert!(
                        dc >= -1e-9 * c0,
                        "direction {k}, eps {eps}: cost fell by {dc:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn optimum_is_c4_at_interior_knots() {
        // The Euler-Lagrange conditions of min ∫ jerk² make the optimum a quintic spline with
        // continuous jerk and snap, although only C² is imposed: an independent optimality check.
        let w = lane_change();
        let t = stop_times(&w, 13.4);
        let tr = min_jerk(&w, &t, &BoundaryConditions::stop(13.4, 0.0, 0.0)).unwrap();
        for (i, pair) in tr.segments().windows(2).enumerate() {
            let (l, r) = (&pair[0], &pair[1]);
            for (cl, cr) in [(&l.x, &r.x), (&l.y, &r.y)] {
                let dl = derivatives(cl, l.duration);
                let dr = derivatives(cr, 0.0);
                for order in 0..5 {
                    let scale = 1.0 + dl[order].abs().max(dr[order].abs());
                    assert!(
                        (dl[order] - dr[order]).abs() < 1e-6 * scale,
                        "knot {}, derivative {order}: {} vs {}",
                        i + 1,
                        dl[order],
                        dr[order]
                    );
                }
            }
        }
    }

    #[test]
    fn two_waypoints_give_the_quintic_hermite() {
        // With one segment the constraints fix all six coefficients.
        let w = Waypoints::from_xy(&[[0.0, 0.0], [10.0, 2.0]]).unwrap();
        let bc = BoundaryConditions {
            start_velocity: Point::new(5.0, 0.0),
            start_acceleration: Point::new(-1.0, 0.5),
            end_velocity: Point::new(1.0, 1.0),
            end_acceleration: Point::zeros(),
        };
        let tr = min_jerk(&w, &[0.0, 2.5], &bc).unwrap();
        let end = tr.state(2.5);
        assert!((end.position - Point::new(10.0, 2.0)).norm() < 1e-10);
        assert!((end.velocity - Point::new(1.0, 1.0)).norm() < 1e-9);
        assert!(end.acceleration.norm() < 1e-9);
        let start = tr.state(0.0);
        assert!((start.acceleration - Point::new(-1.0, 0.5)).norm() < 1e-9);
    }

    #[test]
    fn rejects_bad_inputs_by_name() {
        let w = lane_change();
        let t = stop_times(&w, 15.0);
        let bc = BoundaryConditions::stop(15.0, 0.0, 0.0);
        assert_eq!(
            min_jerk(&w, &t[1..], &bc).unwrap_err().argument(),
            Some("knot_times")
        );
        let mut bad = t.clone();
        bad.swap(3, 4);
        assert_eq!(
            min_jerk(&w, &bad, &bc).unwrap_err().argument(),
            Some("knot_times")
        );
        bad = t.clone();
        bad[2] = f64::NAN;
        assert_eq!(
            min_jerk(&w, &bad, &bc).unwrap_err().argument(),
            Some("knot_times")
        );
        let nan_bc = BoundaryConditions {
            start_velocity: Point::new(f64::NAN, 0.0),
            ..bc
        };
        assert_eq!(
            min_jerk(&w, &t, &nan_bc).unwrap_err().argument(),
            Some("start_velocity")
        );
    }

    proptest! {
        #![proptest_config(estop_test_support::config(64))]
        #[test]
        fn random_paths_interpolate_and_stop(
            steps in proptest::collection::vec((0.5f64..10.0, -0.6f64..0.6), 1..25),
            v0 in 1.0f64..35.0,
        ) {
            let mut heading: f64 = 0.0;
            let mut p = Point::zeros();
            let mut pts = vec![p];
            for (len, turn) in &steps {
                heading += turn;
                p += Point::new(heading.cos(), heading.sin()) * *len;
                pts.push(p);
            }
            let w = Waypoints::new(pts).unwrap();
            let t = stop_times(&w, v0);
            let tr = min_jerk(&w, &t, &BoundaryConditions::stop(v0, w.initial_heading(), 0.0)).unwrap();
            for (tk, wk) in t.iter().zip(w.points()) {
                prop_assert!((tr.state(*tk).position - wk).norm() < 1e-7);
            }
            let end = tr.state(tr.end_time());
            prop_assert!(end.velocity.norm() < 1e-8 && end.acceleration.norm() < 1e-8);
        }
    }

    #[test]
    fn solvers_agree_on_the_lane_change() {
        let w = lane_change();
        for v0 in [5.0, 13.4, 20.0] {
            let t = stop_times(&w, v0);
            let bc = BoundaryConditions::stop(v0, 0.0, -0.5);
            let banded = min_jerk_with(&w, &t, &bc, Solver::Banded).unwrap();
            let clarabel = min_jerk_with(&w, &t, &bc, Solver::Clarabel).unwrap();
            for (a, b) in banded.segments().iter().zip(clarabel.segments()) {
                for (ca, cb) in a.x.iter().chain(&a.y).zip(b.x.iter().chain(&b.y)) {
                    assert!((ca - cb).abs() <= 1e-8 * (1.0 + cb.abs()), "{ca} vs {cb}");
                }
            }
            let (ja, jb) = (banded.jerk_cost(), clarabel.jerk_cost());
            assert!((ja - jb).abs() <= 1e-9 * jb);
        }
    }

    /// A slow stop whose last segment lasts 50× the first: clarabel reports `AlmostSolved` on
    /// problems like it; the direct solve is exact and optimal (C⁴ at the knots).
    #[test]
    fn direct_solve_handles_widely_varying_durations() {
        let mut pts: Vec<[f64; 2]> = (0..15).map(|i| [i as f64, 0.0]).collect();
        pts.extend([[13.9388, 0.2397], [21.837, 4.5545], [30.6129, 9.3488]]);
        let w = Waypoints::from_xy(&pts).unwrap();
        let t = stop_times(&w, 1.0);
        let d: Vec<f64> = durations(&t);
        let ratio =
            d.iter().cloned().fold(0.0, f64::max) / d.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(ratio > 30.0, "ratio {ratio}");
        let tr = min_jerk(&w, &t, &BoundaryConditions::stop(1.0, 0.0, 0.0)).unwrap();
        for pair in tr.segments().windows(2) {
            let (l, r) = (&pair[0], &pair[1]);
            for (cl, cr) in [(&l.x, &r.x), (&l.y, &r.y)] {
                let (dl, dr) = (derivatives(cl, l.duration), derivatives(cr, 0.0));
                for order in 0..5 {
                    let scale = 1.0 + dl[order].abs().max(dr[order].abs());
                    assert!(
                        (dl[order] - dr[order]).abs() < 1e-7 * scale,
                        "order {order}"
                    );
                }
            }
        }
    }

    proptest! {
        #![proptest_config(estop_test_support::config(48))]
        #[test]
        fn solvers_agree_on_random_paths(
            steps in proptest::collection::vec((1.0f64..10.0, -0.5f64..0.5), 1..20),
            v0 in 5.0f64..30.0,
        ) {
            let mut heading: f64 = 0.0;
            let mut p = Point::zeros();
            let mut pts = vec![p];
            for (len, turn) in &steps {
                heading += turn;
                p += Point::new(heading.cos(), heading.sin()) * *len;
                pts.push(p);
            }
            let w = Waypoints::new(pts).unwrap();
            let t = stop_times(&w, v0);
            let bc = BoundaryConditions::stop(v0, 0.0, 0.0);
            let banded = min_jerk_with(&w, &t, &bc, Solver::Banded).unwrap();
            // Clarabel may legitimately refuse (AlmostSolved); when it solves, it must agree.
            if let Ok(clarabel) = min_jerk_with(&w, &t, &bc, Solver::Clarabel) {
                let (ja, jb) = (banded.jerk_cost(), clarabel.jerk_cost());
                prop_assert!((ja - jb).abs() <= 1e-7 * jb.max(1e-12), "{ja} vs {jb}");
                // The exact minimiser can never cost more than another feasible trajectory.
                prop_assert!(ja <= jb * (1.0 + 1e-9) + 1e-12);
            }
        }
    }
}
