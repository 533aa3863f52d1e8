//! The supervisor: a deterministic, sans-IO state machine (model: quinn-proto).
//!
//! The caller feeds it frames ([`Supervisor::handle_frame`]), clock ticks
//! ([`Supervisor::handle_tick`], at least every [`Supervisor::poll_timeout`]), local triggers
//! ([`Supervisor::handle_local_trigger`]) and planning results ([`Supervisor::handle_plan`]),
//! and drains [`Output`]s with [`Supervisor::poll_output`]. It never reads a clock and never
//! touches a socket; `now` is a monotonic time since an arbitrary origin.
//!
//! ```text
//!   PASSIVE ──trigger──▶ ACTIVE ──standstill──▶ STOPPED ──EstopReset(token) at standstill──▶ PASSIVE
//! ```
//!
//! * PASSIVE: every frame is forwarded unchanged (see [`crate::rules`]). The supervisor arms
//!   once it has seen the autonomy's BrakeCmd, ThrottleCmd and SteeringCmd (with EN set, by
//!   default). It keeps a stop plan ready from the latest SafePath and Pose.
//! * Triggers: an EstopTrigger frame (either bus), silence of any of the three commands for
//!   `command_timeout` while armed, or a local trigger (SIGUSR1, GPIO).
//! * ACTIVE: the autonomy's frames are blocked; the gateway sends its own BrakeCmd,
//!   ThrottleCmd and SteeringCmd every `command_period` with EN set, IGNORE and CLEAR clear,
//!   each COUNT continuing from the last forwarded autonomy value; reports still reach the
//!   autonomy. A [`StopController`] computes the commands every control period: the
//!   path-tracking controller along the ready plan when there is one (and a tracker is
//!   installed), else the straight fallback. When the tracker rejects its measurements (a
//!   [`Status::Fallback`] command: stale or invalid pose, speed, …) the straight fallback takes
//!   over for good, continuing from the current deceleration. While tracking, a material
//!   difference between the measured state and the plan asks for a replan (see
//!   [`crate::settings::ReplanSettings`]), made off the control loop and swapped in by the tracker;
//!   the count is reported in EstopStatus.
//! * STOPPED: the brake is held (at the largest allowed torque if the car creeps) and Park
//!   requested until an EstopReset with the configured token arrives at standstill. Nothing
//!   from the autonomy ever ends a stop.

use std::collections::VecDeque;
use std::time::Duration;

use estop_core::control::{Command, Measurement, Status};

use crate::codec::Gear;
use crate::codec::Message;
use crate::codec::dbw_command::{BrakeCmd, COUNT_BYTE, GearCmd, SteeringCmd, ThrottleCmd};
use crate::codec::dbw_report::{GearReport, Gyro, SteeringReport, WheelSpeed};
use crate::codec::estop::{Cause, EstopReset, EstopStatus, EstopTrigger, PlanSource, StateCode};
use crate::codec::pose::{Pose, PoseMotion};
use crate::codec::safe_path::{SafePathHeader, SafePathPoint};
use crate::frame::{Bus, CanFrame};
use crate::measurement::MeasurementState;
use crate::planning::{PlanOutcome, PlanRequest};
use crate::rules::{self, Mode, Verdict};
use crate::safe_path::{Intake, SafePathAssembler, WorldPath, to_world};
use crate::stop::fallback::FallbackStop;
use crate::stop::{NoTracker, ReadyPlan, StopController, TrackerFactory};

pub use crate::settings::{Settings, SettingsError};

/// Supervisor state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// Transparent pass-through.
    Passive,
    /// Driving the DBW modules to a stop.
    Active,
    /// Holding the vehicle at standstill.
    Stopped,
}

impl State {
    /// The forwarding mode of this state.
    pub fn mode(self) -> Mode {
        match self {
            State::Passive => Mode::Passive,
            State::Active | State::Stopped => Mode::Takeover,
        }
    }

    fn code(self) -> StateCode {
        match self {
            State::Passive => StateCode::Passive,
            State::Active => StateCode::Active,
            State::Stopped => StateCode::Stopped,
        }
    }
}

/// A local trigger input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LocalTrigger {
    /// SIGUSR1.
    Signal,
    /// The GPIO trigger input.
    Gpio,
    /// A stop that a restart of the gateway interrupted (the shell's stop marker: the gateway's
    /// `resume` module).
    Resume,
}

/// Why an EstopReset was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ResetRejection {
    /// Resets are not accepted from this bus.
    Bus,
    /// The gateway is not STOPPED.
    NotStopped,
    /// Wrong token.
    Token,
    /// The vehicle is not (known to be) at standstill.
    Moving,
}

/// Something worth logging.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The autonomy's commands have been seen: silence now triggers.
    Armed,
    /// The autonomy disengaged (EN clear on all commands): silence no longer triggers.
    Disarmed,
    /// The stop started.
    Triggered {
        /// What triggered it.
        cause: Cause,
        /// Which stop is used.
        source: PlanSource,
    },
    /// A trigger arrived while already stopping (it changes nothing).
    TriggerWhileActive(Cause),
    /// ACTIVE → STOPPED.
    Stopped,
    /// STOPPED → PASSIVE.
    Reset,
    /// An EstopReset was ignored.
    ResetRejected(ResetRejection),
    /// A SafePath completed.
    PathReceived {
        /// Sequence id.
        seq: u8,
        /// Number of points.
        points: usize,
    },
    /// A SafePath completed but its pose stamp is unknown or too old.
    PathRejected {
        /// Sequence id.
        seq: u8,
    },
    /// A stop plan is ready.
    PlanReady {
        /// Request id.
        id: u64,
    },
    /// Planning failed.
    PlanFailed {
        /// Request id.
        id: u64,
        /// The planner's error.
        error: String,
    },
    /// The controller returned a non-finite command; a safe one was substituted.
    NonFiniteCommand,
    /// The path-tracking controller rejected its measurement: the straight fallback took over.
    TrackerFallback {
        /// The rejected field ("position", "speed", …), or "pose_jump" when the INS pose jumped
        /// during the stop.
        fault: &'static str,
    },
    /// The state differs materially from the plan: a replan was requested.
    ReplanRequested {
        /// Request id.
        id: u64,
        /// Measured minus planned speed, m/s.
        speed_error: f64,
        /// Lateral error e₁, m.
        lateral_error: f64,
        /// Heading error e₂, rad.
        heading_error: f64,
    },
    /// A replan is being followed.
    Replanned {
        /// Request id.
        id: u64,
    },
}

/// What the caller must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Forward a received frame, unchanged, to `to`.
    Forward {
        /// Destination bus.
        to: Bus,
        /// The frame as received.
        frame: CanFrame,
    },
    /// Send one of the gateway's own frames.
    Transmit {
        /// Destination bus.
        bus: Bus,
        /// The frame.
        frame: CanFrame,
    },
    /// Run a planning job off the frame path and hand back the outcome.
    Plan(PlanRequest),
    /// Log.
    Event(Event),
}

/// The three commands whose silence triggers the stop, in COUNT order.
const WATCHED: [u16; 3] = [BrakeCmd::ID, ThrottleCmd::ID, SteeringCmd::ID];

/// The last forwarded command of one ID.
#[derive(Debug, Clone, Copy, Default)]
struct Watch {
    /// When the last sign of life of this ID arrived.
    seen: Option<Duration>,
    /// The last forwarded COUNT (whatever it was: the takeover continues from it).
    count: Option<u8>,
    enabled: bool,
    /// The autonomy's COUNT has been seen rolling (+1 per frame) on this ID.
    counting: bool,
}

/// How long a planning job may stay unanswered before another is issued.
const PLAN_RETRY: Duration = Duration::from_secs(1);
/// Waypoints closer than this ahead of the vehicle are dropped when planning from the current
/// position, m.
const MIN_AHEAD: f64 = 0.5;

/// The state machine.
pub struct Supervisor {
    s: Settings,
    state: State,
    cause: Cause,
    source: PlanSource,
    watches: [Watch; 3],
    armed: bool,
    last_steering_command: Option<f64>,
    meas: MeasurementState,
    assembler: SafePathAssembler,
    path: Option<WorldPath>,
    path_dirty: bool,
    next_plan_id: u64,
    outstanding: Option<(u64, Duration)>,
    last_plan_request: Option<Duration>,
    plan: Option<ReadyPlan>,
    plan_failed: bool,
    tracking_origin: Duration,
    last_replan_request: Option<Duration>,
    replans: u8,
    tracker: Box<dyn TrackerFactory>,
    controller: Option<Box<dyn StopController>>,
    command: Command,
    held_steering: f64,
    sent_steering: Option<(Duration, f64)>,
    counts: [u8; 3],
    parked: bool,
    standstill_since: Option<Duration>,
    /// The INS pose jumps counted when the stop began (see [`MeasurementState::pose_jumps`]).
    pose_jumps_at_trigger: u32,
    next_control: Option<Duration>,
    next_command: Duration,
    next_status: Duration,
    deadline_misses: u64,
    blocked: u64,
    status_counter: u8,
    out: VecDeque<Output>,
}

impl std::fmt::Debug for Supervisor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Supervisor")
            .field("state", &self.state)
            .field("cause", &self.cause)
            .field("source", &self.source)
            .field("armed", &self.armed)
            .finish_non_exhaustive()
    }
}

impl Supervisor {
    /// A supervisor with no path-tracking controller (every stop is the fallback).
    pub fn new(settings: Settings) -> Result<Self, SettingsError> {
        Self::with_tracker(settings, Box::new(NoTracker))
    }

    /// A supervisor whose stops along a ready plan use `tracker`.
    pub fn with_tracker(
        settings: Settings,
        tracker: Box<dyn TrackerFactory>,
    ) -> Result<Self, SettingsError> {
        settings.validate()?;
        let meas = MeasurementState::new(
            settings.measurement_max_age,
            settings.vehicle.wheel_radius,
            settings.vehicle.steering_ratio,
        );
        Ok(Supervisor {
            s: settings,
            state: State::Passive,
            cause: Cause::None,
            source: PlanSource::None,
            watches: [Watch::default(); 3],
            armed: false,
            last_steering_command: None,
            meas,
            assembler: SafePathAssembler::default(),
            path: None,
            path_dirty: false,
            next_plan_id: 1,
            outstanding: None,
            last_plan_request: None,
            plan: None,
            plan_failed: false,
            tracking_origin: Duration::ZERO,
            last_replan_request: None,
            replans: 0,
            tracker,
            controller: None,
            command: Command::default(),
            held_steering: 0.0,
            sent_steering: None,
            counts: [0; 3],
            parked: false,
            standstill_since: None,
            pose_jumps_at_trigger: 0,
            next_control: None,
            next_command: Duration::ZERO,
            next_status: Duration::ZERO,
            deadline_misses: 0,
            blocked: 0,
            status_counter: 0,
            out: VecDeque::new(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.s
    }

    /// Current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// What triggered the current stop.
    pub fn cause(&self) -> Cause {
        self.cause
    }

    /// The stop in use (ACTIVE, STOPPED) or that a trigger would use now (PASSIVE).
    pub fn plan_source(&self, now: Duration) -> PlanSource {
        match self.state {
            State::Passive => self.decide(now).0,
            State::Active | State::Stopped => self.source,
        }
    }

    /// True when silence of the autonomy would trigger.
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// True when a stop plan along a fresh SafePath is ready.
    pub fn plan_ready(&self, now: Duration) -> bool {
        self.usable_plan(now).is_some()
    }

    /// Control periods missed so far.
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Measured speed, if known.
    pub fn speed(&self, now: Duration) -> Option<f64> {
        self.meas.speed(now)
    }

    /// The latest (limited) command of the stop controller.
    pub fn command(&self) -> &Command {
        &self.command
    }

    /// Replans followed since the trigger.
    pub fn replans(&self) -> u8 {
        self.replans
    }

    /// Next output, if any.
    pub fn poll_output(&mut self) -> Option<Output> {
        self.out.pop_front()
    }

    /// The latest time by which [`Supervisor::handle_tick`] must be called.
    pub fn poll_timeout(&self) -> Duration {
        let mut due = self.next_status;
        if let Some(c) = self.next_control {
            due = due.min(c);
        } else {
            due = Duration::ZERO;
        }
        if self.state != State::Passive {
            due = due.min(self.next_command);
        }
        if let Some(silence) = self.silence_deadline() {
            due = due.min(silence);
        }
        due
    }

    /// A frame received on `bus` at `now`.
    pub fn handle_frame(&mut self, now: Duration, bus: Bus, frame: CanFrame) {
        // A deadline that has passed counts before the frame: a late command never cancels
        // the silence it ends.
        self.check_silence(now);
        let verdict = rules::verdict(self.state.mode(), bus, &frame, &self.s.forward_when_active);
        match verdict {
            Verdict::Forward => self.out.push_back(Output::Forward {
                to: bus.other(),
                frame,
            }),
            Verdict::Block => {
                if bus == Bus::Autonomy {
                    self.blocked = self.blocked.saturating_add(1);
                }
            }
        }
        self.observe(now, bus, &frame, verdict);
    }

    /// The clock: call at least every control period and by [`Supervisor::poll_timeout`].
    pub fn handle_tick(&mut self, now: Duration) {
        self.check_silence(now);
        let period = self.s.control_period;
        let control_due = match self.next_control {
            None => {
                self.next_control = Some(now + period);
                self.next_status = now;
                true
            }
            Some(due) if now >= due => {
                let late = (now - due).as_nanos() / period.as_nanos().max(1);
                // Every whole period skipped is a missed deadline.
                self.deadline_misses = self
                    .deadline_misses
                    .saturating_add(u64::try_from(late).unwrap_or(u64::MAX));
                let skip = u32::try_from(late).unwrap_or(u32::MAX).saturating_add(1);
                self.next_control = Some(due + period.saturating_mul(skip));
                true
            }
            Some(_) => false,
        };
        if control_due && self.state != State::Passive {
            self.control_step(now);
        }
        if self.state != State::Passive && now >= self.next_command {
            self.emit_commands(now);
            self.next_command = (self.next_command + self.s.command_period).max(now);
        }
        if now >= self.next_status {
            self.emit_status(now);
            self.next_status = (self.next_status + self.s.status_period).max(now);
        }
        if self.state == State::Passive {
            self.maybe_request_plan(now);
        }
    }

    /// A local trigger (SIGUSR1, GPIO, or a stop resumed after a restart).
    pub fn handle_local_trigger(&mut self, now: Duration, input: LocalTrigger) {
        self.trigger(
            now,
            match input {
                LocalTrigger::Signal => Cause::LocalSignal,
                LocalTrigger::Gpio => Cause::Gpio,
                LocalTrigger::Resume => Cause::Resumed,
            },
        );
    }

    /// The outcome of a planning job: in PASSIVE the plan kept ready, while tracking a replan
    /// (a failed replan keeps the current plan).
    pub fn handle_plan(&mut self, _now: Duration, outcome: PlanOutcome) {
        if self.outstanding.map(|(id, _)| id) != Some(outcome.id) {
            return;
        }
        self.outstanding = None;
        let id = outcome.id;
        let ready = outcome.result.map(|plan| ReadyPlan {
            id,
            plan,
            start: outcome.start,
            origin: outcome.origin,
        });
        match (self.state, ready) {
            (State::Passive, Ok(plan)) => {
                self.plan = Some(plan);
                self.plan_failed = false;
                self.event(Event::PlanReady { id });
            }
            (State::Passive, Err(e)) => {
                self.plan = None;
                self.plan_failed = true;
                self.event(Event::PlanFailed {
                    id,
                    error: e.to_string(),
                });
            }
            (State::Active, Ok(plan)) if self.source == PlanSource::SafePath => {
                if let Some(c) = self.controller.as_mut()
                    && c.replan(plan)
                {
                    self.replans = self.replans.saturating_add(1);
                    self.event(Event::Replanned { id });
                }
            }
            (State::Active, Err(e)) => self.event(Event::PlanFailed {
                id,
                error: e.to_string(),
            }),
            // The fallback took over meanwhile, or the car has stopped.
            (State::Active | State::Stopped, _) => {}
        }
    }

    fn event(&mut self, e: Event) {
        self.out.push_back(Output::Event(e));
    }

    fn silence_deadline(&self) -> Option<Duration> {
        if self.state != State::Passive || !self.armed {
            return None;
        }
        self.watches
            .iter()
            .filter_map(|w| w.seen)
            .min()
            .map(|seen| seen + self.s.command_timeout + Duration::from_nanos(1))
    }

    fn check_silence(&mut self, now: Duration) {
        if let Some(deadline) = self.silence_deadline()
            && now >= deadline
        {
            self.trigger(now, Cause::CommandTimeout);
        }
    }

    fn observe(&mut self, now: Duration, bus: Bus, frame: &CanFrame, verdict: Verdict) {
        let Some(id) = frame.standard_data_id() else {
            return;
        };
        match (bus, id) {
            (Bus::Autonomy, _) if WATCHED.contains(&id) && verdict == Verdict::Forward => {
                self.observe_command(now, id, frame);
            }
            (Bus::Vehicle, SteeringReport::ID) => {
                if let Ok(r) = SteeringReport::decode(frame) {
                    self.meas.steering_report(now, &r);
                }
            }
            (Bus::Vehicle, WheelSpeed::ID) => {
                if let Ok(w) = WheelSpeed::decode(frame) {
                    self.meas.wheel_speed(now, &w);
                }
            }
            (Bus::Vehicle, Gyro::ID) => {
                if let Ok(g) = Gyro::decode(frame) {
                    self.meas.gyro(now, &g);
                }
            }
            (Bus::Vehicle, GearReport::ID) => {
                if let Ok(g) = GearReport::decode(frame) {
                    self.parked = g.state == Gear::Park;
                }
            }
            (_, Pose::ID) => {
                if let Ok(p) = Pose::decode(frame) {
                    self.meas.pose(now, &p);
                }
            }
            (_, PoseMotion::ID) => {
                if let Ok(m) = PoseMotion::decode(frame) {
                    self.meas.pose_motion(now, &m);
                }
            }
            (Bus::Autonomy, SafePathHeader::ID) if self.state == State::Passive => {
                if let Ok(h) = SafePathHeader::decode(frame) {
                    self.assembler.header(&h);
                }
            }
            (Bus::Autonomy, SafePathPoint::ID) if self.state == State::Passive => {
                if let Ok(p) = SafePathPoint::decode(frame) {
                    let intake = self.assembler.point(&p);
                    self.path_intake(now, intake);
                }
            }
            // Any frame with the trigger's ID triggers (dbc/estop.dbc): a short or corrupt
            // trigger is still somebody asking for a stop.
            (_, EstopTrigger::ID) => {
                self.trigger(now, Cause::TriggerFrame);
            }
            (_, EstopReset::ID) => {
                if let Ok(r) = EstopReset::decode(frame) {
                    self.reset(now, bus, r.token);
                }
            }
            _ => {}
        }
    }

    fn observe_command(&mut self, now: Duration, id: u16, frame: &CanFrame) {
        let enabled = match id {
            BrakeCmd::ID => BrakeCmd::decode(frame).map(|c| c.enable),
            ThrottleCmd::ID => ThrottleCmd::decode(frame).map(|c| c.enable),
            _ => SteeringCmd::decode(frame).map(|c| {
                self.last_steering_command = Some(c.angle);
                c.enable
            }),
        };
        let Ok(enabled) = enabled else {
            // A malformed command does not count as a sign of life.
            return;
        };
        let slot = WATCHED.iter().position(|&w| w == id);
        if let Some(w) = slot.and_then(|i| self.watches.get_mut(i)) {
            let count = frame.data().get(COUNT_BYTE).copied();
            let follows = matches!((w.count, count), (Some(p), Some(c)) if c == p.wrapping_add(1));
            // Once the autonomy's COUNT is seen rolling, a command that breaks it (a frozen
            // counter, or a babbling controller's random ones) is no sign of life: the DBW's
            // counter watchdog refuses such commands too. An autonomy that never rolls its
            // counter (COUNT is optional) is judged by its frames alone.
            w.counting |= follows;
            if follows || !w.counting {
                w.seen = Some(now);
            }
            w.count = count;
            w.enabled = enabled;
        }
        let all_seen = self.watches.iter().all(|w| w.seen.is_some());
        let any_enabled = self.watches.iter().any(|w| w.enabled);
        let arm = all_seen && (any_enabled || !self.s.arm_requires_enable);
        if arm != self.armed && self.state == State::Passive {
            // Disarm only on an explicit disengagement, never on silence.
            if arm || (all_seen && !any_enabled) {
                self.armed = arm;
                self.event(if arm { Event::Armed } else { Event::Disarmed });
            }
        }
    }

    fn path_intake(&mut self, now: Duration, intake: Intake) {
        let Intake::Complete {
            seq,
            pose_stamp,
            points,
        } = intake
        else {
            return;
        };
        match self
            .meas
            .pose_with_stamp(now, pose_stamp, self.s.path_max_age)
        {
            Some((pose, at)) => {
                let n = points.len();
                self.path = Some(WorldPath {
                    seq,
                    points: to_world(&pose, &points),
                    pose_time: at,
                });
                self.path_dirty = true;
                self.event(Event::PathReceived { seq, points: n });
            }
            None => self.event(Event::PathRejected { seq }),
        }
    }

    fn usable_plan(&self, now: Duration) -> Option<&ReadyPlan> {
        let path = self.path.as_ref()?;
        if now.saturating_sub(path.pose_time) > self.s.path_max_age {
            return None;
        }
        self.plan
            .as_ref()
            .filter(|p| now.saturating_sub(p.start) <= self.s.path_max_age)
    }

    /// The stop a trigger at `now` would use, with the plan for a path-tracking stop.
    fn decide(&self, now: Duration) -> (PlanSource, Option<&ReadyPlan>) {
        let Some(path) = &self.path else {
            return (PlanSource::FallbackNoPath, None);
        };
        if now.saturating_sub(path.pose_time) > self.s.path_max_age {
            return (PlanSource::FallbackStalePath, None);
        }
        match self.usable_plan(now) {
            Some(plan) if self.tracker.available() => (PlanSource::SafePath, Some(plan)),
            Some(_) => (PlanSource::FallbackNoTracker, None),
            None if self.plan.is_some() => (PlanSource::FallbackStalePath, None),
            // Planning failed, or the first plan of this path is not back yet.
            None => (PlanSource::FallbackPlanError, None),
        }
    }

    fn maybe_request_plan(&mut self, now: Duration) {
        let Some(path) = &self.path else { return };
        if now.saturating_sub(path.pose_time) > self.s.path_max_age {
            return;
        }
        if let Some((_, at)) = self.outstanding
            && now.saturating_sub(at) < PLAN_RETRY
        {
            return;
        }
        let periodic = self
            .last_plan_request
            .is_none_or(|at| now.saturating_sub(at) >= self.s.replan_period);
        if !(self.path_dirty || periodic) {
            return;
        }
        let (Some(pose), Some(speed)) = (self.meas.pose_at(now), self.meas.speed(now)) else {
            return;
        };
        let request = plan_request(
            self.next_plan_id,
            path,
            pose.position,
            pose.heading,
            speed,
            now,
            now,
            self.s.plan_options,
        );
        self.next_plan_id += 1;
        self.outstanding = Some((request.id, now));
        self.last_plan_request = Some(now);
        self.path_dirty = false;
        self.out.push_back(Output::Plan(request));
    }

    /// While tracking: asks for a replan from the measured state when it differs materially
    /// from the plan at the closest point (see [`crate::settings::ReplanSettings`]).
    fn maybe_replan(&mut self, now: Duration, m: &Measurement, command: &Command) {
        let r = self.s.replan;
        if !r.enabled
            || self
                .outstanding
                .is_some_and(|(_, at)| now.saturating_sub(at) < PLAN_RETRY)
            || self
                .last_replan_request
                .is_some_and(|at| now.saturating_sub(at) < r.interval)
            || !(m.speed.is_finite() && m.speed >= r.min_speed)
        {
            return;
        }
        let t = &command.tracking;
        let speed_error = m.speed - t.reference_speed;
        let material = speed_error.abs() > r.speed_error
            || t.e1.abs() > r.lateral_error
            || t.e2.abs() > r.heading_error;
        // The path held since the trigger: the stop is committed to it, however old it gets.
        let Some(path) = self.path.as_ref().filter(|_| material) else {
            return;
        };
        let acceleration = self
            .controller
            .as_ref()
            .and_then(|c| c.planned_acceleration())
            .unwrap_or(0.0);
        let options = estop_core::planning::StopOptions {
            start_acceleration: acceleration,
            ..self.s.plan_options
        };
        let request = plan_request(
            self.next_plan_id,
            path,
            m.position,
            m.heading,
            m.speed,
            now,
            self.tracking_origin,
            options,
        );
        self.next_plan_id += 1;
        self.outstanding = Some((request.id, now));
        self.last_replan_request = Some(now);
        self.event(Event::ReplanRequested {
            id: request.id,
            speed_error,
            lateral_error: t.e1,
            heading_error: t.e2,
        });
        self.out.push_back(Output::Plan(request));
    }

    fn trigger(&mut self, now: Duration, cause: Cause) {
        if self.state != State::Passive {
            self.event(Event::TriggerWhileActive(cause));
            return;
        }
        self.state = State::Active;
        self.cause = cause;
        self.standstill_since = None;
        self.pose_jumps_at_trigger = self.meas.pose_jumps();
        self.held_steering = self
            .meas
            .steering_angle(now)
            .or(self
                .last_steering_command
                .map(|a| a / self.s.vehicle.steering_ratio))
            .unwrap_or(0.0);
        let measurement = self.meas.measurement(now, self.held_steering);
        let (mut source, with_plan) = self.decide(now);
        let with_plan = with_plan.is_some();
        // A planning job still running was asked for in PASSIVE: its result is not used.
        self.outstanding = None;
        self.last_replan_request = None;
        self.replans = 0;
        let plan = if with_plan { self.plan.take() } else { None };
        let tracker = plan.and_then(|p| {
            self.tracking_origin = p.origin;
            self.tracker.tracker(&p, now, &measurement)
        });
        self.controller = match tracker {
            Some(t) => Some(t),
            None => {
                if source == PlanSource::SafePath {
                    source = PlanSource::FallbackNoTracker;
                }
                Some(Box::new(FallbackStop::new(
                    self.s.fallback,
                    self.s.vehicle,
                    now,
                    &measurement,
                    self.held_steering,
                )))
            }
        };
        self.source = source;
        for (count, w) in self.counts.iter_mut().zip(self.watches.iter()) {
            *count = w.count.map_or(0, |c| c.wrapping_add(1));
        }
        self.sent_steering = self.last_steering_command.map(|a| (now, a));
        self.event(Event::Triggered { cause, source });
        // The first commands go out now, not at the next period.
        self.control_step(now);
        self.emit_commands(now);
        self.next_command = now + self.s.command_period;
    }

    fn control_step(&mut self, now: Duration) {
        let measurement: Measurement = self.meas.measurement(now, self.held_steering);
        let raw = match (self.state, self.controller.as_mut()) {
            (State::Active, Some(c)) => {
                let command = c.step(now, &measurement);
                if self.source != PlanSource::SafePath {
                    command
                } else if self.meas.pose_jumps() != self.pose_jumps_at_trigger {
                    // The INS jumped during the stop: the pose can no longer be trusted to steer
                    // by, so the straight stop takes over from the last command sent.
                    let previous = self.command;
                    self.tracker_fallback(now, &measurement, &previous, "pose_jump")
                } else if let Status::Fallback(fault) = command.status {
                    self.tracker_fallback(now, &measurement, &command, fault.name())
                } else {
                    self.maybe_replan(now, &measurement, &command);
                    command
                }
            }
            _ => {
                // Holding: if the car creeps (a slope the hold torque cannot hold), brake with
                // everything the limits allow.
                let creeping = self
                    .meas
                    .speed(now)
                    .is_some_and(|v| v.abs() >= self.s.standstill_speed);
                let brake = if creeping {
                    self.s.max_brake_torque
                } else {
                    self.s.hold_brake_torque
                };
                Command {
                    steering_angle: self.command.steering_angle,
                    steering_wheel_angle: self.command.steering_wheel_angle,
                    wheel_torque: -brake,
                    brake_torque: brake,
                    throttle: 0.0,
                    tracking: self.command.tracking,
                    status: Status::Standstill,
                }
            }
        };
        self.command = self.limit(raw);
        if self.state == State::Active {
            if self.meas.at_standstill(now, self.s.standstill_speed) {
                let since = *self.standstill_since.get_or_insert(now);
                if now.saturating_sub(since) >= self.s.standstill_time {
                    self.state = State::Stopped;
                    self.event(Event::Stopped);
                    self.control_step(now);
                }
            } else {
                self.standstill_since = None;
            }
        }
    }

    /// The tracker rejected its measurement: the straight fallback takes over, holding the
    /// tracker's (held) steering and continuing from the deceleration last commanded.
    fn tracker_fallback(
        &mut self,
        now: Duration,
        measurement: &Measurement,
        rejected: &Command,
        fault: &'static str,
    ) -> Command {
        // The one braking model: the torque the tracker commanded, read back with the same
        // efficiency the fallback will command with.
        let deceleration = self.s.vehicle.deceleration_from(self.command.brake_torque);
        let steering = if rejected.steering_angle.is_finite() {
            rejected.steering_angle
        } else {
            self.held_steering
        };
        self.held_steering = steering;
        let mut fallback = FallbackStop::continuing(
            self.s.fallback,
            self.s.vehicle,
            now,
            measurement,
            steering,
            deceleration,
        );
        let command = fallback.step(now, measurement);
        self.controller = Some(Box::new(fallback));
        self.source = PlanSource::FallbackTracker;
        self.outstanding = None;
        self.event(Event::TrackerFallback { fault });
        command
    }

    /// Keeps a command inside the configured limits; a non-finite part is replaced by the
    /// safe value (hold brake, held steering).
    fn limit(&mut self, mut c: Command) -> Command {
        let ratio = self.s.vehicle.steering_ratio;
        if !(c.brake_torque.is_finite() && c.steering_wheel_angle.is_finite()) {
            self.event(Event::NonFiniteCommand);
            if !c.brake_torque.is_finite() {
                c.brake_torque = self.s.hold_brake_torque;
            }
            if !c.steering_wheel_angle.is_finite() {
                c.steering_wheel_angle = self.held_steering * ratio;
            }
        }
        c.brake_torque = c.brake_torque.clamp(0.0, self.s.max_brake_torque);
        let max = self.s.max_steering_wheel_angle;
        c.steering_wheel_angle = c.steering_wheel_angle.clamp(-max, max);
        c.steering_angle = c.steering_wheel_angle / ratio;
        c.throttle = 0.0;
        c.wheel_torque = -c.brake_torque;
        c
    }

    fn emit_commands(&mut self, now: Duration) {
        let target = self.command.steering_wheel_angle;
        let steering = match self.sent_steering {
            Some((at, previous)) => {
                let step = self.s.max_steering_wheel_rate * now.saturating_sub(at).as_secs_f64();
                target.clamp(previous - step, previous + step)
            }
            None => target,
        };
        self.sent_steering = Some((now, steering));
        let [brake_count, throttle_count, steering_count] = self.counts;
        // The limits keep every value inside the DBC ranges, so encoding cannot fail; the
        // fallbacks below only guard against a future change of limits.
        let brake = BrakeCmd::torque_request(self.command.brake_torque, brake_count)
            .or_else(|_| BrakeCmd::torque_request(self.s.hold_brake_torque, brake_count));
        let throttle = ThrottleCmd::percent(0.0, throttle_count);
        let steer = SteeringCmd {
            angle: steering,
            enable: true,
            clear: false,
            ignore: false,
            quiet: false,
            rate_limit: self.s.steering_rate_limit,
            count: steering_count,
        };
        let frames = [
            brake.and_then(|b| b.encode()),
            throttle.and_then(|t| t.encode()),
            steer.encode(),
        ];
        for frame in frames.into_iter().flatten() {
            self.out.push_back(Output::Transmit {
                bus: Bus::Vehicle,
                frame,
            });
        }
        for c in &mut self.counts {
            *c = c.wrapping_add(1);
        }
        if self.state == State::Stopped && self.s.park_when_stopped && !self.parked {
            let gear = GearCmd {
                gear: Gear::Park,
                clear: false,
            };
            if let Ok(frame) = gear.encode() {
                self.out.push_back(Output::Transmit {
                    bus: Bus::Vehicle,
                    frame,
                });
            }
        }
    }

    fn emit_status(&mut self, now: Duration) {
        let status = EstopStatus {
            state: self.state.code(),
            armed: self.armed && self.state == State::Passive,
            plan_ready: self.plan_ready(now),
            cause: self.cause,
            plan_source: self.plan_source(now),
            deadline_misses: u16::try_from(self.deadline_misses).unwrap_or(u16::MAX),
            blocked: u16::try_from(self.blocked).unwrap_or(u16::MAX),
            replans: self.replans,
            counter: self.status_counter,
        };
        self.status_counter = self.status_counter.wrapping_add(1);
        if let Ok(frame) = status.encode() {
            for bus in Bus::ALL {
                self.out.push_back(Output::Transmit { bus, frame });
            }
        }
    }

    fn reset(&mut self, now: Duration, bus: Bus, token: u32) {
        let allowed = match bus {
            Bus::Autonomy => self.s.reset_from_autonomy,
            Bus::Vehicle => self.s.reset_from_vehicle,
        };
        let rejection = if !allowed {
            Some(ResetRejection::Bus)
        } else if self.state != State::Stopped {
            Some(ResetRejection::NotStopped)
        } else if token != self.s.reset_token {
            Some(ResetRejection::Token)
        } else if !self.meas.at_standstill(now, self.s.standstill_speed) {
            Some(ResetRejection::Moving)
        } else {
            None
        };
        if let Some(r) = rejection {
            self.event(Event::ResetRejected(r));
            return;
        }
        self.state = State::Passive;
        self.cause = Cause::None;
        self.source = PlanSource::None;
        self.controller = None;
        self.outstanding = None;
        self.last_replan_request = None;
        self.replans = 0;
        self.watches = [Watch::default(); 3];
        self.armed = false;
        self.blocked = 0;
        self.sent_steering = None;
        self.event(Event::Reset);
    }
}

/// A planning job from `position` (heading `heading`, `speed`) along `path`: the position,
/// then the waypoints still ahead of it.
#[allow(clippy::too_many_arguments)]
fn plan_request(
    id: u64,
    path: &WorldPath,
    position: estop_core::planning::Point,
    heading: f64,
    speed: f64,
    start: Duration,
    origin: Duration,
    options: estop_core::planning::StopOptions,
) -> PlanRequest {
    let dir = estop_core::planning::Point::new(heading.cos(), heading.sin());
    let mut points = Vec::with_capacity(path.points.len() + 1);
    points.push(position);
    points.extend(
        path.points
            .iter()
            .filter(|q| (*q - position).dot(&dir) > MIN_AHEAD)
            .copied(),
    );
    PlanRequest {
        id,
        seq: path.seq,
        points,
        speed: speed.max(0.0),
        heading,
        start,
        origin,
        options,
    }
}

#[cfg(test)]
mod tests;
