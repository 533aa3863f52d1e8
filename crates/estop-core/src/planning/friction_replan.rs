//! Replanning a stop for a road slipperier than planned.
//!
//! The online friction estimate ([`crate::estimation::friction`]) bounds the road's μ from
//! above once the tyres have shown their limit. When that bound falls clearly below the μ the
//! stop was planned for ([`FrictionReplan::margin`]), the stop is planned again, from the point
//! of the path's curve closest to the car (as every replan: [`PathCurve`]) along the rest of
//! the path, at the measured speed and the planned acceleration, for a road of that bound (the
//! best road the evidence allows; the estimate's lower bound is the worst). A plan infeasible
//! there is still followed: it is the least demanding stop along the path at that μ, and the
//! alternative, leaving the path, is the fallback straight stop's last resort, which the
//! tracking-loss guard makes when the car cannot follow.

use crate::error::{Domain, Error, Result, non_negative};
use crate::estimation::FrictionEstimate;
use crate::planning::friction::check_mu;
use crate::planning::path_curve::PathCurve;
use crate::planning::stop::{StopOptions, StopPlan, plan_stop};
use crate::planning::waypoints::Point;

const D: Domain = Domain::Planning;

/// When a stop replans for the road (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionReplan {
    /// Whether the stop replans at all.
    pub enabled: bool,
    /// A replan happens when the estimate's upper bound is below (1 − margin) × the planned μ.
    /// Default 0.05.
    pub margin: f64,
    /// Most replans in one stop. Default 3.
    pub max_replans: u32,
    /// No replan below this measured speed, m/s (the stop is nearly over). Default 3.
    pub min_speed: f64,
}

impl Default for FrictionReplan {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl FrictionReplan {
    /// Replanning switched on, with the defaults of the other fields.
    pub const ON: Self = FrictionReplan {
        enabled: true,
        margin: 0.05,
        max_replans: 3,
        min_speed: 3.0,
    };

    /// The default: planned once at the trigger (the paper's stop). Measured on the realistic
    /// campaign (the default law, 500 trials per row, `examples/friction_replan.rs`; the table
    /// in RELIABILITY.md), replanning changed no outcome for the better beyond a few trials
    /// and some for the worse: on μ 0.5-1.0 at 15 m/s 196 → 196 (constant), 19 → 18
    /// (friction-aware), 12 → 16 (optimal); on 0.3-0.5 at 13.4 m/s the optimal profile's
    /// 269 → 313. The tyres show the road's limit during the lane change, too late for a new
    /// speed profile to matter. Until a replan is shown to help, the stop keeps its plan.
    pub const DEFAULT: Self = FrictionReplan {
        enabled: false,
        ..Self::ON
    };

    /// Checks the fields, naming them as `friction_replan_<field>`.
    pub fn validate(&self) -> Result<()> {
        non_negative(D, "friction_replan_margin", self.margin)?;
        if self.margin >= 1.0 {
            return Err(Error::invalid(
                D,
                "friction_replan_margin",
                format!("must be below 1, got {}", self.margin),
            ));
        }
        non_negative(D, "friction_replan_min_speed", self.min_speed)?;
        Ok(())
    }

    /// The μ to plan again for, if `estimate` asks for it of a stop planned for `planned` at
    /// measured `speed` after `replans` replans.
    pub fn replan_mu(
        &self,
        planned: f64,
        estimate: &FrictionEstimate,
        speed: f64,
        replans: u32,
    ) -> Option<f64> {
        if !self.enabled || replans >= self.max_replans || speed.is_nan() || speed < self.min_speed
        {
            return None;
        }
        let upper = estimate.upper?;
        (upper < (1.0 - self.margin) * planned)
            .then(|| check_mu(upper.max(MIN_REPLAN_MU)).ok())
            .flatten()
    }
}

/// The lowest μ a stop is planned for: a bound under it is taken as it (ice is about 0.1).
pub const MIN_REPLAN_MU: f64 = 0.05;

/// The stop planned again along `curve` from the point closest to `position`, at `speed` and
/// `acceleration` (the planned one), for a road of exactly `mu`, its trajectory shifted to
/// start at `now` on the stop's clock.
pub fn replan_for_friction(
    curve: &PathCurve,
    position: &Point,
    speed: f64,
    acceleration: f64,
    options: &StopOptions,
    mu: f64,
    now: f64,
) -> Result<StopPlan> {
    let from = curve.closest(position)?;
    let options = StopOptions {
        heading: Some(from.heading),
        start_acceleration: if acceleration.is_finite() {
            acceleration
        } else {
            0.0
        },
        mu,
        mu_nominal: None,
        ..*options
    };
    let plan = plan_stop(&curve.ahead_of(&from)?, speed.max(0.0), &options)?;
    Ok(StopPlan {
        trajectory: plan.trajectory.shifted(now)?,
        ..plan
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounded(upper: f64) -> FrictionEstimate {
        FrictionEstimate {
            lower: 0.1,
            upper: Some(upper),
            estimate: None,
        }
    }

    #[test]
    fn replans_only_for_a_clearly_lower_bound() {
        let r = FrictionReplan::ON;
        assert_eq!(r.replan_mu(1.0, &bounded(0.5), 10.0, 0), Some(0.5));
        // Within the margin, without an upper bound, too slow, too many, or switched off.
        assert_eq!(r.replan_mu(1.0, &bounded(0.96), 10.0, 0), None);
        assert_eq!(r.replan_mu(1.0, &FrictionEstimate::UNKNOWN, 10.0, 0), None);
        assert_eq!(r.replan_mu(1.0, &bounded(0.5), 2.9, 0), None);
        assert_eq!(r.replan_mu(1.0, &bounded(0.5), f64::NAN, 0), None);
        assert_eq!(r.replan_mu(1.0, &bounded(0.5), 10.0, 3), None);
        assert_eq!(
            FrictionReplan::DEFAULT.replan_mu(1.0, &bounded(0.5), 10.0, 0),
            None
        );
        // A bound near zero plans for the slipperiest road planned for.
        assert_eq!(
            r.replan_mu(1.0, &bounded(0.0), 10.0, 0),
            Some(MIN_REPLAN_MU)
        );
    }

    #[test]
    fn bad_settings_are_named() {
        for (name, r) in [
            (
                "friction_replan_margin",
                FrictionReplan {
                    margin: 1.0,
                    ..FrictionReplan::DEFAULT
                },
            ),
            (
                "friction_replan_margin",
                FrictionReplan {
                    margin: f64::NAN,
                    ..FrictionReplan::DEFAULT
                },
            ),
            (
                "friction_replan_min_speed",
                FrictionReplan {
                    min_speed: -1.0,
                    ..FrictionReplan::DEFAULT
                },
            ),
        ] {
            assert_eq!(r.validate().unwrap_err().argument(), Some(name));
        }
    }

    #[test]
    fn a_replan_starts_on_the_curve_at_the_given_time() {
        let w = crate::scenario::lane_change(crate::scenario::LANE_CHANGE_WAYPOINTS).unwrap();
        let curve = PathCurve::new(&w).unwrap();
        let options = StopOptions::default();
        let plan = replan_for_friction(
            &curve,
            &Point::new(20.0, 0.3),
            10.0,
            -2.0,
            &options,
            0.5,
            1.7,
        )
        .unwrap();
        assert!((plan.trajectory.start_time() - 1.7).abs() < 1e-12);
        let start = plan.trajectory.state(1.7);
        assert!((start.speed() - 10.0).abs() < 1e-6);
        assert!(start.position.y.abs() < 0.2, "{:?}", start.position);
        assert_eq!(plan.friction_interval.minimum(), 0.5);
        // The same plan at μ 1 brakes harder or as hard: the lower μ asks less of the road.
        let dry = replan_for_friction(
            &curve,
            &Point::new(20.0, 0.3),
            10.0,
            -2.0,
            &options,
            1.0,
            1.7,
        )
        .unwrap();
        assert!(plan.trajectory.end_time() >= dry.trajectory.end_time());
    }
}
