//! One closed-loop e-stop: `PlantSettings` and `run_closed_loop` (wrapped by
//! `estop.simulate`), and the conversions the campaigns share: sensor noise, loop settings and
//! the trace, summary and plant dicts (built from the core's schema, `estop_core::sim::schema`).
//! Every default is the core's (`LoopSettings::default`, `SensorNoise::default`,
//! `ActuatorSettings::IDEAL`, `Integration::default`).

use estop_core::Domain;
use estop_core::control::{ControllerConfig, Law};
use estop_core::planning::{Profile, Solver, StopOptions};
use estop_core::sim::schema::{Kind, STATUS_NAMES, TRACE_COLUMNS, TRIAL_FIELDS, Value};
use estop_core::sim::{
    ActuatorSettings, ClosedLoop, Integration, LoopSettings, PlantParameters, Sample, SensorNoise,
    Sensors, TireModel, TrialDraw, TrialResult,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyTuple};

use crate::convert::to_array1;
use crate::errors::{IntoPyResult, invalid, type_error};
use crate::planning::{PyPlan, waypoints};
use crate::plant::{index, tire_model};
use crate::stop_loop::{Chosen, LoopArgs};
use crate::vehicle::{PyVehicle, or_mkz};

const D: Domain = Domain::Simulation;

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
    /// The paper's plant: linear tyres, ideal actuators, the simulation's vehicle and μ.
    pub fn ideal() -> Self {
        PyPlantSettings {
            vehicle: None,
            mu: None,
            brake_efficiency: None,
            tire: TireModel::default(),
            steering: ActuatorSettings::IDEAL,
            torque: ActuatorSettings::IDEAL,
            max_substep: Integration::default().max_substep,
        }
    }

    /// The documented drive-by-wire estimates for `vehicle` (see `PlantSettings.dbw`).
    pub fn dbw_for(
        vehicle: Option<estop_core::Vehicle>,
        mu: Option<f64>,
        brake_efficiency: Option<f64>,
        tire: TireModel,
    ) -> estop_core::Result<Self> {
        let v = vehicle.unwrap_or_else(|| or_mkz(None));
        let s = PyPlantSettings {
            vehicle,
            mu,
            brake_efficiency,
            tire,
            steering: ActuatorSettings::dbw_steering(v.max_steering_rate),
            torque: ActuatorSettings::DBW_BRAKE,
            ..Self::ideal()
        };
        s.parameters(v, 1.0)?;
        Ok(s)
    }

    /// The plant's parameters, the vehicle and μ defaulting to the simulation's, the brake
    /// efficiency to the true vehicle's.
    pub fn parameters(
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
        vehicle = None, *, mu = None, brake_efficiency = None, tire = None,
        steering_time_constant = None, steering_rate_limit = None, steering_delay = None,
        torque_time_constant = None, torque_rate_limit = None, torque_delay = None,
        max_substep = None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: Option<PyVehicle>,
        mu: Option<f64>,
        brake_efficiency: Option<f64>,
        tire: Option<&str>,
        steering_time_constant: Option<f64>,
        steering_rate_limit: Option<f64>,
        steering_delay: Option<f64>,
        torque_time_constant: Option<f64>,
        torque_rate_limit: Option<f64>,
        torque_delay: Option<f64>,
        max_substep: Option<f64>,
    ) -> PyResult<Self> {
        let ideal = ActuatorSettings::IDEAL;
        let s = PyPlantSettings {
            vehicle: vehicle.map(|v| v.inner),
            mu,
            brake_efficiency,
            tire: tire_model(tire)?,
            steering: ActuatorSettings {
                time_constant: steering_time_constant.unwrap_or(ideal.time_constant),
                rate_limit: steering_rate_limit.unwrap_or(ideal.rate_limit),
                delay: steering_delay.unwrap_or(ideal.delay),
            },
            torque: ActuatorSettings {
                time_constant: torque_time_constant.unwrap_or(ideal.time_constant),
                rate_limit: torque_rate_limit.unwrap_or(ideal.rate_limit),
                delay: torque_delay.unwrap_or(ideal.delay),
            },
            max_substep: max_substep.unwrap_or(Integration::default().max_substep),
        };
        // Validate now, with the defaults standing in for what the simulation supplies.
        s.parameters(or_mkz(None), 1.0).py()?;
        Ok(s)
    }

    /// The documented estimates of the MKZ's drive-by-wire actuators (steering: 0.05 s lag,
    /// the vehicle's rate limit, 0.02 s delay; brake: 0.1 s lag, 0.02 s delay). Assumptions,
    /// not measurements.
    #[staticmethod]
    #[pyo3(signature = (vehicle = None, *, mu = None, brake_efficiency = None, tire = None))]
    fn dbw(
        vehicle: Option<PyVehicle>,
        mu: Option<f64>,
        brake_efficiency: Option<f64>,
        tire: Option<&str>,
    ) -> PyResult<Self> {
        Self::dbw_for(
            vehicle.map(|v| v.inner),
            mu,
            brake_efficiency,
            tire_model(tire)?,
        )
        .py()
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

    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        let args = PyTuple::new(py, [self.vehicle.map(|inner| PyVehicle { inner })])?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("mu", self.mu)?;
        kwargs.set_item("brake_efficiency", self.brake_efficiency)?;
        kwargs.set_item("tire", self.tire.name())?;
        let (s, t) = (self.steering, self.torque);
        kwargs.set_item("steering_time_constant", s.time_constant)?;
        kwargs.set_item("steering_rate_limit", s.rate_limit)?;
        kwargs.set_item("steering_delay", s.delay)?;
        kwargs.set_item("torque_time_constant", t.time_constant)?;
        kwargs.set_item("torque_rate_limit", t.rate_limit)?;
        kwargs.set_item("torque_delay", t.delay)?;
        kwargs.set_item("max_substep", self.max_substep)?;
        Ok((args, kwargs))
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

/// Sensor noise of a `noise=` argument: None or True (the core's default, the paper's), False
/// (exact), or a dict of standard deviations with keys among `position`, `heading`,
/// `yaw_rate`, `speed`, `steering_angle`, `acceleration` (missing keys are exact).
pub fn sensor_noise(noise: Option<&Bound<'_, PyAny>>) -> PyResult<SensorNoise> {
    let Some(noise) = noise else {
        return Ok(SensorNoise::default());
    };
    if let Ok(b) = noise.cast::<PyBool>() {
        return Ok(if b.is_true() {
            SensorNoise::default()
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
            "acceleration" => &mut n.acceleration,
            other => {
                return Err(invalid(
                    D,
                    "noise",
                    format!(
                        "unknown key {other:?}; expected position, heading, yaw_rate, speed, \
                         steering_angle or acceleration"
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

/// The e-stop of a scenario: the path, speed, profile (None: `default_profile`), μ (None:
/// `StopOptions::default`'s), controller vehicle and tracking law (None: the controller's
/// default), planned once. Its plan carries the profile and μ it was planned with; the
/// controller assumes the road's nominal μ (`StopOptions::nominal_mu`).
#[allow(clippy::too_many_arguments)]
pub fn plan_closed_loop(
    py: Python<'_>,
    waypoints_arg: &Bound<'_, PyAny>,
    speed: f64,
    profile: Option<&str>,
    default_profile: Profile,
    mu: Option<crate::arguments::Mu>,
    vehicle: estop_core::Vehicle,
    law: Option<&str>,
    settings: LoopSettings,
) -> PyResult<ClosedLoop> {
    let w = waypoints(waypoints_arg)?;
    let defaults_controller = ControllerConfig::for_vehicle(&vehicle);
    let law = law.map_or(Ok(defaults_controller.law), |l| l.parse::<Law>().py())?;
    let defaults = StopOptions::default();
    let options = StopOptions {
        profile: profile.map_or(Ok(default_profile), |p| p.parse::<Profile>().py())?,
        mu: mu.map_or(defaults.mu, |m| m.minimum),
        mu_nominal: mu.and_then(|m| m.nominal),
        vehicle,
        solver: Solver::default(),
        ..defaults
    };
    let controller = ControllerConfig {
        law,
        mu: options.nominal_mu(),
        ..defaults_controller
    };
    // Planning arguments first (PlanningError), then the simulation's.
    py.detach(|| ClosedLoop::with_controller(&w, speed, &options, controller, settings))
        .py()
}

/// The loop settings of optional arguments, each None the core's default (`record_every`'s
/// is `default_record_every`).
pub fn loop_settings(
    control_rate: Option<f64>,
    timeout: Option<f64>,
    record_every: Option<i128>,
    path_tolerance: Option<f64>,
    default_record_every: usize,
) -> PyResult<LoopSettings> {
    let defaults = LoopSettings::default();
    let record_every = match record_every {
        None => default_record_every,
        Some(n) => usize::try_from(n).ok().filter(|n| *n >= 1).ok_or_else(|| {
            invalid(
                D,
                "record_every",
                format!("must be an integer >= 1, got {n}"),
            )
        })?,
    };
    Ok(LoopSettings {
        control_rate: control_rate.unwrap_or(defaults.control_rate),
        timeout: timeout.unwrap_or(defaults.timeout),
        record_every,
        path_tolerance: path_tolerance.unwrap_or(defaults.path_tolerance),
        ..defaults
    })
}

/// The trace columns of `samples` (the schema's names), as a dict of equal-length arrays.
pub fn trace_dict<'py>(py: Python<'py>, samples: &[&Sample]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for column in TRACE_COLUMNS {
        let values: Vec<f64> = samples.iter().map(|s| (column.read)(s)).collect();
        out.set_item(column.name, to_array1(py, &values))?;
    }
    Ok(out)
}

/// One value of the schema's per-trial fields as a Python object.
fn value_object<'py>(py: Python<'py>, value: Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Real(x) => x.into_pyobject(py)?.into_any(),
        Value::Count(n) => n.into_pyobject(py)?.into_any(),
        Value::Flag(b) => PyBool::new(py, b).to_owned().into_any(),
    })
}

/// The schema's per-trial fields of one trial as a dict (the summary of one run), with the
/// stop position as a pair.
pub fn trial_dict<'py>(py: Python<'py>, r: &TrialResult) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for field in TRIAL_FIELDS {
        out.set_item(field.name, value_object(py, (field.read)(r))?)?;
    }
    let p = r.summary.stop_position;
    out.set_item("stop_position", (p.x, p.y))?;
    Ok(out)
}

/// The schema's per-trial fields of `results` as a dict of arrays: float64 for reals, uint64
/// for counts and indices, bool for flags.
pub fn trial_arrays<'py>(py: Python<'py>, results: &[TrialResult]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for field in TRIAL_FIELDS {
        let values = results.iter().map(|r| (field.read)(r));
        match field.kind {
            Kind::Real => {
                let v: Vec<f64> = values
                    .map(|v| match v {
                        Value::Real(x) => x,
                        _ => f64::NAN,
                    })
                    .collect();
                out.set_item(field.name, to_array1(py, &v))?;
            }
            Kind::Count => {
                let v: Vec<u64> = values
                    .map(|v| match v {
                        Value::Count(n) => n,
                        _ => 0,
                    })
                    .collect();
                out.set_item(field.name, PyArray1::from_vec(py, v))?;
            }
            Kind::Flag => {
                let v: Vec<bool> = values.map(|v| matches!(v, Value::Flag(true))).collect();
                out.set_item(field.name, PyArray1::from_vec(py, v))?;
            }
        }
    }
    Ok(out)
}

/// The plant's parameters as a dict.
pub fn plant_dict<'py>(py: Python<'py>, p: &PlantParameters) -> PyResult<Bound<'py, PyDict>> {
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

/// The sensor noise as a dict (the keys of a `noise=` dict).
pub fn noise_dict<'py>(py: Python<'py>, n: &SensorNoise) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("position", n.position)?;
    out.set_item("heading", n.heading)?;
    out.set_item("yaw_rate", n.yaw_rate)?;
    out.set_item("speed", n.speed)?;
    out.set_item("steering_angle", n.steering_angle)?;
    out.set_item("acceleration", n.acceleration)?;
    Ok(out)
}

/// The dict of one recorded run: `trace`, `summary` (the per-trial fields), `plant`, `noise`,
/// `status_names`, `plan` and `end`.
pub fn run_dict<'py>(
    py: Python<'py>,
    closed_loop: &ClosedLoop,
    result: &TrialResult,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let samples: Vec<&Sample> = result
        .trace
        .as_ref()
        .map(|t| t.samples.iter().collect())
        .unwrap_or_default();
    out.set_item("trace", trace_dict(py, &samples)?)?;
    out.set_item("summary", trial_dict(py, result)?)?;
    out.set_item("plant", plant_dict(py, &result.plant)?)?;
    out.set_item("noise", noise_dict(py, &result.noise)?)?;
    out.set_item("status_names", STATUS_NAMES.to_vec())?;
    out.set_item(
        "plan",
        PyPlan {
            inner: closed_loop.plan().clone(),
            vehicle: *closed_loop.vehicle(),
        },
    )?;
    out.set_item("end", (closed_loop.end().x, closed_loop.end().y))?;
    Ok(out)
}

/// One closed-loop e-stop (section 4.1): a dict with `plan` (a `Plan`), `summary` (a dict of
/// the per-trial fields), `plant` (the plant's parameters), `noise`, `status_names` and `trace`
/// (a dict of equal-length arrays, see `estop.SimResult`). Optional settings default to the
/// core's. Releases the GIL while simulating.
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, *, profile = None, mu = None, vehicle = None, plant = None, seed = 0,
    noise = None, control_rate = None, timeout = None, record_every = None,
    path_tolerance = None, law = None, r#loop = None, gateway_config = None,
    gateway_config_file = None, fault = None, fault_duration = None,
))]
#[allow(clippy::too_many_arguments)]
fn run_closed_loop<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::arguments::optional_profile)] profile: Option<&str>,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    #[pyo3(from_py_with = crate::arguments::vehicle)] vehicle: Option<PyVehicle>,
    #[pyo3(from_py_with = crate::arguments::plant)] plant: Option<PyPlantSettings>,
    #[pyo3(from_py_with = crate::arguments::seed)] seed: i128,
    noise: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = crate::arguments::control_rate)] control_rate: Option<f64>,
    #[pyo3(from_py_with = crate::arguments::timeout)] timeout: Option<f64>,
    #[pyo3(from_py_with = crate::arguments::record_every)] record_every: Option<i128>,
    #[pyo3(from_py_with = crate::arguments::path_tolerance)] path_tolerance: Option<f64>,
    #[pyo3(from_py_with = crate::arguments::law)] law: Option<&str>,
    #[pyo3(from_py_with = crate::arguments::stop_loop)] r#loop: Option<String>,
    #[pyo3(from_py_with = crate::arguments::gateway_config)] gateway_config: Option<String>,
    #[pyo3(from_py_with = crate::arguments::gateway_config_file)] gateway_config_file: Option<
        String,
    >,
    #[pyo3(from_py_with = crate::arguments::fault)] fault: Option<String>,
    #[pyo3(from_py_with = crate::arguments::fault_duration)] fault_duration: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let speed = crate::convert::real(speed, "speed")?;
    let seed = index(seed, "seed")?;
    let defaults = LoopSettings::default();
    let settings = loop_settings(
        control_rate,
        timeout,
        record_every,
        path_tolerance,
        defaults.record_every,
    )?;
    let args = LoopArgs {
        kind: r#loop.as_deref(),
        gateway_config: gateway_config.as_deref(),
        gateway_config_file: gateway_config_file.as_deref(),
        fault: fault.as_deref(),
        fault_duration,
    };
    let chosen = crate::stop_loop::choose(
        py,
        waypoints,
        speed,
        profile,
        StopOptions::default().profile,
        mu,
        vehicle.as_ref().map(|v| v.inner),
        law,
        settings,
        control_rate.is_some(),
        &args,
    )?;
    let nominal = chosen.nominal();
    let plan_mu = nominal.plan().friction.mu;
    let noise = sensor_noise(noise)?;
    let plant = plant
        .unwrap_or_else(PyPlantSettings::ideal)
        .parameters(*nominal.vehicle(), plan_mu)
        .py()?;
    let draw = TrialDraw {
        plant,
        noise,
        speed: nominal.plan().speed,
        trigger: 0.0,
    };
    let (summary, trace, gateway) = py
        .detach(|| {
            let mut trace = nominal.trace_buffer();
            let mut sensors = Sensors::seeded(noise, seed, 0)?;
            let (summary, gateway) = match &chosen {
                Chosen::Core(c) => (c.run(&plant, &mut sensors, Some(&mut trace))?, None),
                Chosen::Gateway(g) => {
                    let r = g.run(&draw, &mut sensors, Some(&mut trace), None)?;
                    (r.summary, Some(r))
                }
            };
            Ok::<_, estop_core::Error>((summary, trace, gateway))
        })
        .py()?;
    let result = TrialResult {
        trial: 0,
        plant,
        noise,
        speed: draw.speed,
        trigger: 0.0,
        sample_key: 0,
        failed: estop_core::sim::monte_carlo::failed(&summary, nominal.settings().path_tolerance),
        summary,
        trace: Some(trace),
    };
    let out = run_dict(py, nominal, &result)?;
    out.set_item("loop", chosen.name())?;
    match gateway {
        Some(r) => out.set_item("gateway", crate::stop_loop::gateway_dict(py, &r)?)?,
        None => out.set_item("gateway", py.None())?,
    }
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlantSettings>()?;
    m.add_function(wrap_pyfunction!(run_closed_loop, m)?)?;
    Ok(())
}
