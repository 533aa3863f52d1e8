//! Python bindings of estop: the private extension module `estop._core`.
//!
//! This crate holds no logic: it converts numpy arrays and Python values, calls `estop-core`,
//! maps its errors onto the Python exception hierarchy and releases the GIL around long work.
//! The public Python API is curated in `python/estop/__init__.py`.

use pyo3::prelude::*;

mod arguments;
mod closed_loop;
mod codec;
mod control;
mod convert;
mod errors;
mod estimation;
mod gateway;
mod monte_carlo;
mod planning;
mod plant;
mod reliability;
mod schema;
mod stop_loop;
mod vehicle;

/// The extension module; its name matches `[lib] name` and `module-name = "estop._core"`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    vehicle::register(m)?;
    planning::register(m)?;
    plant::register(m)?;
    closed_loop::register(m)?;
    monte_carlo::register(m)?;
    reliability::register(m)?;
    schema::register(m)?;
    control::register(m)?;
    estimation::register(m)?;
    gateway::register(m)?;
    codec::register(m)?;
    Ok(())
}
