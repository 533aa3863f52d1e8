//! One gateway-loop run: the event loop around the supervisor, and its results.
//!
//! # The loop
//!
//! Time runs in integer microseconds from the start of the run. The next instant is the
//! earliest of: a frame's arrival ([`crate::bus`]), a planning job's completion, a source's
//! period (the INS, the DBW reports, the autonomy's commands and SafePath), the supervisor's
//! [`Supervisor::poll_timeout`], the next 500 Hz sample of the plant, the fault and the end.
//! At each instant, in this order:
//!
//! 1. the plant is integrated to it with the DBW modules' input held since the last instant
//!    (before the fault, the autonomy's rails place the car instead; at the release — the
//!    fault, or the start of the nonsense — the plant starts from the rails' state);
//! 2. the frames that have arrived are handed to their receivers (the supervisor's
//!    [`Supervisor::handle_frame`], the DBW modules, the autonomy), in arrival order;
//! 3. a finished planning job is handed back ([`Supervisor::handle_plan`]);
//! 4. the fault acts (the local trigger; the autonomy's trigger frame);
//! 5. the sources due send their frames (one measurement of the plant per instant, the noise
//!    drawn from the trial's sensor stream);
//! 6. the supervisor is ticked when its timeout is due ([`Supervisor::handle_tick`]);
//! 7. a sample is taken on the 500 Hz grid (distance to the path, tyre forces).
//!
//! After every `handle_*` call the supervisor's outputs are drained in order, as the shell
//! does: forwarded and transmitted frames go on the bus, planning jobs to the planner, events
//! to the run's record. The planner runs one job at a time, each taking `plan_latency`; a job
//! asked for while one runs waits, and a newer one replaces it (the gateway's planner thread
//! runs only the newest).
//!
//! The run ends when the plant comes to rest, or as a timeout `timeout` seconds after the
//! nominal plan's end time from the fault.

use std::time::Duration;

use estop_core::control::reference::{ReferenceConfig, ReferenceTracker};
use estop_core::control::{Command, ControllerConfig};
use estop_core::error::{Domain, Error, Result};
use estop_core::planning::Waypoints;
use estop_core::sim::{
    ClosedLoop, LoopSettings, Plant, PlantInput, PlantParameters, PlantState, Sample, Sensors,
    StopKind, StopLoop, Summary, Trace, TrialDraw,
};
use estop_supervisor::codec::Message;
use estop_supervisor::codec::dbw_command::{BrakeCmd, SteeringCmd, ThrottleCmd};
use estop_supervisor::codec::estop::{Cause, PlanSource};
use estop_supervisor::planning::{PlanOutcome, PlanRequest};
use estop_supervisor::stop::tracking::PathTracking;
use estop_supervisor::supervisor::{Event, LocalTrigger, Output, Settings, State, Supervisor};
use estop_supervisor::{Bus, CanFrame};

use crate::autonomy::{Autonomy, Intent};
use crate::bus::{InFlight, Receiver};
use crate::dbw::{Dbw, DbwFaults};
use crate::ins::Ins;
use crate::settings::{Fault, GatewayLoopSettings, micros};
use crate::world::World;

/// One call the supervisor received or one frame it sent, at its supervisor time (µs since
/// the start of the run): the record a replay of the run needs, in the gateway's own terms.
#[derive(Debug, Clone, PartialEq)]
pub enum JournalEntry {
    /// `handle_frame`: a frame received on `bus`.
    Received {
        /// When.
        t: u64,
        /// The bus it came from.
        bus: Bus,
        /// The frame.
        frame: CanFrame,
    },
    /// `handle_tick`.
    Tick {
        /// When.
        t: u64,
    },
    /// `handle_plan` with the outcome of job `id`.
    Plan {
        /// When.
        t: u64,
        /// The job.
        id: u64,
    },
    /// `handle_local_trigger`.
    Local {
        /// When.
        t: u64,
    },
    /// A frame the supervisor sent (forwarded or its own) on `bus`.
    Sent {
        /// When.
        t: u64,
        /// The bus it went to.
        bus: Bus,
        /// The frame.
        frame: CanFrame,
    },
}

/// Every call and every output of a run, in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Journal {
    /// The entries.
    pub entries: Vec<JournalEntry>,
}

/// What a gateway-loop run gives beyond the core loop's [`Summary`].
#[derive(Debug, Clone, PartialEq)]
pub struct GatewayRun {
    /// The summary, with the core loop's meaning (times from the fault).
    pub summary: Summary,
    /// What triggered the stop (`Cause::None` if nothing did).
    pub cause: Cause,
    /// The stop the supervisor chose at the trigger.
    pub source: PlanSource,
    /// When the supervisor triggered, s after the fault (None: it never did).
    pub trigger_time: Option<f64>,
    /// Why the tracker handed over to the fallback, if it did.
    pub tracker_fault: Option<&'static str>,
    /// Plans made before the trigger.
    pub plans_ready: u32,
    /// Replans asked for after the trigger (followed: `summary.replans`).
    pub replans_requested: u32,
    /// Control periods the supervisor missed (0 on this loop's exact timing).
    pub deadline_misses: u64,
    /// Breaches of the DBW modules' rules.
    pub dbw_faults: DbwFaults,
    /// The supervisor's state at the end.
    pub state: State,
}

/// The gateway loop: a supervisor configured as the gateway binary is, the run's settings and
/// the path (see the module documentation).
#[derive(Debug, Clone)]
pub struct GatewayLoop {
    settings: Settings,
    tracking: Option<PathTracking>,
    run: GatewayLoopSettings,
    waypoints: Waypoints,
    nominal: ClosedLoop,
}

/// The planner thread: one job at a time, the newest waiting.
#[derive(Debug, Default)]
struct Planner {
    running: Option<(u64, PlanOutcome)>,
    waiting: Option<PlanRequest>,
}

impl Planner {
    fn submit(&mut self, now: u64, latency: u64, request: PlanRequest) {
        if self.running.is_some() {
            self.waiting = Some(request);
        } else {
            self.running = Some((now.saturating_add(latency), request.execute()));
        }
    }

    fn next(&self) -> Option<u64> {
        self.running.as_ref().map(|(at, _)| *at)
    }

    fn finished(&mut self, now: u64, latency: u64) -> Option<PlanOutcome> {
        let (at, _) = self.running.as_ref()?;
        if *at > now {
            return None;
        }
        let (_, outcome) = self.running.take()?;
        if let Some(request) = self.waiting.take() {
            self.running = Some((now.saturating_add(latency), request.execute()));
        }
        Some(outcome)
    }
}

/// A source that sends every `period` µs.
#[derive(Debug, Clone, Copy)]
struct Periodic {
    next: u64,
    period: u64,
}

impl Periodic {
    fn new(phase: u64, period: u64) -> Self {
        Periodic {
            next: phase,
            period,
        }
    }

    /// True (once per period) when the source sends at `now`.
    fn due(&mut self, now: u64) -> bool {
        if now < self.next {
            return false;
        }
        self.next += self.period;
        true
    }
}

/// The periodic senders of a run.
#[derive(Debug, Clone, Copy)]
struct Sources {
    ins: Periodic,
    wheel: Periodic,
    report: Periodic,
    gear: Periodic,
    command: Periodic,
    path: Periodic,
}

impl Sources {
    /// When the next one sends.
    fn next(&self) -> u64 {
        [
            self.ins,
            self.wheel,
            self.report,
            self.gear,
            self.command,
            self.path,
        ]
        .iter()
        .map(|p| p.next)
        .min()
        .unwrap_or(u64::MAX)
    }
}

/// What the supervisor's outputs did to the run.
#[derive(Debug, Default)]
struct Record {
    cause: Cause,
    source: PlanSource,
    trigger: Option<u64>,
    first_command: Option<u64>,
    handed_over: Option<&'static str>,
    plans_ready: u32,
    replans_requested: u32,
}

fn duration(t: u64) -> Duration {
    Duration::from_micros(t)
}

fn seconds(t: u64) -> f64 {
    t as f64 * 1e-6
}

impl GatewayLoop {
    /// The loop of `settings` (the supervisor's, from a gateway TOML) on `waypoints` entered at
    /// `speed`. `loop_settings` gives the timeout and the path tolerance (its control rate is
    /// the gateway's). Designs the tracker's gains once, as the binary does at start-up.
    /// Errors name `gateway_config` (settings the supervisor rejects) or the run's argument.
    pub fn new(
        settings: Settings,
        run: GatewayLoopSettings,
        waypoints: &Waypoints,
        speed: f64,
        loop_settings: LoopSettings,
    ) -> Result<Self> {
        let config_error = |e: estop_supervisor::supervisor::SettingsError| {
            Error::invalid(Domain::Simulation, "gateway_config", e.to_string())
        };
        settings.validate().map_err(config_error)?;
        run.validate()?;
        let tracking = PathTracking::from_settings(&settings).map_err(config_error)?;
        let controller = tracking.as_ref().map_or_else(
            || ControllerConfig::for_vehicle(&settings.vehicle),
            |t| *t.config(),
        );
        let loop_settings = LoopSettings {
            control_rate: 1.0 / settings.control_period.as_secs_f64(),
            ..loop_settings
        };
        let nominal = ClosedLoop::with_controller(
            waypoints,
            speed,
            &settings.plan_options,
            controller,
            loop_settings,
        )?;
        // The world must be buildable for the nominal trial (path length, points).
        World::new(waypoints, speed, 0.0, run.fault_time())?;
        Ok(GatewayLoop {
            settings,
            tracking,
            run,
            waypoints: waypoints.clone(),
            nominal,
        })
    }

    /// The supervisor's settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The run's settings.
    pub fn run_settings(&self) -> &GatewayLoopSettings {
        &self.run
    }

    fn supervisor(&self) -> Result<Supervisor> {
        let made = match &self.tracking {
            Some(t) => Supervisor::with_tracker(self.settings.clone(), Box::new(t.clone())),
            None => Supervisor::new(self.settings.clone()),
        };
        made.map_err(|e| Error::invalid(Domain::Simulation, "gateway_config", e.to_string()))
    }

    /// One run on `draw`'s plant, entry speed and trigger point, measured by `sensors`;
    /// samples go to `trace` (cleared first) and every supervisor call to `journal` when given.
    pub fn run(
        &self,
        draw: &TrialDraw,
        sensors: &mut Sensors,
        mut trace: Option<&mut Trace>,
        mut journal: Option<&mut Journal>,
    ) -> Result<GatewayRun> {
        let r = &self.run;
        let world = World::new(&self.waypoints, draw.speed, draw.trigger, r.fault_time())?;
        let mut sup = self.supervisor()?;
        let vehicle = draw.plant.vehicle;
        let wheelbase = vehicle.wheelbase();
        let mut bus = InFlight::new(micros(r.bus_latency));
        let plan_latency = micros(r.plan_latency);
        let mut planner = Planner::default();
        let mut dbw = Dbw::new(&vehicle);
        let mut ins = Ins::default();
        let mut autonomy = Autonomy::default();
        let mut record = Record::default();
        if let Some(t) = trace.as_deref_mut() {
            t.samples.clear();
        }
        if let Some(j) = journal.as_deref_mut() {
            j.entries.clear();
        }

        let onset = micros(r.pre_fault);
        let fault = micros(r.fault_time());
        let release = match r.fault {
            Fault::Nonsense { .. } => onset,
            _ => fault,
        };
        let loop_settings = self.nominal.settings();
        let end = fault.saturating_add(micros(
            self.nominal.plan().trajectory.end_time() + loop_settings.timeout,
        ));
        let sample_period = micros(loop_settings.period()).max(1);
        let period = GatewayLoopSettings::period;
        // Phases (µs) so that the sources do not all send at the same instant, on the
        // samples' grid (their measurements then cost no extra integration step).
        let grid = sample_period;
        let mut sources = Sources {
            ins: Periodic::new(3 * grid, period(r.ins_rate)),
            wheel: Periodic::new(grid, period(r.wheel_rate)),
            report: Periodic::new(2 * grid, period(r.report_rate)),
            gear: Periodic::new(4 * grid, period(r.gear_rate)),
            command: Periodic::new(0, period(r.command_rate)),
            path: Periodic::new(5 * grid, period(r.path_rate)),
        };

        // The curve runs at about 1 m/s: a window of 5 m of it (the car moves a few
        // centimetres between two samples), sampled every 0.16 m.
        let reference_config = ReferenceConfig {
            horizon: 5.0,
            samples: 32,
            ..ReferenceConfig::for_vehicle(&self.settings.vehicle)
        };
        let mut tracker = ReferenceTracker::new(world.reference(), reference_config)?;
        tracker.reset(world.reference(), &world.rails(0.0, wheelbase).position);
        let mut car = Car {
            world: &world,
            params: draw.plant,
            wheelbase,
            release,
            plant: None,
            input: PlantInput {
                steering_angle: 0.0,
                wheel_torque: 0.0,
            },
        };
        let mut summary = Summary::start(world.rails(0.0, wheelbase).position);
        let mut next_sample = 0u64;
        let mut samples = 0usize;
        let mut off_path = 0usize;
        let mut last_sample: Option<Sample> = None;
        let every = loop_settings.record_every;
        let tolerance = loop_settings.path_tolerance;
        let mut local_fired = false;
        let mut trigger_sent = false;
        let mut timed_out = false;
        let mut now = 0u64;

        loop {
            // 1. The plant: created at the release, integrated only where its state is
            //    needed (a measurement, a command reaching the modules, a sample) or at the
            //    release itself.
            if now == release {
                car.state(now, &dbw)?;
            }
            // 2. Frames that have arrived.
            while let Some((to, frame)) = bus.arrived(now) {
                match to {
                    Receiver::Gateway(b) => {
                        if let Some(j) = journal.as_deref_mut() {
                            j.entries.push(JournalEntry::Received {
                                t: now,
                                bus: b,
                                frame,
                            });
                        }
                        sup.handle_frame(duration(now), b, frame);
                        self.drain(
                            &mut sup,
                            now,
                            &mut bus,
                            &mut planner,
                            &mut record,
                            &mut journal,
                        );
                    }
                    Receiver::Dbw => {
                        let speed = car.state(now, &dbw)?.vx;
                        dbw.receive(now, &frame, speed);
                        car.refresh_input(now, &dbw);
                    }
                    Receiver::Autonomy => autonomy.receive(&frame),
                }
            }
            // 3. A finished planning job.
            while let Some(outcome) = planner.finished(now, plan_latency) {
                if let Some(j) = journal.as_deref_mut() {
                    j.entries.push(JournalEntry::Plan {
                        t: now,
                        id: outcome.id,
                    });
                }
                sup.handle_plan(duration(now), outcome);
                self.drain(
                    &mut sup,
                    now,
                    &mut bus,
                    &mut planner,
                    &mut record,
                    &mut journal,
                );
            }
            // 4. The fault.
            if now >= fault {
                match r.fault {
                    Fault::LocalTrigger if !local_fired => {
                        local_fired = true;
                        if let Some(j) = journal.as_deref_mut() {
                            j.entries.push(JournalEntry::Local { t: now });
                        }
                        sup.handle_local_trigger(duration(now), LocalTrigger::Gpio);
                        self.drain(
                            &mut sup,
                            now,
                            &mut bus,
                            &mut planner,
                            &mut record,
                            &mut journal,
                        );
                    }
                    Fault::TriggerFrame if !trigger_sent => {
                        trigger_sent = true;
                        if let Some(f) = Autonomy::trigger_frame() {
                            bus.send(now, Receiver::Gateway(Bus::Autonomy), f);
                        }
                    }
                    _ => {}
                }
            }
            // 5. The sources.
            let mut measured = None;
            let mut measure = |car: &mut Car, dbw: &Dbw, sensors: &mut Sensors| -> Result<_> {
                if let Some(m) = measured {
                    return Ok(m);
                }
                let state = car.state(now, dbw)?;
                let m = (state, sensors.measure(&state));
                measured = Some(m);
                Ok(m)
            };
            let commanding = match r.fault {
                Fault::TriggerFrame | Fault::LocalTrigger => true,
                _ => now < fault,
            };
            if sources.ins.due(now) {
                let (_, m) = measure(&mut car, &dbw, sensors)?;
                for f in ins.frames(&m) {
                    bus.send(now, Receiver::Gateway(Bus::Autonomy), f);
                    bus.send(now, Receiver::Autonomy, f);
                }
            }
            if sources.wheel.due(now) {
                let (state, m) = measure(&mut car, &dbw, sensors)?;
                for f in dbw.wheel_frames(&m) {
                    bus.send(now, Receiver::Gateway(Bus::Vehicle), f);
                }
                // The accelerometer and the brakes' torque at the same rate (once the car is
                // the plant's: before, the autonomy drives it on rails).
                if let Some(force) = car.plant.as_ref().map(Plant::specific_force) {
                    let reading = sensors.measure_acceleration(force);
                    for f in dbw.motion_frames(reading, &state) {
                        bus.send(now, Receiver::Gateway(Bus::Vehicle), f);
                    }
                }
            }
            if sources.report.due(now) {
                let (state, m) = measure(&mut car, &dbw, sensors)?;
                for f in dbw.report_frames(now, &m, &state) {
                    bus.send(now, Receiver::Gateway(Bus::Vehicle), f);
                }
            }
            if sources.gear.due(now)
                && let Some(f) = dbw.gear_frame()
            {
                bus.send(now, Receiver::Gateway(Bus::Vehicle), f);
            }
            // `due` first: the source's period runs whether it sends or not.
            if sources.command.due(now) && commanding {
                let nonsense = matches!(r.fault, Fault::Nonsense { .. }) && now >= onset;
                let intent = if nonsense {
                    Intent::Nonsense
                } else {
                    let steering = world.rails(seconds(now), wheelbase).steering_angle;
                    Intent::Drive(steering * vehicle.steering_ratio)
                };
                for f in autonomy.commands(intent) {
                    bus.send(now, Receiver::Gateway(Bus::Autonomy), f);
                }
            }
            if sources.path.due(now) {
                let streaming = match r.fault {
                    Fault::NoPath => false,
                    Fault::StalePath { .. } => now < onset,
                    _ => commanding,
                };
                if streaming {
                    // The path from where the autonomy's driving puts the car.
                    let points = world.ahead(world.along(seconds(now)));
                    for f in autonomy.safe_path(points) {
                        bus.send(now, Receiver::Gateway(Bus::Autonomy), f);
                    }
                }
            }
            // 6. The supervisor's clock.
            if now >= u64::try_from(sup.poll_timeout().as_micros()).unwrap_or(u64::MAX) {
                if let Some(j) = journal.as_deref_mut() {
                    j.entries.push(JournalEntry::Tick { t: now });
                }
                sup.handle_tick(duration(now));
                self.drain(
                    &mut sup,
                    now,
                    &mut bus,
                    &mut planner,
                    &mut record,
                    &mut journal,
                );
            }
            // 7. A sample on the 500 Hz grid, once the car is the plant's.
            if now >= next_sample {
                next_sample += sample_period;
                let state = car.state(now, &dbw)?;
                if let Some(p) = car.plant.as_ref() {
                    let point = tracker.update(world.reference(), &state.position);
                    let (sin, cos) = point.heading.sin_cos();
                    let d = state.position - point.position;
                    let command = if sup.state() == State::Passive {
                        Command::default()
                    } else {
                        *sup.command()
                    };
                    let sample = Sample {
                        time: seconds(now) - seconds(fault),
                        state,
                        forces: p.forces(),
                        command,
                        lateral_error: -sin * d.x + cos * d.y,
                        heading_error: estop_core::angle::wrap_angle(state.heading - point.heading),
                        friction: sup.road_estimate(),
                    };
                    if summary.add(&sample, tolerance) {
                        off_path += 1;
                    }
                    if let Some(t) = trace.as_deref_mut()
                        && samples.is_multiple_of(every)
                    {
                        t.samples.push(sample);
                    }
                    samples += 1;
                    last_sample = Some(sample);
                } else {
                    // On the rails the car is on the path: keep the closest point with it.
                    tracker.update(world.reference(), &state.position);
                }
            }

            // At rest: on until the supervisor has seen the standstill and holds the car.
            if car.is_stopped() && sup.state() != State::Active {
                break;
            }
            if now >= end {
                timed_out = !car.is_stopped();
                break;
            }
            // The next instant.
            let poll = u64::try_from(sup.poll_timeout().as_micros()).unwrap_or(u64::MAX);
            let mut t = sources.next();
            for candidate in [
                bus.next_arrival(),
                planner.next(),
                Some(poll.max(now + 1)),
                Some(next_sample),
                Some(end),
                (now < release).then_some(release),
                (now < fault).then_some(fault),
            ]
            .into_iter()
            .flatten()
            {
                t = t.min(candidate);
            }
            now = t.max(now + 1);
        }

        let last = car.state(now, &dbw)?;
        let p = car.plant.as_ref();
        summary.timed_out = timed_out;
        summary.steps = samples;
        summary.time_off_path = off_path as f64 * seconds(sample_period);
        summary.stop_position = last.position;
        summary.stop_error = (last.position - world.end()).norm();
        summary.stop_time = p.and_then(Plant::stop_time).unwrap_or(seconds(now)) - seconds(fault);
        summary.reaction_time = record
            .first_command
            .map_or(f64::INFINITY, |t| seconds(t) - seconds(fault));
        summary.replans = u32::from(sup.replans());
        summary.stop_kind = if record.source.is_fallback() {
            StopKind::Fallback
        } else if record.handed_over.is_some() {
            StopKind::HandedOver
        } else {
            StopKind::Planned
        };
        // The rest state counts too (as in the core loop).
        let point = tracker.update(world.reference(), &last.position);
        let (sin, cos) = point.heading.sin_cos();
        let d = last.position - point.position;
        let lateral = -sin * d.x + cos * d.y;
        let heading = estop_core::angle::wrap_angle(last.heading - point.heading);
        summary.max_lateral_error = summary.max_lateral_error.max(lateral.abs());
        summary.max_heading_error = summary.max_heading_error.max(heading.abs());
        if let (Some(t), Some(s)) = (trace, last_sample) {
            t.samples.push(Sample {
                time: summary.stop_time,
                state: last,
                forces: p.map_or(s.forces, Plant::forces),
                lateral_error: lateral,
                heading_error: heading,
                ..s
            });
        }
        Ok(GatewayRun {
            summary,
            cause: record.cause,
            source: record.source,
            trigger_time: record.trigger.map(|t| seconds(t) - seconds(fault)),
            tracker_fault: record.handed_over,
            plans_ready: record.plans_ready,
            replans_requested: record.replans_requested,
            deadline_misses: sup.deadline_misses(),
            dbw_faults: dbw.faults(),
            state: sup.state(),
        })
    }

    /// A frame the supervisor sends on `to`, recorded.
    fn send(
        &self,
        now: u64,
        to: Bus,
        frame: CanFrame,
        bus: &mut InFlight,
        journal: &mut Option<&mut Journal>,
    ) {
        if let Some(j) = journal.as_deref_mut() {
            j.entries.push(JournalEntry::Sent {
                t: now,
                bus: to,
                frame,
            });
        }
        bus.send(now, Receiver::from_gateway(to), frame);
    }

    /// Acts on the supervisor's outputs, in order (the shell's part).
    fn drain(
        &self,
        sup: &mut Supervisor,
        now: u64,
        bus: &mut InFlight,
        planner: &mut Planner,
        record: &mut Record,
        journal: &mut Option<&mut Journal>,
    ) {
        while let Some(output) = sup.poll_output() {
            match output {
                Output::Forward { to, frame } => self.send(now, to, frame, bus, journal),
                Output::Transmit { bus: to, frame } => {
                    let command = matches!(
                        frame.standard_data_id(),
                        Some(BrakeCmd::ID | ThrottleCmd::ID | SteeringCmd::ID)
                    );
                    if to == Bus::Vehicle && command && record.first_command.is_none() {
                        record.first_command = Some(now);
                    }
                    self.send(now, to, frame, bus, journal);
                }
                Output::Plan(request) => {
                    planner.submit(now, micros(self.run.plan_latency), *request)
                }
                Output::Event(e) => match e {
                    Event::Triggered { cause, source } => {
                        record.cause = cause;
                        record.source = source;
                        record.trigger = Some(now);
                    }
                    Event::TrackerFallback { fault } => record.handed_over = Some(fault),
                    Event::PlanReady { .. } => record.plans_ready += 1,
                    Event::ReplanRequested { .. } => record.replans_requested += 1,
                    _ => {}
                },
            }
        }
    }
}

/// The car: on the autonomy's rails until the release, then the plant, integrated lazily with
/// the DBW modules' input held between the instants its state is asked for.
struct Car<'w> {
    world: &'w World,
    params: PlantParameters,
    wheelbase: f64,
    release: u64,
    plant: Option<Plant>,
    input: PlantInput,
}

impl Car<'_> {
    /// The state at `now` (never earlier than the last asked for).
    fn state(&mut self, now: u64, dbw: &Dbw) -> Result<PlantState> {
        if self.plant.is_none() && now >= self.release {
            let rails = self.world.rails(seconds(self.release), self.wheelbase);
            let start = PlantState {
                time: seconds(self.release),
                position: rails.position,
                heading: rails.heading,
                vx: rails.speed,
                vy: 0.0,
                yaw_rate: rails.yaw_rate,
                steering_angle: rails.steering_angle,
                steering_rate: 0.0,
                wheel_torque: 0.0,
                stopped: false,
            };
            self.input = dbw.input(self.release, rails.steering_angle);
            self.plant = Some(Plant::new(self.params, &start)?);
        }
        let Some(p) = self.plant.as_mut() else {
            let rails = self.world.rails(seconds(now), self.wheelbase);
            return Ok(PlantState {
                time: seconds(now),
                position: rails.position,
                heading: rails.heading,
                vx: rails.speed,
                yaw_rate: rails.yaw_rate,
                steering_angle: rails.steering_angle,
                ..PlantState::default()
            });
        };
        let dt = seconds(now) - p.state().time;
        if dt > 1e-9 {
            p.step(dt, &self.input)?;
        }
        self.input = dbw.input(now, p.state().steering_angle);
        Ok(*p.state())
    }

    /// The modules' input from `now` on (after a command reached them).
    fn refresh_input(&mut self, now: u64, dbw: &Dbw) {
        if let Some(p) = self.plant.as_ref() {
            self.input = dbw.input(now, p.state().steering_angle);
        }
    }

    fn is_stopped(&self) -> bool {
        self.plant.as_ref().is_some_and(Plant::is_stopped)
    }
}

impl StopLoop for GatewayLoop {
    fn nominal(&self) -> &ClosedLoop {
        &self.nominal
    }

    fn run_trial(
        &self,
        draw: &TrialDraw,
        sensors: &mut Sensors,
        trace: Option<&mut Trace>,
    ) -> Result<Summary> {
        self.run(draw, sensors, trace, None).map(|r| r.summary)
    }
}

#[cfg(test)]
mod tests;
