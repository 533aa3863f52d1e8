//! What the controller did at a step ([`Status`], carried by every [`super::Command`]) and why
//! a measurement was rejected ([`Fault`]). Shared by the controller, its straight stop, the
//! gateway's stop controllers, the simulator's trace and the bindings.

use super::mpc::SolveFailure;
use super::tracking_loss::LossCause;

/// What the controller did this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Status {
    /// Normal path tracking.
    #[default]
    Tracking,
    /// At rest at the end of the stop, holding the brake.
    Standstill,
    /// Tracking, but the lateral error exceeds `max_lateral_error`.
    LargeDeviation,
    /// Tracking with the raw yaw and yaw rate and v_y = 0: the filter refused the step.
    EstimatorFault,
    /// The measurement or time was rejected: steering held, braking at the fallback
    /// deceleration.
    Fallback(Fault),
    /// Tracking was lost (see [`super::tracking_loss`]): braking straight to standstill for
    /// the rest of the stop, the steering held within the friction circle.
    TrackingLost(LossCause),
    /// The model-predictive law's solve failed (or did not converge in its bound): this
    /// step's command is the fallback law's ([`super::mpc::MpcSettings::fallback`]).
    SolverFallback(SolveFailure),
}

impl Status {
    /// True for [`Status::Fallback`].
    pub fn is_fallback(&self) -> bool {
        matches!(self, Status::Fallback(_))
    }

    /// True for [`Status::TrackingLost`].
    pub fn is_tracking_lost(&self) -> bool {
        matches!(self, Status::TrackingLost(_))
    }

    /// Short name ("tracking", "standstill", "large_deviation", "estimator_fault",
    /// "fallback", "tracking_lost", "solver_fallback").
    pub fn name(&self) -> &'static str {
        match self {
            Status::Tracking => "tracking",
            Status::Standstill => "standstill",
            Status::LargeDeviation => "large_deviation",
            Status::EstimatorFault => "estimator_fault",
            Status::Fallback(_) => "fallback",
            Status::TrackingLost(_) => "tracking_lost",
            Status::SolverFallback(_) => "solver_fallback",
        }
    }

    /// Why, for the statuses that carry a reason: the rejected field of a fallback
    /// ([`Fault::name`]), the symptom of lost tracking ([`LossCause::name`]) or the failure of
    /// the MPC's solve ([`SolveFailure::name`]).
    pub fn reason(&self) -> Option<&'static str> {
        match self {
            Status::Fallback(f) => Some(f.name()),
            Status::TrackingLost(c) => Some(c.name()),
            Status::SolverFallback(f) => Some(f.name()),
            _ => None,
        }
    }
}

/// Why a step fell back to the safe command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Fault {
    /// `now` is not finite or earlier than the previous step.
    Time,
    /// The position is not finite or absurdly large.
    Position,
    /// The heading is not finite.
    Heading,
    /// The yaw rate is not finite or above `max_yaw_rate`.
    YawRate,
    /// The speed is not finite or outside [−1, 100] m/s.
    Speed,
    /// The measured steering angle is not finite or beyond 1.5 δ_max.
    SteeringAngle,
    /// A computed value was not finite.
    Numerical,
}

impl Fault {
    /// The offending measurement field ("now", "position", …, or "numerical").
    pub fn name(&self) -> &'static str {
        match self {
            Fault::Time => "now",
            Fault::Position => "position",
            Fault::Heading => "heading",
            Fault::YawRate => "yaw_rate",
            Fault::Speed => "speed",
            Fault::SteeringAngle => "steering_angle",
            Fault::Numerical => "numerical",
        }
    }
}
