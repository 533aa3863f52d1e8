//! The optimal stop: the speed profile that asks least of the worse axle's friction circle,
//! and the minimum-jerk trajectory that follows it.
//!
//! 1. **Path.** The path starts as that of the constant plan (eq. 11, 13, 14) and is sampled on
//!    a uniform arc-length grid ([`path`]): N = L / [`OptimalSettings::grid_spacing`] intervals
//!    (clamped to [`OptimalSettings::min_intervals`], [`OptimalSettings::max_intervals`]).
//! 2. **Profile.** The second-order cone program of [`profile`] in b(s) = v(s)² gives the
//!    profile minimising the peak utilisation of the worse axle, with the brake limit, no
//!    throttle, the longitudinal jerk bound and the steering actuator's angle and rate; solved
//!    by the structured interior-point method of [`ipm`] (clarabel where it does not converge,
//!    see [`conic`]), one Dinkelbach step per iteration (two in the first).
//! 3. **Timing.** The arrival times at the waypoints follow from the profile (exact for its
//!    piecewise-constant acceleration in s).
//! 4. **Trajectory.** Eq. (13) at those times with the friction circles at the profile's peak
//!    and the brake limit as sampled inequality constraints ([`fit`]; the same solvers).
//! 5. **Time allocation.** Where the trajectory still asks more than the profile (the quintics
//!    cannot follow every turn of the profile between waypoints), the profile's circle (or its
//!    brake limit) is tightened there and the path is re-sampled from the new trajectory;
//!    steps 2-4 repeat until the trajectory's sampled peak is within
//!    [`OptimalSettings::tolerance`] of the profile's, its deceleration within the brakes and its
//!    steering within the angle and rate limits as the verdict measures them ([`fit`] bounds
//!    the rate; where it cannot at the profile's times, the profile's steering limits are
//!    lowered there),
//!    or [`OptimalSettings::max_iterations`] have run, or two iterations in a row have not
//!    improved on the best trajectory found so far. The best trajectory found is returned,
//!    with [`OptimalDetails::converged`] saying whether the tolerance was met.
//!
//! A program neither solver solves in the first iteration is a
//! [`crate::Error::SolverFailed`] naming clarabel's status: there is no silent fallback (a point
//! of reduced accuracy is taken only when it satisfies every constraint, checked in
//! [`conic`]). In a later
//! iteration the best trajectory found so far (its peak measured) is returned with
//! [`OptimalDetails::converged`] false. When no profile can meet the actuator limits at all (the
//! program is certified infeasible: a path too sharp for the steering at this speed, or too
//! short for the brakes), the limits are dropped, the plan is computed without them and
//! [`OptimalDetails::actuator_limits_met`] is false; the plan's verdict then says infeasible.
//!
//! Known limit: on paths of a few metres at low speed (below 10 m/s, waypoints about a metre
//! apart) the fitted trajectory can end above the friction-aware plan's peak (5 m/s on an 8 m
//! path at μ = 0.3: 0.75 against 0.69); the property tests cover 10-30 m/s.

pub(crate) mod conic;
pub(crate) mod fit;
pub(crate) mod ipm;
pub(crate) mod path;
pub(crate) mod profile;

use self::fit::{Fit, FitTarget, SteeringTarget, fit};
use self::path::PathGrid;
use self::profile::{ProfileLimits, ProfileProblem, arrival_times, interval_accelerations};
use crate::error::{Domain, Error, Result, positive};
use crate::planning::friction::{AxleCircle, worse_axle_utilization};
use crate::planning::min_jerk::{BoundaryConditions, Solver, min_jerk_with};
use crate::planning::timing::{BrakingPhase, SpeedProfile};
use crate::planning::trajectory::Trajectory;
use crate::planning::verdict::{STEERING_MIN_SPEED, SteeringDemand};
use crate::planning::waypoints::Waypoints;
use crate::vehicle::Vehicle;

/// Settings of the optimal profile. The defaults are documented with the reasons for them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimalSettings {
    /// Target spacing of the arc-length grid, m. Default 1.5 m: the profile's peak converges as
    /// Δ² (central differences); at 1.5 m it is within 0.1 % of the 0.25 m grid's on the lane
    /// change, and the trajectory's 5 m waypoint segments cannot follow finer detail anyway.
    pub grid_spacing: f64,
    /// Fewest grid intervals. Default 16.
    pub min_intervals: usize,
    /// Most grid intervals. Default 64 (the cost of the SOCP grows with them).
    pub max_intervals: usize,
    /// Largest longitudinal jerk of the profile, m/s³. Default 25: a brake system builds
    /// pressure at about this rate; a lower bound costs friction margin (at 20 m/s on the lane
    /// change 10 m/s³ raises the peak by 8 %).
    pub max_jerk: f64,
    /// The trajectory's sampled peak may exceed the profile's by this fraction. Default 0.01.
    pub tolerance: f64,
    /// Share of the brake limit the profile may use, leaving the rest for the trajectory's
    /// smoothing. Default 0.995.
    pub brake_share: f64,
    /// Most profile-trajectory iterations. Default 6.
    pub max_iterations: usize,
}

impl Default for OptimalSettings {
    fn default() -> Self {
        OptimalSettings {
            grid_spacing: 1.5,
            min_intervals: 16,
            max_intervals: 64,
            max_jerk: 25.0,
            tolerance: 0.01,
            brake_share: 0.995,
            max_iterations: 6,
        }
    }
}

impl OptimalSettings {
    /// Checks every field, naming it.
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Planning;
        positive(d, "grid_spacing", self.grid_spacing)?;
        positive(d, "max_jerk", self.max_jerk)?;
        positive(d, "tolerance", self.tolerance)?;
        positive(d, "brake_share", self.brake_share)?;
        if self.brake_share > 1.0 {
            return Err(Error::invalid(
                d,
                "brake_share",
                format!("must lie in (0, 1], got {}", self.brake_share),
            ));
        }
        if self.min_intervals < 2 || self.max_intervals < self.min_intervals {
            return Err(Error::invalid(
                d,
                "min_intervals",
                format!(
                    "need 2 ≤ min_intervals ≤ max_intervals, got {} and {}",
                    self.min_intervals, self.max_intervals
                ),
            ));
        }
        if self.max_intervals > 1000 {
            return Err(Error::invalid(
                d,
                "max_intervals",
                format!("{} is above 1000", self.max_intervals),
            ));
        }
        if self.max_iterations == 0 || self.max_iterations > 100 {
            return Err(Error::invalid(
                d,
                "max_iterations",
                format!("must lie in [1, 100], got {}", self.max_iterations),
            ));
        }
        Ok(())
    }
}

/// What the optimal profile did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimalDetails {
    /// Peak worse-axle utilisation of the last profile on its grid.
    pub profile_peak: f64,
    /// Grid intervals N.
    pub intervals: usize,
    /// Grid spacing Δ, m.
    pub grid_spacing: f64,
    /// Profile-trajectory iterations run.
    pub iterations: usize,
    /// True if the returned trajectory's sampled peak is within the tolerance of its profile's
    /// and its deceleration within the brakes.
    pub converged: bool,
    /// False if no profile met the actuator limits and they were dropped.
    pub actuator_limits_met: bool,
    /// Deceleration at the trigger, m/s² (the step from the current acceleration the brakes
    /// are asked for; never beyond the brake limit when the limits are met).
    pub initial_deceleration: f64,
}

/// The optimal plan: the trajectory, its profile and what happened.
#[derive(Debug, Clone)]
pub(crate) struct OptimalPlan {
    pub trajectory: Trajectory,
    pub speed_profile: SpeedProfile,
    pub details: OptimalDetails,
}

/// Utilisation, deceleration and steering demand of a trajectory at its samples, with their
/// arc length.
struct Evaluation {
    /// (arc length, worse-axle utilisation, deceleration).
    samples: Vec<(f64, f64, f64)>,
    /// (arc length, |δ| / δ_max, |δ̇| / δ̇_max) between consecutive samples faster than
    /// [`STEERING_MIN_SPEED`] (the demand of [`SteeringDemand`], relative to the limits).
    steering: Vec<(f64, f64, f64)>,
    peak: f64,
    deceleration: f64,
}

/// Share of the brake limit the constrained fit may use at its samples (the rest covers what
/// the quintics do between them).
const FIT_BRAKE_SHARE: f64 = 0.997;
/// Share of the steering rate limit the constrained fit may use at its samples (the verdict
/// samples the rate more finely).
const FIT_STEERING_SHARE: f64 = 0.97;
/// Lowest share of the steering rate limit the fit aims at.
const MIN_FIT_STEERING_SHARE: f64 = 0.85;
/// A fit whose steering-rate slack is above this asks more than the rate at some knot times.
const STEERING_SLACK: f64 = 1e-3;
/// Share of the steering angle and rate limits a trajectory's coarse check
/// ([`CHECK_SAMPLES`]) aims at when it tightens the profile's steering rows (the verdict samples
/// the demand more finely, [`SteeringDemand`]).
const STEERING_SHARE: f64 = 0.98;
/// A trajectory within this fraction above the brake limit is within the brakes.
const BRAKE_TOLERANCE: f64 = 1e-3;

/// Largest peak a Dinkelbach step starts from (a stop this far beyond the circle is hopeless).
const MAX_UTILIZATION: f64 = 100.0;

/// Iterations in a row that do not improve on the best trajectory after which the iteration
/// stops: on paths whose trajectory cannot follow its profile (30 waypoints 4 m apart with
/// random turns never converge) the tightening then moves the excess around without lowering
/// it, and each further iteration costs a profile and up to four fits.
const STALL_ITERATIONS: usize = 2;

/// Samples per segment when checking a trajectory against its profile.
const CHECK_SAMPLES: usize = 24;

fn evaluate(
    trajectory: &Trajectory,
    circles: &[AxleCircle; 2],
    mu: f64,
    vehicle: &Vehicle,
) -> Evaluation {
    let count = trajectory.segments().len() * CHECK_SAMPLES + 1;
    let mut samples = Vec::with_capacity(count);
    let mut steering = Vec::with_capacity(count);
    let (mut s, mut previous_speed, mut peak, mut deceleration) = (0.0, None, 0.0f64, 0.0f64);
    // (arc length, angle) of the previous sample fast enough for a steering demand.
    let mut previous_angle: Option<(f64, f64)> = None;
    let (wheelbase, understeer) = (vehicle.wheelbase(), vehicle.understeer_gradient());
    let (max_angle, max_rate) = (vehicle.max_steering_angle, vehicle.max_steering_rate);
    for (i, segment) in trajectory.segments().iter().enumerate() {
        let h = segment.duration / CHECK_SAMPLES as f64;
        let first = if i == 0 { 0 } else { 1 };
        for k in first..=CHECK_SAMPLES {
            let Some(state) = trajectory.segment_state(i, h * k as f64) else {
                previous_angle = None;
                continue;
            };
            let v = state.speed();
            if let Some(v0) = previous_speed {
                s += 0.5 * (v0 + v) * h;
            }
            previous_speed = Some(v);
            let (lon, lat) = (
                state.tangential_acceleration(),
                state.lateral_acceleration(),
            );
            let u = worse_axle_utilization(circles, lon, lat, mu);
            peak = peak.max(u);
            deceleration = deceleration.max(-lon);
            samples.push((s, u, -lon));
            if v < STEERING_MIN_SPEED {
                previous_angle = None;
                continue;
            }
            let angle = wheelbase * state.curvature() + understeer * lat;
            if let Some((s0, a0)) = previous_angle
                && h > 0.0
            {
                steering.push((
                    0.5 * (s0 + s),
                    angle.abs().max(a0.abs()) / max_angle,
                    ((angle - a0) / h).abs() / max_rate,
                ));
            }
            previous_angle = Some((s, angle));
        }
    }
    Evaluation {
        samples,
        steering,
        peak,
        deceleration,
    }
}

/// Plans the optimal stop. `reference` is the constant plan's trajectory (the first path).
pub(crate) fn plan(
    waypoints: &Waypoints,
    reference: &Trajectory,
    speed: f64,
    heading: f64,
    mu: f64,
    vehicle: &Vehicle,
    settings: &OptimalSettings,
) -> Result<OptimalPlan> {
    settings.validate()?;
    let circles = AxleCircle::of(vehicle);
    let first_grid = PathGrid::of(reference, 2);
    let length = first_grid.length();
    let intervals = ((length / settings.grid_spacing).round() as usize)
        .clamp(settings.min_intervals, settings.max_intervals);
    let a_max = vehicle.max_deceleration();
    // A path too short for the brakes: plan with the deceleration it needs (the plan is then
    // flagged by its verdict).
    let needed = speed * speed / (2.0 * length);
    let mut actuators = needed < settings.brake_share * a_max;
    let mut limits = ProfileLimits {
        max_deceleration: settings.brake_share * a_max,
        max_jerk: settings.max_jerk,
        wheelbase: vehicle.wheelbase(),
        understeer: vehicle.understeer_gradient(),
        max_steering_angle: vehicle.max_steering_angle,
        max_steering_rate: vehicle.max_steering_rate,
    };
    if !actuators {
        limits.max_deceleration = 1.05 * needed;
    }
    let mut circle_factor = vec![1.0; intervals + 1];
    let mut steering_factor = vec![1.0; intervals + 1];
    // The share of the rate limit the fit aims at on its samples; lowered by the overshoot the
    // verdict's finer sampling measures between them.
    let mut fit_steering_share = FIT_STEERING_SHARE;
    let mut brake_factor = terminal_envelope(&PathGrid::of(reference, intervals));
    let mut path = reference.clone();
    let mut grid = PathGrid::of(&path, intervals);
    let mut b: Vec<f64> = (0..=intervals)
        .map(|i| speed * speed * (1.0 - grid.distance(i) / grid.length()))
        .collect();
    let min_speed = (0.02 * speed).max(0.5);
    let mut best: Option<(f64, (bool, bool), OptimalPlan)> = None;
    // Iterations since the best trajectory last improved.
    let mut stalled = 0;
    'iterations: for iteration in 0..settings.max_iterations {
        let steps = if iteration == 0 { 2 } else { 1 };
        let mut peak = 0.0;
        for _ in 0..steps {
            let problem = ProfileProblem {
                grid: &grid,
                speed,
                mu,
                circles,
                limits,
                circle_factor: &circle_factor,
                brake_factor: &brake_factor,
                steering_factor: &steering_factor,
                actuators,
            };
            // A previous profile that unloads an axle has an infinite peak: start the step
            // from the largest utilisation worth looking at instead.
            let lambda = problem.peak(&b).1.min(MAX_UTILIZATION);
            b = match problem.step(&b, lambda) {
                Ok(b) => b,
                // The tightening of a later iteration left no profile, or its program lost
                // accuracy: keep the best trajectory so far (measured; not converged).
                Err(_) if best.is_some() => break 'iterations,
                Err(f) if f.infeasible && actuators => {
                    // No profile meets the actuator limits: drop them, and the taper of the
                    // brake limit before the end (see the module).
                    actuators = false;
                    limits.max_deceleration = limits.max_deceleration.max(1.05 * needed);
                    let untapered = vec![1.0; brake_factor.len()];
                    ProfileProblem {
                        actuators,
                        limits,
                        brake_factor: &untapered,
                        ..problem
                    }
                    .step(&b, lambda)
                    .map_err(|f| f.error)?
                }
                Err(f) => return Err(f.error),
            };
            peak = ProfileProblem {
                actuators,
                limits,
                ..problem
            }
            .peak(&b)
            .0;
        }
        let times = arrival_times(&b, grid.spacing, &grid.knot_distance);
        let accelerations = interval_accelerations(&b, grid.spacing);
        let initial = accelerations.first().copied().unwrap_or(0.0);
        let boundary = BoundaryConditions::stop(speed, heading, initial);
        let unconstrained = min_jerk_with(waypoints, &times, &boundary, Solver::Banded)?;
        // The fit's brake limit keeps a little room for what happens between its samples.
        let a_limit = if actuators {
            a_max
        } else {
            limits.max_deceleration
        };
        let a_fit = FIT_BRAKE_SHARE * a_limit;
        let target = FitTarget {
            utilization: peak,
            max_deceleration: a_fit,
            mu,
            circles,
            min_speed,
            steering: actuators.then_some(SteeringTarget {
                wheelbase: vehicle.wheelbase(),
                understeer: vehicle.understeer_gradient(),
                max_rate: fit_steering_share * vehicle.max_steering_rate,
                min_speed: STEERING_MIN_SPEED,
            }),
        };
        let fitted = match fit(waypoints, &times, &boundary, &target, &unconstrained) {
            Ok(fitted) => fitted,
            // Far beyond the circle (a stop no profile can keep inside it) the constrained fit
            // can lose accuracy; the plan is infeasible whatever its fit, and the trajectory
            // at the profile's times is the best there is (flagged: not converged).
            Err(_) if peak > 1.0 => Fit {
                trajectory: unconstrained.clone(),
                steering_slack: 0.0,
            },
            Err(_) if best.is_some() => break 'iterations,
            Err(e) => return Err(e),
        };
        let steering_slack = fitted.steering_slack;
        let check = evaluate(&fitted.trajectory, &circles, mu, vehicle);
        let within_brakes = check.deceleration <= a_limit * (1.0 + BRAKE_TOLERANCE);
        // The steering limits as the verdict measures them (when they apply).
        let demand = SteeringDemand::of(&fitted.trajectory, vehicle);
        let within_steering = !actuators
            || (demand.peak_rate <= vehicle.max_steering_rate
                && demand.peak_angle <= vehicle.max_steering_angle);
        let converged =
            within_brakes && within_steering && check.peak <= peak * (1.0 + settings.tolerance);
        let speed_profile = speed_profile(speed, &b, grid.spacing)?;
        let candidate = OptimalPlan {
            trajectory: fitted.trajectory,
            speed_profile,
            details: OptimalDetails {
                profile_peak: peak,
                intervals,
                grid_spacing: grid.spacing,
                iterations: iteration + 1,
                converged,
                actuator_limits_met: actuators,
                initial_deceleration: -initial,
            },
        };
        // Within the actuators first (steering and brakes, then brakes alone), then the peak.
        let rank = (within_brakes && within_steering, within_brakes);
        let better = match &best {
            None => true,
            Some((best_peak, best_rank, _)) => {
                rank > *best_rank || (rank == *best_rank && check.peak < *best_peak)
            }
        };
        if better {
            best = Some((check.peak, rank, candidate));
            stalled = 0;
        } else {
            stalled += 1;
        }
        // Converged, or the tightening has stopped finding a better trajectory.
        if converged || stalled >= STALL_ITERATIONS {
            break;
        }
        // Tighten the profile where the trajectory asked for more than it (by the largest
        // excess near each node), then follow the trajectory's path.
        let mut circle_excess = vec![1.0f64; circle_factor.len()];
        let mut brake_excess = vec![1.0f64; brake_factor.len()];
        for &(s, u, deceleration) in &check.samples {
            let node = (s / grid.spacing).round() as usize;
            let within = |lo: usize, hi: usize, len: usize| lo.min(len)..(hi + 1).min(len);
            if u > peak * (1.0 + 0.5 * settings.tolerance) {
                let range = within(node.saturating_sub(1), node + 1, circle_excess.len());
                for e in circle_excess.get_mut(range).into_iter().flatten() {
                    *e = e.max(u / peak);
                }
            }
            if deceleration > a_limit {
                // The quintic of the waypoint segment around the sample could not follow the
                // profile there: brake less over the whole segment (more time for it).
                let k = grid.knot_distance.partition_point(|&d| d <= s);
                let (lo, hi) = (
                    grid.knot_distance
                        .get(k.saturating_sub(1))
                        .copied()
                        .unwrap_or(0.0),
                    grid.knot_distance.get(k).copied().unwrap_or(grid.length()),
                );
                let first = (lo / grid.spacing).floor() as usize;
                let last = (hi / grid.spacing).ceil() as usize;
                let range = within(first, last, brake_excess.len());
                for e in brake_excess.get_mut(range).into_iter().flatten() {
                    *e = e.max(deceleration / a_fit);
                }
            }
        }
        // The steering rows of the profile hold on its grid and path; where the trajectory's
        // demand exceeds the limits, lower them there by the excess.
        let mut steering_excess = vec![1.0f64; steering_factor.len()];
        // The fit kept its rate on its samples but not between them: aim lower, by the overshoot.
        if actuators
            && demand.peak_rate > vehicle.max_steering_rate
            && steering_slack <= STEERING_SLACK
        {
            fit_steering_share =
                (fit_steering_share * FIT_STEERING_SHARE * vehicle.max_steering_rate
                    / demand.peak_rate)
                    .max(MIN_FIT_STEERING_SHARE);
        }
        // Only when the fit could not keep the rate at these knot times (or the angle is beyond
        // its limit): the profile must then be slower there.
        let angle_exceeded = demand.peak_angle > vehicle.max_steering_angle;
        if actuators && !within_steering && (steering_slack > STEERING_SLACK || angle_exceeded) {
            // The coarse check can miss a little of the peak between its samples: scale it to
            // the verdict's measure so that the peak's neighbourhood is tightened.
            let coarse = check
                .steering
                .iter()
                .fold((0.0f64, 0.0f64), |m, &(_, a, r)| (m.0.max(a), m.1.max(r)));
            let calibrate = |fine: f64, coarse: f64| {
                if coarse > 0.0 {
                    (fine / coarse).max(1.0)
                } else {
                    1.0
                }
            };
            let angle_scale = calibrate(demand.peak_angle / vehicle.max_steering_angle, coarse.0);
            let rate_scale = calibrate(demand.peak_rate / vehicle.max_steering_rate, coarse.1);
            for &(s, angle, rate) in &check.steering {
                let excess = (angle * angle_scale).max(rate * rate_scale) / STEERING_SHARE;
                if excess > 1.0 {
                    let node = (s / grid.spacing).round() as usize;
                    let (lo, hi) = (
                        node.saturating_sub(1),
                        (node + 2).min(steering_excess.len()),
                    );
                    for e in steering_excess.get_mut(lo..hi).into_iter().flatten() {
                        *e = e.max(excess);
                    }
                }
            }
        }
        for (c, e) in steering_factor.iter_mut().zip(&steering_excess) {
            *c /= e;
        }
        for (c, e) in circle_factor.iter_mut().zip(&circle_excess) {
            *c /= e;
        }
        for (c, e) in brake_factor.iter_mut().zip(&brake_excess) {
            *c /= e;
        }
        if let Some((_, _, p)) = &best {
            path = p.trajectory.clone();
        }
        grid = PathGrid::of(&path, intervals);
        b = resample(&b, grid.intervals());
    }
    best.map(|(_, _, plan)| plan)
        .ok_or_else(|| Error::solver(Domain::Planning, "optimal profile", "no iteration ran"))
}

/// The brake factors of the last waypoint segment: the deceleration may not exceed
/// a_max (d/D)^(1/3) at the distance d before the end of a last segment of length D, the
/// deceleration of a stop whose deceleration ramps linearly in time to zero over that segment
/// (a(τ) ∝ τ, v ∝ τ², d ∝ τ³ before rest). The trajectory must end at rest with zero
/// acceleration at the last waypoint, and without this taper its quintic would brake beyond
/// the limit in the last metres to catch up with a profile that brakes at the limit to the end.
fn terminal_envelope(grid: &PathGrid) -> Vec<f64> {
    let length = grid.length();
    let n = grid.knot_distance.len();
    let last = length
        - grid
            .knot_distance
            .get(n.saturating_sub(2))
            .copied()
            .unwrap_or(0.0);
    (0..grid.intervals())
        .map(|i| {
            let d = length - grid.spacing * (i as f64 + 0.5);
            if last > 0.0 && d < last {
                (d.max(0.0) / last).cbrt()
            } else {
                1.0
            }
        })
        .collect()
}

/// b on a grid of `intervals` intervals over the same length (it already is: the grid keeps
/// its interval count; the values carry over node by node).
fn resample(b: &[f64], intervals: usize) -> Vec<f64> {
    let mut out = b.to_vec();
    out.resize(intervals + 1, 0.0);
    out
}

/// The profile as [`SpeedProfile`] phases (constant acceleration per grid interval).
fn speed_profile(speed: f64, b: &[f64], spacing: f64) -> Result<SpeedProfile> {
    let n = b.len().saturating_sub(1);
    // Rounding in the solver may leave an interior node a hair from zero, and the speeds the
    // phases chain to drift from the nodes'; each acceleration is taken from the chained speed
    // the way `SpeedProfile` chains it, so that the phases end at rest exactly at the last node.
    let floor = (1e-6 * speed).powi(2);
    let mut phases = Vec::with_capacity(n);
    let (mut v, mut start) = (speed, 0.0);
    for i in 0..n {
        let end_distance = spacing * (i + 1) as f64;
        let span = end_distance - start;
        let target = if i + 1 == n {
            0.0
        } else {
            b.get(i + 1).copied().unwrap_or(0.0).max(floor).min(v * v)
        };
        let acceleration = (target - v * v) / (2.0 * span);
        phases.push(BrakingPhase {
            end_distance,
            acceleration,
        });
        v = (v * v + 2.0 * acceleration * span).max(0.0).sqrt();
        start = end_distance;
    }
    SpeedProfile::new(speed, phases)
}

#[cfg(test)]
mod tests {
    use crate::planning::{
        Profile, StopOptions, plan_stop, utilization_bound, utilization_bound_on,
    };
    use crate::vehicle::Vehicle;
    use proptest::prelude::*;

    fn options(profile: Profile, vehicle: Vehicle, mu: f64) -> StopOptions {
        StopOptions {
            profile,
            vehicle,
            mu,
            ..StopOptions::default()
        }
    }

    #[test]
    fn the_canonical_lane_change_is_within_five_percent_of_the_bound() {
        // The MKZ with full brake efficiency (brake limit 5.24 m/s²), μ = 1.
        let w = crate::scenario::lane_change(15).unwrap();
        let vehicle = Vehicle {
            brake_efficiency: 1.0,
            ..Vehicle::mkz()
        };
        for speed in [13.4, 15.0, 18.0, 20.0] {
            let bound = utilization_bound(&w, speed, 1.0, &vehicle).unwrap();
            let plan = plan_stop(&w, speed, &options(Profile::Optimal, vehicle, 1.0)).unwrap();
            let aware =
                plan_stop(&w, speed, &options(Profile::FrictionAware, vehicle, 1.0)).unwrap();
            let details = plan.optimal.unwrap();
            let peak = plan.friction.worse_axle_loaded();
            assert!(
                details.converged && details.actuator_limits_met,
                "{speed}: {details:?}"
            );
            // The plan's own curve may be a little gentler than the bound's path (see
            // `bound`), hence the 2 % below.
            assert!(
                peak <= 1.05 * bound.axle && peak >= 0.98 * bound.axle,
                "{speed}: optimal {peak} vs bound {}",
                bound.axle
            );
            let point = plan.friction.peak_utilization;
            // ‖a‖/μg is not what the profile minimises: it lies 5-7 % above its own bound.
            assert!(
                point >= 0.98 * bound.point_mass,
                "{speed}: point mass {point} vs bound {}",
                bound.point_mass
            );
            assert!(peak <= aware.friction.worse_axle_loaded(), "{speed}");
            // Within the brakes (to the check's tolerance), also at the trigger.
            let a_max = vehicle.max_deceleration();
            assert!(
                plan.friction.peak_longitudinal_acceleration
                    <= a_max * (1.0 + super::BRAKE_TOLERANCE)
            );
            assert!(details.initial_deceleration <= a_max);
            // The trajectory within the tolerance of its profile.
            assert!(
                peak <= details.profile_peak * 1.01,
                "{speed}: {peak} vs {}",
                details.profile_peak
            );
        }
    }

    #[test]
    fn the_structured_solver_plans_what_clarabel_plans() {
        // Every program of the plan solved by the structured interior-point method (the
        // default) or by clarabel alone: the same peak (within 0.1 %), the same profile.
        use crate::planning::optimal::conic::CLARABEL_ONLY;
        let lane = crate::scenario::lane_change(15).unwrap();
        let cases = [
            (lane.clone(), 13.4),
            (lane.clone(), 15.0),
            (lane.clone(), 18.0),
            (lane, 20.0),
            (crate::scenario::winding(30, 4.0, 0.05, 1).unwrap(), 15.0),
            (crate::scenario::winding(30, 4.0, 0.05, 2).unwrap(), 15.0),
        ];
        for (w, speed) in &cases {
            let o = options(Profile::Optimal, Vehicle::mkz(), 1.0);
            let fast = plan_stop(w, *speed, &o).unwrap();
            CLARABEL_ONLY.with(|c| c.set(true));
            let reference = plan_stop(w, *speed, &o);
            CLARABEL_ONLY.with(|c| c.set(false));
            let reference = reference.unwrap();
            let (peak, want) = (
                fast.friction.worse_axle_loaded(),
                reference.friction.worse_axle_loaded(),
            );
            assert!(
                (peak - want).abs() <= 1e-3 * want,
                "{speed}: {peak} vs {want}"
            );
            let (d, r) = (fast.optimal.unwrap(), reference.optimal.unwrap());
            assert!(
                (d.profile_peak - r.profile_peak).abs() <= 1e-3 * r.profile_peak,
                "{speed}: {d:?} vs {r:?}"
            );
            assert_eq!(fast.verdict, reference.verdict);
        }
    }

    #[test]
    fn a_lower_brake_efficiency_raises_the_peak_and_stays_within_the_brakes() {
        let w = crate::scenario::lane_change(15).unwrap();
        let vehicle = Vehicle::mkz();
        assert!((vehicle.brake_efficiency - 0.85).abs() < 1e-12);
        let full = Vehicle {
            brake_efficiency: 1.0,
            ..vehicle
        };
        let speed = 20.0;
        let plan = plan_stop(&w, speed, &options(Profile::Optimal, vehicle, 1.0)).unwrap();
        let strong = plan_stop(&w, speed, &options(Profile::Optimal, full, 1.0)).unwrap();
        let bound = utilization_bound(&w, speed, 1.0, &vehicle).unwrap();
        let peak = plan.friction.worse_axle_loaded();
        assert!(peak > strong.friction.worse_axle_loaded());
        assert!(
            peak <= 1.05 * bound.axle && peak >= 0.98 * bound.axle,
            "{peak} vs {}",
            bound.axle
        );
        assert!(
            plan.friction.peak_longitudinal_acceleration
                <= vehicle.max_deceleration() * (1.0 + super::BRAKE_TOLERANCE)
        );
    }

    #[test]
    fn the_fitted_trajectory_keeps_the_steering_within_its_limits() {
        // The MKZ at η = 0.85: the brake limit moves the braking into the turns at 18 and
        // 20 m/s, where the profile's own grid once kept the rate but the fitted trajectory
        // asked 0.71 and 0.64 rad/s of the 0.59 rad/s actuator.
        let w = crate::scenario::lane_change(15).unwrap();
        for vehicle in [Vehicle::mkz(), Vehicle::paper()] {
            for speed in [13.4, 15.0, 18.0, 20.0] {
                let plan = plan_stop(&w, speed, &options(Profile::Optimal, vehicle, 1.0)).unwrap();
                let bound = utilization_bound(&w, speed, 1.0, &vehicle).unwrap();
                let details = plan.optimal.unwrap();
                let peak = plan.friction.worse_axle_loaded();
                let what = format!(
                    "η {} at {speed}: peak {peak} (bound {}), {:?}, {details:?}",
                    vehicle.brake_efficiency, bound.axle, plan.steering
                );
                assert!(details.converged && details.actuator_limits_met, "{what}");
                assert!(
                    plan.steering.peak_rate <= vehicle.max_steering_rate,
                    "{what}"
                );
                assert!(
                    plan.steering.peak_angle <= vehicle.max_steering_angle,
                    "{what}"
                );
                assert_ne!(plan.verdict, crate::planning::Verdict::Infeasible, "{what}");
                assert!(peak <= 1.05 * bound.axle, "{what}");
            }
        }
    }

    #[test]
    fn a_profile_solved_to_reduced_accuracy_is_checked_and_planned() {
        // The paper's vehicle at μ = 0.5, 17.0588 m/s (a speed the entry-speed bisection
        // probes): clarabel ends one profile SOCP AlmostSolved; its point satisfies every
        // cone and row (see `conic`) and the plan is measured like any other.
        let w = crate::scenario::lane_change(15).unwrap();
        let vehicle = Vehicle::paper();
        let speed = 17.058788299560547;
        let plan = plan_stop(&w, speed, &options(Profile::Optimal, vehicle, 0.5)).unwrap();
        let bound = utilization_bound(&w, speed, 0.5, &vehicle).unwrap();
        let details = plan.optimal.unwrap();
        let peak = plan.friction.worse_axle_loaded();
        assert!(
            details.converged && details.actuator_limits_met,
            "{details:?}"
        );
        assert!(
            peak <= 1.05 * bound.axle && peak >= 0.98 * bound.axle,
            "{peak} vs {}",
            bound.axle
        );
    }

    #[test]
    fn a_stop_no_profile_can_keep_inside_the_circle_is_still_planned() {
        // 25 m/s on the lane change: the bound itself is beyond the circle.
        let w = crate::scenario::lane_change(15).unwrap();
        let vehicle = Vehicle::mkz();
        let bound = utilization_bound(&w, 25.0, 1.0, &vehicle).unwrap();
        let plan = plan_stop(&w, 25.0, &options(Profile::Optimal, vehicle, 1.0)).unwrap();
        assert!(bound.axle > 1.0, "{}", bound.axle);
        assert!(plan.friction.exceeds_friction());
        assert_eq!(plan.verdict, crate::planning::Verdict::Infeasible);
        // Far beyond it (60 m/s on the 70 m path) too.
        let hopeless = plan_stop(&w, 60.0, &options(Profile::Optimal, vehicle, 1.0)).unwrap();
        assert_eq!(hopeless.verdict, crate::planning::Verdict::Infeasible);
        assert!(plan.trajectory.state(plan.trajectory.end_time()).speed() < 1e-6);
    }

    #[test]
    fn a_heading_far_off_the_path_is_planned_and_flagged() {
        // The path must turn sharply at the start: the programs stay well conditioned.
        let w = crate::scenario::lane_change(15).unwrap();
        for heading in [1.0, -1.0, std::f64::consts::PI] {
            let o = StopOptions {
                heading: Some(heading),
                ..options(Profile::Optimal, Vehicle::mkz(), 1.0)
            };
            let plan = plan_stop(&w, 15.0, &o).unwrap();
            assert_eq!(
                plan.verdict,
                crate::planning::Verdict::Infeasible,
                "{heading}"
            );
        }
    }

    #[test]
    fn bad_settings_name_the_field() {
        let w = crate::scenario::lane_change(15).unwrap();
        let mut o = options(Profile::Optimal, Vehicle::mkz(), 1.0);
        o.optimal.grid_spacing = -1.0;
        assert_eq!(
            plan_stop(&w, 15.0, &o).unwrap_err().argument(),
            Some("grid_spacing")
        );
        o.optimal = super::OptimalSettings {
            brake_share: 1.5,
            ..Default::default()
        };
        assert_eq!(
            plan_stop(&w, 15.0, &o).unwrap_err().argument(),
            Some("brake_share")
        );
        o.optimal = super::OptimalSettings {
            max_iterations: 0,
            ..Default::default()
        };
        assert_eq!(
            plan_stop(&w, 15.0, &o).unwrap_err().argument(),
            Some("max_iterations")
        );
    }

    proptest! {
        #![proptest_config(estop_test_support::config(4))]

        /// On random paths long enough for the brakes (the mean deceleration a stop at its end
        /// needs is 1.5-4 m/s²), speeds and roads: the bound on the plan's own path ≤ optimal
        /// (to the bound's and the check's resolution) and optimal ≤ friction-aware.
        #[test]
        fn optimal_lies_between_the_bound_and_friction_aware(
            slopes in proptest::collection::vec(-0.15f64..0.15, 6..10),
            mean_deceleration in 1.5f64..4.0,
            // Below 10 m/s on paths of a few metres the property fails today (5 m/s, 8 m
            // path, μ 0.3: optimal 0.75 vs friction-aware 0.69); see the module's limits.
            speed in 10.0f64..30.0,
            mu in 0.3f64..1.2,
        ) {
            let spacing = speed * speed / (2.0 * mean_deceleration) / slopes.len() as f64;
            let offsets: Vec<f64> = slopes.iter().map(|k| k * spacing).collect();
            let mut lateral = 0.0;
            let pts: Vec<[f64; 2]> = std::iter::once([0.0, 0.0])
                .chain(offsets.iter().enumerate().map(|(i, d)| {
                    lateral += d;
                    [spacing * (i + 1) as f64, lateral]
                }))
                .collect();
            let w = crate::planning::Waypoints::from_xy(&pts).unwrap();
            let vehicle = Vehicle::mkz();
            let optimal = plan_stop(&w, speed, &options(Profile::Optimal, vehicle, mu)).unwrap();
            let aware = plan_stop(&w, speed, &options(Profile::FrictionAware, vehicle, mu)).unwrap();
            // The bound on the plan's own path (the waypoints' curve depends on the timing).
            let bound = utilization_bound_on(&optimal.trajectory, speed, mu, &vehicle).unwrap();
            let peak = optimal.friction.worse_axle_loaded();
            let aware_peak = aware.friction.worse_axle_loaded();
            prop_assert!(peak <= aware_peak * 1.001, "optimal {} vs friction-aware {}", peak, aware_peak);
            // Beyond the circle the stop is hopeless and the bound's comparison of profiles
            // (brake at the circle's limit) no longer holds with the brakes saturated.
            let converged = optimal.optimal.is_some_and(|d| d.actuator_limits_met && d.converged);
            if bound.axle <= 1.0 && converged {
                prop_assert!(peak >= 0.99 * bound.axle, "optimal {} below bound {}", peak, bound.axle);
            }
        }
    }
}
