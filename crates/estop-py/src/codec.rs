//! The gateway's CAN codec, from Python: the message registry of `estop_supervisor::codec`
//! (`CAN_MESSAGES`), encoding and decoding of every message (`encode_message`,
//! `decode_message`, `decode_frame`), the SafePath stream's reassembly (`SafePathAssembler`)
//! and its transformation to the world frame (`safe_path_to_world`).
//!
//! Thin like the rest of the bindings: the layouts, ranges and rounding are the Rust codec's,
//! the very code the gateway runs; this module converts dicts of signal values (DBC units) and
//! bytes, and maps `CodecError` onto `CanCodecError` naming the argument.

use estop_core::Domain;
use estop_core::planning::Point;
use estop_supervisor::codec::safe_path::{SafePathHeader, SafePathPoint};
use estop_supervisor::codec::{self, Codec, Message, Values};
use estop_supervisor::frame::CanFrame;
use estop_supervisor::measurement::PoseSample;
use estop_supervisor::safe_path::{self, Intake};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyByteArray, PyBytes, PyDict, PyMapping, PyMemoryView, PyTuple};

use crate::convert::{points as read_points, real, to_array2};
use crate::errors::{codec_error, type_error};

/// The registry entry called `name`.
fn message(name: &str) -> PyResult<&'static Codec> {
    codec::by_name(name).ok_or_else(|| {
        let known: Vec<&str> = codec::REGISTRY.iter().map(|c| c.name).collect();
        codec_error(
            "name",
            format!("no message {name:?} (the messages: {})", known.join(", ")),
        )
    })
}

/// A message name argument.
fn name_of(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    obj.extract::<String>().map_err(|_| {
        type_error(
            "name",
            format!("expected a message name, got {}", type_name(obj)),
        )
    })
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "?".to_owned(), |n| n.to_string())
}

/// A payload argument: bytes, bytearray or memoryview.
fn payload(obj: &Bound<'_, PyAny>, argument: &'static str) -> PyResult<Vec<u8>> {
    if let Ok(b) = obj.cast::<PyBytes>() {
        return Ok(b.as_bytes().to_vec());
    }
    if let Ok(b) = obj.cast::<PyByteArray>() {
        return Ok(b.to_vec());
    }
    if obj.cast::<PyMemoryView>().is_ok() {
        let bytes = obj.call_method0("tobytes")?;
        return Ok(bytes.cast::<PyBytes>()?.as_bytes().to_vec());
    }
    Err(type_error(
        argument,
        format!("expected bytes, got {}", type_name(obj)),
    ))
}

/// The frame of message `c` carrying `data` (a wrong length is the codec's error).
fn frame_of(c: &Codec, data: &[u8], argument: &'static str) -> PyResult<CanFrame> {
    CanFrame::standard(c.id, data).map_err(|e| codec_error(argument, format!("{}: {e}", c.name)))
}

/// Signal values of message `c` as a dict (an invalid value is None).
fn values_dict<'py>(py: Python<'py>, c: &Codec, values: &Values) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (s, v) in c.signals.iter().zip(values.iter()) {
        if v.is_nan() {
            d.set_item(s.name, py.None())?;
        } else if s.scale == 1.0 && s.offset == 0.0 {
            // An integer signal (flag, counter, enumeration, token) decodes to an int.
            d.set_item(s.name, *v as i64)?;
        } else {
            d.set_item(s.name, *v)?;
        }
    }
    Ok(d)
}

fn signal_dict<'py>(py: Python<'py>, s: &codec::Signal) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", s.name)?;
    d.set_item("start", s.start)?;
    d.set_item("length", s.length)?;
    d.set_item("signed", s.signed)?;
    d.set_item("scale", s.scale)?;
    d.set_item("offset", s.offset)?;
    d.set_item("minimum", s.min)?;
    d.set_item("maximum", s.max)?;
    d.set_item("unit", s.unit)?;
    d.set_item("invalid", s.invalid)?;
    let choices = PyDict::new(py);
    for (raw, name) in s.choices {
        choices.set_item(raw, name)?;
    }
    d.set_item("choices", choices)?;
    Ok(d)
}

/// `CAN_MESSAGES`: every message of the registry, in DBC order.
fn registry(py: Python<'_>) -> PyResult<Bound<'_, PyTuple>> {
    let mut out = Vec::new();
    for c in codec::REGISTRY {
        let d = PyDict::new(py);
        d.set_item("name", c.name)?;
        d.set_item("id", c.id)?;
        d.set_item("dlc", c.dlc)?;
        let signals = c
            .signals
            .iter()
            .map(|s| signal_dict(py, s))
            .collect::<PyResult<Vec<_>>>()?;
        d.set_item("signals", PyTuple::new(py, signals)?)?;
        out.push(d);
    }
    PyTuple::new(py, out)
}

/// The payload of message `name` from its signal values in DBC units (every signal; None for
/// a signal's declared invalid value), range-checked and rounded to the signal's grid exactly
/// as the gateway encodes it.
#[pyfunction]
#[pyo3(signature = (name, values, *, argument = "values"))]
fn encode_message<'py>(
    py: Python<'py>,
    name: &Bound<'py, PyAny>,
    values: &Bound<'py, PyAny>,
    argument: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let c = message(&name_of(name)?)?;
    let Ok(mapping) = values.cast::<PyMapping>() else {
        return Err(type_error(
            argument,
            format!(
                "expected a dict of signal values, got {}",
                type_name(values)
            ),
        ));
    };
    let mut given: Values = [0.0; codec::MAX_SIGNALS];
    let mut missing = Vec::new();
    for (s, slot) in c.signals.iter().zip(given.iter_mut()) {
        let Some(v) = mapping.get_item(s.name).ok() else {
            missing.push(s.name);
            continue;
        };
        *slot = if v.is_none() {
            if s.invalid.is_none() {
                return Err(codec_error(
                    argument,
                    format!("{}.{}: has no invalid value (None)", c.name, s.name),
                ));
            }
            f64::NAN
        } else if v.cast::<PyBool>().is_ok() {
            return Err(type_error(
                argument,
                format!("{}.{}: expected a number, got a bool", c.name, s.name),
            ));
        } else {
            let x = real(&v, "values").map_err(|_| {
                type_error(
                    argument,
                    format!(
                        "{}.{}: expected a number, got {}",
                        c.name,
                        s.name,
                        type_name(&v)
                    ),
                )
            })?;
            if x.is_nan() {
                // NaN stands for the invalid marker inside the codec: refuse it as a value.
                return Err(codec_error(
                    argument,
                    format!("{}.{}: NaN is not finite", c.name, s.name),
                ));
            }
            x
        };
    }
    let keys = mapping.keys()?;
    let mut unknown = Vec::new();
    for k in keys.iter() {
        let key: String = k.str()?.extract()?;
        if !c.signals.iter().any(|s| s.name == key) {
            unknown.push(key);
        }
    }
    if !missing.is_empty() || !unknown.is_empty() {
        unknown.sort();
        return Err(codec_error(
            argument,
            format!(
                "{} needs every signal: missing {missing:?}, unknown {unknown:?}",
                c.name
            ),
        ));
    }
    let frame = (c.encode)(&given).map_err(|e| codec_error(argument, e))?;
    Ok(PyBytes::new(py, frame.data()))
}

/// The signal values (DBC units; integers as int, an invalid value as None) of a payload of
/// message `name`; a wrong length or a value outside the DBC's ranges is a `CanCodecError`.
#[pyfunction]
fn decode_message<'py>(
    py: Python<'py>,
    name: &Bound<'py, PyAny>,
    data: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let c = message(&name_of(name)?)?;
    let bytes = payload(data, "data")?;
    let frame = frame_of(c, &bytes, "data")?;
    let values = (c.decode)(&frame).map_err(|e| codec_error("data", e))?;
    values_dict(py, c, &values)
}

/// The message a frame carries and its signal values, or None when its identifier is not one
/// of the registry's (an extended or remote frame never is). A frame with a registry
/// identifier that does not decode is a `CanCodecError`.
#[pyfunction]
#[pyo3(signature = (id, data, extended = false, remote = false))]
fn decode_frame<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = crate::convert::integer)] id: i128,
    data: &Bound<'py, PyAny>,
    extended: bool,
    remote: bool,
) -> PyResult<Option<(&'static str, Bound<'py, PyDict>)>> {
    let bytes = payload(data, "data")?;
    if !(0..=0x1FFF_FFFF).contains(&id) {
        return Err(codec_error("id", format!("{id} is not a CAN identifier")));
    }
    if extended || remote {
        return Ok(None);
    }
    let Some(c) = u16::try_from(id).ok().and_then(codec::by_id) else {
        return Ok(None);
    };
    let frame = frame_of(c, &bytes, "data")?;
    let values = (c.decode)(&frame).map_err(|e| codec_error("data", e))?;
    Ok(Some((c.name, values_dict(py, c, &values)?)))
}

/// SafePath points in the body frame of the pose (`x`, `y`, `heading`) → the world frame, as
/// the gateway transforms a SafePath: p_world = p_pose + R(ψ) · p_body.
#[pyfunction]
fn safe_path_to_world<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    heading: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let body = read_points(points, "points", Domain::Planning).map_err(|e| relabel(py, e))?;
    let (x, y, heading) = (real(x, "x")?, real(y, "y")?, real(heading, "heading")?);
    for (argument, v) in [("x", x), ("y", y), ("heading", heading)] {
        if !v.is_finite() {
            return Err(codec_error(argument, format!("must be finite, got {v}")));
        }
    }
    if body.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(codec_error("points", "must be finite"));
    }
    let pose = PoseSample {
        position: Point::new(x, y),
        heading,
        speed: 0.0,
        yaw_rate: 0.0,
        stamp: 0,
    };
    Ok(to_array2(py, &safe_path::to_world(&pose, &body)))
}

/// A shape error of the points is a codec error here, not a planning one.
fn relabel(py: Python<'_>, e: PyErr) -> PyErr {
    if e.is_instance_of::<pyo3::exceptions::PyValueError>(py) {
        codec_error(
            "points",
            e.value(py)
                .to_string()
                .trim_start_matches("invalid `points`: "),
        )
    } else {
        e
    }
}

/// A completed SafePath: sequence, pose stamp, body-frame points.
type CompletePath<'py> = (u8, u8, Bound<'py, PyArray2<f64>>);

/// Reassembles SafePath streams as the gateway does: a SafePathHeader opens sequence SEQ with
/// POINTS slots, SafePath frames of that sequence fill them, a new header abandons an
/// incomplete path.
#[pyclass(module = "estop._core", name = "SafePathAssembler")]
#[derive(Default)]
pub struct PySafePathAssembler {
    inner: safe_path::SafePathAssembler,
}

#[pymethods]
impl PySafePathAssembler {
    #[new]
    fn new() -> Self {
        Self::default()
    }

    /// Feeds one frame (any other frame is ignored: None). Returns `(seq, pose_stamp, points)`
    /// when it completes a path, points an (n, 2) array in the body frame of the Pose with
    /// STAMP `pose_stamp`. A SafePath frame that does not decode is a `CanCodecError`.
    #[pyo3(signature = (id, data, extended = false, remote = false))]
    fn feed<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = crate::convert::integer)] id: i128,
        data: &Bound<'py, PyAny>,
        extended: bool,
        remote: bool,
    ) -> PyResult<Option<CompletePath<'py>>> {
        let bytes = payload(data, "data")?;
        if extended || remote {
            return Ok(None);
        }
        let decode = |c: &Codec| -> PyResult<CanFrame> { frame_of(c, &bytes, "data") };
        match u16::try_from(id) {
            Ok(SafePathHeader::ID) => {
                let frame = decode(message(SafePathHeader::NAME)?)?;
                let h = SafePathHeader::decode(&frame).map_err(|e| codec_error("data", e))?;
                self.inner.header(&h);
                Ok(None)
            }
            Ok(SafePathPoint::ID) => {
                let frame = decode(message(SafePathPoint::NAME)?)?;
                let p = SafePathPoint::decode(&frame).map_err(|e| codec_error("data", e))?;
                match self.inner.point(&p) {
                    Intake::Complete {
                        seq,
                        pose_stamp,
                        points,
                    } => Ok(Some((seq, pose_stamp, to_array2(py, &points)))),
                    _ => Ok(None),
                }
            }
            _ => Ok(None),
        }
    }

    fn __repr__(&self) -> String {
        format!("{:?}", self.inner)
    }
}

/// Registers the registry, the functions and the class.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CAN_MESSAGES", registry(py)?)?;
    m.add_function(wrap_pyfunction!(encode_message, m)?)?;
    m.add_function(wrap_pyfunction!(decode_message, m)?)?;
    m.add_function(wrap_pyfunction!(decode_frame, m)?)?;
    m.add_function(wrap_pyfunction!(safe_path_to_world, m)?)?;
    m.add_class::<PySafePathAssembler>()?;
    Ok(())
}
