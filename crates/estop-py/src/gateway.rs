//! The gateway's supervisor, driven from Python: `estop._core.Supervisor` (public as
//! `estop.gateway.Supervisor`), for replaying a CAN log through the very logic the gateway runs.
//!
//! Thin like the rest of the bindings: it parses the gateway's TOML with
//! `estop_supervisor::config`, builds the supervisor as the gateway's shell does (with the
//! path-tracking controller when `control.path_tracking` is on), converts times and frames, and
//! runs a planning job on request with the GIL released. Times are seconds of supervisor time,
//! rounded to the microsecond like the gateway's clock, and never decrease from call to call.

use std::collections::HashMap;
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

use estop_supervisor::config::Config;
use estop_supervisor::frame::{Bus, CanFrame, CanId, FrameKind};
use estop_supervisor::planning::PlanRequest;
use estop_supervisor::stop::tracking::PathTracking;
use estop_supervisor::supervisor::{Event, LocalTrigger, Output, State, Supervisor};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

use crate::convert::{integer, real};
use crate::errors::gateway_error;

/// Largest supervisor time accepted, s (about 31 years in microseconds fits u64 easily; this
/// keeps `t * 1e6` exact in an f64).
const MAX_TIME: f64 = 1.0e9;

/// Planned states returned per plan.
const PLAN_SAMPLES: usize = 200;

fn value_error(argument: &str, reason: impl std::fmt::Display) -> PyErr {
    gateway_error(argument, reason)
}

/// The gateway's supervisor (see the module documentation).
#[pyclass(module = "estop._core", name = "Supervisor")]
pub struct PySupervisor {
    /// In a mutex only to be `Sync` (the stop controllers are `Send`); every access is through
    /// `&mut self`, so it is never contended.
    inner: Mutex<Supervisor>,
    last: Duration,
    /// Planning jobs asked for and not yet delivered, by id.
    pending: HashMap<u64, PlanRequest>,
    control_period: f64,
    command_timeout: f64,
}

impl PySupervisor {
    fn sup(&mut self) -> &mut Supervisor {
        self.inner.get_mut().unwrap_or_else(PoisonError::into_inner)
    }

    /// Checks and converts a time argument, and makes it the latest time.
    fn time(&mut self, t: &Bound<'_, PyAny>) -> PyResult<Duration> {
        let d = self.check_time(t)?;
        self.last = d;
        Ok(d)
    }

    /// Checks and converts a time argument.
    fn check_time(&self, t: &Bound<'_, PyAny>) -> PyResult<Duration> {
        let t = real(t, "t")?;
        if !t.is_finite() || !(0.0..=MAX_TIME).contains(&t) {
            return Err(value_error(
                "t",
                format!("{t} is not a time in [0, {MAX_TIME:e}] s"),
            ));
        }
        // Rounded to the microsecond: the gateway's clock resolution.
        let d = Duration::from_micros((t * 1e6).round() as u64);
        if d < self.last {
            return Err(value_error(
                "t",
                format!(
                    "{t} s is earlier than the previous call ({} s); time never goes back",
                    self.last.as_secs_f64()
                ),
            ));
        }
        Ok(d)
    }

    /// Keeps the planning jobs for `deliver_plan`; the newest job replaces older ones, as the
    /// gateway's planner thread only runs the newest.
    fn keep_request(&mut self, request: &PlanRequest) {
        self.pending.insert(request.id, request.clone());
    }
}

fn event_fields<'py>(
    py: Python<'py>,
    event: &Event,
) -> PyResult<(&'static str, Bound<'py, PyDict>)> {
    let d = PyDict::new(py);
    let name = match event {
        Event::Armed => "armed",
        Event::Disarmed => "disarmed",
        Event::Triggered { cause, source } => {
            d.set_item("cause", cause.name())?;
            d.set_item("source", source.name())?;
            "triggered"
        }
        Event::TriggerWhileActive(cause) => {
            d.set_item("cause", cause.name())?;
            "trigger_while_active"
        }
        Event::Stopped => "stopped",
        Event::Reset => "reset",
        Event::ResetRejected(r) => {
            d.set_item("reason", format!("{r:?}").to_lowercase())?;
            "reset_rejected"
        }
        Event::PathReceived { seq, points } => {
            d.set_item("seq", seq)?;
            d.set_item("points", points)?;
            "path_received"
        }
        Event::PathRejected { seq } => {
            d.set_item("seq", seq)?;
            "path_rejected"
        }
        Event::PlanReady {
            id,
            verdict,
            peak,
            mu,
        } => {
            d.set_item("id", id)?;
            d.set_item("verdict", verdict.name())?;
            d.set_item("peak", peak)?;
            d.set_item("mu", mu)?;
            "plan_ready"
        }
        Event::PlanFailed { id, error } => {
            d.set_item("id", id)?;
            d.set_item("error", error)?;
            "plan_failed"
        }
        Event::NonFiniteCommand => "non_finite_command",
        Event::TrackerFallback { fault } => {
            d.set_item("fault", fault)?;
            "tracker_fallback"
        }
        Event::ReplanRequested {
            id,
            speed_error,
            lateral_error,
            heading_error,
        } => {
            d.set_item("id", id)?;
            d.set_item("speed_error", speed_error)?;
            d.set_item("lateral_error", lateral_error)?;
            d.set_item("heading_error", heading_error)?;
            "replan_requested"
        }
        Event::Replanned { id } => {
            d.set_item("id", id)?;
            "replanned"
        }
    };
    Ok((name, d))
}

fn frame_tuple<'py>(
    py: Python<'py>,
    kind: &str,
    bus: Bus,
    frame: &CanFrame,
) -> PyResult<Bound<'py, PyTuple>> {
    let (id, extended) = match frame.id() {
        CanId::Standard(id) => (u32::from(id), false),
        CanId::Extended(id) => (id, true),
    };
    let remote = frame.kind() == FrameKind::Remote;
    // A remote frame carries no data: its DLC is the length of `data` (zeros).
    let data = if remote {
        vec![0; usize::from(frame.dlc())]
    } else {
        frame.data().to_vec()
    };
    PyTuple::new(
        py,
        [
            kind.into_pyobject(py)?.into_any(),
            bus.name().into_pyobject(py)?.into_any(),
            id.into_pyobject(py)?.into_any(),
            PyBytes::new(py, &data).into_any(),
            extended.into_pyobject(py)?.to_owned().into_any(),
            remote.into_pyobject(py)?.to_owned().into_any(),
        ],
    )
}

#[pymethods]
impl PySupervisor {
    /// A supervisor configured by the gateway's TOML: the text itself, or the path of a file.
    #[new]
    fn new(py: Python<'_>, config: &str) -> PyResult<Self> {
        let text = if !config.contains('\n') && std::path::Path::new(config).is_file() {
            std::fs::read_to_string(config).map_err(|e| value_error("config", e))?
        } else {
            config.to_owned()
        };
        let parsed = Config::from_toml(&text).map_err(|e| value_error("config", e))?;
        let settings = parsed.settings().map_err(|e| value_error("config", e))?;
        let control_period = settings.control_period.as_secs_f64();
        let command_timeout = settings.command_timeout.as_secs_f64();
        // The gain schedule is designed once, as the gateway does at start-up.
        let inner = py
            .detach(|| match PathTracking::from_settings(&settings)? {
                Some(tracking) => Supervisor::with_tracker(settings, Box::new(tracking)),
                None => Supervisor::new(settings),
            })
            .map_err(|e| value_error("config", e))?;
        Ok(PySupervisor {
            inner: Mutex::new(inner),
            last: Duration::ZERO,
            pending: HashMap::new(),
            control_period,
            command_timeout,
        })
    }

    /// A frame received at `t` (s) on `bus` ("autonomy" or "vehicle"); a remote frame's DLC is
    /// the length of `data`.
    #[pyo3(signature = (t, bus, id, data, extended = false, remote = false))]
    fn handle_frame(
        &mut self,
        t: &Bound<'_, PyAny>,
        bus: &str,
        #[pyo3(from_py_with = integer)] id: i128,
        data: &[u8],
        extended: bool,
        remote: bool,
    ) -> PyResult<()> {
        let b = Bus::from_name(bus).ok_or_else(|| {
            value_error("bus", format!("{bus:?} is not \"autonomy\" or \"vehicle\""))
        })?;
        let can_id = if extended {
            u32::try_from(id).ok().and_then(CanId::extended)
        } else {
            u16::try_from(id).ok().and_then(CanId::standard)
        }
        .ok_or_else(|| {
            value_error(
                "id",
                format!(
                    "{id} does not fit in {} bits",
                    if extended { 29 } else { 11 }
                ),
            )
        })?;
        let frame = if remote {
            u8::try_from(data.len())
                .map_err(|_| value_error("data", format!("DLC {} is over 8", data.len())))
                .and_then(|dlc| CanFrame::remote(can_id, dlc).map_err(|e| value_error("data", e)))?
        } else {
            CanFrame::new(can_id, data).map_err(|e| value_error("data", e))?
        };
        let now = self.time(t)?;
        self.sup().handle_frame(now, b, frame);
        Ok(())
    }

    /// The clock: call once `t` reaches `poll_timeout()`.
    fn handle_tick(&mut self, t: &Bound<'_, PyAny>) -> PyResult<()> {
        let now = self.time(t)?;
        self.sup().handle_tick(now);
        Ok(())
    }

    /// A local trigger at `t`: "signal" (SIGUSR1), "gpio" or "resume".
    fn handle_local_trigger(&mut self, t: &Bound<'_, PyAny>, trigger: &str) -> PyResult<()> {
        let input = match trigger {
            "signal" => LocalTrigger::Signal,
            "gpio" => LocalTrigger::Gpio,
            "resume" => LocalTrigger::Resume,
            other => {
                return Err(value_error(
                    "trigger",
                    format!("{other:?} is not \"signal\", \"gpio\" or \"resume\""),
                ));
            }
        };
        let now = self.time(t)?;
        self.sup().handle_local_trigger(now, input);
        Ok(())
    }

    /// Runs planning job `id` (announced by a `("plan", id)` output) now, as the gateway's
    /// planner thread does, and hands its outcome to the supervisor at `t`. Returns the planned
    /// states as an (n, 4) array of (t, x, y, speed) in supervisor time, s, m, m/s, or None when
    /// planning failed.
    fn deliver_plan<'py>(
        &mut self,
        py: Python<'py>,
        t: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = integer)] id: i128,
    ) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let now = self.check_time(t)?;
        let Some(request) = u64::try_from(id).ok().and_then(|k| self.pending.remove(&k)) else {
            return Err(value_error(
                "id",
                format!("no planning job {id} is waiting"),
            ));
        };
        self.last = now;
        let outcome = py.detach(|| request.execute());
        let samples = outcome.result.as_ref().ok().map(|plan| {
            let traj = &plan.trajectory;
            let (t0, t1) = (traj.start_time(), traj.end_time());
            let origin = outcome.origin.as_secs_f64();
            let steps = PLAN_SAMPLES - 1;
            (0..PLAN_SAMPLES)
                .map(|i| {
                    let tau = t0 + (t1 - t0) * (i as f64) / (steps as f64);
                    let s = traj.state(tau);
                    vec![origin + tau, s.position.x, s.position.y, s.speed()]
                })
                .collect::<Vec<_>>()
        });
        self.sup().handle_plan(now, outcome);
        // Jobs older than this one are never answered (the supervisor answers the newest).
        let answered = request.id;
        self.pending.retain(|&k, _| k > answered);
        match samples {
            Some(rows) => Ok(Some(
                PyArray2::from_vec2(py, &rows).map_err(|e| value_error("plan", e))?,
            )),
            None => Ok(None),
        }
    }

    /// The next output or None: `("forward", bus, id, data, extended, remote)` (a received
    /// frame passed on to `bus`), `("transmit", bus, id, data, extended, remote)` (the
    /// gateway's own frame),
    /// `("plan", id)` (a planning job: see `deliver_plan`) or `("event", name, fields)`.
    fn poll_output<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyTuple>>> {
        let Some(output) = self.sup().poll_output() else {
            return Ok(None);
        };
        let tuple = match output {
            Output::Forward { to, frame } => frame_tuple(py, "forward", to, &frame)?,
            Output::Transmit { bus, frame } => frame_tuple(py, "transmit", bus, &frame)?,
            Output::Plan(request) => {
                self.keep_request(&request);
                PyTuple::new(
                    py,
                    [
                        "plan".into_pyobject(py)?.into_any(),
                        request.id.into_pyobject(py)?.into_any(),
                    ],
                )?
            }
            Output::Event(event) => {
                let (name, fields) = event_fields(py, &event)?;
                PyTuple::new(
                    py,
                    [
                        "event".into_pyobject(py)?.into_any(),
                        name.into_pyobject(py)?.into_any(),
                        fields.into_any(),
                    ],
                )?
            }
        };
        Ok(Some(tuple))
    }

    /// The latest time (s) by which `handle_tick` must be called; 0 before the first tick.
    fn poll_timeout(&mut self) -> f64 {
        self.sup().poll_timeout().as_secs_f64()
    }

    /// The control period, s.
    #[getter]
    fn control_period(&self) -> f64 {
        self.control_period
    }

    /// Silence of an autonomy command that triggers the stop while armed, s.
    #[getter]
    fn command_timeout(&self) -> f64 {
        self.command_timeout
    }

    /// "passive", "active" or "stopped".
    #[getter]
    fn state(&mut self) -> &'static str {
        match self.sup().state() {
            State::Passive => "passive",
            State::Active => "active",
            State::Stopped => "stopped",
        }
    }

    /// What triggered the current stop ("none" when PASSIVE).
    #[getter]
    fn cause(&mut self) -> &'static str {
        self.sup().cause().name()
    }

    /// True when silence of the autonomy would trigger.
    #[getter]
    fn armed(&mut self) -> bool {
        self.sup().is_armed()
    }

    /// The stop in use, or that a trigger at the last call's time would use.
    #[getter]
    fn plan_source(&mut self) -> &'static str {
        {
            let last = self.last;
            self.sup().plan_source(last)
        }
        .name()
    }

    /// Measured speed, m/s, at the last call's time (None when unknown or stale).
    #[getter]
    fn speed(&mut self) -> Option<f64> {
        {
            let last = self.last;
            self.sup().speed(last)
        }
    }

    /// The latest complete SafePath the supervisor holds, in the world frame (the pose its
    /// header names applied, as the gateway does): an (n, 2) array, m, or None before the first.
    #[getter]
    fn safe_path<'py>(&mut self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        self.sup()
            .safe_path()
            .map(|path| crate::convert::to_array2(py, &path.points))
    }

    /// The stop controller's latest command: a dict with `steering_angle` (rad),
    /// `steering_wheel_angle` (rad), `brake_torque` (N·m), `throttle` (0–1), `lateral_error`
    /// (e₁, m) and `reference_speed` (the plan's speed at the closest point, m/s).
    #[getter]
    fn command<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.sup().command();
        let d = PyDict::new(py);
        d.set_item("steering_angle", c.steering_angle)?;
        d.set_item("steering_wheel_angle", c.steering_wheel_angle)?;
        d.set_item("brake_torque", c.brake_torque)?;
        d.set_item("throttle", c.throttle)?;
        d.set_item("lateral_error", c.tracking.e1)?;
        d.set_item("reference_speed", c.tracking.reference_speed)?;
        Ok(d)
    }

    fn __repr__(&mut self) -> String {
        format!("{:?}", self.sup())
    }
}

/// Registers the class.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySupervisor>()
}
