//! The supervisor: a deterministic, sans-IO state machine (model: quinn-proto's `Connection`).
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
//!   autonomy. A [`StopController`](crate::stop::StopController) computes the commands every control period: the
//!   path-tracking controller along the ready plan when there is one (and a tracker is
//!   installed), else the straight fallback. When the tracker rejects its measurements (a
//!   [`Status::Fallback`](estop_core::control::Status::Fallback) command: stale or invalid pose, speed, …) the straight fallback takes
//!   over for good, continuing from the current deceleration. While tracking, a material
//!   difference between the measured state and the plan asks for a replan (see
//!   [`crate::settings::ReplanSettings`]), made off the control loop and swapped in by the
//!   tracker; the count is reported in EstopStatus.
//! * STOPPED: the brake is held (at the largest allowed torque if the car creeps) and Park
//!   requested until an EstopReset with the configured token arrives at standstill. Nothing
//!   from the autonomy ever ends a stop.
//!
//! # Parts
//!
//! Like quinn-proto's `Connection`, the state machine is a few parts with one job each, and
//! [`Supervisor`] only routes between them:
//!
//! * [`watchdog`]: arming, the silence of the autonomy's commands, the COUNT check;
//! * `scheduler`: the SafePath held, the planning jobs, their retries, the ready plan and the
//!   replans;
//! * `takeover`: the choice of stop controller, the hand-over to the fallback, the limits
//!   and the DBW commands sent;
//! * [`timers`]: one table of deadlines ([`Timer`]); [`Supervisor::poll_timeout`] is its
//!   minimum;
//! * [`stats`]: the counters ([`Stats`]).
//!
//! # Driving it
//!
//! The supervisor never reads a clock and never touches a socket; `now` is a monotonic time
//! since an arbitrary origin, and it must never go backwards from one call to the next. The
//! caller (the gateway's shell, a test's simulated world, a log replay) does, in a loop:
//!
//! 1. Feed each input when it arrives, with its arrival time, in arrival order:
//!    [`Supervisor::handle_frame`] (a frame received on a bus), [`Supervisor::handle_plan`]
//!    (the outcome of a planning job), [`Supervisor::handle_local_trigger`] (SIGUSR1, GPIO, a
//!    resumed stop).
//! 2. Call [`Supervisor::handle_tick`] with the current time once it has reached
//!    [`Supervisor::poll_timeout`] (which is zero before the first tick: the first tick starts
//!    the control and status clocks). An early or repeated tick is harmless.
//! 3. After every `handle_*` call, drain [`Supervisor::poll_output`] until it returns None and
//!    act on each [`Output`] in order (forward or transmit the frame, run the planning job off
//!    the frame path, log the event) before feeding the next input: forwarded frames then keep
//!    their order.
//! 4. Read [`Supervisor::poll_timeout`] again before waiting: any `handle_*` call may move it.
//!
//! Within one `now`, inputs and the tick may come in either order. A silence deadline that has
//! passed is served first by every `handle_frame`, so a late command never cancels the silence
//! it ends; every other deadline waits for the tick.

mod scheduler;
pub mod stats;
mod takeover;
pub mod timers;
pub mod watchdog;

use std::collections::VecDeque;
use std::time::Duration;

use estop_core::control::Command;
use estop_core::estimation::FrictionEstimate;

use crate::codec::Gear;
use crate::codec::Message;
use crate::codec::dbw_report::{Accel, BrakeInfo, GearReport, Gyro, SteeringReport, WheelSpeed};
use crate::codec::estop::{Cause, EstopReset, EstopStatus, EstopTrigger, PlanSource, StateCode};
use crate::codec::pose::{Pose, PoseMotion};
use crate::codec::safe_path::{SafePathHeader, SafePathPoint};
use crate::frame::{Bus, CanFrame};
use crate::measurement::MeasurementState;
use crate::planning::{PlanOutcome, PlanRequest};
use crate::road::RoadEstimate;
use crate::rules::{self, Mode, Verdict};
use crate::safe_path::WorldPath;
use crate::stop::{NoTracker, TrackerFactory};

pub use crate::settings::{Settings, SettingsError};
pub use scheduler::PLAN_RETRY;
use scheduler::{PathIntake, PlanScheduler};
pub use stats::Stats;
use takeover::{Step, Takeover};
pub use timers::{Timer, TimerTable};
pub use watchdog::WATCHED;
use watchdog::{Arming, Watchdog};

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
        /// Its verdict (an infeasible plan is still kept: it is the best there is).
        verdict: crate::planning::Verdict,
        /// Its worse axle's peak loaded utilisation.
        peak: f64,
        /// The road μ the verdict and the peak are at (`planning.mu_min` when configured).
        mu: f64,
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
    /// Run a planning job off the frame path and hand back the outcome (boxed: it carries the
    /// planner's options).
    Plan(Box<PlanRequest>),
    /// Log.
    Event(Event),
}

/// The state machine (see the module documentation).
pub struct Supervisor {
    s: Settings,
    state: State,
    cause: Cause,
    meas: MeasurementState,
    road: RoadEstimate,
    watchdog: Watchdog,
    scheduler: PlanScheduler,
    takeover: Takeover,
    timers: TimerTable,
    stats: Stats,
    status_counter: u8,
    out: VecDeque<Output>,
}

impl std::fmt::Debug for Supervisor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Supervisor")
            .field("state", &self.state)
            .field("cause", &self.cause)
            .field("source", &self.takeover.source())
            .field("armed", &self.watchdog.is_armed())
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
        let road = RoadEstimate::new(settings.vehicle, settings.measurement_max_age);
        Ok(Supervisor {
            s: settings,
            state: State::Passive,
            cause: Cause::None,
            meas,
            road,
            watchdog: Watchdog::default(),
            scheduler: PlanScheduler::default(),
            takeover: Takeover::new(tracker),
            timers: TimerTable::default(),
            stats: Stats::default(),
            status_counter: 0,
            out: VecDeque::new(),
        })
    }

    /// What the running stop has learnt about the road's friction (unknown in PASSIVE; see
    /// [`crate::road`]).
    pub fn road_estimate(&self) -> FrictionEstimate {
        self.road.estimate()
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
            State::Passive => {
                self.scheduler
                    .decide(now, self.s.path_max_age, self.takeover.tracker_available())
                    .0
            }
            State::Active | State::Stopped => self.takeover.source(),
        }
    }

    /// True when silence of the autonomy would trigger.
    pub fn is_armed(&self) -> bool {
        self.watchdog.is_armed()
    }

    /// True when a stop plan along a fresh SafePath is ready.
    pub fn plan_ready(&self, now: Duration) -> bool {
        self.scheduler
            .usable_plan(now, self.s.path_max_age)
            .is_some()
    }

    /// The latest complete SafePath, in the world frame (the pose its header names applied),
    /// however old; None before the first.
    pub fn safe_path(&self) -> Option<&WorldPath> {
        self.scheduler.path()
    }

    /// The counters.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Control periods missed so far.
    pub fn deadline_misses(&self) -> u64 {
        self.stats.deadline_misses
    }

    /// Measured speed, if known.
    pub fn speed(&self, now: Duration) -> Option<f64> {
        self.meas.speed(now)
    }

    /// The latest (limited) command of the stop controller.
    pub fn command(&self) -> &Command {
        self.takeover.command()
    }

    /// Replans followed since the trigger.
    pub fn replans(&self) -> u8 {
        self.stats.replans
    }

    /// The deadlines (see [`Timer`]).
    pub fn timers(&self) -> &TimerTable {
        &self.timers
    }

    /// Next output, if any.
    pub fn poll_output(&mut self) -> Option<Output> {
        self.out.pop_front()
    }

    /// The latest time by which [`Supervisor::handle_tick`] must be called: the earliest
    /// running [`Timer`], or zero before the first tick.
    pub fn poll_timeout(&self) -> Duration {
        if self.timers.get(Timer::Control).is_none() {
            return Duration::ZERO;
        }
        self.timers.next_timeout().unwrap_or(Duration::ZERO)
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
                    self.stats.blocked = self.stats.blocked.saturating_add(1);
                }
            }
        }
        self.observe(now, bus, &frame, verdict);
    }

    /// The clock: call once `now` reaches [`Supervisor::poll_timeout`]. Serves the expired
    /// timers in [`Timer::ALL`]'s order, then (PASSIVE) asks for the planning job due.
    pub fn handle_tick(&mut self, now: Duration) {
        if self.timers.get(Timer::Control).is_none() {
            // The first tick starts the control loop and the heartbeat.
            self.timers.set(Timer::Control, now);
            self.timers.set(Timer::Status, now);
        }
        for timer in Timer::ALL {
            let Some(due) = self.timers.get(timer).filter(|&at| at <= now) else {
                continue;
            };
            match timer {
                Timer::Silence => self.trigger(now, Cause::CommandTimeout),
                Timer::Control => {
                    let period = self.s.control_period;
                    let late = (now - due).as_nanos() / period.as_nanos().max(1);
                    // Every whole period skipped is a missed deadline.
                    self.stats.deadline_misses = self
                        .stats
                        .deadline_misses
                        .saturating_add(u64::try_from(late).unwrap_or(u64::MAX));
                    let skip = u32::try_from(late).unwrap_or(u32::MAX).saturating_add(1);
                    self.timers
                        .set(Timer::Control, due + period.saturating_mul(skip));
                    if self.state != State::Passive {
                        self.control_step(now);
                    }
                }
                Timer::Command => {
                    self.emit_commands(now);
                    let next = (due + self.s.command_period).max(now);
                    self.timers.set(Timer::Command, next);
                }
                Timer::Status => {
                    self.emit_status(now);
                    let next = (due + self.s.status_period).max(now);
                    self.timers.set(Timer::Status, next);
                }
            }
        }
        if self.state == State::Passive
            && let Some(request) = self.scheduler.poll_request(now, &self.s, &self.meas)
        {
            self.out.push_back(Output::Plan(Box::new(request)));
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
    /// (a failed replan keeps the current plan). Only the job last asked for is answered.
    pub fn handle_plan(&mut self, now: Duration, outcome: PlanOutcome) {
        let id = outcome.id;
        let Some(ready) = self.scheduler.answer(outcome) else {
            return;
        };
        match (self.state, ready) {
            (State::Passive, Ok(plan)) => {
                let (verdict, peak) = (plan.plan.verdict, plan.plan.friction.worse_axle_loaded());
                let mu = plan.plan.friction.mu;
                self.takeover.prepare(now, &self.meas, &plan);
                self.scheduler.keep(Some(plan));
                self.event(Event::PlanReady {
                    id,
                    verdict,
                    peak,
                    mu,
                });
            }
            (State::Passive, Err(e)) => {
                self.scheduler.keep(None);
                self.event(Event::PlanFailed {
                    id,
                    error: e.to_string(),
                });
            }
            (State::Active, Ok(plan)) => {
                // Followed only by a tracker (not once the fallback took over).
                if self.takeover.replan(plan) {
                    self.stats.replans = self.stats.replans.saturating_add(1);
                    self.event(Event::Replanned { id });
                }
            }
            (State::Active, Err(e)) => self.event(Event::PlanFailed {
                id,
                error: e.to_string(),
            }),
            // The car has stopped.
            (State::Stopped, _) => {}
        }
    }

    fn event(&mut self, e: Event) {
        self.out.push_back(Output::Event(e));
    }

    /// The silence timer runs while PASSIVE and armed (see [`Watchdog::silence_deadline`]).
    fn update_silence(&mut self) {
        let deadline = if self.state == State::Passive {
            self.watchdog.silence_deadline(self.s.command_timeout)
        } else {
            None
        };
        self.timers.put(Timer::Silence, deadline);
    }

    fn check_silence(&mut self, now: Duration) {
        if self.timers.is_expired(Timer::Silence, now) {
            self.trigger(now, Cause::CommandTimeout);
        }
    }

    fn observe(&mut self, now: Duration, bus: Bus, frame: &CanFrame, verdict: Verdict) {
        let Some(id) = frame.standard_data_id() else {
            return;
        };
        match (bus, id) {
            (Bus::Autonomy, _) if WATCHED.contains(&id) && verdict == Verdict::Forward => {
                let passive = self.state == State::Passive;
                let change =
                    self.watchdog
                        .observe(now, id, frame, self.s.arm_requires_enable, passive);
                self.update_silence();
                match change {
                    Some(Arming::Armed) => self.event(Event::Armed),
                    Some(Arming::Disarmed) => self.event(Event::Disarmed),
                    None => {}
                }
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
            (Bus::Vehicle, Accel::ID) => {
                if let Ok(a) = Accel::decode(frame) {
                    self.road.accel(now, &a, &self.meas);
                }
            }
            (Bus::Vehicle, BrakeInfo::ID) => {
                if let Ok(b) = BrakeInfo::decode(frame) {
                    self.road.brake_info(now, &b);
                }
            }
            (Bus::Vehicle, GearReport::ID) => {
                if let Ok(g) = GearReport::decode(frame) {
                    self.takeover.set_parked(g.state == Gear::Park);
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
                    self.scheduler.path_header(&h);
                }
            }
            (Bus::Autonomy, SafePathPoint::ID) if self.state == State::Passive => {
                if let Ok(p) = SafePathPoint::decode(frame) {
                    let intake =
                        self.scheduler
                            .path_point(now, &p, &self.meas, self.s.path_max_age);
                    match intake {
                        Some(PathIntake::Received { seq, points }) => {
                            self.event(Event::PathReceived { seq, points });
                        }
                        Some(PathIntake::Rejected { seq }) => {
                            self.event(Event::PathRejected { seq });
                        }
                        None => {}
                    }
                }
            }
            // Any frame with the trigger's ID triggers (python/estop/estop.dbc): a short or
            // corrupt trigger is still somebody asking for a stop.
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

    fn trigger(&mut self, now: Duration, cause: Cause) {
        if self.state != State::Passive {
            self.event(Event::TriggerWhileActive(cause));
            return;
        }
        self.state = State::Active;
        self.cause = cause;
        self.road.start(now);
        self.update_silence();
        let decision =
            self.scheduler
                .start_stop(now, self.s.path_max_age, self.takeover.tracker_available());
        self.stats.replans = 0;
        self.takeover.start(
            now,
            &self.s,
            &self.meas,
            decision,
            self.watchdog.last_steering_command(),
            self.watchdog.next_counts(),
        );
        let source = self.takeover.source();
        self.event(Event::Triggered { cause, source });
        // The first commands go out now, not at the next period.
        self.control_step(now);
        self.emit_commands(now);
        self.timers.set(Timer::Command, now + self.s.command_period);
    }

    fn control_step(&mut self, now: Duration) {
        let step = match self.state {
            State::Active => self.takeover.step(now, &self.s, &self.meas),
            State::Passive | State::Stopped => None,
        };
        let raw = match step {
            Some(Step::Fallback(command)) => command,
            Some(Step::Tracking(command, measurement)) => {
                let takeover = &self.takeover;
                let replan =
                    self.scheduler
                        .poll_replan(now, &self.s, &measurement, &command, || {
                            takeover.planned_acceleration()
                        });
                if let Some(r) = replan {
                    self.event(Event::ReplanRequested {
                        id: r.request.id,
                        speed_error: r.speed_error,
                        lateral_error: r.lateral_error,
                        heading_error: r.heading_error,
                    });
                    self.out.push_back(Output::Plan(Box::new(r.request)));
                }
                command
            }
            Some(Step::HandedOver { command, fault }) => {
                self.scheduler.cancel();
                self.event(Event::TrackerFallback { fault });
                command
            }
            None => self.takeover.hold(now, &self.s, &self.meas),
        };
        if self.takeover.limit(raw, &self.s) {
            self.event(Event::NonFiniteCommand);
        }
        if self.state == State::Active && self.takeover.has_stopped(now, &self.s, &self.meas) {
            self.state = State::Stopped;
            self.event(Event::Stopped);
            self.control_step(now);
        }
    }

    fn emit_commands(&mut self, now: Duration) {
        let stopped = self.state == State::Stopped;
        for frame in self
            .takeover
            .commands(now, &self.s, stopped)
            .into_iter()
            .flatten()
        {
            self.out.push_back(Output::Transmit {
                bus: Bus::Vehicle,
                frame,
            });
        }
    }

    fn emit_status(&mut self, now: Duration) {
        let status = EstopStatus {
            state: self.state.code(),
            armed: self.watchdog.is_armed() && self.state == State::Passive,
            plan_ready: self.plan_ready(now),
            cause: self.cause,
            plan_source: self.plan_source(now),
            deadline_misses: u16::try_from(self.stats.deadline_misses).unwrap_or(u16::MAX),
            blocked: u16::try_from(self.stats.blocked).unwrap_or(u16::MAX),
            replans: self.stats.replans,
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
        self.road.stop();
        self.cause = Cause::None;
        self.takeover.release();
        self.scheduler.end_stop();
        self.stats.replans = 0;
        self.stats.blocked = 0;
        self.watchdog.reset();
        self.timers.stop(Timer::Command);
        self.update_silence();
        self.event(Event::Reset);
    }
}

#[cfg(test)]
mod tests;
