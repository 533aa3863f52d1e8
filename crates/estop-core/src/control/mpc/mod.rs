//! The unified model-predictive stop controller (the paper's third future work, replacing the
//! decoupled lateral/longitudinal architecture of sections 3.1 and 3.3).
//!
//! Every `period` (default 20 ms, the gateway's command period) the law solves one
//! linear time-varying optimal-control problem over a horizon of `stages` × `stage_length`
//! (default 24 × 50 ms = 1.2 s) on the prediction model of [`model`]: the path-tracking error
//! model of eq. (5)-(10) with the steering actuator (lag and delay, lumped) and the speed with
//! the brake actuator, inputs the steering command's rate δ̇_c and the commanded deceleration
//! d_c. Between solves the first stage's inputs are applied (the command ramps at δ̇_c, the
//! deceleration is held), as a controller at that rate would.
//!
//! # The problem
//!
//! ```text
//!   minimise  Σ_k h [ q₁ e₁² + q₂ ė₁² + q₃ (e₂ − e₂,ss)² + q₄ ė₂² + q₅ (δ − δ_ss)² + q₆ (δ_c − δ_c,ss)²
//!                     + q_v (v − v_ref)² + r₁ δ̇_c² + r₂ (d_c − d_ref)² ]  + terminal (× `terminal`)
//!             + w Σ (friction-circle excess)
//!   subject to the linearised stage dynamics, |δ_c| ≤ δ_max, |δ̇_c| ≤ δ̇_max, 0 ≤ d_c ≤ d_max,
//!             each axle's friction circle (two facets per axle and stage, soft).
//! ```
//!
//! The references come from the plan along the predicted path: the closest point's trajectory
//! time τ advances at the predicted speed over the plan's (dτ/dt = v̄/v_plan), and each stage
//! takes the curvature, the planned speed v_ref and deceleration d_ref there; e₂,ss, δ_ss are
//! the steady state on that curvature ([`crate::control::lag_model`]), δ_c,ss the steady
//! state one lumped lag further on (the command leads the wheels). The model is linearised
//! about the previous solution shifted to now (the first solve: the plan).
//!
//! # The steering lag it plans with
//!
//! The lag of the steering actuator decides whether a predictive law helps or hurts: planned
//! with a 0.07 s lag, a 0.25 s actuator makes the MPC oscillate by a metre; planned with the
//! right lag, it tracks within centimetres. The law therefore identifies the lumped lag
//! during the stop from the commands it sent and the measured road-wheel angle
//! ([`crate::control::steering_identification`]) and plans with the nearest of six tabulated
//! models (0.03-0.30 s); until the commands have moved the wheels (on the straight before a
//! curve) it assumes the configured actuator (the DBW estimate, 0.07 s).
//!
//! # The friction circle, and braking harder than planned
//!
//! Each axle's circle √(F_x² + F_y²) ≤ μ F_z (with the load transfer; the forces are what the
//! motion needs, [`model`]) is replaced, at each
//! stage, by the two facets of a polygon inscribed in `friction_share` × the circle whose
//! normals lie `FACET_SPREAD` either side of the predicted force's direction: locally an
//! inner approximation, exact where the force points. The rows are soft (a penalty of
//! `friction_penalty` per unit of utilisation above the share), so the problem is feasible even
//! when the plan is not. When the plan asks more of an axle than its circle, the QP trades:
//! less lateral force (a larger e₁), less braking force in the curve (the circle's room), or
//! a lower speed — the prediction model carries the centripetal demand v²κ, so braking harder
//! than planned before the curve lowers the lateral force it needs, and the speed cost is
//! only q_v. The brake limit d_max bounds how much harder.
//!
//! # Solver, warm start, bounds, fallback
//!
//! The QP is stage-wise: [`stage_qp`] solves it by ADMM with a Riccati recursion, warm-started
//! from the previous solution shifted by the time elapsed. The iterations are bounded
//! ([`AdmmSettings::max_iterations`]); a solve that does not converge, or whose result is not
//! finite, is not used: the step's command comes from the fallback law (`MpcSettings::fallback`)
//! and the status says so ([`crate::control::Status::SolverFallback`]). Below `min_speed` the
//! lateral model (1/v terms) is no longer meaningful and the fallback law steers (and eq. (12)
//! brakes) to the end of the stop. No clock is read; every buffer is allocated at
//! construction.

pub mod model;
pub mod stage_qp;

use std::sync::Arc;

use nalgebra::SVector;

use self::model::{
    Axle, AxleForces, BrakeStage, COMMAND, DECELERATION, INPUT_SCALE, INPUTS, LateralTable, SPEED,
    STATE_SCALE, STATES, STEERING, Vector8, brake_decay, scaled_stage,
};
use self::stage_qp::{AdmmSettings, SolveOutcome, StageQp};
use super::lag_model::{SteeringActuatorModel, steady_state};
use super::law::Law;
use super::reference::{PathPoint, PathSampler};
use super::steering_identification::{CANDIDATE_LAGS, IdentificationSettings, SteeringIdentifier};
use crate::error::{Domain, Error, Result, non_negative, positive};
use crate::planning::Trajectory;
use crate::vehicle::Vehicle;

/// Constraint rows per stage: δ_c, two facets per axle, δ̇_c, d_c.
pub const ROWS: usize = 7;
/// Most stages accepted.
pub const MAX_STAGES: usize = 60;
/// Angle between a facet's normal and the predicted force, rad (15°).
pub const FACET_SPREAD: f64 = 0.2618;

const ROW_COMMAND: usize = 0;
const ROW_FACETS: usize = 1;
const ROW_RATE: usize = 5;
const ROW_DECELERATION: usize = 6;

/// Weights of the MPC's cost (per second of horizon; see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcWeights {
    /// q₁ on e₁, 1/m².
    pub e1: f64,
    /// q₂ on ė₁, s²/m².
    pub e1_rate: f64,
    /// q₃ on e₂ − e₂,ss, 1/rad².
    pub e2: f64,
    /// q₄ on ė₂, s²/rad².
    pub e2_rate: f64,
    /// q₅ on δ − δ_ss, 1/rad².
    pub steering: f64,
    /// q₆ on δ_c − δ_c,ss, 1/rad².
    pub command: f64,
    /// q_v on v − v_ref, s²/m².
    pub speed: f64,
    /// r₁ on δ̇_c, s²/rad².
    pub steering_rate: f64,
    /// r₂ on d_c − d_ref, s⁴/m².
    pub deceleration: f64,
    /// Terminal weight as a multiple of the stage weights, s (≥ 0).
    pub terminal: f64,
}

impl MpcWeights {
    /// The default weights (see [`MpcSettings::mkz`]).
    pub const fn mkz() -> Self {
        MpcWeights {
            e1: 300.0,
            e1_rate: 0.0,
            e2: 0.0,
            e2_rate: 0.1,
            steering: 0.0,
            command: 0.0,
            speed: 1.0,
            steering_rate: 0.005,
            deceleration: 0.03,
            terminal: 0.5,
        }
    }

    fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        for (name, w) in [
            ("mpc.weights.e1", self.e1),
            ("mpc.weights.e1_rate", self.e1_rate),
            ("mpc.weights.e2", self.e2),
            ("mpc.weights.e2_rate", self.e2_rate),
            ("mpc.weights.steering", self.steering),
            ("mpc.weights.command", self.command),
            ("mpc.weights.speed", self.speed),
            ("mpc.weights.terminal", self.terminal),
        ] {
            non_negative(d, name, w)?;
        }
        positive(d, "mpc.weights.steering_rate", self.steering_rate)?;
        positive(d, "mpc.weights.deceleration", self.deceleration)?;
        Ok(())
    }
}

/// Settings of the model-predictive law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcSettings {
    /// Stages of the horizon (1 to [`MAX_STAGES`]).
    pub stages: usize,
    /// Length of a stage, s.
    pub stage_length: f64,
    /// Time between solves, s (the first stage's inputs are applied in between).
    pub period: f64,
    /// The cost's weights.
    pub weights: MpcWeights,
    /// The brake actuator's lumped lag (time constant + delay) the law assumes, s.
    pub brake_lag: f64,
    /// Share of each friction circle the facets allow (0, 1].
    pub friction_share: f64,
    /// Penalty per unit of utilisation above the share, per stage.
    pub friction_penalty: f64,
    /// Below this speed the fallback law steers and eq. (12) brakes, m/s.
    pub min_speed: f64,
    /// Online identification of the steering actuator's lag
    /// ([`crate::control::steering_identification`]).
    pub identification: IdentificationSettings,
    /// The law of a step whose solve failed, and of the end of the stop ([`Law::Lqr`] or
    /// [`Law::LagLqr`]).
    pub fallback: Law,
    /// The ADMM iteration.
    pub admm: AdmmSettings,
}

impl MpcSettings {
    /// The defaults: 24 stages of 50 ms (1.2 s), solved every 20 ms; the brake of
    /// `sim::ActuatorSettings::DBW_BRAKE` (0.1 s lag + 0.02 s delay); facets at 95 % of the
    /// circle; the LQR below 2 m/s and as the fallback.
    pub const fn mkz() -> Self {
        MpcSettings {
            stages: 24,
            stage_length: 0.05,
            period: 0.02,
            weights: MpcWeights::mkz(),
            brake_lag: 0.12,
            friction_share: 0.95,
            friction_penalty: 1000.0,
            min_speed: 2.0,
            identification: IdentificationSettings {
                enabled: true,
                window: 0.3,
                memory: 1.0,
                min_excitation: 2.5e-6,
                hysteresis: 0.8,
            },
            fallback: Law::Lqr,
            admm: AdmmSettings {
                rho: 0.1,
                sigma: 1e-6,
                alpha: 1.6,
                eps_abs: 3e-3,
                eps_rel: 3e-3,
                max_iterations: 300,
                check_every: 2,
                max_refactorisations: 3,
            },
        }
    }

    /// Checks every setting (names `mpc.<field>`).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        if !(1..=MAX_STAGES).contains(&self.stages) {
            return Err(Error::invalid(
                d,
                "mpc.stages",
                format!("must lie in [1, {MAX_STAGES}], got {}", self.stages),
            ));
        }
        positive(d, "mpc.stage_length", self.stage_length)?;
        positive(d, "mpc.period", self.period)?;
        self.weights.validate()?;
        positive(d, "mpc.brake_lag", self.brake_lag)?;
        positive(d, "mpc.friction_share", self.friction_share)?;
        if self.friction_share > 1.0 {
            return Err(Error::invalid(
                d,
                "mpc.friction_share",
                format!("must lie in (0, 1], got {}", self.friction_share),
            ));
        }
        positive(d, "mpc.friction_penalty", self.friction_penalty)?;
        positive(d, "mpc.min_speed", self.min_speed)?;
        self.identification.validate()?;
        if self.fallback == Law::Mpc {
            return Err(Error::invalid(
                d,
                "mpc.fallback",
                "must be \"lqr\" or \"lag_lqr\", not the MPC itself",
            ));
        }
        let a = &self.admm;
        positive(d, "mpc.admm.rho", a.rho)?;
        positive(d, "mpc.admm.sigma", a.sigma)?;
        if !(a.alpha > 0.0 && a.alpha < 2.0) {
            return Err(Error::invalid(
                d,
                "mpc.admm.alpha",
                format!("must lie in (0, 2), got {}", a.alpha),
            ));
        }
        positive(d, "mpc.admm.eps_abs", a.eps_abs)?;
        non_negative(d, "mpc.admm.eps_rel", a.eps_rel)?;
        if a.max_iterations == 0 || a.max_iterations > 100_000 {
            return Err(Error::invalid(
                d,
                "mpc.admm.max_iterations",
                format!("must lie in [1, 100000], got {}", a.max_iterations),
            ));
        }
        Ok(())
    }
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self::mkz()
    }
}

/// Why a step's MPC solve was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SolveFailure {
    /// The ADMM did not converge within its iteration bound.
    IterationLimit,
    /// A factorisation was singular or a value not finite.
    Numerical,
}

impl SolveFailure {
    /// "iteration_limit" or "numerical".
    pub fn name(&self) -> &'static str {
        match self {
            SolveFailure::IterationLimit => "iteration_limit",
            SolveFailure::Numerical => "numerical",
        }
    }
}

/// What the law knows at a step (error states from the controller's observation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcInput {
    /// Time of the step, s.
    pub now: f64,
    /// [e₁, ė₁, e₂, ė₂].
    pub errors: [f64; 4],
    /// Measured road-wheel angle δ, rad.
    pub steering: f64,
    /// The command last sent δ_c, rad.
    pub command: f64,
    /// Measured speed, m/s.
    pub speed: f64,
    /// Trajectory time of the closest point, s.
    pub reference_time: f64,
}

/// What the law commands: the steering command's rate and the deceleration, held until the
/// next solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcPlan {
    /// When it was solved, s.
    pub time: f64,
    /// The command at `time`, rad.
    pub command: f64,
    /// Its rate, rad/s.
    pub rate: f64,
    /// Commanded deceleration, m/s² (≥ 0).
    pub deceleration: f64,
    /// ADMM iterations of the solve.
    pub iterations: usize,
}

impl MpcPlan {
    /// The steering command the plan gives at `now`.
    pub fn command_at(&self, now: f64) -> f64 {
        self.command + self.rate * (now - self.time).max(0.0)
    }
}

/// The prediction model's tables ([`LateralTable`]: one per candidate lag of the
/// identification, or the configured actuator's only), computed once and shared: cloning is
/// cheap (an `Arc`). Building them takes ~1 ms on x86 (six tables of 32 matrix exponentials),
/// so a gateway builds them at start-up, not at the trigger
/// ([`crate::control::Controller::with_mpc_tables`]).
#[derive(Debug, Clone)]
pub struct MpcTables {
    tables: Arc<Vec<LateralTable>>,
    vehicle: Vehicle,
    actuator: SteeringActuatorModel,
    stage_length: f64,
    identification: bool,
}

impl MpcTables {
    /// The tables for `vehicle`, the assumed steering `actuator` and `settings`.
    pub fn new(
        settings: &MpcSettings,
        vehicle: &Vehicle,
        actuator: &SteeringActuatorModel,
    ) -> Result<Self> {
        settings.validate()?;
        vehicle.validate()?;
        actuator.validate(["steering_time_constant", "steering_delay"])?;
        let tables = if settings.identification.enabled {
            CANDIDATE_LAGS
                .iter()
                .map(|&lag| {
                    let candidate = SteeringActuatorModel {
                        time_constant: lag,
                        delay: 0.0,
                    };
                    LateralTable::new(vehicle, &candidate, settings.stage_length)
                })
                .collect::<Result<Vec<_>>>()?
        } else {
            vec![LateralTable::new(vehicle, actuator, settings.stage_length)?]
        };
        Ok(MpcTables {
            tables: Arc::new(tables),
            vehicle: *vehicle,
            actuator: *actuator,
            stage_length: settings.stage_length,
            identification: settings.identification.enabled,
        })
    }

    /// True if the tables are the ones `settings`, `vehicle` and `actuator` need.
    pub fn fits(
        &self,
        settings: &MpcSettings,
        vehicle: &Vehicle,
        actuator: &SteeringActuatorModel,
    ) -> bool {
        self.vehicle == *vehicle
            && self.stage_length == settings.stage_length
            && self.identification == settings.identification.enabled
            && (self.identification || self.actuator == *actuator)
    }
}

/// The model-predictive law's state: tables, QP workspace, the last solution.
#[derive(Debug, Clone)]
pub struct Mpc {
    settings: MpcSettings,
    vehicle: Vehicle,
    mu: f64,
    actuator: SteeringActuatorModel,
    tables: MpcTables,
    identifier: SteeringIdentifier,
    qp: StageQp<STATES, INPUTS, ROWS>,
    /// The predicted trajectory of the last solve (unscaled), stages 0..=N.
    predicted: Vec<Vector8>,
    /// Scratch: the linearisation trajectory of this solve.
    bar: Vec<Vector8>,
    /// Scratch: the path along the horizon.
    preview: Vec<PathPoint>,
    /// Samples the plan along the horizon (keeps the last segment's geometry).
    sampler: PathSampler,
    /// The last solution, if the last solve succeeded.
    plan: Option<MpcPlan>,
    /// When `predicted` was solved (the last successful solve), s.
    solved_at: Option<f64>,
    /// When the QP's iterates were last computed (successful or not), s.
    attempted_at: Option<f64>,
    /// Estimate of the actual deceleration (the brake model run on the commands), m/s².
    deceleration: f64,
    /// The deceleration commanded since `last_update`, m/s².
    commanded: f64,
    last_update: Option<f64>,
    /// The plan was replaced since the last solve ([`Mpc::replan`]).
    replanned: bool,
}

impl Mpc {
    /// The law for `vehicle` on a road of friction `mu` with the assumed steering `actuator`
    /// (builds its tables: see [`MpcTables`]).
    pub fn new(
        settings: MpcSettings,
        vehicle: &Vehicle,
        mu: f64,
        actuator: &SteeringActuatorModel,
    ) -> Result<Self> {
        let tables = MpcTables::new(&settings, vehicle, actuator)?;
        Self::with_tables(settings, vehicle, mu, actuator, tables)
    }

    /// As [`Mpc::new`] with precomputed `tables` (an error if they do not fit).
    pub fn with_tables(
        settings: MpcSettings,
        vehicle: &Vehicle,
        mu: f64,
        actuator: &SteeringActuatorModel,
        tables: MpcTables,
    ) -> Result<Self> {
        settings.validate()?;
        vehicle.validate()?;
        if !tables.fits(&settings, vehicle, actuator) {
            return Err(Error::invalid(
                Domain::Control,
                "mpc_tables",
                "were built for another vehicle, actuator or stage length",
            ));
        }
        let identifier = SteeringIdentifier::new(settings.identification, actuator.lumped_lag());
        let n = settings.stages;
        Ok(Mpc {
            settings,
            vehicle: *vehicle,
            mu,
            actuator: *actuator,
            tables,
            identifier,
            qp: StageQp::new(n),
            predicted: vec![Vector8::zeros(); n + 1],
            bar: vec![Vector8::zeros(); n + 1],
            preview: Vec::with_capacity(n + 1),
            sampler: PathSampler::default(),
            plan: None,
            solved_at: None,
            attempted_at: None,
            deceleration: 0.0,
            commanded: 0.0,
            last_update: None,
            replanned: false,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The QP of the last solve: its data and, after a successful solve, its solution (in the
    /// scaled variables, [`model::STATE_SCALE`], [`model::INPUT_SCALE`]).
    pub fn qp(&self) -> &StageQp<STATES, INPUTS, ROWS> {
        &self.qp
    }

    /// The plan in force (None before the first solve and after a failed one).
    pub fn plan(&self) -> Option<&MpcPlan> {
        self.plan.as_ref()
    }

    /// Forgets the solution: the next solve starts cold.
    pub fn reset(&mut self) {
        self.plan = None;
        self.solved_at = None;
        self.attempted_at = None;
    }

    /// A new plan to follow (a replan): the plan in force is dropped, so that the next step
    /// solves on the new plan, but the last prediction and the QP's iterates stay its warm
    /// start. They are error states, speeds and inputs about the path, which a replan from
    /// where the vehicle is changes little: shifted onto the next solve's time as a steady
    /// solve's are, they start it near its solution. That solve starts from the settings' ρ
    /// (the new plan may bind other constraints) and, should the old solution be a poor start,
    /// restarts cold after a quarter of its iteration bound.
    pub fn replan(&mut self) {
        self.plan = None;
        self.replanned = true;
    }

    /// Solves once for `trajectory` from `input` (its start, before the stop) and keeps the
    /// prediction and iterates as the warm start of the first step, but not the plan: that
    /// step solves again from its own measurement, shifted by the time since. The first step
    /// of a stop then costs what a steady one costs (a cold solve costs up to 50 times more,
    /// and on a slow processor stalls the loop at the trigger). False when the solve failed
    /// (the first step then starts cold).
    pub fn prepare(
        &mut self,
        input: &MpcInput,
        trajectory: &Trajectory,
        max_curvature: f64,
        tangent: crate::planning::Point,
    ) -> bool {
        let solved = self
            .solve(input, trajectory, max_curvature, tangent)
            .is_ok();
        self.plan = None;
        solved
    }

    /// Replaces the plan in force (the controller adjusts the command it sends).
    pub fn set_plan(&mut self, plan: MpcPlan) {
        self.plan = Some(plan);
    }

    /// Tells the actuator models that `steering` (rad) and `deceleration` (m/s²) were
    /// commanded at `now` (the road-wheel angle measured then being `measured_steering`): the
    /// estimates of the actual angle and deceleration follow them through the lumped lags.
    pub fn record(&mut self, now: f64, steering: f64, measured_steering: f64, deceleration: f64) {
        if let Some(last) = self.last_update {
            let dt = (now - last).max(0.0);
            let (decay, _) = brake_decay(self.settings.brake_lag, dt);
            let d = self.commanded;
            self.deceleration = d + (self.deceleration - d) * decay;
        } else {
            // The brake was released before the first command.
            self.deceleration = 0.0;
        }
        self.last_update = Some(now);
        self.identifier.observe(now, measured_steering);
        self.identifier.sent(now, steering);
        self.commanded = if deceleration.is_finite() {
            deceleration
        } else {
            0.0
        };
        if !self.deceleration.is_finite() {
            self.deceleration = 0.0;
        }
    }

    /// The lumped steering lag the law plans with: the identified one, or the configured
    /// actuator's when identification is off, s.
    pub fn steering_lag(&self) -> f64 {
        if self.settings.identification.enabled {
            self.identifier.lag()
        } else {
            self.actuator.lumped_lag()
        }
    }

    /// The estimate of the actual deceleration at the last [`Mpc::record`], m/s².
    pub fn deceleration(&self) -> f64 {
        self.deceleration
    }

    /// The path along the horizon from the closest point at `reference_time`, the trajectory
    /// time advancing at the speeds of `bar` over the plan's, into `self.preview`. With
    /// `cold`, the speeds of `bar` are first set by the plan's deceleration from `speed`.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    fn preview(
        &mut self,
        trajectory: &Trajectory,
        reference_time: f64,
        speed: f64,
        max_curvature: f64,
        tangent: crate::planning::Point,
        cold: bool,
    ) {
        let h = self.settings.stage_length;
        let end = trajectory.end_time();
        let mut tau = reference_time;
        let mut tangent = tangent;
        let mut v = speed.max(0.0);
        self.preview.clear();
        for k in 0..self.bar.len() {
            let point = self.sampler.point(trajectory, tau, max_curvature, tangent);
            tangent = point.tangent;
            if cold {
                if let Some(b) = self.bar.get_mut(k) {
                    b[SPEED] = v;
                }
                v = (v + h * point.acceleration).max(0.0);
            }
            let v_bar = self.bar.get(k).map_or(v, |b| b[SPEED]).max(0.0);
            // dτ/dt = v / v_plan: the closest point moves with the vehicle along the path.
            let rate = if point.speed > 0.1 {
                (v_bar / point.speed).min(3.0)
            } else {
                1.0
            };
            tau = (tau + h * rate).min(end);
            self.preview.push(point);
        }
    }

    /// One solve at `input.now` on `trajectory`; the plan to apply until the next.
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing)]
    pub fn solve(
        &mut self,
        input: &MpcInput,
        trajectory: &Trajectory,
        max_curvature: f64,
        tangent: crate::planning::Point,
    ) -> std::result::Result<MpcPlan, SolveFailure> {
        let s = self.settings;
        let n = s.stages;
        let h = s.stage_length;
        let [e1, e1_rate, e2, e2_rate] = input.errors;
        let x0 = Vector8::from_column_slice(&[
            e1,
            e1_rate,
            e2,
            e2_rate,
            input.steering,
            input.command,
            input.speed.max(0.0),
            self.deceleration,
        ]);
        // Linearisation trajectory: the last prediction shifted to now (also after a failed
        // solve: it is the last plan the QP solved), else the plan. A prediction older than
        // the horizon is no guide: cold start.
        let horizon = n as f64 * h;
        let warm = self
            .solved_at
            .map(|at| (input.now - at).max(0.0))
            .filter(|age| *age < horizon)
            .map(|age| age / h);
        match warm {
            Some(shift) => {
                for k in 0..=n {
                    let at = k as f64 + shift;
                    let i = (at.floor() as usize).min(n);
                    let j = (i + 1).min(n);
                    let f = (at - i as f64).clamp(0.0, 1.0);
                    let (a, b) = (
                        self.predicted.get(i).copied().unwrap_or(x0),
                        self.predicted.get(j).copied().unwrap_or(x0),
                    );
                    if let Some(slot) = self.bar.get_mut(k) {
                        *slot = a * (1.0 - f) + b * f;
                    }
                }
                if let Some(first) = self.bar.first_mut() {
                    *first = x0;
                }
                // The iterates, from wherever the last attempt left them.
                let since = self
                    .attempted_at
                    .map_or(0.0, |at| (input.now - at).max(0.0));
                self.qp_shift(since / h);
            }
            None => {
                for b in self.bar.iter_mut() {
                    *b = x0;
                }
                self.clear_iterates();
            }
        }
        self.preview(
            trajectory,
            input.reference_time,
            input.speed,
            max_curvature,
            tangent,
            warm.is_none(),
        );
        self.assemble(&x0);
        let replanned = std::mem::take(&mut self.replanned);
        if warm.is_none() || replanned {
            self.qp.keep_rho(false);
        }
        let outcome = if replanned && warm.is_some() {
            // The old plan's solution starts the new plan's solve; where the new plan differs
            // much it can start it worse than a cold start would: bounded, then cold.
            let bound = (s.admm.max_iterations / 4).max(1);
            let first = self.qp.solve(&AdmmSettings {
                max_iterations: bound,
                ..s.admm
            });
            if let SolveOutcome::Solved { .. } = first {
                first
            } else {
                self.clear_iterates();
                if let Some(st) = self.qp.stages.first_mut() {
                    st.x = scale_state(&x0);
                }
                self.qp.keep_rho(false);
                match self.qp.solve(&s.admm) {
                    SolveOutcome::Solved { iterations } => SolveOutcome::Solved {
                        iterations: iterations + bound,
                    },
                    other => other,
                }
            }
        } else {
            self.qp.solve(&s.admm)
        };
        self.attempted_at = Some(input.now);
        self.qp.keep_rho(true);
        let iterations = match outcome {
            SolveOutcome::Solved { iterations } => iterations,
            SolveOutcome::IterationLimit => {
                self.plan = None;
                return Err(SolveFailure::IterationLimit);
            }
            SolveOutcome::Numerical => {
                self.plan = None;
                return Err(SolveFailure::Numerical);
            }
        };
        // Unscale the solution: the prediction for the next solve and the first inputs.
        for (k, slot) in self.predicted.iter_mut().enumerate() {
            if let Some(st) = self.qp.stages.get(k) {
                *slot = unscale_state(&st.x);
            }
        }
        let first = self.qp.stages.first().map(|st| st.u).unwrap_or_default();
        let rate = first[0] * INPUT_SCALE[0];
        let deceleration = first[1] * INPUT_SCALE[1];
        let finite = rate.is_finite()
            && deceleration.is_finite()
            && self
                .predicted
                .iter()
                .all(|x| x.iter().all(|v| v.is_finite()));
        if !finite {
            self.plan = None;
            return Err(SolveFailure::Numerical);
        }
        let max_rate = self.vehicle.max_steering_rate;
        self.solved_at = Some(input.now);
        let plan = MpcPlan {
            time: input.now,
            command: input.command,
            rate: rate.clamp(-max_rate, max_rate),
            deceleration: deceleration.clamp(0.0, self.vehicle.max_deceleration()),
            iterations,
        };
        self.plan = Some(plan);
        Ok(plan)
    }

    /// Zero iterates: a cold start.
    fn clear_iterates(&mut self) {
        for st in self.qp.stages.iter_mut() {
            st.x = SVector::zeros();
            st.u = SVector::zeros();
            st.z = SVector::zeros();
            st.y = SVector::zeros();
        }
    }

    /// Shifts the QP's iterates `shift` stages towards the start (the last one is held).
    fn qp_shift(&mut self, shift: f64) {
        let stages = &mut self.qp.stages;
        let n = stages.len();
        if n == 0 || shift <= 0.0 {
            return;
        }
        for k in 0..n {
            let at = k as f64 + shift;
            let i = (at.floor() as usize).min(n - 1);
            let j = (i + 1).min(n - 1);
            let f = (at - i as f64).clamp(0.0, 1.0);
            let (Some(a), Some(b)) = (stages.get(i), stages.get(j)) else {
                continue;
            };
            let x = a.x * (1.0 - f) + b.x * f;
            let u = a.u * (1.0 - f) + b.u * f;
            let z = a.z * (1.0 - f) + b.z * f;
            let y = a.y * (1.0 - f) + b.y * f;
            if let Some(st) = stages.get_mut(k) {
                st.x = x;
                st.u = u;
                st.z = z;
                st.y = y;
            }
        }
    }

    /// Fills the QP's data: stage models, costs and rows about `self.bar` and `self.preview`,
    /// in the scaled variables ([`STATE_SCALE`], [`INPUT_SCALE`]).
    // Every index is a constant of the model's layout or a loop variable bounded by the const
    // dimensions of these fixed-size matrices: none can be out of range.
    #[allow(clippy::indexing_slicing, clippy::needless_range_loop)]
    fn assemble(&mut self, x0: &Vector8) {
        let s = self.settings;
        let n = s.stages;
        let h = s.stage_length;
        let w = s.weights;
        let v = &self.vehicle;
        let lead = self.steering_lag() / h;
        let index = if s.identification.enabled {
            self.identifier.selected()
        } else {
            0
        };
        let Some(table) = self.tables.tables.get(index) else {
            return;
        };
        let brake = BrakeStage::new(s.brake_lag, h);
        let state_weights = [
            w.e1, w.e1_rate, w.e2, w.e2_rate, w.steering, w.command, w.speed, 0.0,
        ];
        // Diagonal state costs of a stage and of the terminal one (`terminal` seconds), scaled.
        let diagonal = |factor: f64| -> [f64; STATES] {
            std::array::from_fn(|i| state_weights[i] * factor * STATE_SCALE[i] * STATE_SCALE[i])
        };
        let (q_stage, q_terminal) = (diagonal(h), diagonal(w.terminal));
        let r = [
            w.steering_rate * h * INPUT_SCALE[0] * INPUT_SCALE[0],
            w.deceleration * h * INPUT_SCALE[1] * INPUT_SCALE[1],
        ];
        let max_angle = v.max_steering_angle;
        let max_rate = v.max_steering_rate;
        let max_deceleration = v.max_deceleration();
        let share = s.friction_share * FACET_SPREAD.cos();
        let spread = FACET_SPREAD.sin_cos();
        let curvature_at = |preview: &[PathPoint], at: f64| -> f64 {
            let last = preview.len().saturating_sub(1);
            let i = (at.floor().max(0.0) as usize).min(last);
            let j = (i + 1).min(last);
            let f = (at - i as f64).clamp(0.0, 1.0);
            let a = preview.get(i).map_or(0.0, |p| p.curvature);
            let b = preview.get(j).map_or(0.0, |p| p.curvature);
            a * (1.0 - f) + b * f
        };
        for k in 0..=n {
            let bar = self.bar.get(k).copied().unwrap_or(*x0);
            let point = self.preview.get(k).copied();
            let kappa = point.map_or(0.0, |p| p.curvature);
            let v_ref = point.map_or(0.0, |p| p.speed);
            let d_ref = point.map_or(0.0, |p| (-p.acceleration).max(0.0));
            let v_bar = bar[SPEED].max(model::TABLE_MIN_SPEED);
            let (e2_ss, delta_ss) = steady_state(v, v_bar, kappa);
            let (_, command_ss) =
                steady_state(v, v_bar, curvature_at(&self.preview, k as f64 + lead));
            let mut reference = [0.0; STATES];
            reference[2] = e2_ss;
            reference[STEERING] = delta_ss;
            reference[COMMAND] = command_ss;
            reference[SPEED] = v_ref;
            // ψ̈_des over the stage from the previewed ψ̇_des = κ v.
            let next = self.preview.get(k + 1).copied();
            let v_next = self
                .bar
                .get(k + 1)
                .map_or(v_bar, |b| b[SPEED].max(model::TABLE_MIN_SPEED));
            let yaw_acceleration = next.map_or(0.0, |p| (p.curvature * v_next - kappa * v_bar) / h);
            let Some(st) = self.qp.stages.get_mut(k) else {
                continue;
            };
            // Dynamics in scaled variables: x = S x̂, u = S_u û.
            scaled_stage(
                v,
                table,
                &bar,
                kappa,
                yaw_acceleration,
                &brake,
                &mut st.a,
                &mut st.b,
                &mut st.c,
            );
            // State cost (stages 1..N; the terminal one weighted by `terminal` seconds).
            let q = if k == n { &q_terminal } else { &q_stage };
            st.q = nalgebra::SMatrix::zeros();
            for i in 0..STATES {
                st.q[(i, i)] = q[i];
                st.q_lin[i] = -q[i] * reference[i] / STATE_SCALE[i];
            }
            // Input cost.
            st.r = nalgebra::SMatrix::zeros();
            st.r[(0, 0)] = r[0];
            st.r[(1, 1)] = r[1];
            st.r_lin[0] = 0.0;
            st.r_lin[1] = -r[1] * d_ref / INPUT_SCALE[1];
            // Rows.
            st.gx = nalgebra::SMatrix::zeros();
            st.gu = nalgebra::SMatrix::zeros();
            let state_rows = k > 0;
            let input_rows = k < n;
            st.gx[(ROW_COMMAND, COMMAND)] = STATE_SCALE[COMMAND];
            set_bounds(
                st,
                ROW_COMMAND,
                state_rows,
                -max_angle,
                max_angle,
                f64::INFINITY,
            );
            for (a, axle) in [Axle::Front, Axle::Rear].into_iter().enumerate() {
                let forces = AxleForces::of(v, axle, &bar, kappa);
                let (facets, fz) = forces.facet_pair(&bar, spread, share, self.mu);
                // Rows in units of the axle's normal load (utilisation).
                let per_load = 1.0 / (fz.abs().max(1.0) * self.mu);
                for (f, facet) in facets.into_iter().enumerate() {
                    let row = ROW_FACETS + 2 * a + f;
                    st.gx[(row, 3)] = facet.heading_rate * (STATE_SCALE[3] * per_load);
                    st.gx[(row, SPEED)] = facet.speed * (STATE_SCALE[SPEED] * per_load);
                    st.gx[(row, DECELERATION)] =
                        facet.deceleration * (STATE_SCALE[DECELERATION] * per_load);
                    set_bounds(
                        st,
                        row,
                        state_rows,
                        f64::NEG_INFINITY,
                        facet.bound * per_load,
                        s.friction_penalty,
                    );
                }
            }
            st.gu[(ROW_RATE, 0)] = INPUT_SCALE[0];
            set_bounds(st, ROW_RATE, input_rows, -max_rate, max_rate, f64::INFINITY);
            st.gu[(ROW_DECELERATION, 1)] = INPUT_SCALE[1];
            set_bounds(
                st,
                ROW_DECELERATION,
                input_rows,
                0.0,
                max_deceleration,
                f64::INFINITY,
            );
        }
        if let Some(first) = self.qp.stages.first_mut() {
            first.x = scale_state(x0);
        }
    }

    /// True when a new solve is due at `now`.
    pub fn due(&self, now: f64) -> bool {
        self.plan
            .is_none_or(|p| now - p.time >= self.settings.period - 1e-9)
    }
}

/// x / scale.
// Every index is a constant of the model's layout or a loop variable bounded by the const
// dimensions of these fixed-size matrices: none can be out of range.
#[allow(clippy::indexing_slicing)]
fn scale_state(x: &Vector8) -> Vector8 {
    Vector8::from_fn(|i, _| x[i] / STATE_SCALE[i])
}

/// scale · x̂.
// Every index is a constant of the model's layout or a loop variable bounded by the const
// dimensions of these fixed-size matrices: none can be out of range.
#[allow(clippy::indexing_slicing)]
fn unscale_state(x: &Vector8) -> Vector8 {
    Vector8::from_fn(|i, _| x[i] * STATE_SCALE[i])
}

/// Row `row`'s bounds and softness, or a free row when not `active`.
// Every index is a constant of the model's layout or a loop variable bounded by the const
// dimensions of these fixed-size matrices: none can be out of range.
#[allow(clippy::indexing_slicing)]
fn set_bounds(
    st: &mut stage_qp::Stage<STATES, INPUTS, ROWS>,
    row: usize,
    active: bool,
    lo: f64,
    hi: f64,
    soft: f64,
) {
    if active {
        st.lo[row] = lo;
        st.hi[row] = hi;
        st.soft[row] = soft;
    } else {
        st.lo[row] = f64::NEG_INFINITY;
        st.hi[row] = f64::INFINITY;
        st.soft[row] = f64::INFINITY;
    }
}
