//! The speed profile that asks least of the worse axle: a second-order cone program in
//! b(s) = v(s)², TOPP-RA's variable, on a uniform arc-length grid s_i = iΔ, i = 0 … N.
//!
//! Between nodes b is linear, so the acceleration a_i = (b_{i+1} − b_i)/(2Δ) is constant on each
//! interval; at the nodes the acceleration is the central difference â_i = (a_{i−1} + a_i)/2
//! (â_0 = a_0, â_N = a_{N−1}), which makes the grid's error second order in Δ. With the
//! lateral acceleration b_i κ_i, each axle's circle ([`AxleCircle`]) at each node is
//!
//! ```text
//!     ‖(σ â_i, β κ_i b_i)‖ ≤ u μ (g β + τ â_i),
//! ```
//!
//! a second-order cone for a fixed utilisation u. The normal load depends on â_i, so "minimise
//! the largest u" is a generalised fractional program (the max of ratios of a convex function
//! to a positive affine one). It is solved by the Dinkelbach-type method of Crouzeix, Ferland
//! and Schaible (1985): given the peak λ of the previous iterate, one SOCP
//!
//! ```text
//!     minimise   t + ε Σ ((a_i − a_{i−1})/a_ref)²
//!     subject to ‖(σ â_i, β κ_i b_i)‖ ≤ c_i μ [λ (g β + τ â_i) + t (g β + τ â_i⁻)]   (cones)
//!                b_0 = v₀²,  b_N = 0                                             (stop at the end)
//!                −β_i a_max ≤ a_i ≤ 0                                            (brakes, no throttle)
//!                |v_i⁻ ((a_i − a_{i−1})/Δ − b_i κ_i²)| ≤ j_max                    (longitudinal jerk)
//!                |κ_i (L + K b_i)| ≤ δ_max                                       (steering angle)
//!                |v_i⁻ (L κ′_i + K (2 â_i κ_i + b_i κ′_i))| ≤ δ̇_max               (steering rate)
//! ```
//!
//! (⁻: the previous iterate; K the understeer gradient: the steady-state steering is
//! δ = L κ + K a_y, whose rate along the path is v dδ/ds) gives a profile whose peak λ′ < λ;
//! the iteration converges superlinearly to the optimum. The small smoothing weight ε picks,
//! among the profiles with the optimal peak, the one whose acceleration varies least; c_i ≤ 1
//! and β_i ≤ 1 tighten the circle and the brake limit, and γ_i ≤ 1 the steering angle and rate
//! limits (δ_max, δ̇_max above stand for γ_i δ_max, γ_i δ̇_max), where the fitted trajectory asked
//! for more than the profile (see [`super`]).
//!
//! The unknowns are b_1 … b_{N−1} (scaled by v₀²) and t.

use super::conic::{Affine, ConicProgram, Failure, settings};
use super::path::PathGrid;
use crate::planning::friction::AxleCircle;

/// Weight ε of the smoothing term (in units of utilisation).
pub(crate) const SMOOTHING: f64 = 1e-3;
/// Below this speed of the previous profile, m/s, the steering rows are left out.
pub(crate) const STEERING_MIN_SPEED: f64 = 1.0;
/// Iteration limit of one SOCP.
const MAX_ITERATIONS: u32 = 80;

/// What the vehicle and its actuators allow, for the profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ProfileLimits {
    /// Largest deceleration, m/s².
    pub max_deceleration: f64,
    /// Largest longitudinal jerk, m/s³.
    pub max_jerk: f64,
    /// Wheelbase L, m.
    pub wheelbase: f64,
    /// Understeer gradient K, rad·s²/m.
    pub understeer: f64,
    /// Largest road-wheel angle, rad.
    pub max_steering_angle: f64,
    /// Largest road-wheel angle rate, rad/s.
    pub max_steering_rate: f64,
}

/// The profile problem on one path.
#[derive(Debug, Clone)]
pub(crate) struct ProfileProblem<'a> {
    /// The path.
    pub grid: &'a PathGrid,
    /// Speed at the trigger, m/s.
    pub speed: f64,
    /// Road friction coefficient.
    pub mu: f64,
    /// Front and rear circles.
    pub circles: [AxleCircle; 2],
    /// Actuator limits.
    pub limits: ProfileLimits,
    /// Per-node factor c_i ≤ 1 on the circles.
    pub circle_factor: &'a [f64],
    /// Per-interval factor β_i ≤ 1 on the brake limit.
    pub brake_factor: &'a [f64],
    /// Per-node factor γ_i ≤ 1 on the steering angle and rate limits.
    pub steering_factor: &'a [f64],
    /// Which constraints apply (the actuator ones are dropped when no profile meets them).
    pub actuators: bool,
}

impl ProfileProblem<'_> {
    fn n(&self) -> usize {
        self.grid.intervals()
    }

    /// b at node `i` as an affine expression of the unknowns.
    fn b(&self, i: usize) -> Affine {
        let v2 = self.speed * self.speed;
        if i == 0 {
            Affine::constant(v2)
        } else if i >= self.n() {
            Affine::constant(0.0)
        } else {
            Affine::variable(i - 1, v2)
        }
    }

    /// Acceleration of interval `i` (from node i to i + 1).
    fn interval_acceleration(&self, i: usize) -> Affine {
        let k = 0.5 / self.grid.spacing;
        self.b(i + 1).scaled(k).plus(-k, &self.b(i))
    }

    /// Central acceleration at node `i`.
    fn node_acceleration(&self, i: usize) -> Affine {
        let n = self.n();
        if i == 0 {
            self.interval_acceleration(0)
        } else if i >= n {
            self.interval_acceleration(n - 1)
        } else {
            self.interval_acceleration(i - 1)
                .scaled(0.5)
                .plus(0.5, &self.interval_acceleration(i))
        }
    }

    /// The index of t among the unknowns.
    fn t(&self) -> usize {
        self.n() - 1
    }

    /// One Dinkelbach step from the previous profile `previous` (b at the nodes) with peak
    /// `lambda`; returns the new b at the nodes.
    pub fn step(&self, previous: &[f64], lambda: f64) -> Result<Vec<f64>, Failure> {
        let n = self.n();
        // b₁ … b_{N−1} enter rows of neighbouring nodes only; t enters every cone.
        let mut program = ConicProgram::with_border(n, 1);
        program.add_linear_cost(self.t(), 1.0);
        let a_ref = self.limits.max_deceleration.max(1.0);
        let weight = SMOOTHING / (a_ref * a_ref);
        for i in 1..n {
            let change = self
                .interval_acceleration(i)
                .plus(-1.0, &self.interval_acceleration(i - 1));
            program.add_square(weight, &change);
        }
        // Brakes and no throttle.
        let a_max = self.limits.max_deceleration;
        for i in 0..n {
            let a = self.interval_acceleration(i);
            let factor = self.brake_factor.get(i).copied().unwrap_or(1.0);
            program.add_at_most_zero(a);
            program.add_at_most_zero(a.scaled(-1.0).plus(-factor * a_max, &Affine::constant(1.0)));
        }
        let previous_speed = |i: usize| previous.get(i).copied().unwrap_or(0.0).max(0.0).sqrt();
        let g = self.grid;
        let curvature = |i: usize| g.curvature.get(i).copied().unwrap_or(0.0);
        let curvature_rate = |i: usize| g.curvature_rate.get(i).copied().unwrap_or(0.0);
        if self.actuators {
            let lim = &self.limits;
            for i in 1..n {
                let v = previous_speed(i);
                let k = curvature(i);
                let jerk = self
                    .interval_acceleration(i)
                    .plus(-1.0, &self.interval_acceleration(i - 1))
                    .scaled(v / g.spacing)
                    .plus(-v * k * k, &self.b(i));
                let bound = Affine::constant(lim.max_jerk);
                program.add_at_most_zero(jerk.plus(-1.0, &bound));
                program.add_at_most_zero(jerk.scaled(-1.0).plus(-1.0, &bound));
            }
            let v0 = self.speed;
            let k_us = lim.understeer;
            for i in 0..=n {
                // Within the last metres of the stop the vehicle barely moves: whatever the
                // path's shape there (its heading at rest is free), it asks nothing of the
                // steering actuator worth constraining.
                if previous_speed(i) < STEERING_MIN_SPEED {
                    continue;
                }
                let (k, dk) = (curvature(i), curvature_rate(i));
                let gamma = self.steering_factor.get(i).copied().unwrap_or(1.0);
                let (max_angle, max_rate) = (
                    gamma * lim.max_steering_angle,
                    gamma * lim.max_steering_rate,
                );
                // δ = κ (L + K b): rows only where some speed up to v₀ could reach the limit.
                if k.abs() * (lim.wheelbase + k_us.abs() * v0 * v0) > max_angle {
                    let angle = self
                        .b(i)
                        .scaled(k * k_us)
                        .plus(1.0, &Affine::constant(k * lim.wheelbase));
                    let bound = Affine::constant(max_angle);
                    program.add_at_most_zero(angle.plus(-1.0, &bound));
                    program.add_at_most_zero(angle.scaled(-1.0).plus(-1.0, &bound));
                }
                // δ̇ = v (L κ′ + K (2 â κ + b κ′)).
                let reach = v0
                    * (lim.wheelbase * dk.abs()
                        + k_us.abs() * (2.0 * a_max * k.abs() + v0 * v0 * dk.abs()));
                if reach > max_rate {
                    let v = previous_speed(i);
                    let rate = self
                        .node_acceleration(i)
                        .scaled(2.0 * k_us * k)
                        .plus(k_us * dk, &self.b(i))
                        .plus(1.0, &Affine::constant(lim.wheelbase * dk))
                        .scaled(v);
                    let bound = Affine::constant(max_rate);
                    program.add_at_most_zero(rate.plus(-1.0, &bound));
                    program.add_at_most_zero(rate.scaled(-1.0).plus(-1.0, &bound));
                }
            }
        }
        // The circles: r = c μ (λ (gβ + τ â) + t (gβ + τ â⁻)), p = σ â, q = β κ b.
        let previous_acceleration = node_accelerations(previous, g.spacing);
        for i in 0..=n {
            let a = self.node_acceleration(i);
            let c = self.circle_factor.get(i).copied().unwrap_or(1.0) * self.mu;
            let a_prev = previous_acceleration.get(i).copied().unwrap_or(0.0);
            for circle in &self.circles {
                let static_load = crate::GRAVITY * circle.load_share;
                let r = a
                    .scaled(c * lambda * circle.transfer)
                    .plus(c * lambda * static_load, &Affine::constant(1.0))
                    .plus_term(
                        self.t(),
                        // The previous profile's load, kept positive if it unloaded the axle.
                        c * circle.normal_load(a_prev).max(0.1 * static_load),
                    );
                let p = a.scaled(circle.brake_share);
                let q = self.b(i).scaled(circle.load_share * curvature(i).abs());
                program.add_cone(r, p, q);
            }
        }
        let x = program
            .solve_or_infeasible("speed-profile SOCP (clarabel)", settings(MAX_ITERATIONS))?;
        let v2 = self.speed * self.speed;
        let mut b = Vec::with_capacity(n + 1);
        b.push(v2);
        b.extend(x.iter().take(n - 1).map(|xi| (xi * v2).max(0.0)));
        b.push(0.0);
        Ok(b)
    }

    /// The peak utilisation of the profile `b` over the nodes: (raw, divided by c_i).
    pub fn peak(&self, b: &[f64]) -> (f64, f64) {
        let accelerations = node_accelerations(b, self.grid.spacing);
        let mut raw = 0.0f64;
        let mut scaled = 0.0f64;
        for (i, (&bi, &a)) in b.iter().zip(&accelerations).enumerate() {
            let lateral = bi * self.grid.curvature.get(i).copied().unwrap_or(0.0);
            let u = crate::planning::friction::worse_axle_utilization(
                &self.circles,
                a,
                lateral,
                self.mu,
            );
            raw = raw.max(u);
            scaled = scaled.max(u / self.circle_factor.get(i).copied().unwrap_or(1.0));
        }
        (raw, scaled)
    }
}

/// Interval accelerations a_i = (b_{i+1} − b_i)/(2Δ).
pub(crate) fn interval_accelerations(b: &[f64], spacing: f64) -> Vec<f64> {
    b.windows(2)
        .map(|p| match p {
            [b0, b1] => (b1 - b0) / (2.0 * spacing),
            _ => 0.0,
        })
        .collect()
}

/// Central node accelerations â_i (see the module documentation).
pub(crate) fn node_accelerations(b: &[f64], spacing: f64) -> Vec<f64> {
    let a = interval_accelerations(b, spacing);
    let n = a.len();
    (0..=n)
        .map(|i| {
            let at = |j: usize| a.get(j).copied().unwrap_or(0.0);
            if i == 0 {
                at(0)
            } else if i >= n {
                at(n.saturating_sub(1))
            } else {
                0.5 * (at(i - 1) + at(i))
            }
        })
        .collect()
}

/// Arrival time at each arc length of `at` (increasing, within the grid) under the profile `b`:
/// exact for the constant acceleration of each interval, dt = 2 ds / (v_i + v(s)).
pub(crate) fn arrival_times(b: &[f64], spacing: f64, at: &[f64]) -> Vec<f64> {
    let speed: Vec<f64> = b.iter().map(|x| x.max(0.0).sqrt()).collect();
    let a = interval_accelerations(b, spacing);
    let mut out = Vec::with_capacity(at.len());
    let mut elapsed = 0.0;
    let mut node = 0;
    for &s in at {
        while node + 1 < speed.len() && spacing * (node + 1) as f64 <= s {
            let (v0, v1) = (
                speed.get(node).copied().unwrap_or(0.0),
                speed.get(node + 1).copied().unwrap_or(0.0),
            );
            elapsed += 2.0 * spacing / (v0 + v1).max(f64::MIN_POSITIVE);
            node += 1;
        }
        // Past the last node (rounding in the path length) the vehicle is at rest: no time.
        if node >= a.len() {
            out.push(elapsed);
            continue;
        }
        let ds = (s - spacing * node as f64).max(0.0);
        let v0 = speed.get(node).copied().unwrap_or(0.0);
        let vs = (v0 * v0 + 2.0 * a.get(node).copied().unwrap_or(0.0) * ds)
            .max(0.0)
            .sqrt();
        let partial = if ds > 0.0 {
            2.0 * ds / (v0 + vs).max(f64::MIN_POSITIVE)
        } else {
            0.0
        };
        out.push(elapsed + partial);
    }
    out
}
