//! Monte Carlo campaigns: `RealisticPlant`, `run_monte_carlo` and `run_trial` (wrapped by
//! `estop.monte_carlo` and `estop.simulate(trial=...)`). Every default is the core's
//! (`Realistic::default`, `estop_core::sim::monte_carlo`'s constants, `LoopSettings`).

use estop_core::Domain;
use estop_core::sim::monte_carlo::{
    DEFAULT_RECORD_EVERY, DEFAULT_SAMPLE_TRACES, DEFAULT_TRIALS, DEFAULT_WORST, MAX_TRIALS,
};
use estop_core::sim::{
    Draws, Interval, LoopSettings, MonteCarlo, Realistic, Sample, Selection, TrialResult,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyString, PyTuple};

use crate::closed_loop::{
    PyPlantSettings, loop_settings, noise_dict, plant_dict, run_dict, sensor_noise, trace_dict,
    trial_arrays,
};
use crate::convert::{optional_integer, pair};
use crate::errors::{IntoPyResult, invalid, type_error};
use crate::planning::PyPlan;
use crate::plant::{index, tire_model};
use crate::stop_loop::LoopArgs;
use crate::vehicle::PyVehicle;

const D: Domain = Domain::Simulation;

/// An interval argument: None, or any pair (lo, hi) (a SimulationError naming `argument` for
/// another shape, a TypeError for what is not numbers).
fn pair_of(value: Option<&Bound<'_, PyAny>>, argument: &'static str) -> PyResult<Option<Interval>> {
    value
        .filter(|v| !v.is_none())
        .map(|v| pair(v, argument, D).map(|p| Interval::new(p.x, p.y)))
        .transpose()
}

/// An interval argument with a default.
fn interval(
    value: Option<&Bound<'_, PyAny>>,
    argument: &'static str,
    default: Interval,
) -> PyResult<Interval> {
    Ok(pair_of(value, argument)?.unwrap_or(default))
}

/// The realistic plant a campaign draws from: tyre, road friction, brakes, drive-by-wire
/// actuators and sensor noise, each uniform on a documented range (see
/// `estop_core::sim::draws`; None is the core's default).
#[pyclass(
    module = "estop._core",
    name = "RealisticPlant",
    frozen,
    eq,
    from_py_object
)]
#[derive(Clone, PartialEq)]
pub struct PyRealistic {
    pub inner: Realistic,
}

#[pymethods]
impl PyRealistic {
    #[new]
    #[pyo3(signature = (
        *, mu_range = None, brake_efficiency = None, brake_efficiency_spread = None,
        steering_time_constant_range = None, steering_delay_range = None,
        steering_rate_range = None, torque_time_constant_range = None,
        torque_delay_range = None, noise_scale_range = None, speed_range = None,
        trigger_range = None, tire = None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        mu_range: Option<&Bound<'_, PyAny>>,
        brake_efficiency: Option<f64>,
        brake_efficiency_spread: Option<f64>,
        steering_time_constant_range: Option<&Bound<'_, PyAny>>,
        steering_delay_range: Option<&Bound<'_, PyAny>>,
        steering_rate_range: Option<&Bound<'_, PyAny>>,
        torque_time_constant_range: Option<&Bound<'_, PyAny>>,
        torque_delay_range: Option<&Bound<'_, PyAny>>,
        noise_scale_range: Option<&Bound<'_, PyAny>>,
        speed_range: Option<&Bound<'_, PyAny>>,
        trigger_range: Option<&Bound<'_, PyAny>>,
        tire: Option<&str>,
    ) -> PyResult<Self> {
        let d = Realistic::default();
        let inner = Realistic {
            tire: tire.map_or(Ok(d.tire), |t| tire_model(Some(t)))?,
            mu: interval(mu_range, "mu_range", d.mu)?,
            brake_efficiency: brake_efficiency.unwrap_or(d.brake_efficiency),
            brake_efficiency_spread: brake_efficiency_spread.unwrap_or(d.brake_efficiency_spread),
            steering_time_constant: interval(
                steering_time_constant_range,
                "steering_time_constant_range",
                d.steering_time_constant,
            )?,
            steering_delay: interval(
                steering_delay_range,
                "steering_delay_range",
                d.steering_delay,
            )?,
            steering_rate_factor: interval(
                steering_rate_range,
                "steering_rate_range",
                d.steering_rate_factor,
            )?,
            torque_time_constant: interval(
                torque_time_constant_range,
                "torque_time_constant_range",
                d.torque_time_constant,
            )?,
            torque_delay: interval(torque_delay_range, "torque_delay_range", d.torque_delay)?,
            noise_scale: interval(noise_scale_range, "noise_scale_range", d.noise_scale)?,
            speed: pair_of(speed_range, "speed_range")?,
            trigger: pair_of(trigger_range, "trigger_range")?,
        };
        inner.validate().py()?;
        Ok(PyRealistic { inner })
    }

    /// Every setting as a dict (the constructor's keywords).
    fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = &self.inner;
        let pair = |i: Interval| (i.lo, i.hi);
        let out = PyDict::new(py);
        out.set_item("mu_range", pair(r.mu))?;
        out.set_item("brake_efficiency", r.brake_efficiency)?;
        out.set_item("brake_efficiency_spread", r.brake_efficiency_spread)?;
        out.set_item(
            "steering_time_constant_range",
            pair(r.steering_time_constant),
        )?;
        out.set_item("steering_delay_range", pair(r.steering_delay))?;
        out.set_item("steering_rate_range", pair(r.steering_rate_factor))?;
        out.set_item("torque_time_constant_range", pair(r.torque_time_constant))?;
        out.set_item("torque_delay_range", pair(r.torque_delay))?;
        out.set_item("noise_scale_range", pair(r.noise_scale))?;
        out.set_item("speed_range", r.speed.map(pair))?;
        out.set_item("trigger_range", r.trigger.map(pair))?;
        out.set_item("tire", r.tire.name())?;
        Ok(out)
    }

    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        Ok((PyTuple::empty(py), self.as_dict(py)?))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let d = self.as_dict(py)?;
        let body: Vec<String> = d
            .iter()
            .map(|(k, v)| Ok(format!("{k}={}", v.repr()?)))
            .collect::<PyResult<_>>()?;
        Ok(format!("RealisticPlant({})", body.join(", ")))
    }
}

/// What the `plant=` argument of a campaign says: the nominal plant around which Table 3 is
/// drawn (None, "paper" or a `PlantSettings`) or the realistic plant ("realistic" or a
/// `RealisticPlant`).
enum PlantKind {
    Paper(PyPlantSettings),
    Realistic(Realistic),
}

fn plant_kind(plant: Option<&Bound<'_, PyAny>>) -> PyResult<PlantKind> {
    let Some(plant) = plant else {
        return Ok(PlantKind::Paper(PyPlantSettings::ideal()));
    };
    if let Ok(s) = plant.cast::<PyString>() {
        return match s.to_str()? {
            "paper" => Ok(PlantKind::Paper(PyPlantSettings::ideal())),
            "realistic" => Ok(PlantKind::Realistic(Realistic::default())),
            other => Err(invalid(
                D,
                "plant",
                format!(
                    "unknown plant {other:?}; expected \"paper\", \"realistic\", a \
                     PlantSettings or a RealisticPlant"
                ),
            )),
        };
    }
    if let Ok(settings) = plant.extract::<PyPlantSettings>() {
        return Ok(PlantKind::Paper(settings));
    }
    if let Ok(r) = plant.extract::<PyRealistic>() {
        return Ok(PlantKind::Realistic(r.inner));
    }
    Err(type_error(
        "plant",
        format!(
            "expected \"paper\", \"realistic\", a PlantSettings, a RealisticPlant or None, got {}",
            plant.get_type().name()?
        ),
    ))
}

/// The campaign of the shared arguments.
#[allow(clippy::too_many_arguments)]
pub(crate) fn campaign(
    py: Python<'_>,
    waypoints: &Bound<'_, PyAny>,
    speed: f64,
    seed: u64,
    profile: Option<&str>,
    mu: Option<crate::arguments::Mu>,
    vehicle: Option<&PyVehicle>,
    plant: Option<&Bound<'_, PyAny>>,
    noise: Option<&Bound<'_, PyAny>>,
    law: Option<&str>,
    settings: LoopSettings,
    control_rate_given: bool,
    args: &LoopArgs<'_>,
) -> PyResult<MonteCarlo> {
    let kind = plant_kind(plant)?;
    let chosen = crate::stop_loop::choose(
        py,
        waypoints,
        speed,
        profile,
        estop_core::planning::Profile::default(),
        mu,
        vehicle.map(|v| v.inner),
        law,
        settings,
        control_rate_given,
        args,
    )?;
    let vehicle = *chosen.nominal().vehicle();
    let mu = chosen.nominal().plan().friction.mu;
    let noise = sensor_noise(noise)?;
    let (nominal, draws) = match kind {
        PlantKind::Paper(s) => (s.parameters(vehicle, mu).py()?, Draws::Table3),
        PlantKind::Realistic(r) => (
            PyPlantSettings::ideal().parameters(vehicle, mu).py()?,
            Draws::Realistic(r),
        ),
    };
    MonteCarlo::with_loop(chosen.into_stop_loop(), nominal, noise, seed)
        .and_then(|mc| mc.with_draws(draws))
        .py()
}

/// Trial indices of a `trials=` argument: an int n ≥ 1 (trials 0..n), or a non-empty
/// sequence of indices; at most `MAX_TRIALS` either way.
fn trial_indices(trials: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
    if trials.cast::<PyBool>().is_ok() {
        return Err(type_error(
            "trials",
            "expected an int or a sequence of ints, got a bool",
        ));
    }
    if let Ok(n) = trials.extract::<i128>() {
        let n = u64::try_from(n)
            .ok()
            .filter(|n| (1..=MAX_TRIALS).contains(n))
            .ok_or_else(|| {
                invalid(
                    D,
                    "trials",
                    format!("must lie in [1, {MAX_TRIALS}], got {n}"),
                )
            })?;
        return Ok((0..n).collect());
    }
    let indices: Vec<i128> = trials
        .extract()
        .map_err(|_| type_error("trials", "expected an int or a sequence of ints"))?;
    if indices.is_empty() || indices.len() as u64 > MAX_TRIALS {
        return Err(invalid(
            D,
            "trials",
            format!(
                "between 1 and {MAX_TRIALS} trials per call, got {}",
                indices.len()
            ),
        ));
    }
    indices.into_iter().map(|i| index(i, "trials")).collect()
}

/// A count argument in [0, MAX_KEPT_TRACES] (None: `default`).
fn count(value: Option<i128>, default: usize, argument: &'static str) -> PyResult<usize> {
    match value {
        None => Ok(default),
        Some(n) => usize::try_from(n)
            .map_err(|_| invalid(D, argument, format!("must be an integer >= 0, got {n}"))),
    }
}

/// The campaign's settings as a dict: what the plant kind is, the realistic ranges, the
/// nominal plant and noise.
pub(crate) fn describe<'py>(py: Python<'py>, mc: &MonteCarlo) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("draws", mc.draws.name())?;
    match mc.draws {
        Draws::Realistic(r) => {
            out.set_item("realistic", PyRealistic { inner: r }.as_dict(py)?)?;
        }
        _ => out.set_item("realistic", py.None())?,
    }
    out.set_item("nominal_plant", plant_dict(py, &mc.nominal)?)?;
    out.set_item("noise", noise_dict(py, &mc.noise)?)?;
    out.set_item(
        "plan",
        PyPlan {
            inner: mc.closed_loop().plan().clone(),
            vehicle: *mc.closed_loop().vehicle(),
        },
    )?;
    out.set_item("end", (mc.closed_loop().end().x, mc.closed_loop().end().y))?;
    out.set_item("path_tolerance", mc.closed_loop().settings().path_tolerance)?;
    Ok(out)
}

/// The rayon pool of a `threads=` argument (None: the global pool, all cores).
pub(crate) fn thread_pool(threads: Option<i128>) -> PyResult<Option<rayon::ThreadPool>> {
    match threads {
        None => Ok(None),
        Some(n) if (1..=1024).contains(&n) => Ok(Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n as usize)
                .build()
                .map_err(|e| invalid(D, "threads", e.to_string()))?,
        )),
        Some(n) => Err(invalid(
            D,
            "threads",
            format!("must lie in [1, 1024], got {n}"),
        )),
    }
}

/// Section 4.3's Monte Carlo: `trials` (an int n ≥ 1 for trials 0..n, or a sequence of
/// trial indices) on plants drawn from `seed` (`plant`: None or "paper" for Table 3 around the
/// paper's plant, a `PlantSettings` for Table 3 around it, "realistic" or a `RealisticPlant`
/// for the realistic plant). Returns a dict with `fields` (the per-trial arrays of
/// `TRIAL_FIELDS`), `traced` (positions of the trials whose traces were kept: every trial with
/// `traces=True`, else the `worst` by peak |e1| and a uniform sample of `sample_traces`),
/// `trace` (their concatenated decimated traces) and `offsets` (trace k's rows are
/// `offsets[k]:offsets[k + 1]`), and the campaign (`describe`). Runs on `threads` threads
/// (None: all cores); the results do not depend on it. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, *, trials = None, seed = 0, profile = None, mu = None,
    vehicle = None, plant = None, noise = None, control_rate = None, timeout = None,
    traces = false, record_every = None, threads = None, worst = None, sample_traces = None,
    path_tolerance = None, law = None, r#loop = None, gateway_config = None,
    gateway_config_file = None, fault = None, fault_duration = None,
))]
#[allow(clippy::too_many_arguments)]
fn run_monte_carlo<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    trials: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = crate::convert::integer)] seed: i128,
    profile: Option<&str>,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    vehicle: Option<PyVehicle>,
    plant: Option<&Bound<'py, PyAny>>,
    noise: Option<&Bound<'py, PyAny>>,
    control_rate: Option<f64>,
    timeout: Option<f64>,
    traces: bool,
    #[pyo3(from_py_with = optional_integer)] record_every: Option<i128>,
    #[pyo3(from_py_with = optional_integer)] threads: Option<i128>,
    #[pyo3(from_py_with = optional_integer)] worst: Option<i128>,
    #[pyo3(from_py_with = optional_integer)] sample_traces: Option<i128>,
    path_tolerance: Option<f64>,
    law: Option<&str>,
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
    let args = LoopArgs {
        kind: r#loop.as_deref(),
        gateway_config: gateway_config.as_deref(),
        gateway_config_file: gateway_config_file.as_deref(),
        fault: fault.as_deref(),
        fault_duration,
    };
    let indices = match trials {
        Some(t) => trial_indices(t)?,
        None => (0..DEFAULT_TRIALS).collect(),
    };
    let selection = Selection {
        worst: count(worst, DEFAULT_WORST, "worst")?,
        sample: count(sample_traces, DEFAULT_SAMPLE_TRACES, "sample_traces")?,
        all: traces,
    };
    selection.validate().py()?;
    let settings = loop_settings(
        control_rate,
        timeout,
        record_every,
        path_tolerance,
        DEFAULT_RECORD_EVERY,
    )?;
    let mc = campaign(
        py,
        waypoints,
        speed,
        seed,
        profile,
        mu,
        vehicle.as_ref(),
        plant,
        noise,
        law,
        settings,
        control_rate.is_some(),
        &args,
    )?;
    let pool = thread_pool(threads)?;
    let results = py
        .detach(|| match &pool {
            Some(pool) => pool.install(|| mc.run_selected(&indices, selection)),
            None => mc.run_selected(&indices, selection),
        })
        .py()?;
    let out = describe(py, &mc)?;
    out.set_item("fields", trial_arrays(py, &results)?)?;
    let mut traced: Vec<u64> = Vec::new();
    let mut offsets: Vec<u64> = vec![0];
    let mut samples: Vec<&Sample> = Vec::new();
    for (position, r) in results.iter().enumerate() {
        if let Some(t) = &r.trace {
            traced.push(position as u64);
            samples.extend(t.samples.iter());
            offsets.push(samples.len() as u64);
        }
    }
    out.set_item("traced", PyArray1::from_vec(py, traced))?;
    out.set_item("trace", trace_dict(py, &samples)?)?;
    out.set_item("offsets", PyArray1::from_vec(py, offsets))?;
    out.set_item(
        "status_names",
        estop_core::sim::schema::STATUS_NAMES.to_vec(),
    )?;
    Ok(out)
}

/// One trial of a campaign, alone, with its full trace (every control step unless
/// `record_every` says otherwise): the dict of `run_closed_loop` for trial `trial` of the
/// campaign the other arguments describe (as `run_monte_carlo`'s). Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, *, trial, seed = 0, profile = None, mu = None,
    vehicle = None, plant = None, noise = None, control_rate = None, timeout = None,
    record_every = None, path_tolerance = None, law = None, r#loop = None,
    gateway_config = None, gateway_config_file = None, fault = None, fault_duration = None,
))]
#[allow(clippy::too_many_arguments)]
fn run_trial<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::arguments::trial)] trial: i128,
    #[pyo3(from_py_with = crate::arguments::seed)] seed: i128,
    #[pyo3(from_py_with = crate::arguments::optional_profile)] profile: Option<&str>,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    #[pyo3(from_py_with = crate::arguments::vehicle)] vehicle: Option<PyVehicle>,
    plant: Option<&Bound<'py, PyAny>>,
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
    let trial = index(trial, "trial")?;
    let args = LoopArgs {
        kind: r#loop.as_deref(),
        gateway_config: gateway_config.as_deref(),
        gateway_config_file: gateway_config_file.as_deref(),
        fault: fault.as_deref(),
        fault_duration,
    };
    let settings = loop_settings(
        control_rate,
        timeout,
        record_every,
        path_tolerance,
        LoopSettings::default().record_every,
    )?;
    let mc = campaign(
        py,
        waypoints,
        speed,
        seed,
        profile,
        mu,
        vehicle.as_ref(),
        plant,
        noise,
        law,
        settings,
        control_rate.is_some(),
        &args,
    )?;
    let result: TrialResult = py.detach(|| mc.trial(trial, true)).py()?;
    // The trial's own stop (another speed or trigger point plans another one).
    let closed_loop = if result.speed == mc.closed_loop().plan().speed && result.trigger == 0.0 {
        mc.closed_loop().clone()
    } else {
        mc.closed_loop()
            .replanned(result.speed, result.trigger)
            .py()?
    };
    let out = run_dict(py, &closed_loop, &result)?;
    out.set_item("campaign", describe(py, &mc)?)?;
    out.set_item("loop", args.kind.unwrap_or("core"))?;
    out.set_item("gateway", py.None())?;
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRealistic>()?;
    m.add_function(wrap_pyfunction!(run_monte_carlo, m)?)?;
    m.add_function(wrap_pyfunction!(run_trial, m)?)?;
    Ok(())
}
