//! `#[pyo3(from_py_with = …)]` converters of the scalar arguments of `plan_stop`,
//! `run_closed_loop` and `run_trial`, one per argument, so that a wrong type is a `TypeError`
//! whose message names the argument (`plan_stop(w, 15, mu="1")`: "`mu`: expected a real
//! number, got str"). pyo3 itself names it only in a note, which `str(error)` leaves out. The
//! signature's defaults stay where they are (a converter runs only on a given value).

use estop_core::control::Law;
use estop_core::planning::{DEFAULT_MU, FrictionInterval, Profile, Solver};
use pyo3::prelude::*;

use crate::closed_loop::PyPlantSettings;
use crate::convert::real;
use crate::errors::{IntoPyResult, type_error};
use crate::vehicle::PyVehicle;

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "?".to_owned(), |n| n.to_string())
}

fn optional_real(obj: &Bound<'_, PyAny>, argument: &'static str) -> PyResult<Option<f64>> {
    if obj.is_none() {
        Ok(None)
    } else {
        real(obj, argument).map(Some)
    }
}

fn text<'py>(obj: &Bound<'py, PyAny>, argument: &'static str) -> PyResult<String> {
    obj.extract::<String>().map_err(|_| {
        type_error(
            argument,
            format!("expected a string, got {}", type_name(obj)),
        )
    })
}

fn instance<T>(obj: &Bound<'_, PyAny>, argument: &'static str, what: &str) -> PyResult<Option<T>>
where
    T: pyo3::PyClass + Clone,
{
    if obj.is_none() {
        return Ok(None);
    }
    obj.cast::<T>()
        .map(|b| Some(b.borrow().clone()))
        .map_err(|_| {
            type_error(
                argument,
                format!("expected {what} or None, got {}", type_name(obj)),
            )
        })
}

fn integer(obj: &Bound<'_, PyAny>, argument: &'static str) -> PyResult<i128> {
    crate::convert::integer(obj).map_err(|e| {
        if e.is_instance_of::<pyo3::exceptions::PyTypeError>(obj.py()) {
            type_error(
                argument,
                format!("expected an integer, got {}", type_name(obj)),
            )
        } else {
            e
        }
    })
}

/// Real-number arguments.
macro_rules! reals {
    ($($name:ident),* $(,)?) => {$(
        #[doc = concat!("`", stringify!($name), "`: a real number.")]
        pub fn $name(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
            real(obj, stringify!($name))
        }
    )*};
}

/// Real-number arguments that may be None (the core's default).
macro_rules! optional_reals {
    ($($function:ident: $name:ident),* $(,)?) => {$(
        #[doc = concat!("`", stringify!($name), "`: a real number or None.")]
        pub fn $function(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
            optional_real(obj, stringify!($name))
        }
    )*};
}

reals!(acceleration, margin);
optional_reals!(
    heading: heading,
    control_rate: control_rate,
    timeout: timeout,
    path_tolerance: path_tolerance,
);

/// `profile`: the canonical name of a braking profile (the planner's error for an unknown one).
pub fn profile(obj: &Bound<'_, PyAny>) -> PyResult<&'static str> {
    Ok(text(obj, "profile")?.parse::<Profile>().py()?.name())
}

/// `profile` or None.
pub fn optional_profile(obj: &Bound<'_, PyAny>) -> PyResult<Option<&'static str>> {
    if obj.is_none() {
        Ok(None)
    } else {
        profile(obj).map(Some)
    }
}

/// `solver`: "banded" or "clarabel".
pub fn solver(obj: &Bound<'_, PyAny>) -> PyResult<&'static str> {
    Ok(text(obj, "solver")?.parse::<Solver>().py()?.name())
}

/// `law`: the canonical name of a path-tracking law, or None.
pub fn law(obj: &Bound<'_, PyAny>) -> PyResult<Option<&'static str>> {
    if obj.is_none() {
        return Ok(None);
    }
    Ok(Some(text(obj, "law")?.parse::<Law>().py()?.name()))
}

/// `vehicle`: a Vehicle or None.
pub fn vehicle(obj: &Bound<'_, PyAny>) -> PyResult<Option<PyVehicle>> {
    instance(obj, "vehicle", "a Vehicle")
}

/// `plant`: a PlantSettings or None.
pub fn plant(obj: &Bound<'_, PyAny>) -> PyResult<Option<PyPlantSettings>> {
    instance(obj, "plant", "a PlantSettings")
}

/// `seed`: an integer (range-checked by the caller).
pub fn seed(obj: &Bound<'_, PyAny>) -> PyResult<i128> {
    integer(obj, "seed")
}

/// `trial`: an integer (range-checked by the caller).
pub fn trial(obj: &Bound<'_, PyAny>) -> PyResult<i128> {
    integer(obj, "trial")
}

/// `record_every`: an integer or None.
pub fn record_every(obj: &Bound<'_, PyAny>) -> PyResult<Option<i128>> {
    if obj.is_none() {
        Ok(None)
    } else {
        integer(obj, "record_every").map(Some)
    }
}

/// A string argument or None.
fn optional_text(obj: &Bound<'_, PyAny>, argument: &'static str) -> PyResult<Option<String>> {
    if obj.is_none() {
        Ok(None)
    } else {
        text(obj, argument).map(Some)
    }
}

/// `loop`: "core", "gateway" or None.
pub fn stop_loop(obj: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
    optional_text(obj, "loop")
}

/// `gateway_config`: a gateway TOML's text or None.
pub fn gateway_config(obj: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
    optional_text(obj, "gateway_config")
}

/// `gateway_config_file`: the name the errors of `gateway_config` give, or None.
pub fn gateway_config_file(obj: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
    optional_text(obj, "gateway_config_file")
}

/// `fault`: a fault's name or None.
pub fn fault(obj: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
    optional_text(obj, "fault")
}

/// `fault_duration`: seconds or None.
pub fn fault_duration(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    optional_real(obj, "fault_duration")
}

/// `mu`: the road's friction, a number (the road exactly at it) or an interval
/// `(mu_min, mu)` the road is known to lie in: plans are judged at `mu_min`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mu {
    /// The μ plans are judged at (the interval's minimum).
    pub minimum: f64,
    /// The interval's top, the nominal μ (None: a single number was given).
    pub nominal: Option<f64>,
}

impl Mu {
    /// The default road: exactly [`DEFAULT_MU`].
    pub const ROAD: Mu = Mu {
        minimum: DEFAULT_MU,
        nominal: None,
    };

    /// A single μ.
    pub fn exactly(mu: f64) -> Self {
        Mu {
            minimum: mu,
            nominal: None,
        }
    }
}

/// `mu`: a real number, or a pair `(mu_min, mu)` checked here (a PlanningError naming `mu`:
/// each in (0, 2], `mu_min` ≤ `mu`). A single number is checked where it is used, as before.
pub fn mu(obj: &Bound<'_, PyAny>) -> PyResult<Mu> {
    if let Ok(x) = real(obj, "mu") {
        return Ok(Mu::exactly(x));
    }
    let is_text = obj.is_instance_of::<pyo3::types::PyString>()
        || obj.is_instance_of::<pyo3::types::PyBytes>();
    let items: Option<Vec<Bound<'_, PyAny>>> = if is_text {
        None
    } else {
        obj.try_iter()
            .ok()
            .and_then(|it| it.collect::<PyResult<Vec<_>>>().ok())
    };
    let Some(items) = items else {
        return Err(type_error(
            "mu",
            format!(
                "expected a real number or a pair (mu_min, mu), got {}",
                type_name(obj)
            ),
        ));
    };
    let [low, high] = items.as_slice() else {
        return Err(crate::errors::invalid(
            estop_core::error::Domain::Planning,
            "mu",
            format!(
                "a friction interval is a pair (mu_min, mu), got {} value{}",
                items.len(),
                if items.len() == 1 { "" } else { "s" }
            ),
        ));
    };
    let interval = FrictionInterval::new(real(low, "mu")?, real(high, "mu")?).py()?;
    Ok(Mu {
        minimum: interval.minimum(),
        nominal: Some(interval.nominal()),
    })
}

/// `mu` or None.
pub fn optional_mu(obj: &Bound<'_, PyAny>) -> PyResult<Option<Mu>> {
    if obj.is_none() {
        Ok(None)
    } else {
        mu(obj).map(Some)
    }
}
