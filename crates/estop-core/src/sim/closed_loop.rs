//! The closed loop of section 4: an e-stop triggered at t = 0, planned once, tracked by the
//! [`Controller`] on the simulated [`Plant`] through the [`Sensors`] until the vehicle stops.
//!
//! # One run
//!
//! 1. At the trigger (t = 0) the vehicle is at the first waypoint, heading along the plan's
//!    initial heading (the first path segment unless the options say otherwise), at speed v₀,
//!    wheels straight, no lateral motion.
//! 2. The stop is planned once with [`plan_stop`] (constant or friction-aware profile, μ) on the
//!    controller's (nominal) vehicle; the controller gets the nominal [`GainSchedule`].
//! 3. Every control period Δt = 1 / `control_rate` (500 Hz by default, the paper's effective
//!    loop rate), at t_k = k Δt: the sensors measure the plant, the controller maps the
//!    measurement to a [`Command`], and the plant integrates over [t_k, t_k + Δt] with that
//!    command held (sub-stepped by the plant itself, see [`super::plant`]).
//! 4. The run ends when the plant reports `stopped` (v_x reached 0; its [`Plant::stop_time`] is
//!    the stop time). A plant still moving `timeout` seconds after the plan's end time ends the
//!    run as a flagged failure ([`Summary::timed_out`]).
//!
//! A recorded [`Sample`] at t_k holds the plant's state at t_k (before the step), the tyre forces
//! at that instant (with the actuators' outputs at t_k: for ideal actuators the command of the
//! previous period), and the command the controller computed from the measurement taken at t_k.
//! One last sample is the plant at rest (or at the timeout).
//!
//! # Errors reported
//!
//! [`Summary::max_lateral_error`] and the sampled lateral errors are the *true* lateral error:
//! the distance of the true centre of gravity from the controller's reference point along the
//! path normal (e₁ of eq. 5 with the true position). With exact position measurements, the
//! default, this equals the controller's own e₁; with position noise the controller's e₁ (in
//! [`crate::control::Tracking`]) contains that noise, the true error does not. The heading error
//! is ψ − ψ_des of the true heading, wrapped to (−π, π].
//!
//! # Cost
//!
//! A run allocates once (the controller's copy of the trajectory and, if recording, the trace
//! buffer pre-sized for the plan's duration plus a margin); the per-step work is allocation-free
//! and the summary is accumulated on the fly.

use super::parameters::PlantParameters;
use super::plant::{Plant, PlantInput, PlantState, TireForces};
use super::sensors::{SensorNoise, Sensors};
use crate::angle::wrap_angle;
use crate::control::{
    Command, Controller, ControllerConfig, GainSchedule, Law, Measurement, MpcTables, Tracking,
};
use crate::error::{Domain, Error, Result, positive};
use crate::estimation::{
    FrictionEstimate, FrictionEstimator, FrictionEstimatorConfig, FrictionReading,
};
use crate::planning::{
    FrictionReplan, PathCurve, Point, StopOptions, StopPlan, Waypoints, plan_stop,
    replan_for_friction,
};
use crate::vehicle::Vehicle;

/// Highest control rate accepted, Hz.
pub const MAX_CONTROL_RATE: f64 = 20_000.0;

/// Lowest control rate accepted, Hz (the controller's largest step is 0.1 s).
pub const MIN_CONTROL_RATE: f64 = 10.0;

/// Longest timeout accepted, s.
pub const MAX_TIMEOUT: f64 = 600.0;

/// Largest path tolerance accepted, m.
pub const MAX_PATH_TOLERANCE: f64 = 100.0;

/// Extra seconds beyond the plan's end for which a trace buffer is pre-sized.
const TRACE_MARGIN: f64 = 3.0;

/// How a closed-loop run is stepped, ended and recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// Control rate, Hz (default 500: the paper's effective loop rate over its serial link).
    pub control_rate: f64,
    /// A run still moving this long after the plan's end time is stopped and flagged
    /// ([`Summary::timed_out`]), s. Default 10 s.
    pub timeout: f64,
    /// Record every n-th control step in a trace (1: every step); the last state is always
    /// recorded. Only used when a trace is asked for. Default 1.
    pub record_every: usize,
    /// A true |e₁| above this is off the path, m: [`Summary::time_off_path`] counts the time
    /// spent so. Default 0.3 m (half the margin of a 3.5 m lane to a 1.9 m wide car, less
    /// what the sensors and the map leave).
    pub path_tolerance: f64,
    /// When the stop plans again for a road the friction estimate shows slipperier than
    /// planned ([`FrictionReplan`]; only a loop that planned its own stop can).
    pub friction_replan: FrictionReplan,
}

impl Default for LoopSettings {
    fn default() -> Self {
        LoopSettings {
            control_rate: 500.0,
            timeout: 10.0,
            record_every: 1,
            path_tolerance: 0.3,
            friction_replan: FrictionReplan::DEFAULT,
        }
    }
}

impl LoopSettings {
    /// Checks every field, naming it.
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Simulation;
        positive(d, "control_rate", self.control_rate)?;
        if !(MIN_CONTROL_RATE..=MAX_CONTROL_RATE).contains(&self.control_rate) {
            return Err(Error::invalid(
                d,
                "control_rate",
                format!(
                    "must lie in [{MIN_CONTROL_RATE}, {MAX_CONTROL_RATE}] Hz, got {}",
                    self.control_rate
                ),
            ));
        }
        positive(d, "timeout", self.timeout)?;
        if self.timeout > MAX_TIMEOUT {
            return Err(Error::invalid(
                d,
                "timeout",
                format!("must be at most {MAX_TIMEOUT} s, got {}", self.timeout),
            ));
        }
        if self.record_every == 0 {
            return Err(Error::invalid(d, "record_every", "must be at least 1"));
        }
        positive(d, "path_tolerance", self.path_tolerance)?;
        if self.path_tolerance > MAX_PATH_TOLERANCE {
            return Err(Error::invalid(
                d,
                "path_tolerance",
                format!(
                    "must be at most {MAX_PATH_TOLERANCE} m, got {}",
                    self.path_tolerance
                ),
            ));
        }
        self.friction_replan.validate()
    }

    /// The control period, s.
    pub fn period(&self) -> f64 {
        1.0 / self.control_rate
    }
}

/// One recorded instant of a run (see the module documentation for what is sampled when).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Time since the trigger, s.
    pub time: f64,
    /// The true plant state at `time` (its `steering_angle` is the actual road-wheel angle).
    pub state: PlantState,
    /// Tyre forces and utilisation at `time`.
    pub forces: TireForces,
    /// The command computed at `time` (with the controller's tracking state and status).
    pub command: Command,
    /// True lateral error e₁, m, positive left of the path.
    pub lateral_error: f64,
    /// True heading error ψ − ψ_des, rad, wrapped to (−π, π].
    pub heading_error: f64,
    /// The online friction interval after the measurements up to `time` (observed only: the
    /// controller does not read it).
    pub friction: FrictionEstimate,
}

/// A recorded run: decimated samples in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// The samples.
    pub samples: Vec<Sample>,
}

impl Trace {
    /// An empty trace with room for `capacity` samples.
    pub fn with_capacity(capacity: usize) -> Self {
        Trace {
            samples: Vec::with_capacity(capacity),
        }
    }
}

/// What a run gives, accumulated on the fly (no trace needed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Largest |true lateral error| over the run, m.
    pub max_lateral_error: f64,
    /// Largest |true heading error| over the run, rad.
    pub max_heading_error: f64,
    /// Largest front-axle utilisation √(F_x² + F_y²)/(μ F_z) over the control instants.
    pub max_front_utilization: f64,
    /// Largest rear-axle utilisation.
    pub max_rear_utilization: f64,
    /// Largest |commanded road-wheel angle|, rad.
    pub max_steering_angle: f64,
    /// Where the vehicle came to rest (or was at the timeout), m.
    pub stop_position: Point,
    /// Distance from `stop_position` to the path's last waypoint, m.
    pub stop_error: f64,
    /// When the vehicle came to rest, s (the timeout instant if it did not).
    pub stop_time: f64,
    /// True if any utilisation exceeded 1 (a tyre left its friction circle).
    pub violated: bool,
    /// Number of control steps that returned a fallback command.
    pub fallbacks: usize,
    /// True if the vehicle was still moving at the timeout: a failed run.
    pub timed_out: bool,
    /// Time with the true |e₁| above the loop's `path_tolerance`, s (control steps × Δt).
    pub time_off_path: f64,
    /// Control steps taken.
    pub steps: usize,
    /// Time from the fault to the first stop command, s. The core loop's controller commands
    /// at the trigger instant (0); the gateway loop's supervisor first has to see the fault.
    pub reaction_time: f64,
    /// Plans followed after the trigger: the core loop's replans for the road
    /// ([`FrictionReplan`]), the gateway loop's replans.
    pub replans: u32,
    /// Which stop was made.
    pub stop_kind: StopKind,
}

/// Which stop a run made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum StopKind {
    /// The planned stop, tracked along the path to the end.
    #[default]
    Planned,
    /// The straight fallback stop from the trigger (no usable plan).
    Fallback,
    /// The planned stop, handed over to the straight fallback during the stop (the tracker
    /// rejected its measurements).
    HandedOver,
}

impl StopKind {
    /// The name the results use.
    pub fn name(self) -> &'static str {
        match self {
            StopKind::Planned => "planned",
            StopKind::Fallback => "fallback",
            StopKind::HandedOver => "handed_over",
        }
    }
}

impl Summary {
    /// The larger of the two axles' peak utilisations.
    pub fn max_utilization(&self) -> f64 {
        self.max_front_utilization.max(self.max_rear_utilization)
    }

    /// The summary of a run that starts at `position`, before its first control instant.
    pub fn start(position: Point) -> Self {
        Summary {
            max_lateral_error: 0.0,
            max_heading_error: 0.0,
            max_front_utilization: 0.0,
            max_rear_utilization: 0.0,
            max_steering_angle: 0.0,
            stop_position: position,
            stop_error: 0.0,
            stop_time: 0.0,
            violated: false,
            fallbacks: 0,
            timed_out: false,
            time_off_path: 0.0,
            steps: 0,
            reaction_time: 0.0,
            replans: 0,
            stop_kind: StopKind::Planned,
        }
    }

    /// Adds one control instant; returns whether the vehicle was off the path then.
    pub fn add(&mut self, sample: &Sample, tolerance: f64) -> bool {
        self.max_lateral_error = self.max_lateral_error.max(sample.lateral_error.abs());
        self.max_heading_error = self.max_heading_error.max(sample.heading_error.abs());
        let (front, rear) = (
            sample.forces.front.utilization,
            sample.forces.rear.utilization,
        );
        self.max_front_utilization = self.max_front_utilization.max(front);
        self.max_rear_utilization = self.max_rear_utilization.max(rear);
        self.violated |= front > 1.0 || rear > 1.0;
        self.max_steering_angle = self
            .max_steering_angle
            .max(sample.command.steering_angle.abs());
        if sample.command.status.is_fallback() {
            self.fallbacks += 1;
        }
        sample.lateral_error.abs() > tolerance
    }
}

/// True lateral and heading errors of `state` about the reference in `tracking` (eq. 5-6 with
/// the true pose): e₁ = n̂ · (p − p_ref) with n̂ the path's left normal.
pub fn true_errors(state: &PlantState, tracking: &Tracking) -> (f64, f64) {
    let (sin, cos) = tracking.reference_heading.sin_cos();
    let d = state.position - tracking.reference_position;
    let e1 = -sin * d.x + cos * d.y;
    (e1, wrap_angle(state.heading - tracking.reference_heading))
}

/// What runs one trial of a campaign on a drawn plant: the core loop ([`ClosedLoop`]: the
/// controller at the control rate, measuring the plant directly) or another driver of the same
/// plant (the gateway loop of the `estop-gateway-loop` crate: the gateway's own supervisor,
/// fed the frames the buses carry). [`super::MonteCarlo`] runs either.
pub trait StopLoop: std::fmt::Debug + Send + Sync {
    /// The nominal e-stop: the plan at the campaign's speed from the path's start with the
    /// controller's vehicle and settings (what a campaign reports as its plan, and what sizes
    /// its trace buffers).
    fn nominal(&self) -> &ClosedLoop;

    /// One run on `draw`'s plant, speed and trigger point, measured by `sensors`; samples go
    /// to `trace` (cleared first) when given.
    fn run_trial(
        &self,
        draw: &super::TrialDraw,
        sensors: &mut Sensors,
        trace: Option<&mut Trace>,
    ) -> Result<Summary>;
}

impl StopLoop for ClosedLoop {
    fn nominal(&self) -> &ClosedLoop {
        self
    }

    /// The plan is shared unless the trial draws another speed or trigger point, which plans
    /// its own stop ([`ClosedLoop::replanned`]).
    fn run_trial(
        &self,
        draw: &super::TrialDraw,
        sensors: &mut Sensors,
        trace: Option<&mut Trace>,
    ) -> Result<Summary> {
        if draw.speed == self.plan.speed && draw.trigger == 0.0 {
            self.run(&draw.plant, sensors, trace)
        } else {
            self.replanned(draw.speed, draw.trigger)?
                .run(&draw.plant, sensors, trace)
        }
    }
}

/// An e-stop ready to simulate: the plan, the controller's vehicle, gains and settings, and the
/// trigger state. Cheap to share between threads; each run builds its own controller and plant.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    plan: StopPlan,
    vehicle: Vehicle,
    schedule: GainSchedule,
    controller: ControllerConfig,
    settings: LoopSettings,
    start: Point,
    end: Point,
    /// The path and the planning options, kept to plan the same stop from another speed or
    /// trigger point ([`ClosedLoop::replanned`]); None when built from a given plan.
    planning: Option<(Waypoints, StopOptions)>,
    /// The model-predictive law's tables, built once for every run ([`Law::Mpc`] only).
    mpc_tables: Option<MpcTables>,
}

impl ClosedLoop {
    /// Plans the stop on `waypoints` from `speed` with `options` (its vehicle is the controller's
    /// nominal vehicle) and prepares the nominal gain schedule and controller settings.
    pub fn new(
        waypoints: &Waypoints,
        speed: f64,
        options: &StopOptions,
        settings: LoopSettings,
    ) -> Result<Self> {
        let controller = ControllerConfig::for_vehicle(&options.vehicle);
        Self::with_controller(waypoints, speed, options, controller, settings)
    }

    /// [`ClosedLoop::new`] with the controller settings `controller` (its law, gains and
    /// limits) instead of the vehicle's defaults.
    pub fn with_controller(
        waypoints: &Waypoints,
        speed: f64,
        options: &StopOptions,
        controller: ControllerConfig,
        settings: LoopSettings,
    ) -> Result<Self> {
        settings.validate()?;
        let plan = plan_stop(waypoints, speed, options)?;
        let schedule = GainSchedule::for_vehicle(&options.vehicle)?;
        let mut closed_loop = Self::from_parts(
            plan,
            options.vehicle,
            schedule,
            controller,
            waypoints,
            settings,
        )?;
        closed_loop.planning = Some((waypoints.clone(), *options));
        Ok(closed_loop)
    }

    /// The same stop planned from `speed` with the trigger `trigger` metres along the path
    /// (0: its first waypoint), sharing the controller's vehicle, gains and settings. A loop
    /// built by [`ClosedLoop::from_parts`] has no path to plan on: its error names `speed`.
    pub fn replanned(&self, speed: f64, trigger: f64) -> Result<Self> {
        let Some((waypoints, options)) = &self.planning else {
            return Err(Error::invalid(
                Domain::Simulation,
                "speed",
                "this e-stop was built from a given plan and cannot be planned again",
            ));
        };
        let path = if trigger == 0.0 {
            waypoints.clone()
        } else {
            super::draws::path_from(waypoints, trigger)?
        };
        let plan = plan_stop(&path, speed, options)?;
        Ok(ClosedLoop {
            plan,
            start: path.first(),
            end: path.last(),
            planning: self.planning.clone(),
            ..self.clone()
        })
    }

    /// An e-stop from a given plan, controller vehicle, schedule and settings; the vehicle
    /// starts at the first of `waypoints` and should stop at the last.
    pub fn from_parts(
        plan: StopPlan,
        vehicle: Vehicle,
        schedule: GainSchedule,
        controller: ControllerConfig,
        waypoints: &Waypoints,
        settings: LoopSettings,
    ) -> Result<Self> {
        settings.validate()?;
        vehicle.validate()?;
        controller.validate()?;
        let mpc_tables = match controller.law {
            Law::Mpc => Some(MpcTables::new(
                &controller.mpc,
                &vehicle,
                &controller.steering_actuator,
            )?),
            _ => None,
        };
        Ok(ClosedLoop {
            plan,
            vehicle,
            schedule,
            controller,
            settings,
            start: waypoints.first(),
            end: waypoints.last(),
            planning: None,
            mpc_tables,
        })
    }

    /// The plan being tracked.
    pub fn plan(&self) -> &StopPlan {
        &self.plan
    }

    /// The controller's (nominal) vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The loop settings.
    pub fn settings(&self) -> &LoopSettings {
        &self.settings
    }

    /// The controller's settings.
    pub fn controller(&self) -> &ControllerConfig {
        &self.controller
    }

    /// The gain schedule the controller uses.
    pub fn schedule(&self) -> &GainSchedule {
        &self.schedule
    }

    /// The path's last waypoint (where the vehicle should stop).
    pub fn end(&self) -> Point {
        self.end
    }

    /// The plant's state at the trigger.
    pub fn initial_state(&self) -> PlantState {
        PlantState::moving(self.start, self.plan.heading, self.plan.speed)
    }

    /// Control steps after which a run times out.
    pub fn max_steps(&self) -> usize {
        let horizon = self.plan.trajectory.end_time() + self.settings.timeout;
        // Both factors are validated finite and bounded: the product fits a usize.
        (horizon * self.settings.control_rate).ceil() as usize
    }

    /// A trace buffer sized for a run that stops within a few seconds of the plan's end.
    pub fn trace_buffer(&self) -> Trace {
        let horizon = self.plan.trajectory.end_time() + TRACE_MARGIN;
        let steps = (horizon * self.settings.control_rate).ceil() as usize;
        Trace::with_capacity(steps / self.settings.record_every + 2)
    }

    /// One run on a plant with parameters `plant`, measured by `sensors`; samples go to
    /// `trace` (cleared first) when given.
    pub fn run(
        &self,
        plant: &PlantParameters,
        sensors: &mut Sensors,
        mut trace: Option<&mut Trace>,
    ) -> Result<Summary> {
        let trajectory = self.plan.trajectory.clone();
        let mut controller = match &self.mpc_tables {
            Some(tables) => Controller::with_mpc_tables(
                self.vehicle,
                self.schedule.clone(),
                trajectory,
                self.controller,
                tables,
            )?,
            None => Controller::new(
                self.vehicle,
                self.schedule.clone(),
                trajectory,
                self.controller,
            )?,
        };
        let mut plant = Plant::new(*plant, &self.initial_state())?;
        let mut friction =
            FrictionEstimator::new(self.vehicle, FrictionEstimatorConfig::default())?;
        let mass = plant.parameters().vehicle.m;
        let mut replanning = self.friction_replanning();
        // The accelerometer reports at its own rate (the DBW Accel report's 100 Hz).
        let accelerometer_every = (ACCELEROMETER_PERIOD / self.settings.period())
            .round()
            .max(1.0) as usize;
        if let Some(t) = trace.as_deref_mut() {
            t.samples.clear();
        }
        let dt = self.settings.period();
        let every = self.settings.record_every;
        let max_steps = self.max_steps();
        let mut summary = Summary::start(self.start);
        let mut tracking = Tracking::default();
        let mut command = Command::default();
        let mut k = 0usize;
        let mut off_path = 0usize;
        let tolerance = self.settings.path_tolerance;
        while !plant.is_stopped() {
            if k >= max_steps {
                summary.timed_out = true;
                break;
            }
            let t = k as f64 * dt;
            let state = *plant.state();
            let measurement = sensors.measure(&state);
            command = controller.step(t, &measurement);
            if !command.status.is_fallback() {
                tracking = command.tracking;
            }
            let (lateral_error, heading_error) = true_errors(&state, &tracking);
            let forces = plant.forces();
            let estimate = if k.is_multiple_of(accelerometer_every) {
                observe_friction(
                    &mut friction,
                    t,
                    &measurement,
                    sensors.measure_acceleration(forces.specific_force(state.steering_angle, mass)),
                    state.wheel_torque,
                )
            } else {
                friction.estimate()
            };
            if let Some(replan) = replanning.as_mut() {
                replan.consider(&mut controller, &estimate, &measurement, &command, t);
            }
            let sample = Sample {
                time: t,
                state,
                forces,
                command,
                lateral_error,
                heading_error,
                friction: estimate,
            };
            if summary.add(&sample, tolerance) {
                off_path += 1;
            }
            if let Some(t) = trace.as_deref_mut()
                && k.is_multiple_of(every)
            {
                t.samples.push(sample);
            }
            plant.step(dt, &PlantInput::from(&command))?;
            k += 1;
        }
        let last = *plant.state();
        summary.replans = replanning.as_ref().map_or(0, |r| r.replans);
        summary.steps = k;
        summary.time_off_path = off_path as f64 * dt;
        summary.stop_position = last.position;
        summary.stop_error = (last.position - self.end).norm();
        summary.stop_time = plant.stop_time().unwrap_or(k as f64 * dt);
        // The rest state counts too: a vehicle that slid on after its last control instant
        // ends further off the path than any instant measured.
        let (lateral_error, heading_error) = true_errors(&last, &tracking);
        summary.max_lateral_error = summary.max_lateral_error.max(lateral_error.abs());
        summary.max_heading_error = summary.max_heading_error.max(heading_error.abs());
        if let Some(t) = trace {
            t.samples.push(Sample {
                time: summary.stop_time,
                state: last,
                forces: plant.forces(),
                command,
                lateral_error,
                heading_error,
                friction: friction.estimate(),
            });
        }
        Ok(summary)
    }

    /// The friction replanning of a run, if the settings ask for it and the loop planned its
    /// own stop (a loop built from a given plan has no path to plan along).
    fn friction_replanning(&self) -> Option<FrictionReplanning<'_>> {
        let policy = self.settings.friction_replan;
        let (waypoints, options) = self.planning.as_ref()?;
        if !policy.enabled {
            return None;
        }
        Some(FrictionReplanning {
            policy,
            waypoints,
            curve: None,
            options,
            planned_mu: self.plan.friction_interval.nominal(),
            replans: 0,
        })
    }

    /// One run of the nominal case: `plant` with sensors of `noise` seeded by `seed` (trial 0).
    pub fn simulate(
        &self,
        plant: &PlantParameters,
        noise: SensorNoise,
        seed: u64,
        trace: Option<&mut Trace>,
    ) -> Result<Summary> {
        let mut sensors = Sensors::seeded(noise, seed, 0)?;
        self.run(plant, &mut sensors, trace)
    }
}

/// A run's replanning for the road (see [`FrictionReplan`]).
struct FrictionReplanning<'a> {
    policy: FrictionReplan,
    waypoints: &'a Waypoints,
    /// The path's curve, made at the first replan (most stops never replan).
    curve: Option<PathCurve>,
    options: &'a StopOptions,
    /// The μ the plan being followed was made for.
    planned_mu: f64,
    replans: u32,
}

impl FrictionReplanning<'_> {
    /// Plans again from `measurement` at `t` if `estimate` asks for it. A replan that fails
    /// keeps the plan (and is not tried again at that μ).
    fn consider(
        &mut self,
        controller: &mut Controller,
        estimate: &FrictionEstimate,
        measurement: &Measurement,
        command: &Command,
        t: f64,
    ) {
        let Some(mu) =
            self.policy
                .replan_mu(self.planned_mu, estimate, measurement.speed, self.replans)
        else {
            return;
        };
        self.planned_mu = mu;
        if self.curve.is_none() {
            self.curve = PathCurve::new(self.waypoints).ok();
        }
        let Some(curve) = self.curve.as_ref() else {
            return;
        };
        let acceleration = controller
            .trajectory()
            .state(command.tracking.reference_time)
            .tangential_acceleration();
        if let Ok(plan) = replan_for_friction(
            curve,
            &measurement.position,
            measurement.speed,
            acceleration,
            self.options,
            mu,
            t,
        ) {
            controller.replace_trajectory(plan.trajectory);
            self.replans += 1;
        }
    }
}

/// Period of the accelerometer's reports (DBW Accel 0x06B: 100 Hz), s.
pub const ACCELEROMETER_PERIOD: f64 = 0.01;

/// Feeds one instant to the friction estimator: the measurement, the accelerometer's reading
/// and the brakes' actual torque (the plant's, as BrakeInfo reports it to 4 N·m). Its readings
/// come from a finite plant state
/// at increasing times, so it cannot refuse them; if it did, the last interval stands.
pub fn observe_friction(
    estimator: &mut FrictionEstimator,
    time: f64,
    measurement: &Measurement,
    (ax, ay): (f64, f64),
    wheel_torque: f64,
) -> FrictionEstimate {
    let reading = FrictionReading {
        time,
        speed: measurement.speed,
        yaw_rate: measurement.yaw_rate,
        steering_angle: measurement.steering_angle,
        longitudinal_acceleration: ax,
        lateral_acceleration: ay,
        wheel_torque,
    };
    estimator
        .update(&reading)
        .unwrap_or_else(|_| estimator.estimate())
}

#[cfg(test)]
pub(crate) mod tests;
