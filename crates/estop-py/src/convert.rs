//! Conversions between Python values and core types, with errors that name the argument.
//!
//! Array-likes go through `numpy.asarray(x, dtype=float64)`, so lists, tuples and arrays of any
//! real dtype are accepted; what cannot be read as numbers is a `TypeError` naming the argument,
//! and a wrong shape is the domain's `ValueError` subclass naming the argument and the shape.

use estop_core::Domain;
use estop_core::planning::Point;
use nalgebra::SMatrix;
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{invalid, type_error};

/// `numpy.asarray(obj, dtype=float64)` as an n-dimensional array. Complex numbers (numpy would
/// drop their imaginary parts with a warning), strings (numpy would parse "1.5") and booleans
/// are not real numbers: a `TypeError` naming the argument.
fn as_float_array<'py>(
    obj: &Bound<'py, PyAny>,
    argument: &'static str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = obj.py();
    if obj.is_none() {
        return Err(type_error(argument, "expected numbers, got None"));
    }
    let np = py.import("numpy")?;
    let kind: String = np
        .call_method1("asarray", (obj,))
        .and_then(|a| a.getattr("dtype")?.getattr("kind")?.extract())
        .map_err(|e| type_error(argument, format!("expected real numbers ({e})")))?;
    if !matches!(kind.as_str(), "f" | "i" | "u" | "O") {
        return Err(type_error(
            argument,
            format!("expected real numbers, got numpy dtype kind {kind:?}"),
        ));
    }
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", np.getattr("float64")?)?;
    let array = np
        .call_method("asarray", (obj,), Some(&kwargs))
        .map_err(|e| type_error(argument, format!("expected real numbers ({e})")))?;
    array
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| type_error(argument, e))
}

/// An (n, 2) array of points.
pub fn points(
    obj: &Bound<'_, PyAny>,
    argument: &'static str,
    domain: Domain,
) -> PyResult<Vec<Point>> {
    let array = as_float_array(obj, argument)?;
    let shape = array.shape().to_vec();
    if shape.len() != 2 || shape.get(1) != Some(&2) {
        return Err(invalid(
            domain,
            argument,
            format!("must have shape (n, 2), got {shape:?}"),
        ));
    }
    let view = array.readonly();
    let a = view.as_array();
    Ok(a.rows()
        .into_iter()
        .map(|r| {
            Point::new(
                r.get(0).copied().unwrap_or(f64::NAN),
                r.get(1).copied().unwrap_or(f64::NAN),
            )
        })
        .collect())
}

/// A 1-D array (a scalar counts as one element).
pub fn vector(
    obj: &Bound<'_, PyAny>,
    argument: &'static str,
    domain: Domain,
) -> PyResult<Vec<f64>> {
    let array = as_float_array(obj, argument)?;
    match array.ndim() {
        0 | 1 => Ok(array.readonly().as_array().iter().copied().collect()),
        _ => Err(invalid(
            domain,
            argument,
            format!("must be 1-D, got shape {:?}", array.shape()),
        )),
    }
}

/// Rows of `width` numbers: an (n, width) array, or one row as a 1-D array of `width`.
pub fn rows(
    obj: &Bound<'_, PyAny>,
    argument: &'static str,
    domain: Domain,
    width: usize,
) -> PyResult<Vec<Vec<f64>>> {
    let array = as_float_array(obj, argument)?;
    let shape = array.shape().to_vec();
    let ok = match shape.as_slice() {
        [w] => *w == width,
        [n, w] => *w == width && *n >= 1,
        _ => false,
    };
    if !ok {
        return Err(invalid(
            domain,
            argument,
            format!("must have shape (n, {width}) with n >= 1, or ({width},), got {shape:?}"),
        ));
    }
    let view = array.readonly();
    let values: Vec<f64> = view.as_array().iter().copied().collect();
    Ok(values.chunks(width).map(<[f64]>::to_vec).collect())
}

/// A 2-vector given as any length-2 sequence.
pub fn pair(obj: &Bound<'_, PyAny>, argument: &'static str, domain: Domain) -> PyResult<Point> {
    let array = as_float_array(obj, argument)?;
    let values: Vec<f64> = array.readonly().as_array().iter().copied().collect();
    match (array.ndim(), values.as_slice()) {
        (1, [x, y]) => Ok(Point::new(*x, *y)),
        _ => Err(invalid(
            domain,
            argument,
            format!("must be a pair (x, y), got shape {:?}", array.shape()),
        )),
    }
}

/// A real-number argument taken as `&Bound<PyAny>` so that a wrong type is a `TypeError` whose
/// message names the argument (pyo3 names it only in a note, which `str(error)` leaves out).
/// Accepts what `float()` of a number accepts (int, float, numpy scalars); a bool, a string or
/// a complex is a `TypeError`.
pub fn real(obj: &Bound<'_, PyAny>, argument: &'static str) -> PyResult<f64> {
    if obj.cast::<pyo3::types::PyBool>().is_ok() {
        return Err(type_error(argument, "expected a real number, got a bool"));
    }
    obj.extract::<f64>().map_err(|_| {
        let kind = obj
            .get_type()
            .name()
            .map_or_else(|_| "?".to_owned(), |n| n.to_string());
        type_error(argument, format!("expected a real number, got {kind}"))
    })
}

/// An integer argument (`#[pyo3(from_py_with = …)]`): a Python int, or anything with
/// `__index__`, as an i128. A float or a string is a `TypeError` and an int beyond ±2¹²⁷ a
/// `SimulationError` (not an `OverflowError`); pyo3 adds the argument's name as a note and the
/// caller range-checks the value.
pub fn integer(obj: &Bound<'_, PyAny>) -> PyResult<i128> {
    let py = obj.py();
    if obj.cast::<pyo3::types::PyBool>().is_ok() {
        return Err(pyo3::exceptions::PyTypeError::new_err(
            "expected an integer, got a bool",
        ));
    }
    match obj.extract::<i128>() {
        Ok(v) => Ok(v),
        Err(e) if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(py) => {
            Err(crate::errors::domain_error(
                Domain::Simulation,
                format!("integer {obj} is out of range"),
            ))
        }
        Err(e) => Err(e),
    }
}

/// [`integer`] or None.
pub fn optional_integer(obj: &Bound<'_, PyAny>) -> PyResult<Option<i128>> {
    if obj.is_none() {
        Ok(None)
    } else {
        integer(obj).map(Some)
    }
}

/// An (n,) numpy array.
pub fn to_array1<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, values)
}

/// An (n, 2) numpy array of points.
pub fn to_array2<'py>(py: Python<'py>, values: &[Point]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = values.iter().flat_map(|p| [p.x, p.y]).collect();
    let array = PyArray1::from_vec(py, flat);
    match array.reshape([values.len(), 2]) {
        Ok(a) => a,
        // Unreachable: the flat vector has exactly 2n elements.
        Err(_) => PyArray2::zeros(py, [values.len(), 2], false),
    }
}

/// `numpy.asarray(obj, dtype=float64)` read as an R × C matrix (TypeError if not numbers,
/// the domain's error naming `argument` for a wrong shape).
pub fn matrix<const R: usize, const C: usize>(
    obj: &Bound<'_, PyAny>,
    argument: &'static str,
    domain: Domain,
) -> PyResult<SMatrix<f64, R, C>> {
    let array = as_float_array(obj, argument)?;
    let shape = array.shape().to_vec();
    let ok = match shape.as_slice() {
        [r, c] => *r == R && *c == C,
        [n] => C == 1 && *n == R,
        [] => R == 1 && C == 1,
        _ => false,
    };
    if !ok {
        return Err(invalid(
            domain,
            argument,
            format!("must have shape ({R}, {C}), got {shape:?}"),
        ));
    }
    let view = array.readonly();
    let values: Vec<f64> = view.as_array().iter().copied().collect();
    // numpy iterates in row-major order.
    Ok(SMatrix::<f64, R, C>::from_row_iterator(values))
}

/// An R × C matrix as an (R, C) numpy array.
pub fn to_matrix<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    let rows: Vec<Vec<f64>> = (0..R).map(|i| m.row(i).iter().copied().collect()).collect();
    match PyArray2::from_vec2(py, &rows) {
        Ok(a) => a,
        // Unreachable: every row has C entries.
        Err(_) => PyArray2::zeros(py, [R, C], false),
    }
}
