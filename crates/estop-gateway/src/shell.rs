//! The imperative shell: clock, threads, signals and transports around the supervisor.
//!
//! One run loop owns the [`Supervisor`]. It waits on a single input channel (frames from the
//! transports' receive threads, planning results from the planner thread, the GPIO hook) with
//! a timeout of at most one control period, then calls `handle_tick`, and drains the outputs
//! after every call: frames to the transport (and the candump log), planning jobs to the
//! planner thread, events to the structured log. With `log.candump` set, every call is
//! recorded with its exact time (frames in the candump log, the rest in [`crate::journal`]). SIGUSR1 is a local trigger; SIGTERM and SIGINT stop the gateway.
//!
//! GPIO hook: with `trigger.gpio_path` set (a sysfs GPIO `value` file, e.g. exported with
//! `echo 17 > /sys/class/gpio/export`), a thread polls the file every `trigger.gpio_poll_s`;
//! the input triggers on the edge to its active level (`0` when `gpio_active_low`). Wire a
//! normally-closed e-stop loop so that a broken wire also triggers.

use estop_supervisor::planning::Verdict;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::{Duration, Instant, SystemTime};

use crate::candump::{CandumpLog, Direction};
use crate::config::Config;
use crate::io::socketcan::SocketCan;
use crate::io::socketcand::{ServerSettings, Socketcand};
use crate::io::{Input, Transport};
use crate::journal::{self, Call, Journal};
use crate::log::{self, Level};
use crate::resume::StopMarker;
use estop_supervisor::frame::{Bus, CanFrame};
use estop_supervisor::planning::PlanRequest;
use estop_supervisor::stop::tracking::PathTracking;
use estop_supervisor::supervisor::{Event, LocalTrigger, Output, Supervisor};

/// Which transport to run on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TransportChoice {
    /// SocketCAN interfaces from the configuration.
    SocketCan,
    /// The socketcand server on a loopback address.
    Sil(SocketAddr),
}

/// Why the gateway could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ShellError {
    /// Invalid settings.
    #[error(transparent)]
    Settings(#[from] estop_supervisor::supervisor::SettingsError),
    /// A transport could not start.
    #[error("transport: {0}")]
    Transport(String),
    /// The candump log could not be opened.
    #[error("candump log {path}: {source}")]
    Candump {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A thread or signal handler could not be set up.
    #[error("setup: {0}")]
    Setup(std::io::Error),
}

/// Runs the gateway until SIGTERM or SIGINT.
pub fn run(config: &Config, choice: &TransportChoice) -> Result<(), ShellError> {
    if let Some(level) = Level::parse(&config.log.level) {
        log::set_level(level);
    }
    let settings = config.settings()?;
    let control_period = settings.control_period;
    let start = Instant::now();
    // Supervisor time has microsecond resolution: the candump log and the replay journal then
    // hold the very times the supervisor was given, and a replay can give them again.
    let origin = SystemTime::UNIX_EPOCH
        + Duration::from_micros(
            u64::try_from(
                SystemTime::now()
                    .duration_since(SystemTime::UNIX_EPOCH)
                    .unwrap_or_default()
                    .as_micros(),
            )
            .unwrap_or(0),
        );
    let now =
        || Duration::from_micros(u64::try_from(start.elapsed().as_micros()).unwrap_or(u64::MAX));
    // The gain schedule is designed here, once, never on the frame path or at the trigger.
    let mut supervisor = match PathTracking::from_settings(&settings)? {
        Some(tracking) => Supervisor::with_tracker(settings, Box::new(tracking))?,
        None => Supervisor::new(settings)?,
    };
    log::emit(
        now(),
        Level::Info,
        "path_tracking",
        &[("enabled", &config.control.path_tracking)],
    );

    let (inputs, rx) = channel::<Input>();
    let mut transport: Box<dyn Transport> = match choice {
        TransportChoice::SocketCan => {
            let restart = Duration::try_from_secs_f64(config.buses.restart_after_s)
                .ok()
                .filter(|d| !d.is_zero());
            let t = SocketCan::open(
                &config.buses.autonomy,
                &config.buses.vehicle,
                restart,
                inputs.clone(),
            )
            .map_err(|e| ShellError::Transport(e.to_string()))?;
            log::emit(
                now(),
                Level::Info,
                "listening",
                &[
                    ("transport", &"socketcan"),
                    ("autonomy", &config.buses.autonomy),
                    ("vehicle", &config.buses.vehicle),
                ],
            );
            Box::new(t)
        }
        TransportChoice::Sil(addr) => {
            let server_settings = ServerSettings {
                handshake_delay: config.sil.handshake_delay(),
                client_queue: config.sil.client_queue,
            };
            let server = Socketcand::start(*addr, server_settings, inputs.clone())
                .map_err(|e| ShellError::Transport(e.to_string()))?;
            log::emit(
                now(),
                Level::Info,
                "listening",
                &[("transport", &"socketcand"), ("addr", &server.local_addr())],
            );
            Box::new(server)
        }
    };
    let mut rec = Recorder::open(&config.log.candump, origin)?;
    let marker = StopMarker::new(&config.stop.resume_file);
    let planner = spawn_planner(inputs.clone()).map_err(ShellError::Setup)?;
    let mut out = Sink {
        transport: transport.as_mut(),
        planner: &planner,
        marker: &marker,
        send_errors: 0,
    };
    if marker.present() {
        // The previous process died during a stop: finish it (see `crate::resume`).
        let t = now();
        log::emit(
            t,
            Level::Warn,
            "resuming_stop",
            &[("marker", &config.stop.resume_file)],
        );
        rec.call(t, Call::Local(LocalTrigger::Resume));
        supervisor.handle_local_trigger(t, LocalTrigger::Resume);
        out.drain(&mut supervisor, t, &rec);
    }
    if !config.trigger.gpio_path.is_empty() {
        spawn_gpio(config, inputs.clone(), start).map_err(ShellError::Setup)?;
    }
    drop(inputs);

    let usr1 = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGUSR1, Arc::clone(&usr1))
        .map_err(ShellError::Setup)?;
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).map_err(ShellError::Setup)?;
    }

    while !stop.load(Ordering::Relaxed) {
        if usr1.swap(false, Ordering::Relaxed) {
            let t = now();
            rec.call(t, Call::Local(LocalTrigger::Signal));
            supervisor.handle_local_trigger(t, LocalTrigger::Signal);
            out.drain(&mut supervisor, t, &rec);
        }
        let wait = supervisor
            .poll_timeout()
            .saturating_sub(now())
            .min(control_period);
        match rx.recv_timeout(wait) {
            Ok(input) => {
                let t = now();
                handle_input(&mut supervisor, t, input, &mut rec);
                out.drain(&mut supervisor, t, &rec);
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let t = now();
        if t >= supervisor.poll_timeout() {
            rec.call(t, Call::Tick);
            supervisor.handle_tick(t);
            out.drain(&mut supervisor, t, &rec);
        }
    }
    let send_errors = out.send_errors;
    log::emit(
        now(),
        Level::Info,
        "shutdown",
        &[
            ("state", &format!("{:?}", supervisor.state())),
            ("frames_in", &rec.frames_in),
            ("send_errors", &send_errors),
            ("deadline_misses", &supervisor.deadline_misses()),
            (
                "candump_dropped",
                &rec.candump.as_ref().map_or(0, CandumpLog::dropped),
            ),
            (
                "journal_dropped",
                &rec.journal.as_ref().map_or(0, Journal::dropped),
            ),
        ],
    );
    Ok(())
}

fn handle_input(supervisor: &mut Supervisor, now: Duration, input: Input, rec: &mut Recorder) {
    match input {
        Input::Frame { bus, frame } => {
            rec.received(now, bus, &frame);
            supervisor.handle_frame(now, bus, frame);
        }
        Input::Plan(outcome) => {
            rec.call(now, Call::Plan(outcome.id));
            supervisor.handle_plan(now, *outcome);
        }
        Input::Local(trigger) => {
            rec.call(now, Call::Local(trigger));
            supervisor.handle_local_trigger(now, trigger);
        }
        Input::BusProblem { bus, description } => log::emit(
            now,
            Level::Warn,
            "bus_problem",
            &[("bus", &bus), ("description", &description)],
        ),
    }
}

/// The candump log and the replay journal of a run (both off when `log.candump` is empty).
struct Recorder {
    candump: Option<CandumpLog>,
    journal: Option<Journal>,
    frames_in: u64,
}

impl Recorder {
    fn open(candump: &str, origin: SystemTime) -> Result<Recorder, ShellError> {
        if candump.is_empty() {
            return Ok(Recorder {
                candump: None,
                journal: None,
                frames_in: 0,
            });
        }
        let path = PathBuf::from(candump);
        let origin_us = origin
            .duration_since(SystemTime::UNIX_EPOCH)
            .unwrap_or_default()
            .as_micros();
        let log = CandumpLog::open(&path, origin).map_err(|source| ShellError::Candump {
            path: path.clone(),
            source,
        })?;
        let journal_path = journal::path_for(&path);
        let journal =
            Journal::open(&journal_path, origin_us).map_err(|source| ShellError::Candump {
                path: journal_path,
                source,
            })?;
        Ok(Recorder {
            candump: Some(log),
            journal: Some(journal),
            frames_in: 0,
        })
    }

    fn received(&mut self, t: Duration, bus: Bus, frame: &CanFrame) {
        self.frames_in += 1;
        if let Some(c) = &self.candump {
            c.record(t, bus, Direction::Rx, frame);
        }
    }

    fn sent(&self, t: Duration, bus: Bus, frame: &CanFrame) {
        if let Some(c) = &self.candump {
            c.record(t, bus, Direction::Tx, frame);
        }
    }

    fn call(&self, t: Duration, call: Call) {
        if let Some(j) = &self.journal {
            j.record(t, self.frames_in, call);
        }
    }
}

/// Where the supervisor's outputs go.
struct Sink<'a> {
    transport: &'a mut dyn Transport,
    planner: &'a Sender<PlanRequest>,
    marker: &'a StopMarker,
    send_errors: u64,
}

impl Sink<'_> {
    /// Acts on every output of the call just made at `t`, in order.
    fn drain(&mut self, supervisor: &mut Supervisor, t: Duration, rec: &Recorder) {
        while let Some(output) = supervisor.poll_output() {
            match output {
                Output::Forward { to: bus, frame } | Output::Transmit { bus, frame } => {
                    rec.sent(t, bus, &frame);
                    if let Err(e) = self.transport.send(bus, &frame) {
                        self.send_errors += 1;
                        // Rate-limited: the first and every 1000th.
                        if self.send_errors % 1000 == 1 {
                            log::emit(
                                t,
                                Level::Warn,
                                "send_failed",
                                &[("error", &e), ("count", &self.send_errors)],
                            );
                        }
                    }
                }
                Output::Plan(request) => {
                    let _ = self.planner.send(*request);
                }
                Output::Event(event) => {
                    record_stop(t, self.marker, &event);
                    log_event(t, supervisor, &event);
                }
            }
        }
    }
}

/// Keeps the stop marker in step with the supervisor: set when a stop begins, cleared on reset.
fn record_stop(t: Duration, marker: &StopMarker, event: &Event) {
    let result = match event {
        Event::Triggered { cause, .. } => marker.set(cause.name()),
        Event::Reset => marker.clear(),
        _ => return,
    };
    if let (Err(e), Some(path)) = (result, marker.path()) {
        log::emit(
            t,
            Level::Warn,
            "stop_marker_failed",
            &[("marker", &path.display()), ("error", &e)],
        );
    }
}

fn log_event(t: Duration, supervisor: &Supervisor, event: &Event) {
    let speed = supervisor
        .speed(t)
        .map_or_else(|| "unknown".to_owned(), |v| format!("{v:.3}"));
    match event {
        Event::Triggered { cause, source } => log::emit(
            t,
            Level::Warn,
            "triggered",
            &[
                ("cause", &cause.name()),
                ("source", &source.name()),
                ("speed", &speed),
            ],
        ),
        Event::Stopped => log::emit(t, Level::Info, "stopped", &[("speed", &speed)]),
        Event::Reset => log::emit(t, Level::Info, "reset", &[]),
        Event::Armed => log::emit(t, Level::Info, "armed", &[]),
        Event::Disarmed => log::emit(t, Level::Info, "disarmed", &[]),
        Event::ResetRejected(r) => log::emit(
            t,
            Level::Warn,
            "reset_rejected",
            &[("reason", &format!("{r:?}"))],
        ),
        Event::TriggerWhileActive(cause) => log::emit(
            t,
            Level::Info,
            "trigger_while_active",
            &[("cause", &cause.name())],
        ),
        Event::PathReceived { seq, points } => log::emit(
            t,
            Level::Debug,
            "path_received",
            &[("seq", seq), ("points", points)],
        ),
        Event::PathRejected { seq } => log::emit(
            t,
            Level::Warn,
            "path_rejected",
            &[("seq", seq), ("reason", &"unknown or old pose stamp")],
        ),
        Event::PlanReady {
            id,
            verdict,
            peak,
            mu,
        } => log::emit(
            t,
            match verdict {
                Verdict::Feasible => Level::Debug,
                Verdict::Marginal | Verdict::Infeasible => Level::Warn,
            },
            "plan_ready",
            &[
                ("id", id),
                ("verdict", verdict),
                ("peak", &format!("{peak:.3}")),
                ("mu", mu),
            ],
        ),
        Event::PlanFailed { id, error } => log::emit(
            t,
            Level::Warn,
            "plan_failed",
            &[("id", id), ("error", error)],
        ),
        Event::NonFiniteCommand => log::emit(t, Level::Error, "non_finite_command", &[]),
        Event::TrackerFallback { fault } => log::emit(
            t,
            Level::Warn,
            "tracker_fallback",
            &[("fault", fault), ("speed", &speed)],
        ),
        Event::ReplanRequested {
            id,
            speed_error,
            lateral_error,
            heading_error,
        } => log::emit(
            t,
            Level::Info,
            "replan_requested",
            &[
                ("id", id),
                ("speed_error", &format!("{speed_error:.3}")),
                ("lateral_error", &format!("{lateral_error:.3}")),
                ("heading_error", &format!("{heading_error:.4}")),
            ],
        ),
        Event::Replanned { id } => log::emit(t, Level::Info, "replanned", &[("id", id)]),
    }
}

/// The planner thread: runs `plan_stop` off the frame path.
fn spawn_planner(inputs: Sender<Input>) -> std::io::Result<Sender<PlanRequest>> {
    let (tx, rx): (Sender<PlanRequest>, Receiver<PlanRequest>) = channel();
    std::thread::Builder::new()
        .name("planner".into())
        .spawn(move || {
            while let Ok(mut request) = rx.recv() {
                // Only the newest job matters.
                while let Ok(newer) = rx.try_recv() {
                    request = newer;
                }
                if inputs
                    .send(Input::Plan(Box::new(request.execute())))
                    .is_err()
                {
                    return;
                }
            }
        })?;
    Ok(tx)
}

/// Active level of a sysfs GPIO value.
pub fn gpio_active(content: &str, active_low: bool) -> Option<bool> {
    match content.trim() {
        "0" => Some(active_low),
        "1" => Some(!active_low),
        _ => None,
    }
}

fn spawn_gpio(config: &Config, inputs: Sender<Input>, start: Instant) -> std::io::Result<()> {
    let path = PathBuf::from(&config.trigger.gpio_path);
    let active_low = config.trigger.gpio_active_low;
    let poll = config.trigger.gpio_poll();
    std::thread::Builder::new()
        .name("gpio".into())
        .spawn(move || {
            let mut was_active = false;
            let mut warned = false;
            loop {
                // An unreadable input is treated as active: a broken hook must not hide a
                // pressed e-stop.
                let reading = std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|text| gpio_active(&text, active_low));
                if reading.is_none() && !warned {
                    warned = true;
                    log::emit(
                        start.elapsed(),
                        Level::Error,
                        "gpio_unreadable",
                        &[("path", &path.display())],
                    );
                }
                let active = reading.unwrap_or(true);
                if active && !was_active && inputs.send(Input::Local(LocalTrigger::Gpio)).is_err() {
                    return;
                }
                was_active = active;
                std::thread::sleep(poll);
            }
        })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpio_levels() {
        assert_eq!(gpio_active("0\n", true), Some(true));
        assert_eq!(gpio_active("1\n", true), Some(false));
        assert_eq!(gpio_active("1", false), Some(true));
        assert_eq!(gpio_active("x", false), None);
    }
}
