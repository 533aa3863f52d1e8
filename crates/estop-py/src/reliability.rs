//! A campaign's standard-normal input space and runs at its points: `campaign_inputs`,
//! `run_trials_at` and `run_point` (wrapped by `estop.campaign_inputs`, `estop.run_trial_at`,
//! the estimators of `estop.reliability` and `estop.simulate_at`). The transforms, the order
//! of the coordinates and the margin are the core's (`estop_core::sim::inputs`).

use estop_core::Domain;
use estop_core::sim::inputs::{
    MAX_COORDINATE, MAX_POINTS, NUMERICAL_FAILURE_MARGIN, check_coordinates,
};
use estop_core::sim::{InputSpace, LoopSettings, MonteCarlo, PointResult, Transform};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::closed_loop::{loop_settings, run_dict, trial_arrays};
use crate::convert::rows;
use crate::errors::{IntoPyResult, invalid};
use crate::monte_carlo::{campaign, describe, thread_pool};
use crate::plant::index;
use crate::vehicle::PyVehicle;

const D: Domain = Domain::Simulation;

/// The campaign of the shared arguments and its input space.
#[allow(clippy::too_many_arguments)]
fn space(
    py: Python<'_>,
    waypoints: &Bound<'_, PyAny>,
    speed: &Bound<'_, PyAny>,
    seed: i128,
    profile: Option<&str>,
    mu: Option<crate::arguments::Mu>,
    vehicle: Option<&PyVehicle>,
    plant: Option<&Bound<'_, PyAny>>,
    noise: Option<&Bound<'_, PyAny>>,
    law: Option<&str>,
    settings: LoopSettings,
) -> PyResult<(MonteCarlo, InputSpace)> {
    let speed = crate::convert::real(speed, "speed")?;
    let seed = index(seed, "seed")?;
    // The rare-event estimates run the core loop.
    let core = crate::stop_loop::LoopArgs::default();
    let mc = campaign(
        py, waypoints, speed, seed, profile, mu, vehicle, plant, noise, law, settings, false, &core,
    )?;
    let space = mc.inputs().py()?;
    Ok((mc, space))
}

/// The points of a `u=` argument: finite rows of the space's dimension.
fn points(u: &Bound<'_, PyAny>, space: &InputSpace) -> PyResult<Vec<Vec<f64>>> {
    let points = rows(u, "u", D, space.dimension())?;
    if points.len() > MAX_POINTS {
        return Err(invalid(
            D,
            "u",
            format!("at most {MAX_POINTS} points per call, got {}", points.len()),
        ));
    }
    for point in &points {
        check_coordinates(point).py()?;
    }
    Ok(points)
}

/// The inputs of a campaign, in coordinate order: a list of dicts with `name`, `unit`,
/// `transform` ("normal", "uniform" or "stream") and its parameters (`mean`, `std_dev`,
/// `floor`; `lo`, `hi`; `streams`).
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, *, profile = None, mu = None, vehicle = None, plant = None, noise = None,
    law = None,
))]
#[allow(clippy::too_many_arguments)]
fn campaign_inputs<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::arguments::optional_profile)] profile: Option<&str>,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    #[pyo3(from_py_with = crate::arguments::vehicle)] vehicle: Option<PyVehicle>,
    plant: Option<&Bound<'py, PyAny>>,
    noise: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = crate::arguments::law)] law: Option<&str>,
) -> PyResult<Bound<'py, PyList>> {
    let (_, space) = space(
        py,
        waypoints,
        speed,
        0,
        profile,
        mu,
        vehicle.as_ref(),
        plant,
        noise,
        law,
        LoopSettings::default(),
    )?;
    let out = PyList::empty(py);
    for input in space.inputs() {
        let d = PyDict::new(py);
        d.set_item("name", input.name)?;
        d.set_item("unit", input.unit)?;
        match input.transform {
            Transform::Normal {
                mean,
                std_dev,
                floor,
            } => {
                d.set_item("transform", "normal")?;
                d.set_item("mean", mean)?;
                d.set_item("std_dev", std_dev)?;
                d.set_item("floor", floor)?;
            }
            Transform::Uniform(i) => {
                d.set_item("transform", "uniform")?;
                d.set_item("lo", i.lo)?;
                d.set_item("hi", i.hi)?;
            }
            Transform::Stream => {
                d.set_item("transform", "stream")?;
                d.set_item("streams", estop_core::sim::inputs::STREAMS)?;
            }
        }
        out.append(d)?;
    }
    Ok(out)
}

/// Runs the campaign's trial at each row of `u` (an (n, d) array of standard-normal points,
/// or one point of d) in parallel on `threads` threads (None: all cores), without the GIL.
/// Returns a dict with `margin` (the limit state: failure ⇔ margin ≤ 0; a run the core could
/// not complete has `NUMERICAL_FAILURE_MARGIN`), `completed` (bool per row), `errors` (the
/// message of each row not completed, in row order) and `fields` (the per-trial arrays of
/// the completed rows; `trial` is the sensor stream), with the campaign (`describe`).
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, u, *, seed = 0, profile = None, mu = None, vehicle = None, plant = None,
    noise = None, control_rate = None, timeout = None, path_tolerance = None, law = None,
    threads = None,
))]
#[allow(clippy::too_many_arguments)]
fn run_trials_at<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::arguments::seed)] seed: i128,
    #[pyo3(from_py_with = crate::arguments::optional_profile)] profile: Option<&str>,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    #[pyo3(from_py_with = crate::arguments::vehicle)] vehicle: Option<PyVehicle>,
    plant: Option<&Bound<'py, PyAny>>,
    noise: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = crate::arguments::control_rate)] control_rate: Option<f64>,
    #[pyo3(from_py_with = crate::arguments::timeout)] timeout: Option<f64>,
    #[pyo3(from_py_with = crate::arguments::path_tolerance)] path_tolerance: Option<f64>,
    #[pyo3(from_py_with = crate::arguments::law)] law: Option<&str>,
    #[pyo3(from_py_with = crate::convert::optional_integer)] threads: Option<i128>,
) -> PyResult<Bound<'py, PyDict>> {
    let settings = loop_settings(control_rate, timeout, Some(1), path_tolerance, 1)?;
    let (mc, space) = space(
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
    )?;
    let points = points(u, &space)?;
    let pool = thread_pool(threads)?;
    let runs: Vec<estop_core::Result<PointResult>> = py.detach(|| match &pool {
        Some(pool) => pool.install(|| mc.run_points(&space, &points)),
        None => mc.run_points(&space, &points),
    });
    let mut margin = Vec::with_capacity(runs.len());
    let mut completed = Vec::with_capacity(runs.len());
    let mut errors: Vec<String> = Vec::new();
    let mut results = Vec::with_capacity(runs.len());
    for run in runs {
        match run {
            Ok(p) => {
                margin.push(p.margin);
                completed.push(true);
                results.push(p.result);
            }
            Err(e) => {
                margin.push(NUMERICAL_FAILURE_MARGIN);
                completed.push(false);
                errors.push(e.to_string());
            }
        }
    }
    let out = describe(py, &mc)?;
    out.set_item("margin", PyArray1::from_vec(py, margin))?;
    out.set_item("completed", PyArray1::from_vec(py, completed))?;
    out.set_item("errors", errors)?;
    out.set_item("fields", trial_arrays(py, &results)?)?;
    Ok(out)
}

/// The run at one point `u` (d coordinates) with its full trace (every control step unless
/// `record_every` says otherwise): the dict of `run_closed_loop`, with `margin` and the
/// campaign (`describe`). A run the core cannot complete is its error. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, u, *, seed = 0, profile = None, mu = None, vehicle = None, plant = None,
    noise = None, control_rate = None, timeout = None, record_every = None,
    path_tolerance = None, law = None,
))]
#[allow(clippy::too_many_arguments)]
fn run_point<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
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
) -> PyResult<Bound<'py, PyDict>> {
    let settings = loop_settings(
        control_rate,
        timeout,
        record_every,
        path_tolerance,
        LoopSettings::default().record_every,
    )?;
    let (mc, space) = space(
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
    )?;
    let points = points(u, &space)?;
    let [point] = points.as_slice() else {
        return Err(invalid(
            D,
            "u",
            format!("must be one point, got {}", points.len()),
        ));
    };
    let run = py.detach(|| mc.run_at(&space, point, true)).py()?;
    // The run's own stop (a drawn speed or trigger point plans another one).
    let r = &run.result;
    let nominal = mc.closed_loop();
    let closed_loop = if r.speed == nominal.plan().speed && r.trigger == 0.0 {
        nominal.clone()
    } else {
        nominal.replanned(r.speed, r.trigger).py()?
    };
    let out = run_dict(py, &closed_loop, r)?;
    out.set_item("margin", run.margin)?;
    out.set_item("campaign", describe(py, &mc)?)?;
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(campaign_inputs, m)?)?;
    m.add_function(wrap_pyfunction!(run_trials_at, m)?)?;
    m.add_function(wrap_pyfunction!(run_point, m)?)?;
    m.add("NUMERICAL_FAILURE_MARGIN", NUMERICAL_FAILURE_MARGIN)?;
    m.add("MAX_COORDINATE", MAX_COORDINATE)?;
    Ok(())
}
