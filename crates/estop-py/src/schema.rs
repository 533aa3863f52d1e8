//! What the core reports and assumes, exported once for `estop`: the trace columns, per-trial
//! fields, stepped-plant columns and status names with their units (`estop_core::sim::schema`),
//! gravity, the defaults of every simulation setting (the core's `Default`s and constants), and
//! the canonical scenarios (`estop_core::scenario`).

use estop_core::control::ControllerConfig;
use estop_core::planning::Point;
use estop_core::planning::StopOptions;
use estop_core::scenario::{LaneChange, straight_points};
use estop_core::sim::monte_carlo::{
    DEFAULT_RECORD_EVERY, DEFAULT_SAMPLE_TRACES, DEFAULT_TRIALS, DEFAULT_WORST, MAX_KEPT_TRACES,
    MAX_TRIALS, UTILIZATION_LIMIT,
};
use estop_core::sim::schema::{PLANT_COLUMNS, STATUS_NAMES, TRACE_COLUMNS, TRIAL_FIELDS};
use estop_core::sim::{Integration, LoopSettings, Realistic, SensorNoise};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::closed_loop::noise_dict;
use crate::convert::to_array2;
use crate::errors::IntoPyResult;

/// Every default of the simulation settings, as the core defines them.
fn defaults<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let o = StopOptions::default();
    out.set_item("profile", o.profile.name())?;
    out.set_item("mu", o.mu)?;
    out.set_item("law", ControllerConfig::default().law.name())?;
    out.set_item("loop", crate::stop_loop::LOOPS[0])?;
    out.set_item("loops", crate::stop_loop::LOOPS.to_vec())?;
    out.set_item(
        "fault",
        estop_gateway_loop::GatewayLoopSettings::default()
            .fault
            .name(),
    )?;
    out.set_item("faults", estop_gateway_loop::Fault::NAMES.to_vec())?;
    let l = LoopSettings::default();
    out.set_item("control_rate", l.control_rate)?;
    out.set_item("timeout", l.timeout)?;
    out.set_item("record_every", l.record_every)?;
    out.set_item("path_tolerance", l.path_tolerance)?;
    out.set_item("noise", noise_dict(py, &SensorNoise::default())?)?;
    let i = Integration::default();
    out.set_item("max_substep", i.max_substep)?;
    out.set_item("kinematic_speed", i.kinematic_speed)?;
    out.set_item("dynamic_speed", i.dynamic_speed)?;
    out.set_item("trials", DEFAULT_TRIALS)?;
    out.set_item("max_trials", MAX_TRIALS)?;
    out.set_item("monte_carlo_record_every", DEFAULT_RECORD_EVERY)?;
    out.set_item("worst", DEFAULT_WORST)?;
    out.set_item("sample_traces", DEFAULT_SAMPLE_TRACES)?;
    out.set_item("max_kept_traces", MAX_KEPT_TRACES)?;
    out.set_item("utilization_limit", UTILIZATION_LIMIT)?;
    let r = Realistic::default();
    out.set_item("mu_range", (r.mu.lo, r.mu.hi))?;
    out.set_item("brake_efficiency", r.brake_efficiency)?;
    out.set_item("brake_efficiency_spread", r.brake_efficiency_spread)?;
    let c = LaneChange::default();
    let lane = PyDict::new(py);
    lane.set_item("offset", c.offset)?;
    lane.set_item("start", c.start)?;
    lane.set_item("length", c.length)?;
    lane.set_item("end", c.end)?;
    lane.set_item("spacing", c.spacing)?;
    out.set_item("lane_change", lane)?;
    Ok(out)
}

fn points_array<'py>(py: Python<'py>, points: &[Point]) -> Bound<'py, PyArray2<f64>> {
    to_array2(py, points)
}

/// The paper's single lane change (`estop_core::scenario::LaneChange`): waypoints every
/// `spacing` m from x = 0 to `end`, an (n, 2) array. None is the paper's value.
#[pyfunction]
#[pyo3(signature = (offset = None, start = None, length = None, end = None, spacing = None))]
fn lane_change<'py>(
    py: Python<'py>,
    offset: Option<f64>,
    start: Option<f64>,
    length: Option<f64>,
    end: Option<f64>,
    spacing: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let d = LaneChange::default();
    let c = LaneChange {
        offset: offset.unwrap_or(d.offset),
        start: start.unwrap_or(d.start),
        length: length.unwrap_or(d.length),
        end: end.unwrap_or(d.end),
        spacing: spacing.unwrap_or(d.spacing),
    };
    let points = c.points().py()?;
    Ok(points_array(py, &points))
}

/// A straight path along +x of `length` m, waypoints every `spacing` m (None: the lane
/// change's end and spacing).
#[pyfunction]
#[pyo3(signature = (length = None, spacing = None))]
fn straight<'py>(
    py: Python<'py>,
    length: Option<f64>,
    spacing: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let d = LaneChange::default();
    let points = straight_points(length.unwrap_or(d.end), spacing.unwrap_or(d.spacing)).py()?;
    Ok(points_array(py, &points))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let columns: Vec<(&str, &str)> = TRACE_COLUMNS.iter().map(|c| (c.name, c.unit)).collect();
    m.add("TRACE_COLUMNS", PyTuple::new(py, columns)?)?;
    let plant: Vec<(&str, &str)> = PLANT_COLUMNS.iter().map(|c| (c.name, c.unit)).collect();
    m.add("PLANT_COLUMNS", PyTuple::new(py, plant)?)?;
    let fields: Vec<(&str, &str, &str, &str)> = TRIAL_FIELDS
        .iter()
        .map(|f| (f.name, f.unit, f.kind.name(), f.description))
        .collect();
    m.add("TRIAL_FIELDS", PyTuple::new(py, fields)?)?;
    m.add("STATUS_NAMES", PyTuple::new(py, STATUS_NAMES)?)?;
    m.add("GRAVITY", estop_core::GRAVITY)?;
    m.add("DEFAULTS", defaults(py)?)?;
    m.add_function(wrap_pyfunction!(lane_change, m)?)?;
    m.add_function(wrap_pyfunction!(straight, m)?)?;
    Ok(())
}
