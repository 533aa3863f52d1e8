//! The Python exception hierarchy and the mapping of core errors onto it.
//!
//! ```text
//! EstopError(Exception)
//! ├── VehicleError(EstopError, ValueError)
//! ├── PlanningError(EstopError, ValueError)
//! ├── ControlError(EstopError, ValueError)
//! ├── EstimationError(EstopError, ValueError)
//! ├── SimulationError(EstopError, ValueError)
//! ├── GatewayError(EstopError, ValueError)
//! ├── CanCodecError(EstopError, ValueError)
//! └── SolverError(EstopError, RuntimeError)
//! ```
//!
//! `create_exception!` takes a single base, so the subclasses with two bases are created once with
//! `type(name, bases, namespace)` at import time and kept in `PyOnceLock`s.

use estop_core::{Domain, Error};
use pyo3::exceptions::{PyException, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

pyo3::create_exception!(
    estop._core,
    EstopError,
    PyException,
    "Base class of every error raised by estop."
);

/// One dynamically created exception class.
struct Class {
    name: &'static str,
    doc: &'static str,
    value_error: bool,
    cell: PyOnceLock<Py<PyType>>,
}

static VEHICLE_ERROR: Class = Class::new("VehicleError", "Invalid vehicle parameters.", true);
static PLANNING_ERROR: Class = Class::new(
    "PlanningError",
    "Invalid planning input (waypoints, speeds, knot times, profiles, friction).",
    true,
);
static CONTROL_ERROR: Class = Class::new("ControlError", "Invalid controller input.", true);
static ESTIMATION_ERROR: Class =
    Class::new("EstimationError", "Invalid state-estimation input.", true);
static SIMULATION_ERROR: Class = Class::new("SimulationError", "Invalid simulation input.", true);
static GATEWAY_ERROR: Class = Class::new(
    "GatewayError",
    "Invalid input of the gateway's supervisor (configuration, frames, times).",
    true,
);
static CAN_CODEC_ERROR: Class = Class::new(
    "CanCodecError",
    "A value that does not fit its CAN signal, or a frame that is not a valid message; the \
     message names the argument and the signal.",
    true,
);
static SOLVER_ERROR: Class = Class::new(
    "SolverError",
    "A numerical solver (QP, Riccati) did not reach a trustworthy solution.",
    false,
);

impl Class {
    const fn new(name: &'static str, doc: &'static str, value_error: bool) -> Self {
        Class {
            name,
            doc,
            value_error,
            cell: PyOnceLock::new(),
        }
    }

    fn get<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyType>> {
        let cls = self.cell.get_or_try_init(py, || -> PyResult<Py<PyType>> {
            let base = py.get_type::<EstopError>();
            let other = if self.value_error {
                py.get_type::<PyValueError>()
            } else {
                py.get_type::<PyRuntimeError>()
            };
            let namespace = PyDict::new(py);
            namespace.set_item("__module__", "estop._core")?;
            namespace.set_item("__doc__", self.doc)?;
            let bases = PyTuple::new(py, [base, other])?;
            let cls = py
                .get_type::<PyType>()
                .call1((self.name, bases, namespace))?;
            Ok(cls.cast_into::<PyType>()?.unbind())
        })?;
        Ok(cls.bind(py).clone())
    }

    /// A new instance of this class carrying `message`.
    fn err(&self, py: Python<'_>, message: String) -> PyErr {
        match self.get(py) {
            Ok(cls) => PyErr::from_type(cls, message),
            Err(e) => e,
        }
    }
}

const CLASSES: [&Class; 8] = [
    &VEHICLE_ERROR,
    &PLANNING_ERROR,
    &CONTROL_ERROR,
    &ESTIMATION_ERROR,
    &SIMULATION_ERROR,
    &GATEWAY_ERROR,
    &CAN_CODEC_ERROR,
    &SOLVER_ERROR,
];

/// Adds the hierarchy to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("EstopError", py.get_type::<EstopError>())?;
    for class in CLASSES {
        m.add(class.name, class.get(py)?)?;
    }
    Ok(())
}

/// The Python exception class of a domain's invalid-argument errors.
fn domain_class(domain: Domain) -> &'static Class {
    match domain {
        Domain::Vehicle => &VEHICLE_ERROR,
        Domain::Planning => &PLANNING_ERROR,
        Domain::Control => &CONTROL_ERROR,
        Domain::Estimation => &ESTIMATION_ERROR,
        Domain::Simulation => &SIMULATION_ERROR,
        // `Domain` is non-exhaustive: a domain added later is still an invalid argument.
        _ => &PLANNING_ERROR,
    }
}

/// Maps a core error onto its Python exception.
pub fn to_py(err: Error) -> PyErr {
    Python::attach(|py| {
        let message = err.to_string();
        match err {
            Error::InvalidArgument { domain, .. } => domain_class(domain).err(py, message),
            Error::SolverFailed { .. } => SOLVER_ERROR.err(py, message),
            // `Error` is non-exhaustive; anything new is still an estop error.
            _ => EstopError::new_err(message),
        }
    })
}

/// An invalid-argument error of `domain` raised from the bindings themselves (shapes).
pub fn invalid(domain: Domain, argument: &'static str, reason: impl Into<String>) -> PyErr {
    to_py(Error::invalid(domain, argument, reason))
}

/// The domain's invalid-argument exception with `message` as it is.
pub fn domain_error(domain: Domain, message: String) -> PyErr {
    Python::attach(|py| domain_class(domain).err(py, message))
}

/// A `GatewayError` naming the argument (the supervisor's inputs are not a core domain).
pub fn gateway_error(argument: &str, reason: impl std::fmt::Display) -> PyErr {
    Python::attach(|py| GATEWAY_ERROR.err(py, format!("`{argument}`: {reason}")))
}

/// A `CanCodecError` naming the argument.
pub fn codec_error(argument: &str, reason: impl std::fmt::Display) -> PyErr {
    Python::attach(|py| CAN_CODEC_ERROR.err(py, format!("`{argument}`: {reason}")))
}

/// A `TypeError` naming the argument.
pub fn type_error(argument: &str, reason: impl std::fmt::Display) -> PyErr {
    PyTypeError::new_err(format!("`{argument}`: {reason}"))
}

/// Extension trait: `result.py()?` maps a core error.
pub trait IntoPyResult<T> {
    /// Maps the error onto its Python exception.
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for Result<T, Error> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}
