//! The simulated vehicle: the dynamic bicycle model (eq. 1-4) with tangent-frame mechanization,
//! longitudinal dynamics from the wheel torque, per-axle tyre forces, and the hand-over to a
//! kinematic model near standstill.
//!
//! # Model
//!
//! The state is the world position (x, y) of the centre of gravity, the heading ψ, the body
//! velocities v_x, v_y and the yaw rate ψ̇ = r, plus the outputs of the two actuators (road-wheel
//! angle δ and wheel torque τ, see [`super::actuator`]). The tangent-frame mechanization turns
//! body velocities into world rates:
//!
//! ẋ = v_x cos ψ − v_y sin ψ,   ẏ = v_x sin ψ + v_y cos ψ,   ψ̇ = r.
//!
//! Lateral and yaw dynamics are eq. (3-4) with the slip angles of eq. (1-2) and the chosen tyre
//! ([`TireModel`]), the front one taken in the steered wheel's frame
//! ([`super::tire::wheel_slip_angle`], eq. 1 to first order in δ):
//!
//! m (v̇_x − v_y r) = F_xf cos δ − F_yf sin δ + F_xr,
//! m (v̇_y + v_x r) = F_xf sin δ + F_yf cos δ + F_yr,
//! I_z ṙ = a (F_xf sin δ + F_yf cos δ) − b F_yr,
//!
//! with each axle's forces (F_x along the wheel, F_y across it) rotated into the body frame.
//! With cos δ ≈ 1 and sin δ ≈ 0 these reduce to the paper's eq. (3-4) (and
//! m (v̇_x − v_y r) = F_xf + F_xr), the model the controller is designed on. The plant keeps the
//! rotation because it is the physics the controller must cope with: braking while steered, the
//! front braking force has a lateral component F_xf sin δ (180 N for 6 kN at δ = 0.03 rad), and
//! at large angles, without the rotation, the front lateral force would push the car along
//! instead of dragging it (the energy tests check that tyres only dissipate).
//!
//! # Wheel torque, brakes and loads
//!
//! τ is the total wheel torque (N·m, negative when braking). A braking torque reaches the road
//! scaled by the brake efficiency η and is split by the vehicle's `front_brake_share` s:
//! F_xf = s η τ / R_w, F_xr = (1 − s) η τ / R_w. A driving torque goes to the front axle (the
//! MKZ is front-wheel drive) without η. The normal loads include the longitudinal load transfer
//! through the CG height h:
//!
//! F_zf = m g b / L − m h a_x / L,   F_zr = m g a / L + m h a_x / L,   a_x = (F_xf + F_xr)/m,
//!
//! with a_x from the forces actually transmitted (with the Fiala tyre, which caps each axle at
//! μ F_z, solved exactly: see `Plant::friction_limited`). There is no rolling resistance or
//! aerodynamic drag: a coasting vehicle keeps its speed.
//!
//! # Integration
//!
//! Each [`Plant::step`] of `dt` is split into equal sub-steps of classical RK4, no longer than
//! `Integration::max_substep` and short enough that h·λ ≤ `stiffness_step` for the lateral
//! eigenvalue bound λ (the lateral dynamics scale as 1/v_x). At 500 Hz and for the nominal MKZ
//! this is one sub-step at every speed.
//! The actuators' commands are constant over a sub-step and their lag is exact (closed form).
//!
//! # Low speed and the end of a run
//!
//! Eq. (1-2) divide by v_x, so the lateral dynamics stiffen without bound as the vehicle stops.
//! Below `Integration::kinematic_speed` (0.5 m/s) the plant uses the kinematic single-track
//! model, no slip at either axle: ψ̇* = v_x tan δ / L and v_y* = b ψ̇*, towards which v_y and r
//! relax with time constant `kinematic_relaxation` (plus the rate of change of the targets),
//! and m v̇_x is the longitudinal force alone.
//! Above `Integration::dynamic_speed` (1.5 m/s) it is purely dynamic, and in between the two
//! models' derivatives are blended linearly in v_x. The dynamic model is never evaluated below
//! 0.5 m/s, so nothing divides by a small speed. Below 1.5 m/s the reported lateral forces are
//! those that produce the blended motion (eq. 3-4 solved for F_yf and F_yr); the kinematic part
//! is not friction-limited, which matters only for a vehicle turning hard at walking pace.
//!
//! The vehicle never reverses. When a sub-step would take v_x through zero, the crossing time is
//! found by regula falsi on the sub-step length, the state is integrated to it, and the plant
//! enters the **stopped** state: v_x = v_y = r = 0, position and heading frozen, brakes holding
//! (no force). That is how a run ends: [`PlantState::stopped`] becomes true and
//! [`Plant::stop_time`] records the instant. A stopped plant stays put under any braking or zero
//! torque; only a positive (driving) torque moves it off again. The plant does not model a
//! vehicle sliding backwards: a spin that takes v_x to zero ends the run the same way.

use super::actuator::Actuator;
use super::parameters::PlantParameters;
use super::tire::{TireModel, rear_slip_angle, wheel_slip_angle};
use crate::control::Command;
use crate::error::{Domain, Error, Result, finite};
use crate::planning::Point;
use crate::planning::friction::axle_utilization;

/// Longest step accepted by [`Plant::step`], s.
pub const MAX_DT: f64 = 1.0;

/// Deceleration assumed when bounding the stiffness over a step, m/s² (above any tyre's 2 g).
const DECELERATION_BOUND: f64 = 20.0;

/// What the plant is asked to do over one step (what a [`Command`] carries).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantInput {
    /// Commanded road-wheel angle δ, rad, positive left (clamped to the vehicle's limit).
    pub steering_angle: f64,
    /// Commanded total wheel torque, N·m, negative when braking.
    pub wheel_torque: f64,
}

impl From<&Command> for PlantInput {
    fn from(command: &Command) -> Self {
        PlantInput {
            steering_angle: command.steering_angle,
            wheel_torque: command.wheel_torque,
        }
    }
}

/// The plant's state (world frame, SI units).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Simulation time, s.
    pub time: f64,
    /// Position of the centre of gravity, m.
    pub position: Point,
    /// Heading ψ, rad, counter-clockwise from +x (continuous, not wrapped).
    pub heading: f64,
    /// Longitudinal body velocity v_x, m/s (≥ 0).
    pub vx: f64,
    /// Lateral body velocity v_y, m/s, positive left.
    pub vy: f64,
    /// Yaw rate ψ̇, rad/s, positive counter-clockwise.
    pub yaw_rate: f64,
    /// Actual road-wheel angle δ (the steering actuator's output), rad.
    pub steering_angle: f64,
    /// Rate of the actual road-wheel angle, rad/s.
    pub steering_rate: f64,
    /// Actual wheel torque (the torque actuator's output), N·m.
    pub wheel_torque: f64,
    /// True once the vehicle has come to rest (see the module documentation).
    pub stopped: bool,
}

impl PlantState {
    /// Driving straight at `speed` from `position` with heading `heading`, wheels straight.
    pub fn moving(position: Point, heading: f64, speed: f64) -> Self {
        PlantState {
            position,
            heading,
            vx: speed,
            ..PlantState::default()
        }
    }

    /// ½ m (v_x² + v_y²) + ½ I_z r², J.
    pub fn kinetic_energy(&self, m: f64, iz: f64) -> f64 {
        0.5 * m * (self.vx * self.vx + self.vy * self.vy) + 0.5 * iz * self.yaw_rate.powi(2)
    }
}

/// Forces on one axle, N, in its wheel frame (F_x along the wheel, F_y across it: for the rear
/// axle the body frame, for the front one the body frame turned by δ), and its friction-circle
/// utilisation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxleForces {
    /// Longitudinal force F_x, negative when braking.
    pub fx: f64,
    /// Lateral force F_y, positive left.
    pub fy: f64,
    /// Normal load F_z.
    pub fz: f64,
    /// Slip angle α of eq. (1-2), rad; 0 in the kinematic regime and at rest.
    pub slip_angle: f64,
    /// Eq. (20): √(F_x² + F_y²) / (μ F_z); above 1 the linear tyre has left the friction circle.
    /// Infinite for an axle that braking has lifted off the road (F_z = 0).
    pub utilization: f64,
}

/// Forces on both axles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TireForces {
    /// Front axle.
    pub front: AxleForces,
    /// Rear axle.
    pub rear: AxleForces,
}

impl TireForces {
    /// The specific force (a_x, a_y) in body axes, m/s², these forces give a vehicle of mass
    /// `m` with road-wheel angle `steering_angle`: their sum over m, the front ones turned by δ.
    pub fn specific_force(&self, steering_angle: f64, m: f64) -> (f64, f64) {
        let (front, rear) = (&self.front, &self.rear);
        let (sd, cd) = steering_angle.sin_cos();
        (
            (front.fx * cd - front.fy * sd + rear.fx) / m,
            (front.fx * sd + front.fy * cd + rear.fy) / m,
        )
    }
}

/// The integrated part of the state: x, y, ψ, v_x, v_y, r.
type Motion = [f64; 6];

/// Constants derived once from the parameters.
#[derive(Debug, Clone, Copy)]
struct Derived {
    inv_wheelbase: f64,
    /// 1 / kinematic_relaxation.
    inv_relaxation: f64,
    inv_m: f64,
    inv_iz: f64,
    /// Static loads m g b / L, m g a / L.
    fz_front: f64,
    fz_rear: f64,
    /// h / L: load moved to the front per newton of braking force.
    transfer: f64,
    /// η s / R_w and η (1 − s) / R_w: axle braking force per N·m of braking torque.
    brake_front: f64,
    brake_rear: f64,
    /// 1 / R_w: front driving force per N·m.
    drive: f64,
    /// Lateral eigenvalue bound times v_x: (C_f + C_r)/m + (a² C_f + b² C_r)/I_z, 1/s·m/s.
    stiffness: f64,
    /// 1 / (dynamic_speed − kinematic_speed).
    inv_blend: f64,
}

/// The simulated vehicle (see the module documentation).
///
/// Fixed-size state and no allocation per step: stepping is a few hundred floating-point
/// operations per sub-step.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParameters,
    derived: Derived,
    state: PlantState,
    steering: Actuator,
    torque: Actuator,
    stop_time: Option<f64>,
}

/// One evaluation of the dynamics.
struct Evaluation {
    rate: Motion,
    /// F_x, F_y, F_z and α of each axle (utilisation is computed only when asked for).
    front: [f64; 4],
    rear: [f64; 4],
}

impl Evaluation {
    fn forces(&self, mu: f64) -> TireForces {
        let axle = |[fx, fy, fz, slip_angle]: [f64; 4]| AxleForces {
            fx,
            fy,
            fz,
            slip_angle,
            utilization: axle_utilization(fx, fy, fz, mu),
        };
        TireForces {
            front: axle(self.front),
            rear: axle(self.rear),
        }
    }
}

impl Plant {
    /// A plant with parameters `params` starting from `initial` (its time, motion, steering
    /// angle and wheel torque; both actuators start at rest with their commands equal to those
    /// values). A plant starting at v_x = 0 starts stopped.
    pub fn new(params: PlantParameters, initial: &PlantState) -> Result<Self> {
        params.validate()?;
        let d = Domain::Simulation;
        finite(d, "time", initial.time)?;
        finite(d, "position", initial.position.x)?;
        finite(d, "position", initial.position.y)?;
        finite(d, "heading", initial.heading)?;
        finite(d, "speed", initial.vx)?;
        if initial.vx < 0.0 {
            return Err(Error::invalid(
                d,
                "speed",
                format!(
                    "must be >= 0 (the plant does not reverse), got {}",
                    initial.vx
                ),
            ));
        }
        finite(d, "lateral_velocity", initial.vy)?;
        finite(d, "yaw_rate", initial.yaw_rate)?;
        finite(d, "steering_angle", initial.steering_angle)?;
        finite(d, "wheel_torque", initial.wheel_torque)?;
        let v = &params.vehicle;
        let l = v.wheelbase();
        let (fz_front, fz_rear) = v.static_axle_loads();
        // The lateral model's diagonal at 1 m/s: the stiffness term is speed-independent.
        let unit_speed = v.single_track(1.0);
        let eta = v.brake_efficiency;
        let ig = &params.integration;
        let derived = Derived {
            inv_wheelbase: 1.0 / l,
            inv_relaxation: 1.0 / ig.kinematic_relaxation,
            inv_m: 1.0 / v.m,
            inv_iz: 1.0 / v.iz,
            fz_front,
            fz_rear,
            transfer: v.cg_height / l,
            brake_front: eta * v.front_brake_share / v.wheel_radius,
            brake_rear: eta * (1.0 - v.front_brake_share) / v.wheel_radius,
            drive: 1.0 / v.wheel_radius,
            stiffness: -(unit_speed.vy_vy + unit_speed.yaw_yaw_rate),
            inv_blend: 1.0 / (ig.dynamic_speed - ig.kinematic_speed),
        };
        let steering = Actuator::new(
            params.steering,
            v.max_steering_angle,
            initial.steering_angle,
        );
        let torque = Actuator::new(params.torque, f64::INFINITY, initial.wheel_torque);
        let stopped = initial.vx == 0.0;
        let state = PlantState {
            steering_angle: steering.output(),
            steering_rate: 0.0,
            wheel_torque: torque.output(),
            stopped,
            vx: initial.vx,
            vy: if stopped { 0.0 } else { initial.vy },
            yaw_rate: if stopped { 0.0 } else { initial.yaw_rate },
            ..*initial
        };
        Ok(Plant {
            params,
            derived,
            state,
            steering,
            torque,
            stop_time: stopped.then_some(initial.time),
        })
    }

    /// The parameters.
    pub fn parameters(&self) -> &PlantParameters {
        &self.params
    }

    /// The current state.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// True once the vehicle has come to rest.
    pub fn is_stopped(&self) -> bool {
        self.state.stopped
    }

    /// When the vehicle came to rest, s (None while moving).
    pub fn stop_time(&self) -> Option<f64> {
        self.stop_time
    }

    /// Tyre forces and utilisation at the current state, actuator outputs and road-wheel rate.
    pub fn forces(&self) -> TireForces {
        let s = &self.state;
        if s.stopped {
            return self.rest_forces();
        }
        let motion = [
            s.position.x,
            s.position.y,
            s.heading,
            s.vx,
            s.vy,
            s.yaw_rate,
        ];
        // The heading only turns the world-frame rates, which the forces do not depend on.
        let heading_unused = (0.0, 1.0);
        let steer = Steer::new(s.steering_angle, s.steering_rate);
        self.evaluate(&motion, heading_unused, &steer, s.wheel_torque)
            .forces(self.params.mu)
    }

    /// The specific force an accelerometer at the CG reads, (a_x, a_y) in body axes, m/s²: the
    /// tyre forces' sum over the mass (the front ones turned by δ), i.e. v̇_x − v_y r and
    /// v̇_y + v_x r of the dynamic model. 0 at rest.
    pub fn specific_force(&self) -> (f64, f64) {
        self.forces()
            .specific_force(self.state.steering_angle, self.params.vehicle.m)
    }

    /// Advances the plant by `dt` seconds with `input` held constant (after the actuators).
    ///
    /// Errors (Domain::Simulation) name the argument: `dt` must be finite, > 0 and ≤
    /// [`MAX_DT`]; both inputs must be finite. A non-finite state after the step (impossible for
    /// valid parameters and bounded inputs, which the property tests check) is a solver error.
    pub fn step(&mut self, dt: f64, input: &PlantInput) -> Result<&PlantState> {
        let d = Domain::Simulation;
        if !(dt.is_finite() && dt > 0.0 && dt <= MAX_DT) {
            return Err(Error::invalid(
                d,
                "dt",
                format!("must be finite and in (0, {MAX_DT}] s, got {dt}"),
            ));
        }
        finite(d, "steering_angle", input.steering_angle)?;
        finite(d, "wheel_torque", input.wheel_torque)?;
        let t0 = self.state.time;
        // Both delay lines are checked before either takes the command, so a full line leaves
        // the plant unchanged.
        self.steering.check_room()?;
        self.torque.check_room()?;
        self.steering.command_at(t0, input.steering_angle)?;
        self.torque.command_at(t0, input.wheel_torque)?;

        let n = self.substeps(dt);
        let h = dt / n as f64;
        for k in 0..n {
            let t = t0 + k as f64 * h;
            self.substep(t, h);
        }
        self.state.time = t0 + dt;
        let s = &self.state;
        let values = [
            s.position.x,
            s.position.y,
            s.heading,
            s.vx,
            s.vy,
            s.yaw_rate,
            s.steering_angle,
            s.wheel_torque,
        ];
        if values.iter().any(|v| !v.is_finite()) {
            return Err(Error::solver(
                d,
                "plant integrator",
                format!("non-finite state at t = {}: {s:?}", self.state.time),
            ));
        }
        Ok(&self.state)
    }

    /// Number of sub-steps for a step of `dt` from the current state.
    ///
    /// The lateral eigenvalues are bounded by λ = w(v)·stiffness / v (w the blend weight) plus
    /// the kinematic relaxation rate. Below the dynamic speed w(v)/v ≤ 1/dynamic_speed; above it
    /// λ grows as the vehicle slows, so the bound is taken at the lowest speed the step can
    /// reach at a deceleration of [`DECELERATION_BOUND`].
    fn substeps(&self, dt: f64) -> usize {
        let ig = &self.params.integration;
        let slowest = (self.state.vx - DECELERATION_BOUND * dt).max(ig.dynamic_speed);
        let lambda = self.derived.stiffness / slowest + self.derived.inv_relaxation;
        // n = ⌈dt / h⌉ with h = min(max_substep, stiffness_step / λ). dt ≤ MAX_DT and λ ≤ its
        // value at dynamic_speed bound the count; the cast saturates in any case.
        let n = (dt / ig.max_substep).max(dt * lambda / ig.stiffness_step);
        (n.ceil() as usize).max(1)
    }

    /// Weight of the dynamic model at speed `vx`: 0 below the kinematic speed, 1 above the
    /// dynamic speed, linear in between.
    fn blend(&self, vx: f64) -> f64 {
        let ig = &self.params.integration;
        ((vx - ig.kinematic_speed) * self.derived.inv_blend).clamp(0.0, 1.0)
    }

    /// Forces of a vehicle at rest: brakes holding, no force but the static loads.
    fn rest_forces(&self) -> TireForces {
        let axle = |fz| AxleForces {
            fz,
            ..AxleForces::default()
        };
        TireForces {
            front: axle(self.derived.fz_front),
            rear: axle(self.derived.fz_rear),
        }
    }

    /// One RK4 sub-step of length `h` starting at time `t`.
    fn substep(&mut self, t: f64, h: f64) {
        let targets = (self.steering.target(t), self.torque.target(t));
        let inputs = StageInputs::new(&self.steering, &self.torque, targets, h);
        let s0 = self.state;
        if s0.stopped && s0.wheel_torque > 0.0 {
            self.state.stopped = false;
            self.stop_time = None;
        }
        if !self.state.stopped {
            let start = [
                s0.position.x,
                s0.position.y,
                s0.heading,
                s0.vx,
                s0.vy,
                s0.yaw_rate,
            ];
            let end = self.rk4(&start, h, &inputs);
            let [_, _, _, vx_end, _, _] = end;
            if vx_end > 0.0 {
                self.set_motion(&end);
            } else {
                let (stop, at) = self.crossing(&start, h, targets, vx_end);
                self.set_motion(&stop);
                self.state.vx = 0.0;
                self.state.vy = 0.0;
                self.state.yaw_rate = 0.0;
                self.state.stopped = true;
                self.stop_time = Some(t + at);
            }
        }
        let [_, _, delta_end] = inputs.delta;
        let [_, _, rate_end] = inputs.delta_rate;
        let [_, _, torque_end] = inputs.torque;
        self.steering.set_output(delta_end);
        self.torque.set_output(torque_end);
        self.state.steering_angle = delta_end;
        self.state.steering_rate = rate_end;
        self.state.wheel_torque = torque_end;
    }

    fn set_motion(&mut self, m: &Motion) {
        let [x, y, psi, vx, vy, r] = *m;
        self.state.position = Point::new(x, y);
        self.state.heading = psi;
        self.state.vx = vx.max(0.0);
        self.state.vy = vy;
        self.state.yaw_rate = r;
    }

    /// The motion at the instant v_x reaches zero within a sub-step whose end speed is
    /// `vx_end` ≤ 0, and that instant's offset in the sub-step. Regula falsi on the sub-step
    /// length (exact in one pass when the deceleration is constant over the sub-step).
    fn crossing(&self, start: &Motion, h: f64, targets: (f64, f64), vx_end: f64) -> (Motion, f64) {
        let [_, _, _, vx_start, _, _] = *start;
        let (mut lo, mut v_lo) = (0.0, vx_start);
        let (mut hi, mut v_hi) = (h, vx_end);
        let mut best = (*start, 0.0);
        for _ in 0..4 {
            if v_lo <= 0.0 || v_lo - v_hi <= 0.0 {
                break;
            }
            let at = lo + (hi - lo) * v_lo / (v_lo - v_hi);
            let inputs = StageInputs::new(&self.steering, &self.torque, targets, at);
            let m = self.rk4(start, at, &inputs);
            best = (m, at);
            let [_, _, _, v, _, _] = m;
            if v.abs() <= 1e-9 {
                break;
            }
            if v > 0.0 {
                (lo, v_lo) = (at, v);
            } else {
                (hi, v_hi) = (at, v);
            }
        }
        best
    }

    /// Classical RK4 over `h` with the actuator outputs at the start, middle and end.
    fn rk4(&self, start: &Motion, h: f64, inputs: &StageInputs) -> Motion {
        let [d0, d1, d2] = inputs.delta;
        let [r0, r1, r2] = inputs.delta_rate;
        let [q0, q1, q2] = inputs.torque;
        // One sin_cos per sub-step: the later stages' δ differ from δ₀ by at most ṙ_max h.
        let s0 = Steer::new(d0, r0);
        let (s1, s2) = (s0.turned(d1 - d0, r1), s0.turned(d2 - d0, r2));
        let [_, _, psi0, _, _, _] = *start;
        let trig0 = psi0.sin_cos();
        let stage = |m: &Motion, steer: &Steer, torque| {
            let [_, _, psi, _, _, _] = *m;
            self.evaluate(m, rotate(trig0, psi - psi0), steer, torque)
                .rate
        };
        let k1 = self.evaluate(start, trig0, &s0, q0).rate;
        let k2 = stage(&axpy(start, 0.5 * h, &k1), &s1, q1);
        let k3 = stage(&axpy(start, 0.5 * h, &k2), &s1, q1);
        let k4 = stage(&axpy(start, h, &k3), &s2, q2);
        let mut out = *start;
        let stages = k1.iter().zip(&k2).zip(&k3).zip(&k4);
        for (o, (((a, b), c), d)) in out.iter_mut().zip(stages) {
            *o += h / 6.0 * (a + 2.0 * (b + c) + d);
        }
        out
    }

    /// Axle longitudinal force demands of a wheel torque, N.
    fn demands(&self, torque: f64) -> (f64, f64) {
        if torque < 0.0 {
            (
                self.derived.brake_front * torque,
                self.derived.brake_rear * torque,
            )
        } else {
            (self.derived.drive * torque, 0.0)
        }
    }

    /// Longitudinal forces and normal loads when each axle transmits at most μ F_z and F_z
    /// depends on the forces transmitted (load transfer): the exact solution of
    /// F_xi = clamp(d_i, ±μ F_zi(F_xf + F_xr)). With t = h/L, a saturated front axle gives
    /// F_xf = s μ (F_zf0 − t F_xr) / (1 + s μ t), a saturated rear one
    /// F_xr = s μ (F_zr0 + t F_xf) / (1 − s μ t) (s the sign of the demand), and both saturated
    /// F_xf + F_xr = μ (s_f F_zf0 + s_r F_zr0) / (1 − μ t (s_r − s_f)). The first consistent case
    /// is the solution (it is unique: the loads are monotone in the forces).
    fn friction_limited(&self, demand_f: f64, demand_r: f64) -> (f64, f64, f64, f64) {
        let mu = self.params.mu;
        let t = self.derived.transfer;
        let (z0f, z0r) = (self.derived.fz_front, self.derived.fz_rear);
        let fits = |fx: f64, fz: f64| fx.abs() <= mu * fz;
        let (sf, sr) = (demand_f.signum(), demand_r.signum());
        // Neither axle saturated.
        let (zf, zr) = self.loads(demand_f + demand_r);
        if fits(demand_f, zf) && fits(demand_r, zr) {
            return (demand_f, demand_r, zf, zr);
        }
        // Front saturated, rear not.
        let fxf = sf * mu * (z0f - t * demand_r) / (1.0 + sf * mu * t);
        let (zf, zr) = self.loads(fxf + demand_r);
        if fits(demand_r, zr) && demand_f.abs() >= fxf.abs() {
            return (sf * mu * zf, demand_r, zf, zr);
        }
        // Rear saturated, front not.
        let fxr = sr * mu * (z0r + t * demand_f) / (1.0 - sr * mu * t);
        let (zf, zr) = self.loads(demand_f + fxr);
        if fits(demand_f, zf) && demand_r.abs() >= fxr.abs() {
            return (demand_f, sr * mu * zr, zf, zr);
        }
        // Both saturated.
        let total = mu * (sf * z0f + sr * z0r) / (1.0 - mu * t * (sr - sf));
        let (zf, zr) = self.loads(total);
        (sf * mu * zf, sr * mu * zr, zf, zr)
    }

    /// Normal loads with the longitudinal load transfer of a total longitudinal force `fx`.
    fn loads(&self, fx: f64) -> (f64, f64) {
        let moved = self.derived.transfer * fx;
        (
            (self.derived.fz_front - moved).max(0.0),
            (self.derived.fz_rear + moved).max(0.0),
        )
    }

    /// The state derivative and the tyre forces at `motion` with road-wheel angle `delta`
    /// (rate `delta_rate`) and wheel torque `torque`.
    /// `trig` is (sin ψ, cos ψ).
    fn evaluate(
        &self,
        motion: &Motion,
        trig: (f64, f64),
        steer: &Steer,
        torque: f64,
    ) -> Evaluation {
        let [_, _, _, vx, vy, r] = *motion;
        let v = &self.params.vehicle;
        let p = &self.params;
        let dv = &self.derived;
        let (demand_f, demand_r) = self.demands(torque);

        // Longitudinal forces actually transmitted and the loads they produce.
        let (mut fxf, mut fxr, fzf, fzr) = match p.tire {
            TireModel::Linear => {
                let (zf, zr) = self.loads(demand_f + demand_r);
                (demand_f, demand_r, zf, zr)
            }
            TireModel::Fiala => self.friction_limited(demand_f, demand_r),
        };

        let w = self.blend(vx);
        let (sd, cd) = (steer.sin, steer.cos);
        let (mut fyf, mut fyr, mut alpha_f, mut alpha_r) = (0.0, 0.0, 0.0, 0.0);
        if w > 0.0 {
            // w > 0 implies v_x > kinematic_speed > 0: eq. (1-2) are safe.
            alpha_f = wheel_slip_angle(vx, vy, r, v.a, sd, cd);
            alpha_r = rear_slip_angle(vx, vy, r, v.b);
            (fxf, fyf) = p.tire.forces(fxf, alpha_f, v.c_af, fzf, p.mu);
            (fxr, fyr) = p.tire.forces(fxr, alpha_r, v.c_ar, fzr, p.mu);
        }
        // The front forces act in the wheel frame, rotated by δ into the body frame.
        let front_x = fxf * cd - fyf * sd;
        let front_y = fxf * sd + fyf * cd;
        // The v_y r coupling belongs to the dynamic model; fading it with w keeps the blend
        // dissipative (the kinematic model has no lateral slip to couple).
        let vx_dot = (front_x + fxr) * dv.inv_m + w * vy * r;

        let (mut vy_dot, mut r_dot) = (0.0, 0.0);
        if w > 0.0 {
            vy_dot = w * ((front_y + fyr) * dv.inv_m - vx * r);
            r_dot = w * ((v.a * front_y - v.b * fyr) * dv.inv_iz);
        }
        if w < 1.0 {
            // Kinematic single track: no slip at either axle.
            let tan = sd / cd;
            let r_kin = vx * tan * dv.inv_wheelbase;
            let r_kin_dot = (vx_dot * tan + vx * steer.rate * (1.0 + tan * tan)) * dv.inv_wheelbase;
            let relax = dv.inv_relaxation;
            vy_dot += (1.0 - w) * ((v.b * r_kin - vy) * relax + v.b * r_kin_dot);
            r_dot += (1.0 - w) * ((r_kin - r) * relax + r_kin_dot);
            // The lateral forces that produce this motion (the balances solved for the body-
            // frame front and rear lateral forces; the front one rotated back to the wheel).
            let fy_total = v.m * (vy_dot + vx * r);
            let moment = v.iz * r_dot;
            let front_body = (v.b * fy_total + moment) * dv.inv_wheelbase;
            fyr = (v.a * fy_total - moment) * dv.inv_wheelbase;
            fyf = (front_body - fxf * sd) / cd;
        }

        let (sin, cos) = trig;
        let rate = [
            vx * cos - vy * sin,
            vx * sin + vy * cos,
            r,
            vx_dot,
            vy_dot,
            r_dot,
        ];
        Evaluation {
            rate,
            front: [fxf, fyf, fzf, alpha_f],
            rear: [fxr, fyr, fzr, alpha_r],
        }
    }
}

/// The sine, cosine and rate of the road-wheel angle at one stage.
struct Steer {
    sin: f64,
    cos: f64,
    rate: f64,
}

impl Steer {
    fn new(angle: f64, rate: f64) -> Self {
        let (sin, cos) = angle.sin_cos();
        Steer { sin, cos, rate }
    }

    /// The steer of angle δ + `d`, with rate `rate`.
    fn turned(&self, d: f64, rate: f64) -> Self {
        let (sin, cos) = rotate((self.sin, self.cos), d);
        Steer { sin, cos, rate }
    }
}

/// Actuator outputs at the three RK4 stage times (start, middle, end of a sub-step).
struct StageInputs {
    delta: [f64; 3],
    delta_rate: [f64; 3],
    torque: [f64; 3],
}

impl StageInputs {
    /// The actuator outputs over a sub-step of length `h` from the actuators' current outputs
    /// towards constant targets.
    fn new(steering: &Actuator, torque: &Actuator, targets: (f64, f64), h: f64) -> Self {
        let (steer_target, torque_target) = targets;
        let (d0, r0) = steering.response(steer_target, 0.0);
        let (d1, r1) = steering.response(steer_target, 0.5 * h);
        let (d2, r2) = steering.response(steer_target, h);
        let (q0, _) = torque.response(torque_target, 0.0);
        let (q1, _) = torque.response(torque_target, 0.5 * h);
        let (q2, _) = torque.response(torque_target, h);
        StageInputs {
            delta: [d0, d1, d2],
            delta_rate: [r0, r1, r2],
            torque: [q0, q1, q2],
        }
    }
}

/// (sin, cos) of ψ₀ + Δ from those of ψ₀: a Taylor series for the small Δ of one sub-step
/// (error below 2·10⁻¹⁵ for |Δ| < 0.01), `sin_cos` otherwise.
fn rotate((sin0, cos0): (f64, f64), d: f64) -> (f64, f64) {
    let (sd, cd) = if d.abs() < 0.01 {
        let d2 = d * d;
        (
            d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0)),
            1.0 - d2 / 2.0 * (1.0 - d2 / 12.0),
        )
    } else {
        d.sin_cos()
    };
    (sin0 * cd + cos0 * sd, cos0 * cd - sin0 * sd)
}

/// x + a·k.
fn axpy(x: &Motion, a: f64, k: &Motion) -> Motion {
    let mut out = *x;
    for (o, ki) in out.iter_mut().zip(k) {
        *o += a * ki;
    }
    out
}

#[cfg(test)]
mod tests;
