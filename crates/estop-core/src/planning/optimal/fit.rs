//! Eq. (13) with the friction circles and the brakes as constraints: the minimum-jerk
//! trajectory through the waypoints at given knot times whose sampled accelerations stay inside
//! each axle's circle at the target utilisation and within the brake limit.
//!
//! The unknowns are the velocity and acceleration of both axes at every interior knot (the
//! quintic Hermite form of [`crate::planning::min_jerk`]: interpolation, C² continuity and the
//! boundary states hold by construction), in the time unit u of the geometric mean of the
//! segment durations, plus two slacks. At each sample (segment i, τ = T_i j/M) the acceleration
//! is linear in the unknowns; so are its components a_x, a_y along and across the path when the
//! direction of motion is taken from a reference trajectory at the same knot times. Each circle
//! ‖(σ a_x, β a_y)‖ ≤ u* μ (g β + τ a_x) is replaced by its inscribed K-gon (facets at
//! cos(π/K) of the radius, so the polygon lies inside the circle):
//!
//! ```text
//!     minimise   J(x)/J_ref + ρ (s_c + s_b + s_r)
//!     subject to σ a_x cos θ_k + β a_y sin θ_k ≤ cos(π/K) u* μ (g β + τ a_x) + s_c μ g β
//!                −a_x ≤ a_brake + s_b a_brake,   a_x ≤ s_b a_brake,
//!                |δ̇(x)| ≤ δ̇_fit (1 + s_r),   s_c, s_b, s_r ≥ 0
//! ```
//!
//! The road-wheel steering the verdict measures is δ = L κ + K a_y = w(|v|) (v × a) with
//! w(v) = L/v³ + K/v, whose rate is δ̇ = w′(|v|) (v·a/|v|) (v × a) + w(|v|) (v × j). Holding the
//! velocity v and the speed's rate v·a/|v| at the reference's (the trajectory of the round in
//! which the row enters) makes δ̇ linear in the unknowns: a and j at a sample are. The constraint
//! keeps the steering actuator's rate where the profile's grid alone does not: the fitted quintics
//! bend the path between the waypoints to keep the circles and the brakes, and that bending is
//! fast (at 18 m/s on the lane change with η = 0.85 it asked 0.71 rad/s of a 0.59 rad/s actuator,
//! where the unconstrained quintics at the same times ask 0.38 rad/s).
//!
//! J is eq. (13)'s squared jerk, J_ref that of the unconstrained solution; the slacks keep the
//! program feasible when no trajectory with these knot times meets the target and measure by
//! how much (their penalty ρ makes them zero whenever possible). Only the facets within
//! [`FACET_WINDOW`] of the expected force direction, at the samples whose reference
//! utilisation is within [`ACTIVE_FRACTION`] of the target, enter at first; the solution is then
//! checked against the exact circles and the brake limit at every sample, and any sample that
//! violates them adds its facets (cutting planes) for another round.

use super::conic::{Affine, ConicProgram, settings};
use crate::GRAVITY;
use crate::error::Result;
use crate::planning::friction::AxleCircle;
use crate::planning::min_jerk::hermite::{NC, derivative_weights, segment_gram};
use crate::planning::min_jerk::{BoundaryConditions, EndStates, assemble};
use crate::planning::trajectory::{Trajectory, TrajectoryState, cross};
use crate::planning::waypoints::{Point, Waypoints};

/// Sample intervals per segment.
pub(crate) const SAMPLES: usize = 8;
/// Sample intervals per segment of the steering-rate rows: the rate the fitted quintics ask
/// peaks sharply between the circles' samples.
pub(crate) const STEERING_SAMPLES: usize = 32;
/// Facets of the inscribed polygon of each circle.
pub(crate) const FACETS: usize = 32;
/// Facets on each side of the expected force direction that enter the program.
pub(crate) const FACET_WINDOW: usize = 2;
/// A sample's circle enters the first round when its reference utilisation is at least this
/// fraction of the target.
pub(crate) const ACTIVE_FRACTION: f64 = 0.85;
/// Penalty ρ of the slacks.
const PENALTY: f64 = 1e3;
/// Rounds of cutting planes.
const MAX_ROUNDS: usize = 4;
/// Relative excess over the target (or the brake limit) that counts as a violation.
const VIOLATION: f64 = 1e-3;
/// Iteration limit of one QP.
const MAX_ITERATIONS: u32 = 80;
/// A sample's steering-rate row enters the first round when the reference's rate is at least
/// this fraction of the limit.
const STEERING_ACTIVE_FRACTION: f64 = 0.9;

/// What the fitted trajectory must respect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FitTarget {
    /// Target utilisation u* of both circles.
    pub utilization: f64,
    /// Deceleration the trajectory may reach, m/s².
    pub max_deceleration: f64,
    /// Road friction coefficient.
    pub mu: f64,
    /// Front and rear circles.
    pub circles: [AxleCircle; 2],
    /// Slower samples than this have no direction of motion to constrain, m/s.
    pub min_speed: f64,
    /// The steering actuator's rate limit, if it applies.
    pub steering: Option<SteeringTarget>,
}

/// The steering-rate limit of the fit (see the module).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SteeringTarget {
    /// Wheelbase L, m.
    pub wheelbase: f64,
    /// Understeer gradient K, rad·s²/m.
    pub understeer: f64,
    /// Largest road-wheel angle rate the fit aims at, rad/s.
    pub max_rate: f64,
    /// Slower samples than this ask nothing of the steering (the verdict skips them), m/s.
    pub min_speed: f64,
}

impl SteeringTarget {
    /// w(v) = L/v³ + K/v and its derivative w′(v).
    fn weight(&self, v: f64) -> (f64, f64) {
        let (l, k) = (self.wheelbase, self.understeer);
        (
            l / (v * v * v) + k / v,
            -3.0 * l / (v * v * v * v) - k / (v * v),
        )
    }

    /// The exact δ̇ of a state (see the module); None below the speed that counts.
    fn rate(&self, state: &TrajectoryState) -> Option<f64> {
        let v = state.speed();
        if v < self.min_speed.max(f64::MIN_POSITIVE) {
            return None;
        }
        let (w, dw) = self.weight(v);
        let speed_rate = state.velocity.dot(&state.acceleration) / v;
        Some(
            dw * speed_rate * cross(&state.velocity, &state.acceleration)
                + w * cross(&state.velocity, &state.jerk),
        )
    }
}

/// The constrained fit.
#[derive(Debug, Clone)]
pub(crate) struct Fit {
    /// The trajectory.
    pub trajectory: Trajectory,
    /// The steering-rate slack s_r: positive when no trajectory at these knot times keeps
    /// the rate (the profile must then be slower where the rate is asked).
    pub steering_slack: f64,
}

/// One sample point of the program.
#[derive(Debug, Clone, Copy)]
struct Sample {
    segment: usize,
    sigma: f64,
}

/// The unknowns and how each segment's end states depend on them.
struct Layout<'a> {
    waypoints: &'a Waypoints,
    boundary: &'a BoundaryConditions,
    durations: Vec<f64>,
    unit: f64,
}

impl Layout<'_> {
    fn knots(&self) -> usize {
        self.durations.len() + 1
    }

    /// Index of the first slack.
    fn slacks(&self) -> usize {
        4 * self.knots().saturating_sub(2)
    }

    /// Scaled duration of segment `i`.
    fn duration(&self, i: usize) -> f64 {
        self.durations.get(i).copied().unwrap_or(1.0) / self.unit
    }

    /// End state `datum` (0 … 5) of segment `i` on `axis` (0 = x, 1 = y), in scaled units.
    fn end_state(&self, i: usize, axis: usize, datum: usize) -> Affine {
        let coordinate = |p: &Point| if axis == 0 { p.x } else { p.y };
        let (knot, order) = match datum {
            0 => (i, 0),
            1 => (i, 1),
            2 => (i, 2),
            3 => (i + 1, 0),
            4 => (i + 1, 1),
            _ => (i + 1, 2),
        };
        let (u, u2) = (self.unit, self.unit * self.unit);
        if order == 0 {
            let p = self.waypoints.points().get(knot).map_or(0.0, &coordinate);
            return Affine::constant(p);
        }
        let b = self.boundary;
        let last = self.knots() - 1;
        let fixed = match (knot, order) {
            (0, 1) => Some(coordinate(&b.start_velocity) * u),
            (0, _) => Some(coordinate(&b.start_acceleration) * u2),
            (k, 1) if k == last => Some(coordinate(&b.end_velocity) * u),
            (k, _) if k == last => Some(coordinate(&b.end_acceleration) * u2),
            _ => None,
        };
        match fixed {
            Some(value) => Affine::constant(value),
            None => Affine::variable(4 * (knot - 1) + 2 * axis + (order - 1), 1.0),
        }
    }

    /// The `order`-th derivative (SI units) on `axis` at a sample.
    fn derivative(&self, sample: Sample, axis: usize, order: usize) -> Affine {
        let t = self.duration(sample.segment);
        let w = derivative_weights(order, sample.sigma, t);
        let scale = self.unit.powi(-(order as i32));
        let mut e = Affine::constant(0.0);
        for (d, wd) in w.iter().enumerate() {
            e = e.plus(wd * scale, &self.end_state(sample.segment, axis, d));
        }
        e
    }

    /// End states of every segment of the solution `x`, in SI units.
    fn ends(&self, x: &[f64], axis: usize) -> Vec<EndStates> {
        let (u, u2) = (self.unit, self.unit * self.unit);
        (0..self.durations.len())
            .map(|i| {
                let mut e = [0.0; NC];
                for (d, slot) in e.iter_mut().enumerate() {
                    let value = self.end_state(i, axis, d).value(x);
                    *slot = match d {
                        1 | 4 => value / u,
                        2 | 5 => value / u2,
                        _ => value,
                    };
                }
                e
            })
            .collect()
    }
}

/// The constrained minimum-jerk trajectory through `waypoints` at `knot_times`; `reference`
/// is the unconstrained one at the same knot times (its directions of motion and its
/// utilisation choose the constraints of the first round).
pub(crate) fn fit(
    waypoints: &Waypoints,
    knot_times: &[f64],
    boundary: &BoundaryConditions,
    target: &FitTarget,
    reference: &Trajectory,
) -> Result<Fit> {
    let durations: Vec<f64> = knot_times
        .windows(2)
        .map(|w| match w {
            [t0, t1] => t1 - t0,
            _ => 0.0,
        })
        .collect();
    let unit =
        (durations.iter().map(|t| t.ln()).sum::<f64>() / durations.len().max(1) as f64).exp();
    let layout = Layout {
        waypoints,
        boundary,
        durations,
        unit,
    };
    let samples: Vec<Sample> = (0..layout.durations.len())
        .flat_map(|segment| {
            let first = if segment == 0 { 0 } else { 1 };
            (first..=SAMPLES).map(move |j| Sample {
                segment,
                sigma: j as f64 / SAMPLES as f64,
            })
        })
        .collect();
    let steering_samples: Vec<Sample> = if target.steering.is_some() {
        (0..layout.durations.len())
            .flat_map(|segment| {
                (0..STEERING_SAMPLES).map(move |j| Sample {
                    segment,
                    sigma: (j as f64 + 0.5) / STEERING_SAMPLES as f64,
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    if layout.slacks() == 0 {
        // One segment: eq. (13) has no freedom left.
        return Ok(Fit {
            trajectory: reference.clone(),
            steering_slack: 0.0,
        });
    }
    let n = layout.slacks() + 3;
    // The knots' unknowns enter the rows of their two segments only; the slacks every row.
    let mut program = ConicProgram::with_border(n, 3);
    // J(x)/J_ref: the squared jerk of every segment and axis, Σ êᵀ G ê.
    let j_ref = (reference.jerk_cost() * unit.powi(5)).max(1e-12);
    for i in 0..layout.durations.len() {
        let g = segment_gram(layout.duration(i));
        for axis in 0..2 {
            let e: Vec<Affine> = (0..NC).map(|d| layout.end_state(i, axis, d)).collect();
            for (j, row) in g.iter().enumerate() {
                for (l, gjl) in row.iter().enumerate().skip(j) {
                    let weight = if j == l { *gjl } else { 2.0 * gjl } / j_ref;
                    if let (Some(ej), Some(el)) = (e.get(j), e.get(l)) {
                        program.add_product(weight, ej, el);
                    }
                }
            }
        }
    }
    let (circle_slack, brake_slack, steering_slack) =
        (layout.slacks(), layout.slacks() + 1, layout.slacks() + 2);
    for slack in [circle_slack, brake_slack, steering_slack] {
        program.add_linear_cost(slack, PENALTY);
        program.add_at_most_zero(Affine::variable(slack, -1.0));
    }
    let mut constrained = vec![[false; 4]; samples.len()];
    // First round: the reference's active samples.
    for (&sample, active) in samples.iter().zip(constrained.iter_mut()) {
        let state = reference.segment_state(
            sample.segment,
            sample.sigma * layout.duration(sample.segment) * unit,
        );
        if let Some(state) = state {
            add_sample_rows(&mut program, &layout, target, sample, &state, active, false);
        }
    }
    let mut steering_constrained = vec![[false; 4]; steering_samples.len()];
    for (&sample, active) in steering_samples.iter().zip(steering_constrained.iter_mut()) {
        let t = sample.sigma * layout.duration(sample.segment) * unit;
        if let Some(state) = reference.segment_state(sample.segment, t) {
            add_steering_rows(&mut program, &layout, target, sample, &state, active, false);
        }
    }
    let mut rounds = 0;
    loop {
        rounds += 1;
        let x = program.solve(
            "constrained minimum-jerk QP (clarabel)",
            settings(MAX_ITERATIONS),
        )?;
        let trajectory = assemble(
            waypoints,
            knot_times,
            boundary,
            &layout.ends(&x, 0),
            &layout.ends(&x, 1),
        )?;
        let slack = |j: usize| x.get(j).copied().unwrap_or(0.0).max(0.0);
        let (s_c, s_b, s_r) = (
            slack(circle_slack),
            slack(brake_slack),
            slack(steering_slack),
        );
        let mut added = false;
        if rounds < MAX_ROUNDS {
            for (&sample, active) in samples.iter().zip(constrained.iter_mut()) {
                let t = sample.sigma * layout.duration(sample.segment) * unit;
                let Some(state) = trajectory.segment_state(sample.segment, t) else {
                    continue;
                };
                if violates(target, &state, s_c, s_b, s_r) {
                    added |= add_sample_rows(
                        &mut program,
                        &layout,
                        target,
                        sample,
                        &state,
                        active,
                        true,
                    );
                }
            }
        }
        if rounds < MAX_ROUNDS {
            for (&sample, active) in steering_samples.iter().zip(steering_constrained.iter_mut()) {
                let t = sample.sigma * layout.duration(sample.segment) * unit;
                let Some(state) = trajectory.segment_state(sample.segment, t) else {
                    continue;
                };
                if violates_steering(target, &state, s_r) {
                    added |= add_steering_rows(
                        &mut program,
                        &layout,
                        target,
                        sample,
                        &state,
                        active,
                        true,
                    );
                }
            }
        }
        if !added {
            return Ok(Fit {
                trajectory,
                steering_slack: s_r,
            });
        }
    }
}

/// Along-path and across-path acceleration of a state, with its unit tangent and normal.
fn frame(state: &TrajectoryState) -> Option<(Point, Point)> {
    let v = state.speed();
    if v <= 0.0 {
        return None;
    }
    let t = state.velocity / v;
    Some((t, Point::new(-t.y, t.x)))
}

/// True if `state` leaves a circle at the target (plus the slack), the brake range or the
/// steering rate.
fn violates(target: &FitTarget, state: &TrajectoryState, s_c: f64, s_b: f64, s_r: f64) -> bool {
    if violates_steering(target, state, s_r) {
        return true;
    }
    if state.speed() < target.min_speed {
        return false;
    }
    let (lon, lat) = (
        state.tangential_acceleration(),
        state.lateral_acceleration(),
    );
    let limit = (target.utilization + s_c) * (1.0 + VIOLATION);
    let circles = target
        .circles
        .iter()
        .any(|c| c.utilization(lon, lat, target.mu) > limit);
    let brake = target.max_deceleration * (1.0 + s_b) * (1.0 + VIOLATION);
    circles || -lon > brake || lon > target.max_deceleration * s_b + VIOLATION
}

/// True if `state` asks more than the steering rate (plus the slack).
fn violates_steering(target: &FitTarget, state: &TrajectoryState, s_r: f64) -> bool {
    target.steering.is_some_and(|st| {
        st.rate(state)
            .is_some_and(|r| r.abs() > st.max_rate * (1.0 + s_r) * (1.0 + VIOLATION))
    })
}

/// Adds the rows of one sample: each circle's facets around the force direction `state`
/// implies (where its utilisation is near the target, or every circle when `all`), and the brake
/// and throttle rows, and the steering-rate rows (where the rate is near the limit, or always when
/// `all`). `done` marks what this sample already has (front, rear, longitudinal, steering).
/// Returns true if a row was added.
fn add_sample_rows(
    program: &mut ConicProgram,
    layout: &Layout<'_>,
    target: &FitTarget,
    sample: Sample,
    state: &TrajectoryState,
    done: &mut [bool; 4],
    all: bool,
) -> bool {
    let mut added = add_steering_rows(program, layout, target, sample, state, done, all);
    if state.speed() < target.min_speed {
        return added;
    }
    let Some((tangent, normal)) = frame(state) else {
        return added;
    };
    let ax = layout.derivative(sample, 0, 2);
    let ay = layout.derivative(sample, 1, 2);
    let lon = ax.scaled(tangent.x).plus(tangent.y, &ay);
    let lat = ax.scaled(normal.x).plus(normal.y, &ay);
    let (lon_ref, lat_ref) = (
        state.tangential_acceleration(),
        state.lateral_acceleration(),
    );
    let slack = layout.slacks();
    let inscribed = (std::f64::consts::PI / FACETS as f64).cos();
    let (u, mu) = (target.utilization, target.mu);
    for (circle, flag) in target.circles.iter().zip(done.iter_mut()) {
        let active = circle.utilization(lon_ref, lat_ref, mu) >= ACTIVE_FRACTION * u;
        if *flag || !(all || active) {
            continue;
        }
        *flag = true;
        added = true;
        let direction = (circle.load_share * lat_ref).atan2(circle.brake_share * lon_ref);
        let step = 2.0 * std::f64::consts::PI / FACETS as f64;
        let centre = (direction / step).round() as i64;
        let window = FACET_WINDOW as i64;
        for k in (centre - window)..=(centre + window) {
            let theta = step * k as f64;
            let static_load = GRAVITY * circle.load_share;
            // σ cosθ a_x + β sinθ a_y − cos(π/K) u μ (gβ + τ a_x) − s_c μ g β ≤ 0
            let row = lon
                .scaled(circle.brake_share * theta.cos() - inscribed * u * mu * circle.transfer)
                .plus(circle.load_share * theta.sin(), &lat)
                .plus(-inscribed * u * mu * static_load, &Affine::constant(1.0))
                .plus_term(slack, -mu * static_load);
            program.add_at_most_zero(row);
        }
    }
    if let Some(flag) = done.get_mut(2) {
        let braking = -lon_ref > 0.5 * target.max_deceleration;
        let coasting = lon_ref > -0.2 * target.max_deceleration;
        if !*flag && (all || braking || coasting) {
            *flag = true;
            added = true;
            let a = target.max_deceleration;
            // −a_x − a_brake − s_b a_brake ≤ 0 and a_x − s_b a_brake ≤ 0.
            program.add_at_most_zero(
                lon.scaled(-1.0)
                    .plus(-a, &Affine::constant(1.0))
                    .plus_term(slack + 1, -a),
            );
            program.add_at_most_zero(lon.plus_term(slack + 1, -a));
        }
    }
    added
}

/// Adds the steering-rate rows −δ̇_fit (1 + s_r) ≤ δ̇(x) ≤ δ̇_fit (1 + s_r) of one sample, linearised
/// about `state` (see the module), unless it has them or its rate is far from the limit.
fn add_steering_rows(
    program: &mut ConicProgram,
    layout: &Layout<'_>,
    target: &FitTarget,
    sample: Sample,
    state: &TrajectoryState,
    done: &mut [bool; 4],
    all: bool,
) -> bool {
    let Some(steering) = target.steering else {
        return false;
    };
    let Some(flag) = done.get_mut(3) else {
        return false;
    };
    let Some(rate) = steering.rate(state) else {
        return false;
    };
    if *flag || !(all || rate.abs() >= STEERING_ACTIVE_FRACTION * steering.max_rate) {
        return false;
    }
    *flag = true;
    let v = state.speed();
    let (w, dw) = steering.weight(v);
    let speed_rate = state.velocity.dot(&state.acceleration) / v;
    let (vx, vy) = (state.velocity.x, state.velocity.y);
    // v × e = v_x e_y − v_y e_x for the acceleration and the jerk.
    let cross_with = |order: usize| {
        layout
            .derivative(sample, 1, order)
            .scaled(vx)
            .plus(-vy, &layout.derivative(sample, 0, order))
    };
    let rate = cross_with(2)
        .scaled(dw * speed_rate)
        .plus(w, &cross_with(3));
    let limit = steering.max_rate;
    let slack = layout.slacks() + 2;
    program.add_at_most_zero(
        rate.plus(-limit, &Affine::constant(1.0))
            .plus_term(slack, -limit),
    );
    program.add_at_most_zero(
        rate.scaled(-1.0)
            .plus(-limit, &Affine::constant(1.0))
            .plus_term(slack, -limit),
    );
    true
}
