//! `plan_stop`: the stopping trajectory with a constant (eq. 11) or friction-aware (section 4.2)
//! braking profile.
//!
//! The friction-aware profile splits the braking at the point where the constant plan's lateral
//! acceleration peaks. With d₁ the distance to that point, d₂ the distance from it to the end and
//! κ the path curvature there, the transition speed v_c makes the acceleration magnitude equal in
//! both phases, |a₁| = √(a₂² + a_y²) with a₁ = (v_c² − v₀²)/(2d₁), a₂ = −v_c²/(2d₂) and
//! a_y = v_c² κ, which gives the closed form
//!
//! ```text
//!     v_c² = v₀² / (1 + 2 d₁ √(1/(4 d₂²) + κ²)).
//! ```
//!
//! The paper's balance holds for the idealised constant-speed geometry; the re-solved minimum-jerk
//! trajectory smooths the profile, so the result is checked: the plan returned never has a higher
//! peak acceleration than the constant plan. When the paper's split does not lower it, a bounded
//! search over the transition speed looks for a split that does ("refined"); when none does, the
//! constant plan is returned and the reason is reported.

use std::fmt;
use std::str::FromStr;

use super::friction::loaded_axle_utilization;
use super::friction::{DEFAULT_MU, FrictionInterval, FrictionReport, lowest_mu_within};
use super::min_jerk::{BoundaryConditions, MAX_ACCELERATION, Solver, min_jerk_with};
use super::optimal::{OptimalDetails, OptimalSettings};
use super::timing::{BrakingPhase, SpeedProfile};
use super::trajectory::Trajectory;
use super::verdict::{DEFAULT_MARGIN, SteeringDemand, Verdict, check_margin};
use super::waypoints::{Point, Waypoints};
use crate::error::{Domain, Error, Result, finite};
use crate::vehicle::Vehicle;

/// Braking profile of a stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Profile {
    /// Eq. (11): one constant deceleration to rest at the last waypoint. The paper's profile.
    Constant,
    /// Section 4.2: two phases split at the peak lateral demand. The default: it lowers the
    /// peak utilisation of the constant profile and, unlike the optimal profile, keeps spare
    /// friction where the road is slipperier than planned, and plans in well under a
    /// millisecond.
    #[default]
    FrictionAware,
    /// The profile that asks least of the worse axle's friction circle within the brakes,
    /// the jerk bound and the steering actuator ([`super::optimal`]).
    Optimal,
}

impl Profile {
    /// The name used by the Python API and the CLI.
    pub fn name(&self) -> &'static str {
        match self {
            Profile::Constant => "constant",
            Profile::FrictionAware => "friction_aware",
            Profile::Optimal => "optimal",
        }
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Profile {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "constant" => Ok(Profile::Constant),
            "friction_aware" | "friction-aware" => Ok(Profile::FrictionAware),
            "optimal" => Ok(Profile::Optimal),
            other => Err(Error::invalid(
                Domain::Planning,
                "profile",
                format!(
                    "unknown profile {other:?}; expected \"constant\", \"friction_aware\" or \"optimal\""
                ),
            )),
        }
    }
}

/// Options of [`plan_stop`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopOptions {
    /// Heading at the trigger, rad; `None` uses the direction of the first path segment.
    pub heading: Option<f64>,
    /// Longitudinal acceleration at the trigger, m/s², along the heading (the start
    /// acceleration of the QP).
    pub start_acceleration: f64,
    /// Braking profile.
    pub profile: Profile,
    /// Road friction coefficient μ the plan is judged at: the bottom of the friction interval
    /// the road is known to lie in ([`FrictionInterval`]; the plan's shape is the nominal
    /// road's, which holds best there too).
    pub mu: f64,
    /// The road's nominal μ, the top of that interval (≥ `mu`); `None`: the road is exactly
    /// `mu`.
    pub mu_nominal: Option<f64>,
    /// Vehicle (for the per-axle friction view).
    pub vehicle: Vehicle,
    /// Solver of eq. (13).
    pub solver: Solver,
    /// Settings of the optimal profile.
    pub optimal: OptimalSettings,
    /// The worse axle's peak utilisation up to which a plan is feasible (its verdict).
    pub margin: f64,
}

impl Default for StopOptions {
    fn default() -> Self {
        StopOptions {
            heading: None,
            start_acceleration: 0.0,
            profile: Profile::default(),
            mu: DEFAULT_MU,
            mu_nominal: None,
            vehicle: Vehicle::mkz(),
            solver: Solver::default(),
            optimal: OptimalSettings::default(),
            margin: DEFAULT_MARGIN,
        }
    }
}

impl StopOptions {
    /// The road's nominal μ, the top of the friction interval: what the tracking law assumes.
    /// The plan holds at the bottom (`mu`); a model-predictive law whose friction circles were
    /// drawn at the bottom too would hold back the steering and braking that keep the car on
    /// the path (the realistic campaign: 829 of 1000 stops failed at 18 m/s with μ in
    /// [0.5, 1.0] against 584 with the nominal μ, and 25 against 8 at 13.4 m/s on a road at
    /// 0.5), and the plant's own tyres bound what it gets.
    pub fn nominal_mu(&self) -> f64 {
        self.mu_nominal.unwrap_or(self.mu)
    }

    /// The paper's planning: the defaults with the constant braking of eq. (11). For
    /// reproducing the paper, and for tests written against it.
    pub fn paper() -> Self {
        StopOptions {
            profile: Profile::Constant,
            ..StopOptions::default()
        }
    }
}

/// What the friction-aware planner did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrictionAwareOutcome {
    /// The paper's balanced two-phase split, which lowered the peak acceleration.
    Split,
    /// The paper's split did not lower the peak; a searched transition speed did.
    Refined,
    /// No split lowered the peak: the constant plan is returned.
    ConstantFallback(FallbackReason),
}

impl FrictionAwareOutcome {
    /// Short name: "split", "refined" or "constant_fallback".
    pub fn name(&self) -> &'static str {
        match self {
            FrictionAwareOutcome::Split => "split",
            FrictionAwareOutcome::Refined => "refined",
            FrictionAwareOutcome::ConstantFallback(_) => "constant_fallback",
        }
    }
}

/// Why the friction-aware planner fell back to the constant plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallbackReason {
    /// The path is straight: there is no lateral demand to balance.
    StraightPath,
    /// Neither the paper's split nor any searched transition speed lowered the peak (typical when
    /// the lateral demand peaks at the start or the very end of the path).
    NoImprovement,
    /// No split is within the brakes' reach: either phase would need more than the vehicle's
    /// `max_deceleration`.
    BrakeLimit,
}

impl FallbackReason {
    /// Human-readable explanation.
    pub fn describe(&self) -> &'static str {
        match self {
            FallbackReason::StraightPath => "the path has no lateral demand to balance",
            FallbackReason::NoImprovement => {
                "no two-phase split lowered the peak acceleration of the constant plan"
            }
            FallbackReason::BrakeLimit => {
                "every two-phase split would brake harder than the vehicle's maximum deceleration"
            }
        }
    }
}

/// Details of the friction-aware profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionAwareDetails {
    /// Time of the constant plan's peak lateral acceleration, s.
    pub critical_time: f64,
    /// Where that peak is on the constant plan, m.
    pub critical_point: Point,
    /// Distance along the waypoint chain to the split, m (d₁).
    pub critical_distance: f64,
    /// Path curvature at the critical point, 1/m (unsigned).
    pub critical_curvature: f64,
    /// Transition speed at the split, m/s (of the returned plan when split or refined, of the
    /// paper's balance otherwise).
    pub transition_speed: f64,
    /// First-phase acceleration, m/s² (negative).
    pub first_acceleration: f64,
    /// Second-phase acceleration, m/s² (negative).
    pub second_acceleration: f64,
    /// Peak |a| of the constant plan, m/s².
    pub constant_peak_acceleration: f64,
    /// Peak |a| of the paper's balanced split, m/s² (None when it could not be formed).
    pub balanced_peak_acceleration: Option<f64>,
    /// What was returned.
    pub outcome: FrictionAwareOutcome,
}

/// A planned stop.
#[derive(Debug, Clone, PartialEq)]
pub struct StopPlan {
    /// The stopping trajectory (t = 0 at the trigger).
    pub trajectory: Trajectory,
    /// Profile requested.
    pub profile: Profile,
    /// Speed at the trigger, m/s.
    pub speed: f64,
    /// Heading at the trigger, rad.
    pub heading: f64,
    /// The braking profile the knot times come from.
    pub speed_profile: SpeedProfile,
    /// Eq. (11) acceleration of the constant plan, m/s².
    pub constant_acceleration: f64,
    /// Peaks and friction utilisation of the returned trajectory.
    pub friction: FrictionReport,
    /// Details of the friction-aware profile (None for the other profiles).
    pub friction_aware: Option<FrictionAwareDetails>,
    /// Details of the optimal profile (None for the other profiles).
    pub optimal: Option<OptimalDetails>,
    /// Road-wheel steering the trajectory demands.
    pub steering: SteeringDemand,
    /// Feasible, marginal or infeasible ([`super::verdict`]), at the interval's minimum μ.
    pub verdict: Verdict,
    /// The friction interval the plan holds over (`friction` is at its minimum).
    pub friction_interval: FrictionInterval,
    /// The margin the verdict was judged against.
    pub margin: f64,
}

impl StopPlan {
    /// The lowest road μ at which this plan's worse axle stays within the verdict's margin
    /// (eq. 20 scales as 1/μ; exact for the constant and friction-aware plans, whose
    /// trajectories do not depend on μ, and for the optimal plan at the μ it was made for).
    pub fn feasible_down_to(&self) -> f64 {
        lowest_mu_within(
            self.friction.worse_axle_loaded(),
            self.friction.mu,
            self.margin,
        )
    }

    /// The verdict in words: the verdict's name, "at μ_min" when the road is an interval, and
    /// where it is not feasible the worse axle's demand and the lowest μ that would carry it.
    pub fn verdict_statement(&self) -> String {
        let interval = &self.friction_interval;
        let at = if interval.is_exact() {
            format!("at μ {}", interval.minimum())
        } else {
            format!(
                "at μ_min {} (μ in [{}, {}])",
                interval.minimum(),
                interval.minimum(),
                interval.nominal()
            )
        };
        let name = self.verdict.name();
        let peak = self.friction.worse_axle_loaded();
        match self.verdict {
            Verdict::Feasible => format!(
                "{name} {at}: the worse axle uses {peak:.3} of its circle (margin {})",
                self.margin
            ),
            Verdict::Marginal | Verdict::Infeasible => format!(
                "{name} {at}: the worse axle uses {peak:.3} of its circle (margin {}); \
                 feasible on roads of μ ≥ {:.3}{}",
                self.margin,
                self.feasible_down_to(),
                if self.verdict == Verdict::Infeasible && peak <= 1.0 {
                    " (the steering's angle or rate is beyond the actuator's on any road)"
                } else {
                    ""
                }
            ),
        }
    }

    /// True if the plan asks for more than μ g somewhere (it is still returned: an e-stop must
    /// do something, and the caller decides whether to brake harder instead).
    pub fn exceeds_friction(&self) -> bool {
        self.friction.exceeds_friction()
    }

    /// True if a phase of the braking profile needs more deceleration than `vehicle` can be
    /// commanded to give ([`Vehicle::max_deceleration`]): the path is too short for the speed
    /// and the vehicle will overrun the plan.
    pub fn exceeds_brake_limit(&self, vehicle: &Vehicle) -> bool {
        let limit = vehicle.max_deceleration() * (1.0 + 1e-9);
        self.speed_profile
            .phases()
            .iter()
            .any(|p| -p.acceleration > limit)
    }
}

/// Fraction of the path length kept on each side of a split: a phase shorter than this cannot
/// change the demand at the critical point and only adds a jerk spike.
const MIN_PHASE_FRACTION: f64 = 0.02;
/// Golden-section iterations of the transition-speed search: 12 narrow the range to 0.3 % of
/// itself (a few hundredths of a m/s), below what the tyres can tell apart.
const REFINE_ITERATIONS: usize = 12;
/// Lowest transition speed searched, as a fraction of the paper's balanced one.
const REFINE_LOW: f64 = 0.5;
/// The transition-speed search runs when the balanced split asks more than this share of the
/// more loaded axle's friction circle (or breaks the peak-|a| invariant): below it the margin
/// is ample and the search would cost a dozen plans for nothing.
const REFINE_ABOVE: f64 = 0.7;
/// Samples per segment when screening candidate plans (their peaks are broad; the plan
/// returned gets the full [`FrictionReport`]).
const SCREEN_SAMPLES: usize = 8;

/// Longest stop planned, s (11.6 days: nothing real comes near it).
pub const MAX_STOP_DURATION: f64 = 1e6;

/// Plans a stop along `waypoints` from `speed` (section 3.2 and 4.2).
///
/// A path too short for the speed is planned and flagged, not rejected: the plan's
/// [`StopPlan::exceeds_friction`] says the road cannot give the deceleration it needs.
///
/// Every plan carries its steering demand and its [`Verdict`]: the optimal plan is flagged too
/// when the actuator limits could not be met.
pub fn plan_stop(waypoints: &Waypoints, speed: f64, options: &StopOptions) -> Result<StopPlan> {
    let margin = check_margin(options.margin)?;
    let mut plan = plan_profile(waypoints, speed, options)?;
    plan.margin = margin;
    // Judged at the bottom of the friction interval (the plan itself is the nominal road's:
    // see `plan_profile`).
    let interval = plan.friction_interval;
    if !interval.is_exact() {
        plan.friction = FrictionReport::of(&plan.trajectory, &options.vehicle, interval.minimum())?;
    }
    plan.steering = SteeringDemand::of(&plan.trajectory, &options.vehicle);
    plan.verdict = Verdict::of(
        plan.friction.worse_axle_loaded(),
        &plan.steering,
        &options.vehicle,
        margin,
    );
    if plan.optimal.is_some_and(|d| !d.actuator_limits_met) {
        plan.verdict = Verdict::Infeasible;
    }
    Ok(plan)
}

fn plan_profile(waypoints: &Waypoints, speed: f64, options: &StopOptions) -> Result<StopPlan> {
    options.vehicle.validate()?;
    // The shape of the plan is the nominal road's. Each profile's plan asks the least of the
    // circles it can, and eq. (20) scales every demand by 1/μ, so the shape that holds best
    // at μ_min is the nominal one (the friction-aware transition-speed search, which runs
    // only above a utilisation, is the exception: run at μ 0.5 it lowered the worse axle's
    // peak by 1 % and its stops failed three times as often in the realistic campaign, 25
    // against 8 of 1000 at 13.4 m/s on a road at 0.5). `plan_stop` judges it at μ_min.
    let friction_interval = FrictionInterval::of(options.mu, options.mu_nominal)?;
    let mu = friction_interval.nominal();
    let heading = match options.heading {
        Some(h) => finite(Domain::Planning, "heading", h)?,
        None => waypoints.initial_heading(),
    };
    let start_acceleration = finite(Domain::Planning, "acceleration", options.start_acceleration)?;
    if start_acceleration.abs() > MAX_ACCELERATION {
        return Err(Error::invalid(
            Domain::Planning,
            "acceleration",
            format!("|{start_acceleration}| m/s² is above {MAX_ACCELERATION}"),
        ));
    }
    let length = waypoints.length();
    let constant = SpeedProfile::constant_stop(speed, length)?;
    // Eq. (11)'s stop lasts 2 L / v. A speed so low that it outlasts any drive is a units
    // error; named here, not later as an internal knot time out of range.
    let duration = 2.0 * length / speed;
    if duration > MAX_STOP_DURATION {
        return Err(Error::invalid(
            Domain::Planning,
            "speed",
            format!(
                "{speed:e} m/s is too low for a {length:.3} m path: the stop would take {duration:.3e} s \
                 (at most {MAX_STOP_DURATION:e} s)"
            ),
        ));
    }
    let constant_acceleration = constant.phases().first().map_or(0.0, |p| p.acceleration);
    let solve = |profile: &SpeedProfile, start_acceleration: f64| -> Result<Trajectory> {
        let boundary = BoundaryConditions::stop(speed, heading, start_acceleration);
        min_jerk_with(
            waypoints,
            &profile.arrival_times(waypoints)?,
            &boundary,
            options.solver,
        )
    };
    let trajectory = solve(&constant, start_acceleration)?;
    let friction = FrictionReport::of(&trajectory, &options.vehicle, mu)?;
    let plan = StopPlan {
        trajectory,
        profile: options.profile,
        speed,
        heading,
        speed_profile: constant,
        constant_acceleration,
        friction,
        friction_aware: None,
        optimal: None,
        steering: SteeringDemand::default(),
        verdict: Verdict::Feasible,
        friction_interval,
        margin: DEFAULT_MARGIN,
    };
    match options.profile {
        Profile::Constant => Ok(plan),
        Profile::FrictionAware => friction_aware(plan, waypoints, &options.vehicle, &solve),
        Profile::Optimal => {
            let optimal = super::optimal::plan(
                waypoints,
                &plan.trajectory,
                speed,
                heading,
                mu,
                &options.vehicle,
                &options.optimal,
            )?;
            let friction = FrictionReport::of(&optimal.trajectory, &options.vehicle, mu)?;
            Ok(StopPlan {
                trajectory: optimal.trajectory,
                speed_profile: optimal.speed_profile,
                friction,
                optimal: Some(optimal.details),
                ..plan
            })
        }
    }
}

/// A candidate two-phase plan.
struct Candidate {
    trajectory: Trajectory,
    profile: SpeedProfile,
    /// Peak |a|, m/s².
    peak: f64,
    /// Peak utilisation of the more loaded axle, with load transfer.
    axle_peak: f64,
    transition_speed: f64,
}

impl Candidate {
    /// What the search minimises: the worse axle's peak utilisation, among plans whose peak
    /// |a| does not exceed the constant plan's (the invariant of the friction-aware profile).
    fn objective(&self, constant_peak: f64) -> f64 {
        if self.peak <= constant_peak {
            self.axle_peak
        } else {
            f64::INFINITY
        }
    }
}

fn friction_aware(
    constant: StopPlan,
    waypoints: &Waypoints,
    vehicle: &Vehicle,
    solve: &dyn Fn(&SpeedProfile, f64) -> Result<Trajectory>,
) -> Result<StopPlan> {
    let v0 = constant.speed;
    let mu = constant.friction.mu;
    let length = waypoints.length();
    let constant_peak = constant.friction.peak_acceleration;
    let critical_time = constant.friction.peak_lateral_time;
    let at_peak = constant.trajectory.state(critical_time);
    let curvature = at_peak.curvature().abs();
    let critical_distance = constant.speed_profile.distance_at_time(critical_time)?;
    let mut details = FrictionAwareDetails {
        critical_time,
        critical_point: at_peak.position,
        critical_distance,
        critical_curvature: curvature,
        transition_speed: constant.speed_profile.speed_at(critical_distance)?,
        first_acceleration: constant.constant_acceleration,
        second_acceleration: constant.constant_acceleration,
        constant_peak_acceleration: constant_peak,
        balanced_peak_acceleration: None,
        outcome: FrictionAwareOutcome::ConstantFallback(FallbackReason::StraightPath),
    };
    let fallback = |details: FrictionAwareDetails| StopPlan {
        friction_aware: Some(details),
        ..constant.clone()
    };
    // A lateral acceleration below a thousandth of g is a straight path for this purpose.
    if constant.friction.peak_lateral_acceleration < 1e-3 * crate::GRAVITY {
        return Ok(fallback(details));
    }
    let d1 = critical_distance.clamp(
        MIN_PHASE_FRACTION * length,
        (1.0 - MIN_PHASE_FRACTION) * length,
    );
    let d2 = length - d1;
    details.critical_distance = d1;
    let two_phase = |v_c: f64| -> Result<Candidate> {
        let u = v_c * v_c;
        let first = (u - v0 * v0) / (2.0 * d1);
        let profile = SpeedProfile::new(
            v0,
            vec![
                BrakingPhase {
                    end_distance: d1,
                    acceleration: first,
                },
                BrakingPhase {
                    end_distance: length,
                    acceleration: -u / (2.0 * d2),
                },
            ],
        )?;
        // Eq. (14) assumes the first phase's deceleration from the trigger on; starting the
        // trajectory at it (rather than at the current acceleration) keeps the minimum-jerk
        // fit from overshooting it in the first metres to catch up with the knot times.
        let trajectory = solve(&profile, first)?;
        let [(_, peak), (_, front), (_, rear)] = trajectory.peaks_sampled(SCREEN_SAMPLES, |s| {
            let (longitudinal, lateral) = (s.tangential_acceleration(), s.lateral_acceleration());
            let axle = loaded_axle_utilization(vehicle, longitudinal, lateral, mu);
            [s.acceleration_magnitude(), axle.front, axle.rear]
        });
        Ok(Candidate {
            trajectory,
            profile,
            peak,
            axle_peak: front.max(rear),
            transition_speed: v_c,
        })
    };
    // Transition speeds whose phases the brakes can deliver: the first phase may not brake
    // harder than `max_deceleration` (v_c ≥ √(v₀² − 2 a_max d₁)), nor the second
    // (v_c ≤ √(2 a_max d₂)).
    let a_max = vehicle.max_deceleration();
    let lowest = (v0 * v0 - 2.0 * a_max * d1).max(0.0).sqrt() * (1.0 + 1e-9);
    let highest = (2.0 * a_max * d2).sqrt().min(v0) * (1.0 - 1e-9);
    if lowest >= highest {
        details.outcome = FrictionAwareOutcome::ConstantFallback(FallbackReason::BrakeLimit);
        return Ok(fallback(details));
    }
    // The paper's balance |a₁| = √(a₂² + a_y²) with a_y = v_c² κ, in closed form, within what
    // the brakes can do.
    let c = (1.0 / (4.0 * d2 * d2) + curvature * curvature).sqrt();
    let balanced_speed = (v0 * v0 / (1.0 + 2.0 * d1 * c))
        .sqrt()
        .clamp(lowest, highest);
    let balanced = two_phase(balanced_speed)?;
    details.balanced_peak_acceleration = Some(balanced.peak);
    let balanced_phases = phase_accelerations(&balanced.profile);
    // The balance is exact only for the idealised profile; the trajectory smooths it and the
    // axles share the force unevenly. Search the transition speed for the plan that asks least
    // of the more loaded axle: below the balance point the first phase brakes harder, above it
    // more gently (up to not braking harder than eq. (11) at all).
    // The search costs a dozen plans, so it runs only where the margin matters.
    let refined = if balanced.objective(constant_peak) > REFINE_ABOVE {
        refine(
            &two_phase,
            (REFINE_LOW * balanced_speed).max(lowest),
            highest,
            constant_peak,
        )
    } else {
        None
    };
    let best = [
        (Some(balanced), FrictionAwareOutcome::Split),
        (refined, FrictionAwareOutcome::Refined),
    ]
    .into_iter()
    .filter_map(|(c, outcome)| c.map(|c| (c, outcome)))
    .filter(|(c, _)| c.objective(constant_peak).is_finite())
    .min_by(|(x, _), (y, _)| {
        x.objective(constant_peak)
            .total_cmp(&y.objective(constant_peak))
    });
    match best {
        Some((candidate, outcome)) => {
            details.transition_speed = candidate.transition_speed;
            (details.first_acceleration, details.second_acceleration) =
                phase_accelerations(&candidate.profile);
            details.outcome = outcome;
            let friction = FrictionReport::of(&candidate.trajectory, vehicle, mu)?;
            Ok(StopPlan {
                trajectory: candidate.trajectory,
                speed_profile: candidate.profile,
                friction,
                friction_aware: Some(details),
                ..constant
            })
        }
        None => {
            details.transition_speed = balanced_speed;
            details.outcome = FrictionAwareOutcome::ConstantFallback(FallbackReason::NoImprovement);
            (details.first_acceleration, details.second_acceleration) = balanced_phases;
            Ok(fallback(details))
        }
    }
}

/// Accelerations of the first and last phase of a profile.
fn phase_accelerations(profile: &SpeedProfile) -> (f64, f64) {
    let phases = profile.phases();
    (
        phases.first().map_or(0.0, |p| p.acceleration),
        phases.last().map_or(0.0, |p| p.acceleration),
    )
}

/// Golden-section search over [lo, hi] of the transition speed minimising the candidates'
/// objective. Candidates that fail to plan count as infinitely bad; None if none planned.
fn refine(
    two_phase: &dyn Fn(f64) -> Result<Candidate>,
    lo: f64,
    hi: f64,
    constant_peak: f64,
) -> Option<Candidate> {
    const INV_PHI: f64 = 0.618_033_988_749_894_8;
    let eval = |v: f64| two_phase(v).ok();
    let score = |c: &Option<Candidate>| {
        c.as_ref()
            .map_or(f64::INFINITY, |c| c.objective(constant_peak))
    };
    let (mut lo, mut hi) = (lo, hi);
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let mut c1 = eval(x1);
    let mut c2 = eval(x2);
    for _ in 0..REFINE_ITERATIONS {
        if score(&c1) < score(&c2) {
            hi = x2;
            x2 = x1;
            c2 = c1;
            x1 = hi - INV_PHI * (hi - lo);
            c1 = eval(x1);
        } else {
            lo = x1;
            x1 = x2;
            c1 = c2;
            x2 = lo + INV_PHI * (hi - lo);
            c2 = eval(x2);
        }
    }
    if score(&c1) <= score(&c2) { c1 } else { c2 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::cubic_spline;

    /// The paper's 4 m single lane change (waypoints every 5 m from 0 to 70 m).
    pub(crate) fn lane_change() -> Waypoints {
        crate::scenario::lane_change(crate::scenario::LANE_CHANGE_WAYPOINTS).unwrap()
    }

    fn plan(speed: f64, profile: Profile) -> StopPlan {
        let options = StopOptions {
            profile,
            ..StopOptions::default()
        };
        plan_stop(&lane_change(), speed, &options).unwrap()
    }

    #[test]
    fn canonical_lane_change_behaves_as_the_paper_says() {
        for speed in [13.4, 15.0, 20.0] {
            let c = plan(speed, Profile::Constant);
            let f = plan(speed, Profile::FrictionAware);
            let d = f.friction_aware.unwrap();
            println!(
                "{speed:5.1} m/s  constant: lat {:.3} |a| {:.3} u {:.3}  friction-aware ({}): lat {:.3} |a| {:.3} u {:.3}  v_c {:.2} a1 {:.2} a2 {:.2}",
                c.friction.peak_lateral_acceleration,
                c.friction.peak_acceleration,
                c.friction.peak_utilization,
                d.outcome.name(),
                f.friction.peak_lateral_acceleration,
                f.friction.peak_acceleration,
                f.friction.peak_utilization,
                d.transition_speed,
                d.first_acceleration,
                d.second_acceleration,
            );
            assert!(f.friction.peak_acceleration <= c.friction.peak_acceleration);
            let cubic = cubic_spline(&lane_change(), c.trajectory.knot_times()).unwrap();
            let (_, cubic_lat) = cubic.peak(|s| s.lateral_acceleration().abs());
            println!("        cubic spline peak lateral {cubic_lat:.3}");
            assert!(c.friction.peak_lateral_acceleration < cubic_lat);
        }
        assert!(!plan(15.0, Profile::Constant).exceeds_friction());
        assert!(!plan(15.0, Profile::FrictionAware).exceeds_friction());
        assert!(plan(20.0, Profile::Constant).exceeds_friction());
        // At 20 m/s the friction-aware plan keeps ‖a‖ below μg (0.96) but its rear axle,
        // unloaded by the braking, is beyond its circle (1.10 with brake efficiency 0.85).
        let f = plan(20.0, Profile::FrictionAware);
        assert!(f.friction.peak_utilization < 1.0 && f.friction.worse_axle_loaded() > 1.0);
        assert!(f.exceeds_friction());
    }

    #[test]
    fn balanced_split_satisfies_the_balance_condition() {
        // At 15 m/s the brakes can give the balance; the split is the paper's closed form.
        let v0 = 15.0;
        let f = plan(v0, Profile::FrictionAware);
        let d = f.friction_aware.unwrap();
        assert_eq!(d.outcome, FrictionAwareOutcome::Split);
        let u = d.transition_speed.powi(2);
        let (d1, d2) = (
            d.critical_distance,
            lane_change().length() - d.critical_distance,
        );
        assert!((d.first_acceleration - (u - v0 * v0) / (2.0 * d1)).abs() < 1e-12);
        assert!((d.second_acceleration + u / (2.0 * d2)).abs() < 1e-12);
        let lateral = u * d.critical_curvature;
        let balance = d.second_acceleration.hypot(lateral);
        assert!((d.first_acceleration.abs() - balance).abs() < 1e-9 * balance);
    }

    #[test]
    fn no_phase_brakes_harder_than_the_brakes_can() {
        // At 20 m/s the balance would need 6.1 m/s² before the turn; the MKZ's brake torque
        // limit gives 5.2, and the plan brakes at exactly that.
        let vehicle = Vehicle::mkz();
        let f = plan(20.0, Profile::FrictionAware);
        let d = f.friction_aware.unwrap();
        assert!((d.first_acceleration + vehicle.max_deceleration()).abs() < 1e-6);
        assert!(!f.exceeds_brake_limit(&vehicle));
        // A path far too short for the speed is planned and flagged.
        let short = Waypoints::from_xy(&[[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]).unwrap();
        let p = plan_stop(&short, 20.0, &StopOptions::default()).unwrap();
        assert!(p.exceeds_brake_limit(&vehicle) && p.exceeds_friction());
        // Any vehicle: the friction-aware phases stay within its brakes (2000 N·m at η = 1
        // still stops within the lane change).
        for torque in [2000.0, 3250.0, 6000.0] {
            let v = Vehicle {
                max_brake_torque: torque,
                ..Vehicle::paper()
            };
            let options = StopOptions {
                profile: Profile::FrictionAware,
                vehicle: v,
                ..StopOptions::default()
            };
            let p = plan_stop(&lane_change(), 20.0, &options).unwrap();
            assert!(!p.exceeds_brake_limit(&v), "torque {torque}");
        }
    }
}
