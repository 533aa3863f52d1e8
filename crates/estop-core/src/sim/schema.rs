//! What a simulation reports, defined once: the trace columns, the per-trial fields of a
//! campaign and the status codes, each with its unit. The Python bindings export these tables
//! and `estop` builds its result attributes, CSV headers and files from them.

use super::closed_loop::{Sample, StopKind};
use super::monte_carlo::TrialResult;
use super::plant::{PlantState, TireForces};
use crate::control::Status;

/// One column of a trace: its name, SI unit ("1" for a ratio, "" for a code) and how to read
/// it from a [`Sample`].
#[derive(Debug, Clone, Copy)]
pub struct Column {
    /// Name (a Python identifier).
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// The value at one sample.
    pub read: fn(&Sample) -> f64,
}

const fn column(name: &'static str, unit: &'static str, read: fn(&Sample) -> f64) -> Column {
    Column { name, unit, read }
}

/// The trace columns, in order (see `Sample` for what is sampled when).
pub const TRACE_COLUMNS: [Column; 42] = [
    column("t", "s", |s| s.time),
    column("x", "m", |s| s.state.position.x),
    column("y", "m", |s| s.state.position.y),
    column("heading", "rad", |s| s.state.heading),
    column("vx", "m/s", |s| s.state.vx),
    column("vy", "m/s", |s| s.state.vy),
    column("yaw_rate", "rad/s", |s| s.state.yaw_rate),
    column("steering", "rad", |s| s.state.steering_angle),
    column("steering_rate", "rad/s", |s| s.state.steering_rate),
    column("wheel_torque", "N·m", |s| s.state.wheel_torque),
    column("lateral_error", "m", |s| s.lateral_error),
    column("heading_error", "rad", |s| s.heading_error),
    column("reference_time", "s", |s| s.command.tracking.reference_time),
    column("reference_x", "m", |s| {
        s.command.tracking.reference_position.x
    }),
    column("reference_y", "m", |s| {
        s.command.tracking.reference_position.y
    }),
    column("reference_heading", "rad", |s| {
        s.command.tracking.reference_heading
    }),
    column("reference_curvature", "1/m", |s| {
        s.command.tracking.reference_curvature
    }),
    column("reference_speed", "m/s", |s| {
        s.command.tracking.reference_speed
    }),
    column("e1", "m", |s| s.command.tracking.e1),
    column("e1_rate", "m/s", |s| s.command.tracking.e1_rate),
    column("e2", "rad", |s| s.command.tracking.e2),
    column("e2_rate", "rad/s", |s| s.command.tracking.e2_rate),
    column("feedforward", "rad", |s| s.command.tracking.feedforward),
    column("lateral_velocity_estimate", "m/s", |s| {
        s.command.tracking.lateral_velocity
    }),
    column("steering_command", "rad", |s| s.command.steering_angle),
    column("steering_wheel_angle", "rad", |s| {
        s.command.steering_wheel_angle
    }),
    column("wheel_torque_command", "N·m", |s| s.command.wheel_torque),
    column("brake_torque", "N·m", |s| s.command.brake_torque),
    column("status", "", |s| f64::from(status_code(&s.command.status))),
    column("front_fx", "N", |s| s.forces.front.fx),
    column("front_fy", "N", |s| s.forces.front.fy),
    column("front_fz", "N", |s| s.forces.front.fz),
    column("front_utilization", "1", |s| s.forces.front.utilization),
    column("front_slip_angle", "rad", |s| s.forces.front.slip_angle),
    column("rear_fx", "N", |s| s.forces.rear.fx),
    column("rear_fy", "N", |s| s.forces.rear.fy),
    column("rear_fz", "N", |s| s.forces.rear.fz),
    column("rear_utilization", "1", |s| s.forces.rear.utilization),
    column("rear_slip_angle", "rad", |s| s.forces.rear.slip_angle),
    // The online friction interval; NaN where the evidence does not tell.
    column("mu_lower", "1", |s| s.friction.lower),
    column("mu_upper", "1", |s| s.friction.upper.unwrap_or(f64::NAN)),
    column("mu_estimate", "1", |s| {
        s.friction.estimate.unwrap_or(f64::NAN)
    }),
];

/// One column of a stepped plant's record (`estop.Plant.run`): the state after a step and the
/// tyre forces there.
#[derive(Debug, Clone, Copy)]
pub struct PlantColumn {
    /// Name (a Python identifier).
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// The value after one step.
    pub read: fn(&PlantState, &TireForces) -> f64,
}

const fn plant(
    name: &'static str,
    unit: &'static str,
    read: fn(&PlantState, &TireForces) -> f64,
) -> PlantColumn {
    PlantColumn { name, unit, read }
}

/// The columns of a stepped plant's record, in order.
pub const PLANT_COLUMNS: [PlantColumn; 18] = [
    plant("t", "s", |s, _| s.time),
    plant("x", "m", |s, _| s.position.x),
    plant("y", "m", |s, _| s.position.y),
    plant("heading", "rad", |s, _| s.heading),
    plant("vx", "m/s", |s, _| s.vx),
    plant("vy", "m/s", |s, _| s.vy),
    plant("yaw_rate", "rad/s", |s, _| s.yaw_rate),
    plant("steering_angle", "rad", |s, _| s.steering_angle),
    plant("wheel_torque", "N·m", |s, _| s.wheel_torque),
    plant("stopped", "", |s, _| if s.stopped { 1.0 } else { 0.0 }),
    plant("front_fx", "N", |_, f| f.front.fx),
    plant("front_fy", "N", |_, f| f.front.fy),
    plant("front_fz", "N", |_, f| f.front.fz),
    plant("front_utilization", "1", |_, f| f.front.utilization),
    plant("rear_fx", "N", |_, f| f.rear.fx),
    plant("rear_fy", "N", |_, f| f.rear.fy),
    plant("rear_fz", "N", |_, f| f.rear.fz),
    plant("rear_utilization", "1", |_, f| f.rear.utilization),
];

/// The controller statuses in the order of their codes (the `status` column).
pub const STATUS_NAMES: [&str; 7] = [
    "tracking",
    "standstill",
    "large_deviation",
    "estimator_fault",
    "fallback",
    "tracking_lost",
    "solver_fallback",
];

/// The code of `status` in [`STATUS_NAMES`].
pub fn status_code(status: &Status) -> u8 {
    match status {
        Status::Tracking => 0,
        Status::Standstill => 1,
        Status::LargeDeviation => 2,
        Status::EstimatorFault => 3,
        Status::Fallback(_) => 4,
        Status::TrackingLost(_) => 5,
        Status::SolverFallback(_) => 6,
    }
}

/// A per-trial value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A real number.
    Real(f64),
    /// A count or an index.
    Count(u64),
    /// A flag.
    Flag(bool),
}

/// The type of a per-trial field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// [`Value::Real`].
    Real,
    /// [`Value::Count`].
    Count,
    /// [`Value::Flag`].
    Flag,
}

impl Kind {
    /// The name of the array's type: "float", "uint" or "bool".
    pub fn name(self) -> &'static str {
        match self {
            Kind::Real => "float",
            Kind::Count => "uint",
            Kind::Flag => "bool",
        }
    }
}

/// One per-trial field of a campaign: its name, unit, type and how to read it from a
/// [`TrialResult`].
#[derive(Debug, Clone, Copy)]
pub struct TrialField {
    /// Type of its values.
    pub kind: Kind,
    /// Name (a Python identifier).
    pub name: &'static str,
    /// Unit ("1" for a ratio, "" for an index, a count or a flag).
    pub unit: &'static str,
    /// What it says.
    pub description: &'static str,
    /// The value of one trial.
    pub read: fn(&TrialResult) -> Value,
}

const fn field(
    kind: Kind,
    name: &'static str,
    unit: &'static str,
    description: &'static str,
    read: fn(&TrialResult) -> Value,
) -> TrialField {
    TrialField {
        kind,
        name,
        unit,
        description,
        read,
    }
}

/// The per-trial fields of a campaign, in order: the trial, its summary (every control step),
/// then what it drew.
pub const TRIAL_FIELDS: [TrialField; 45] = [
    field(Kind::Count, "trial", "", "trial index", |r| {
        Value::Count(r.trial)
    }),
    field(
        Kind::Real,
        "max_lateral_error",
        "m",
        "peak |true e1|",
        |r| Value::Real(r.summary.max_lateral_error),
    ),
    field(
        Kind::Real,
        "max_heading_error",
        "rad",
        "peak |true e2|",
        |r| Value::Real(r.summary.max_heading_error),
    ),
    field(
        Kind::Real,
        "max_front_utilization",
        "1",
        "peak front eq. (20)",
        |r| Value::Real(r.summary.max_front_utilization),
    ),
    field(
        Kind::Real,
        "max_rear_utilization",
        "1",
        "peak rear eq. (20)",
        |r| Value::Real(r.summary.max_rear_utilization),
    ),
    field(
        Kind::Real,
        "max_utilization",
        "1",
        "peak eq. (20) of the worse axle",
        |r| Value::Real(r.summary.max_utilization()),
    ),
    field(
        Kind::Real,
        "max_steering_angle",
        "rad",
        "peak |commanded road-wheel angle|",
        |r| Value::Real(r.summary.max_steering_angle),
    ),
    field(
        Kind::Real,
        "stop_error",
        "m",
        "distance of the stop from the path end",
        |r| Value::Real(r.summary.stop_error),
    ),
    field(
        Kind::Real,
        "stop_time",
        "s",
        "time at rest (or the timeout)",
        |r| Value::Real(r.summary.stop_time),
    ),
    field(Kind::Real, "stop_x", "m", "stop position x", |r| {
        Value::Real(r.summary.stop_position.x)
    }),
    field(Kind::Real, "stop_y", "m", "stop position y", |r| {
        Value::Real(r.summary.stop_position.y)
    }),
    field(
        Kind::Real,
        "time_off_path",
        "s",
        "time with |true e1| above the path tolerance",
        |r| Value::Real(r.summary.time_off_path),
    ),
    field(
        Kind::Flag,
        "failed",
        "",
        "left the path, reached a friction circle or timed out",
        |r| Value::Flag(r.failed),
    ),
    field(Kind::Flag, "violated", "", "a utilisation above 1", |r| {
        Value::Flag(r.summary.violated)
    }),
    field(
        Kind::Flag,
        "timed_out",
        "",
        "still moving at the timeout",
        |r| Value::Flag(r.summary.timed_out),
    ),
    field(Kind::Count, "fallbacks", "", "fallback commands", |r| {
        Value::Count(r.summary.fallbacks as u64)
    }),
    field(
        Kind::Real,
        "reaction_time",
        "s",
        "fault to the first stop command",
        |r| Value::Real(r.summary.reaction_time),
    ),
    field(
        Kind::Count,
        "replans",
        "",
        "plans followed after the trigger",
        |r| Value::Count(u64::from(r.summary.replans)),
    ),
    field(
        Kind::Flag,
        "fallback_stop",
        "",
        "the straight fallback stop from the trigger",
        |r| Value::Flag(r.summary.stop_kind == StopKind::Fallback),
    ),
    field(
        Kind::Flag,
        "handed_over",
        "",
        "the planned stop handed over to the fallback",
        |r| Value::Flag(r.summary.stop_kind == StopKind::HandedOver),
    ),
    field(Kind::Count, "steps", "", "control steps", |r| {
        Value::Count(r.summary.steps as u64)
    }),
    field(Kind::Real, "a", "m", "CG to front axle", |r| {
        Value::Real(r.plant.vehicle.a)
    }),
    field(Kind::Real, "b", "m", "CG to rear axle", |r| {
        Value::Real(r.plant.vehicle.b)
    }),
    field(Kind::Real, "m", "kg", "mass", |r| {
        Value::Real(r.plant.vehicle.m)
    }),
    field(Kind::Real, "iz", "kg·m²", "yaw inertia", |r| {
        Value::Real(r.plant.vehicle.iz)
    }),
    field(
        Kind::Real,
        "c_af",
        "N/rad",
        "front cornering stiffness",
        |r| Value::Real(r.plant.vehicle.c_af),
    ),
    field(
        Kind::Real,
        "c_ar",
        "N/rad",
        "rear cornering stiffness",
        |r| Value::Real(r.plant.vehicle.c_ar),
    ),
    field(
        Kind::Real,
        "brake_efficiency",
        "1",
        "brake efficiency",
        |r| Value::Real(r.plant.vehicle.brake_efficiency),
    ),
    field(Kind::Real, "mu", "1", "road friction", |r| {
        Value::Real(r.plant.mu)
    }),
    field(Kind::Real, "front_static_load", "N", "m g b / L", |r| {
        Value::Real(r.plant.vehicle.static_axle_loads().0)
    }),
    field(Kind::Real, "rear_static_load", "N", "m g a / L", |r| {
        Value::Real(r.plant.vehicle.static_axle_loads().1)
    }),
    field(
        Kind::Real,
        "steering_time_constant",
        "s",
        "steering lag",
        |r| Value::Real(r.plant.steering.time_constant),
    ),
    field(
        Kind::Real,
        "steering_rate_limit",
        "rad/s",
        "steering rate limit",
        |r| Value::Real(r.plant.steering.rate_limit),
    ),
    field(Kind::Real, "steering_delay", "s", "steering delay", |r| {
        Value::Real(r.plant.steering.delay)
    }),
    field(Kind::Real, "torque_time_constant", "s", "brake lag", |r| {
        Value::Real(r.plant.torque.time_constant)
    }),
    field(Kind::Real, "torque_delay", "s", "brake delay", |r| {
        Value::Real(r.plant.torque.delay)
    }),
    field(Kind::Real, "position_noise", "m", "position σ", |r| {
        Value::Real(r.noise.position)
    }),
    field(Kind::Real, "heading_noise", "rad", "heading σ", |r| {
        Value::Real(r.noise.heading)
    }),
    field(Kind::Real, "yaw_rate_noise", "rad/s", "yaw rate σ", |r| {
        Value::Real(r.noise.yaw_rate)
    }),
    field(Kind::Real, "speed_noise", "m/s", "speed σ", |r| {
        Value::Real(r.noise.speed)
    }),
    field(
        Kind::Real,
        "steering_noise",
        "rad",
        "steering angle σ",
        |r| Value::Real(r.noise.steering_angle),
    ),
    field(Kind::Real, "speed", "m/s", "speed at the trigger", |r| {
        Value::Real(r.speed)
    }),
    field(
        Kind::Real,
        "trigger",
        "m",
        "trigger point along the path",
        |r| Value::Real(r.trigger),
    ),
    field(
        Kind::Count,
        "tire",
        "",
        "tyre model (0 linear, 1 fiala)",
        |r| {
            Value::Count(match r.plant.tire {
                super::tire::TireModel::Linear => 0,
                super::tire::TireModel::Fiala => 1,
            })
        },
    ),
    field(
        Kind::Count,
        "sample_key",
        "",
        "orders the uniform sample of traces",
        |r| Value::Count(r.sample_key),
    ),
];

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn names_are_unique_identifiers() {
        let names: Vec<&str> = TRACE_COLUMNS.iter().map(|c| c.name).collect();
        let fields: Vec<&str> = TRIAL_FIELDS.iter().map(|f| f.name).collect();
        let plant: Vec<&str> = PLANT_COLUMNS.iter().map(|c| c.name).collect();
        for list in [&names, &fields, &plant] {
            let set: HashSet<&&str> = list.iter().collect();
            assert_eq!(set.len(), list.len());
            for n in list.iter() {
                assert!(
                    n.chars()
                        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                );
            }
        }
    }

    #[test]
    fn every_field_reads_its_kind() {
        let r = crate::sim::monte_carlo::tests::result();
        for f in TRIAL_FIELDS {
            let kind = match (f.read)(&r) {
                Value::Real(_) => Kind::Real,
                Value::Count(_) => Kind::Count,
                Value::Flag(_) => Kind::Flag,
            };
            assert_eq!(kind, f.kind, "{}", f.name);
        }
    }

    #[test]
    fn status_codes_index_the_names() {
        use crate::control::{Fault, LossCause, SolveFailure};
        for (status, name) in [
            (Status::Tracking, "tracking"),
            (Status::Standstill, "standstill"),
            (Status::LargeDeviation, "large_deviation"),
            (Status::EstimatorFault, "estimator_fault"),
            (Status::Fallback(Fault::Speed), "fallback"),
            (Status::TrackingLost(LossCause::Deviation), "tracking_lost"),
            (
                Status::SolverFallback(SolveFailure::Numerical),
                "solver_fallback",
            ),
        ] {
            assert_eq!(STATUS_NAMES[usize::from(status_code(&status))], name);
            assert_eq!(status.name(), name);
        }
    }
}
