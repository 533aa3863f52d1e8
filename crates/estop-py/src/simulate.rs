//! Closed-loop simulation and Monte Carlo: `PlantSettings`, `run_closed_loop`,
//! `run_monte_carlo` (wrapped by `estop.simulate` and `estop.monte_carlo`).

use estop_core::Domain;
use estop_core::control::{ControllerConfig, GainSchedule, Law};
use estop_core::planning::{Profile, Solver, StopOptions, plan_stop};
use estop_core::sim::{
    ActuatorSettings, ClosedLoop, Integration, LoopSettings, MonteCarlo, PlantParameters, Sample,
    SensorNoise, TireModel, TrialResult,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};

use crate::convert::{optional_integer, to_array1};
use crate::errors::{IntoPyResult, invalid, type_error};
use crate::planning::{PyPlan, waypoints};
use crate::sim::index;
use crate::vehicle::{PyVehicle, or_mkz};

const D: Domain = Domain::Simulation;

/// Most trials accepted in one call.
const MAX_TRIALS: usize = 10_000_000;

/// The simulated vehicle's settings (everything the plant has that the controller may not
/// know): the true vehicle, road friction, brake efficiency, tyre model and actuators.
#[pyclass(module = "estop._core", name = "PlantSettings", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyPlantSettings {
    vehicle: Option<estop_core::Vehicle>,
    mu: Option<f64>,
    brake_efficiency: Option<f64>,
    tire: TireModel,
    steering: ActuatorSettings,
    torque: ActuatorSettings,
    max_substep: f64,
}

impl PyPlantSettings {
    fn ideal() -> Self {
        PyPlantSettings {
            vehicle: None,
            mu: None,
            brake_efficiency: None,
            tire: TireModel::Linear,
            steering: ActuatorSettings::IDEAL,
            torque: ActuatorSettings::IDEAL,
            max_substep: Integration::default().max_substep,
        }
    }

    /// The plant's parameters, the vehicle and μ defaulting to the simulation's, the brake
    /// efficiency to the true vehicle's.
    fn parameters(
        &self,
        vehicle: estop_core::Vehicle,
        mu: f64,
    ) -> estop_core::Result<PlantParameters> {
        let vehicle = self.vehicle.unwrap_or(vehicle);
        let p = PlantParameters {
            vehicle: estop_core::Vehicle {
                brake_efficiency: self.brake_efficiency.unwrap_or(vehicle.brake_efficiency),
                ..vehicle
            },
            mu: self.mu.unwrap_or(mu),
            tire: self.tire,
            steering: self.steering,
            torque: self.torque,
            integration: Integration {
                max_substep: self.max_substep,
                ..Integration::default()
            },
        };
        p.validate()?;
        Ok(p)
    }
}

#[pymethods]
impl PyPlantSettings {
    #[new]
    #[pyo3(signature = (
        vehicle = None, *, mu = None, brake_efficiency = None, tire = "linear",
        steering_time_constant = 0.0, steering_rate_limit = f64::INFINITY, steering_delay = 0.0,
        torque_time_constant = 0.0, torque_rate_limit = f64::INFINITY, torque_delay = 0.0,
        max_substep = 0.002,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: Option<PyVehicle>,
        mu: Option<f64>,
        brake_efficiency: Option<f64>,
        tire: &str,
        steering_time_constant: f64,
        steering_rate_limit: f64,
        steering_delay: f64,
        torque_time_constant: f64,
        torque_rate_limit: f64,
        torque_delay: f64,
        max_substep: f64,
    ) -> PyResult<Self> {
        let s = PyPlantSettings {
            vehicle: vehicle.map(|v| v.inner),
            mu,
            brake_efficiency,
            tire: tire.parse::<TireModel>().py()?,
            steering: ActuatorSettings {
                time_constant: steering_time_constant,
                rate_limit: steering_rate_limit,
                delay: steering_delay,
            },
            torque: ActuatorSettings {
                time_constant: torque_time_constant,
                rate_limit: torque_rate_limit,
                delay: torque_delay,
            },
            max_substep,
        };
        // Validate now, with the defaults standing in for what the simulation supplies.
        s.parameters(or_mkz(None), 1.0).py()?;
        Ok(s)
    }

    /// The documented estimates of the MKZ's drive-by-wire actuators (steering: 0.05 s lag,
    /// the vehicle's rate limit, 0.02 s delay; brake: 0.1 s lag, 0.02 s delay). Assumptions,
    /// not measurements.
    #[staticmethod]
    #[pyo3(signature = (vehicle = None, *, mu = None, brake_efficiency = None, tire = "linear"))]
    fn dbw(
        vehicle: Option<PyVehicle>,
        mu: Option<f64>,
        brake_efficiency: Option<f64>,
        tire: &str,
    ) -> PyResult<Self> {
        let v = or_mkz(vehicle.as_ref());
        let s = PyPlantSettings {
            vehicle: vehicle.map(|v| v.inner),
            mu,
            brake_efficiency,
            tire: tire.parse::<TireModel>().py()?,
            steering: ActuatorSettings::dbw_steering(v.max_steering_rate),
            torque: ActuatorSettings::DBW_BRAKE,
            ..Self::ideal()
        };
        s.parameters(v, 1.0).py()?;
        Ok(s)
    }

    /// The true vehicle (None: the controller's).
    #[getter]
    fn vehicle(&self) -> Option<PyVehicle> {
        self.vehicle.map(|inner| PyVehicle { inner })
    }

    /// Road friction of the plant (None: the simulation's `mu`).
    #[getter]
    fn mu(&self) -> Option<f64> {
        self.mu
    }

    /// Fraction of the brake torque reaching the road (None: the true vehicle's).
    #[getter]
    fn brake_efficiency(&self) -> Option<f64> {
        self.brake_efficiency
    }

    /// "linear" (the paper's) or "fiala".
    #[getter]
    fn tire(&self) -> &'static str {
        self.tire.name()
    }

    /// Steering actuator (time_constant s, rate_limit rad/s, delay s).
    #[getter]
    fn steering(&self) -> (f64, f64, f64) {
        let a = self.steering;
        (a.time_constant, a.rate_limit, a.delay)
    }

    /// Torque actuator (time_constant s, rate_limit N·m/s, delay s).
    #[getter]
    fn torque(&self) -> (f64, f64, f64) {
        let a = self.torque;
        (a.time_constant, a.rate_limit, a.delay)
    }

    /// Longest integration sub-step, s.
    #[getter]
    fn max_substep(&self) -> f64 {
        self.max_substep
    }

    fn __repr__(&self) -> String {
        let a =
            |a: &ActuatorSettings| format!("({}, {}, {})", a.time_constant, a.rate_limit, a.delay);
        format!(
            "PlantSettings(vehicle={}, mu={}, brake_efficiency={}, tire={:?}, steering={}, \
             torque={}, max_substep={})",
            if self.vehicle.is_some() {
                "<Vehicle>"
            } else {
                "None"
            },
            self.mu.map_or("None".to_string(), |m| m.to_string()),
            self.brake_efficiency
                .map_or("None".to_string(), |e| e.to_string()),
            self.tire.name(),
            a(&self.steering),
            a(&self.torque),
            self.max_substep,
        )
    }
}

/// Sensor noise of a `noise=` argument: True (the paper's), False (exact), or a dict of
/// standard deviations with keys among `position`, `heading`, `yaw_rate`, `speed`,
/// `steering_angle` (missing keys are exact).
fn sensor_noise(noise: &Bound<'_, PyAny>) -> PyResult<SensorNoise> {
    if let Ok(b) = noise.cast::<PyBool>() {
        return Ok(if b.is_true() {
            SensorNoise::PAPER
        } else {
            SensorNoise::NONE
        });
    }
    let Ok(dict) = noise.cast::<PyDict>() else {
        return Err(type_error(
            "noise",
            format!(
                "expected a bool or a dict of standard deviations, got {}",
                noise.get_type().name()?
            ),
        ));
    };
    let mut n = SensorNoise::NONE;
    for (key, value) in dict.iter() {
        let key: String = key
            .extract()
            .map_err(|_| type_error("noise", "keys must be strings"))?;
        let value: f64 = value
            .extract()
            .map_err(|_| type_error("noise", format!("{key:?} must be a number")))?;
        let slot = match key.as_str() {
            "position" => &mut n.position,
            "heading" => &mut n.heading,
            "yaw_rate" => &mut n.yaw_rate,
            "speed" => &mut n.speed,
            "steering_angle" => &mut n.steering_angle,
            other => {
                return Err(invalid(
                    D,
                    "noise",
                    format!(
                        "unknown key {other:?}; expected position, heading, yaw_rate, speed \
                         or steering_angle"
                    ),
                ));
            }
        };
        *slot = value;
    }
    // Named as the caller spelled it: the dict is `noise`.
    n.validate()
        .map_err(|e| invalid(D, "noise", e.to_string()))?;
    Ok(n)
}

/// The scenario arguments shared by both entry points.
struct Scenario {
    closed_loop: ClosedLoop,
    plant: PlantParameters,
    noise: SensorNoise,
}

#[allow(clippy::too_many_arguments)]
fn scenario(
    py: Python<'_>,
    waypoints_arg: &Bound<'_, PyAny>,
    speed: f64,
    profile: &str,
    mu: f64,
    vehicle: Option<&PyVehicle>,
    plant: Option<&PyPlantSettings>,
    noise: Option<&Bound<'_, PyAny>>,
    settings: LoopSettings,
    law: &str,
) -> PyResult<Scenario> {
    let w = waypoints(waypoints_arg)?;
    let vehicle = or_mkz(vehicle);
    let options = StopOptions {
        profile: profile.parse::<Profile>().py()?,
        mu,
        vehicle,
        solver: Solver::default(),
        ..StopOptions::default()
    };
    let law = law.parse::<Law>().py()?;
    // Planning arguments first (PlanningError), then the simulation's. The controller tracks
    // with `law` and assumes the plan's μ.
    settings.validate().py()?;
    let plan = py.detach(|| plan_stop(&w, speed, &options)).py()?;
    let schedule = py.detach(|| GainSchedule::for_vehicle(&vehicle)).py()?;
    let controller = ControllerConfig {
        law,
        mu,
        ..ControllerConfig::for_vehicle(&vehicle)
    };
    let closed_loop =
        ClosedLoop::from_parts(plan, vehicle, schedule, controller, &w, settings).py()?;
    // `noise=None` is the paper's sensor noise, as `noise=True`.
    let noise = match noise {
        Some(n) => sensor_noise(n)?,
        None => sensor_noise(PyBool::new(py, true).as_any())?,
    };
    let plant = plant
        .cloned()
        .unwrap_or_else(PyPlantSettings::ideal)
        .parameters(vehicle, mu)
        .py()?;
    Ok(Scenario {
        closed_loop,
        plant,
        noise,
    })
}

/// Status codes of the `status` column, in order.
const STATUS_NAMES: [&str; 7] = [
    "tracking",
    "standstill",
    "large_deviation",
    "estimator_fault",
    "fallback",
    "tracking_lost",
    "solver_fallback",
];

fn status_code(s: &Sample) -> f64 {
    let name = s.command.status.name();
    STATUS_NAMES.iter().position(|n| *n == name).unwrap_or(0) as f64
}

/// One column of a trace: its name and how to read it from a sample.
type Column = (&'static str, fn(&Sample) -> f64);

/// The trace columns (SI units; see `estop.SimResult`).
const COLUMNS: [Column; 39] = [
    ("t", |s| s.time),
    ("x", |s| s.state.position.x),
    ("y", |s| s.state.position.y),
    ("heading", |s| s.state.heading),
    ("vx", |s| s.state.vx),
    ("vy", |s| s.state.vy),
    ("yaw_rate", |s| s.state.yaw_rate),
    ("steering", |s| s.state.steering_angle),
    ("steering_rate", |s| s.state.steering_rate),
    ("wheel_torque", |s| s.state.wheel_torque),
    ("lateral_error", |s| s.lateral_error),
    ("heading_error", |s| s.heading_error),
    ("reference_time", |s| s.command.tracking.reference_time),
    ("reference_x", |s| s.command.tracking.reference_position.x),
    ("reference_y", |s| s.command.tracking.reference_position.y),
    ("reference_heading", |s| {
        s.command.tracking.reference_heading
    }),
    ("reference_curvature", |s| {
        s.command.tracking.reference_curvature
    }),
    ("reference_speed", |s| s.command.tracking.reference_speed),
    ("e1", |s| s.command.tracking.e1),
    ("e1_rate", |s| s.command.tracking.e1_rate),
    ("e2", |s| s.command.tracking.e2),
    ("e2_rate", |s| s.command.tracking.e2_rate),
    ("feedforward", |s| s.command.tracking.feedforward),
    ("lateral_velocity_estimate", |s| {
        s.command.tracking.lateral_velocity
    }),
    ("steering_command", |s| s.command.steering_angle),
    ("steering_wheel_angle", |s| s.command.steering_wheel_angle),
    ("wheel_torque_command", |s| s.command.wheel_torque),
    ("brake_torque", |s| s.command.brake_torque),
    ("status", status_code),
    ("front_fx", |s| s.forces.front.fx),
    ("front_fy", |s| s.forces.front.fy),
    ("front_fz", |s| s.forces.front.fz),
    ("front_utilization", |s| s.forces.front.utilization),
    ("front_slip_angle", |s| s.forces.front.slip_angle),
    ("rear_fx", |s| s.forces.rear.fx),
    ("rear_fy", |s| s.forces.rear.fy),
    ("rear_fz", |s| s.forces.rear.fz),
    ("rear_utilization", |s| s.forces.rear.utilization),
    ("rear_slip_angle", |s| s.forces.rear.slip_angle),
];

fn trace_dict<'py>(py: Python<'py>, samples: &[&Sample]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for (name, read) in COLUMNS {
        let values: Vec<f64> = samples.iter().map(|s| read(s)).collect();
        out.set_item(name, to_array1(py, &values))?;
    }
    Ok(out)
}

fn summary_dict<'py>(
    py: Python<'py>,
    s: &estop_core::sim::Summary,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("max_lateral_error", s.max_lateral_error)?;
    out.set_item("max_heading_error", s.max_heading_error)?;
    out.set_item("max_front_utilization", s.max_front_utilization)?;
    out.set_item("max_rear_utilization", s.max_rear_utilization)?;
    out.set_item("max_steering_angle", s.max_steering_angle)?;
    out.set_item("stop_position", (s.stop_position.x, s.stop_position.y))?;
    out.set_item("stop_error", s.stop_error)?;
    out.set_item("stop_time", s.stop_time)?;
    out.set_item("violated", s.violated)?;
    out.set_item("fallbacks", s.fallbacks)?;
    out.set_item("timed_out", s.timed_out)?;
    out.set_item("steps", s.steps)?;
    Ok(out)
}

fn plant_dict<'py>(py: Python<'py>, p: &PlantParameters) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("vehicle", PyVehicle { inner: p.vehicle })?;
    out.set_item("mu", p.mu)?;
    out.set_item("brake_efficiency", p.vehicle.brake_efficiency)?;
    out.set_item("tire", p.tire.name())?;
    let a = |a: &ActuatorSettings| (a.time_constant, a.rate_limit, a.delay);
    out.set_item("steering", a(&p.steering))?;
    out.set_item("torque", a(&p.torque))?;
    Ok(out)
}

fn loop_settings(control_rate: f64, timeout: f64, record_every: i128) -> PyResult<LoopSettings> {
    let record_every = usize::try_from(record_every)
        .ok()
        .filter(|n| *n >= 1)
        .ok_or_else(|| {
            invalid(
                D,
                "record_every",
                format!("must be an integer >= 1, got {record_every}"),
            )
        })?;
    Ok(LoopSettings {
        control_rate,
        timeout,
        record_every,
    })
}

/// One closed-loop e-stop (section 4.1): a dict with `plan` (a `Plan`), `summary` (a dict),
/// `plant` (the plant's parameters), `noise`, `status_names` and `trace` (a dict of equal-length
/// arrays, see `estop.SimResult`). Releases the GIL while simulating.
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, *, profile = "constant", mu = 1.0, vehicle = None, plant = None, seed = 0,
    noise = None, control_rate = 500.0, timeout = 10.0, record_every = 1, law = "lqr",
))]
#[allow(clippy::too_many_arguments)]
fn run_closed_loop<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    profile: &str,
    mu: f64,
    vehicle: Option<PyVehicle>,
    plant: Option<PyPlantSettings>,
    #[pyo3(from_py_with = crate::convert::integer)] seed: i128,
    noise: Option<&Bound<'py, PyAny>>,
    control_rate: f64,
    timeout: f64,
    #[pyo3(from_py_with = crate::convert::integer)] record_every: i128,
    law: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let speed = crate::convert::real(speed, "speed")?;
    let seed = index(seed, "seed")?;
    let settings = loop_settings(control_rate, timeout, record_every)?;
    let sc = scenario(
        py,
        waypoints,
        speed,
        profile,
        mu,
        vehicle.as_ref(),
        plant.as_ref(),
        noise,
        settings,
        law,
    )?;
    let run = py.detach(|| {
        let mut trace = sc.closed_loop.trace_buffer();
        sc.closed_loop
            .simulate(&sc.plant, sc.noise, seed, Some(&mut trace))
            .map(|s| (s, trace))
    });
    let (summary, trace) = run.py()?;
    let out = PyDict::new(py);
    let samples: Vec<&Sample> = trace.samples.iter().collect();
    out.set_item("trace", trace_dict(py, &samples)?)?;
    out.set_item("summary", summary_dict(py, &summary)?)?;
    out.set_item("plant", plant_dict(py, &sc.plant)?)?;
    out.set_item("noise", noise_dict(py, &sc.noise)?)?;
    out.set_item("status_names", STATUS_NAMES.to_vec())?;
    out.set_item(
        "plan",
        PyPlan {
            inner: sc.closed_loop.plan().clone(),
            vehicle: *sc.closed_loop.vehicle(),
        },
    )?;
    out.set_item("end", (sc.closed_loop.end().x, sc.closed_loop.end().y))?;
    Ok(out)
}

fn noise_dict<'py>(py: Python<'py>, n: &SensorNoise) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("position", n.position)?;
    out.set_item("heading", n.heading)?;
    out.set_item("yaw_rate", n.yaw_rate)?;
    out.set_item("speed", n.speed)?;
    out.set_item("steering_angle", n.steering_angle)?;
    Ok(out)
}

/// Trial indices of a `trials=` argument: an int n (trials 0..n) or a sequence of indices.
fn trial_indices(trials: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
    if trials.cast::<PyBool>().is_ok() {
        return Err(type_error(
            "trials",
            "expected an int or a sequence of ints, got a bool",
        ));
    }
    if let Ok(n) = trials.extract::<i128>() {
        let n = usize::try_from(n)
            .ok()
            .filter(|n| *n <= MAX_TRIALS)
            .ok_or_else(|| {
                invalid(
                    D,
                    "trials",
                    format!("must lie in [0, {MAX_TRIALS}], got {n}"),
                )
            })?;
        return Ok((0..n as u64).collect());
    }
    let indices: Vec<i128> = trials
        .extract()
        .map_err(|_| type_error("trials", "expected an int or a sequence of ints"))?;
    if indices.len() > MAX_TRIALS {
        return Err(invalid(
            D,
            "trials",
            format!("at most {MAX_TRIALS} trials per call"),
        ));
    }
    indices.into_iter().map(|i| index(i, "trials")).collect()
}

/// Section 4.3's Monte Carlo: `trials` (an int n for trials 0..n, or a sequence of trial
/// indices) on Table 3 plants drawn from `seed`. Returns a dict with `plan`, `trial`, the
/// per-trial summary arrays, the drawn parameters, and with `traces=True` the concatenated
/// decimated traces (`trace`, a dict of arrays) and `offsets` (trial i's rows are
/// `offsets[i]:offsets[i + 1]`). Runs on `threads` threads (None: all cores); the results do
/// not depend on it. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, *, trials = None, seed = 0, profile = "friction_aware", mu = 1.0,
    vehicle = None, plant = None, noise = None, control_rate = 500.0, timeout = 10.0,
    traces = false, record_every = 20, threads = None, law = "lqr",
))]
#[allow(clippy::too_many_arguments)]
fn run_monte_carlo<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    trials: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = crate::convert::integer)] seed: i128,
    profile: &str,
    mu: f64,
    vehicle: Option<PyVehicle>,
    plant: Option<PyPlantSettings>,
    noise: Option<&Bound<'py, PyAny>>,
    control_rate: f64,
    timeout: f64,
    traces: bool,
    #[pyo3(from_py_with = crate::convert::integer)] record_every: i128,
    #[pyo3(from_py_with = optional_integer)] threads: Option<i128>,
    law: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let speed = crate::convert::real(speed, "speed")?;
    let seed = index(seed, "seed")?;
    let indices = match trials {
        Some(t) => trial_indices(t)?,
        None => (0..1000).collect(),
    };
    let settings = loop_settings(control_rate, timeout, record_every)?;
    let sc = scenario(
        py,
        waypoints,
        speed,
        profile,
        mu,
        vehicle.as_ref(),
        plant.as_ref(),
        noise,
        settings,
        law,
    )?;
    let pool = match threads {
        None => None,
        Some(n) if (1..=1024).contains(&n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n as usize)
                .build()
                .map_err(|e| invalid(D, "threads", e.to_string()))?,
        ),
        Some(n) => {
            return Err(invalid(
                D,
                "threads",
                format!("must lie in [1, 1024], got {n}"),
            ));
        }
    };
    let mc = MonteCarlo::new(sc.closed_loop, sc.plant, sc.noise, seed).py()?;
    let results = py
        .detach(|| match &pool {
            Some(pool) => pool.install(|| mc.run(&indices, traces)),
            None => mc.run(&indices, traces),
        })
        .py()?;
    monte_carlo_dict(py, &mc, &results, traces)
}

fn monte_carlo_dict<'py>(
    py: Python<'py>,
    mc: &MonteCarlo,
    results: &[TrialResult],
    traces: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let column = |f: &dyn Fn(&TrialResult) -> f64| -> Bound<'py, PyArray1<f64>> {
        let values: Vec<f64> = results.iter().map(f).collect();
        to_array1(py, &values)
    };
    let trial: Vec<u64> = results.iter().map(|r| r.trial).collect();
    out.set_item("trial", PyArray1::from_vec(py, trial))?;
    out.set_item(
        "max_lateral_error",
        column(&|r| r.summary.max_lateral_error),
    )?;
    out.set_item(
        "max_heading_error",
        column(&|r| r.summary.max_heading_error),
    )?;
    out.set_item(
        "max_front_utilization",
        column(&|r| r.summary.max_front_utilization),
    )?;
    out.set_item(
        "max_rear_utilization",
        column(&|r| r.summary.max_rear_utilization),
    )?;
    out.set_item(
        "max_steering_angle",
        column(&|r| r.summary.max_steering_angle),
    )?;
    out.set_item("stop_error", column(&|r| r.summary.stop_error))?;
    out.set_item("stop_time", column(&|r| r.summary.stop_time))?;
    out.set_item("stop_x", column(&|r| r.summary.stop_position.x))?;
    out.set_item("stop_y", column(&|r| r.summary.stop_position.y))?;
    let flags = |f: &dyn Fn(&TrialResult) -> bool| -> Vec<bool> { results.iter().map(f).collect() };
    out.set_item(
        "violated",
        PyArray1::from_vec(py, flags(&|r| r.summary.violated)),
    )?;
    out.set_item(
        "timed_out",
        PyArray1::from_vec(py, flags(&|r| r.summary.timed_out)),
    )?;
    let counts = |f: &dyn Fn(&TrialResult) -> usize| -> Vec<u64> {
        results.iter().map(|r| f(r) as u64).collect()
    };
    out.set_item(
        "fallbacks",
        PyArray1::from_vec(py, counts(&|r| r.summary.fallbacks)),
    )?;
    out.set_item(
        "steps",
        PyArray1::from_vec(py, counts(&|r| r.summary.steps)),
    )?;
    out.set_item("a", column(&|r| r.plant.vehicle.a))?;
    out.set_item("b", column(&|r| r.plant.vehicle.b))?;
    out.set_item("m", column(&|r| r.plant.vehicle.m))?;
    out.set_item("iz", column(&|r| r.plant.vehicle.iz))?;
    out.set_item("c_af", column(&|r| r.plant.vehicle.c_af))?;
    out.set_item("c_ar", column(&|r| r.plant.vehicle.c_ar))?;
    out.set_item(
        "brake_efficiency",
        column(&|r| r.plant.vehicle.brake_efficiency),
    )?;
    out.set_item("mu", column(&|r| r.plant.mu))?;
    out.set_item(
        "plan",
        PyPlan {
            inner: mc.closed_loop.plan().clone(),
            vehicle: *mc.closed_loop.vehicle(),
        },
    )?;
    out.set_item("end", (mc.closed_loop.end().x, mc.closed_loop.end().y))?;
    out.set_item("status_names", STATUS_NAMES.to_vec())?;
    out.set_item("nominal_plant", plant_dict(py, &mc.nominal)?)?;
    out.set_item("noise", noise_dict(py, &mc.noise)?)?;
    if traces {
        let mut offsets = Vec::with_capacity(results.len() + 1);
        let mut samples: Vec<&Sample> = Vec::new();
        offsets.push(0u64);
        for r in results {
            if let Some(t) = &r.trace {
                samples.extend(t.samples.iter());
            }
            offsets.push(samples.len() as u64);
        }
        out.set_item("trace", trace_dict(py, &samples)?)?;
        out.set_item("offsets", PyArray1::from_vec(py, offsets))?;
    }
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlantSettings>()?;
    m.add_function(wrap_pyfunction!(run_closed_loop, m)?)?;
    m.add_function(wrap_pyfunction!(run_monte_carlo, m)?)?;
    Ok(())
}
