//! `estop.Vehicle`.

use estop_core::Vehicle as CoreVehicle;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::errors::IntoPyResult;

/// Vehicle parameters (single-track model). Defaults are the paper's Table 3 design values for
/// the Lincoln MKZ and documented MKZ values for the rest; see `Vehicle.mkz()`.
#[pyclass(module = "estop._core", name = "Vehicle", frozen, eq, from_py_object)]
#[derive(Clone, PartialEq)]
pub struct PyVehicle {
    pub inner: CoreVehicle,
}

const MKZ: CoreVehicle = CoreVehicle::mkz();

#[pymethods]
impl PyVehicle {
    #[new]
    #[pyo3(signature = (
        a = MKZ.a, b = MKZ.b, m = MKZ.m, iz = MKZ.iz, c_af = MKZ.c_af, c_ar = MKZ.c_ar,
        wheel_radius = MKZ.wheel_radius, steering_ratio = MKZ.steering_ratio,
        cg_height = MKZ.cg_height, max_steering_angle = MKZ.max_steering_angle,
        max_steering_rate = MKZ.max_steering_rate, front_brake_share = MKZ.front_brake_share,
        max_brake_torque = MKZ.max_brake_torque, brake_efficiency = MKZ.brake_efficiency,
    ))]
    // The defaults are the MKZ constants; spelled out here so that Python sees them (a test checks
    // that they equal `Vehicle.mkz()`).
    #[pyo3(
        text_signature = "(a=1.257, b=1.593, m=1857.0, iz=4292.0, c_af=120000.0, c_ar=184600.0, \
        wheel_radius=0.334, steering_ratio=14.8, cg_height=0.55, \
        max_steering_angle=0.5542599651603614, max_steering_rate=0.5896382608088951, \
        front_brake_share=0.7, max_brake_torque=3250.0, brake_efficiency=0.85)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        a: f64,
        b: f64,
        m: f64,
        iz: f64,
        c_af: f64,
        c_ar: f64,
        wheel_radius: f64,
        steering_ratio: f64,
        cg_height: f64,
        max_steering_angle: f64,
        max_steering_rate: f64,
        front_brake_share: f64,
        max_brake_torque: f64,
        brake_efficiency: f64,
    ) -> PyResult<Self> {
        let inner = CoreVehicle {
            a,
            b,
            m,
            iz,
            c_af,
            c_ar,
            wheel_radius,
            steering_ratio,
            cg_height,
            max_steering_angle,
            max_steering_rate,
            front_brake_share,
            max_brake_torque,
            brake_efficiency,
        }
        .validated()
        .py()?;
        Ok(PyVehicle { inner })
    }

    /// The 2017 Lincoln MKZ: Table 3's design values, the documented defaults, and Table 3's
    /// simulated brake efficiency 0.85 (what planning and control assume).
    #[staticmethod]
    fn mkz() -> Self {
        PyVehicle { inner: MKZ }
    }

    /// The paper's design vehicle: `Vehicle.mkz()` with Table 3's design brake efficiency 1.0,
    /// the value the paper's controller assumes (used to reproduce the paper's figures).
    #[staticmethod]
    fn paper() -> Self {
        PyVehicle {
            inner: CoreVehicle::paper(),
        }
    }

    /// CG to front axle, m.
    #[getter]
    fn a(&self) -> f64 {
        self.inner.a
    }
    /// CG to rear axle, m.
    #[getter]
    fn b(&self) -> f64 {
        self.inner.b
    }
    /// Mass, kg.
    #[getter]
    fn m(&self) -> f64 {
        self.inner.m
    }
    /// Yaw moment of inertia, kg·m².
    #[getter]
    fn iz(&self) -> f64 {
        self.inner.iz
    }
    /// Front cornering stiffness, N/rad.
    #[getter]
    fn c_af(&self) -> f64 {
        self.inner.c_af
    }
    /// Rear cornering stiffness, N/rad.
    #[getter]
    fn c_ar(&self) -> f64 {
        self.inner.c_ar
    }
    /// Tyre rolling radius, m.
    #[getter]
    fn wheel_radius(&self) -> f64 {
        self.inner.wheel_radius
    }
    /// Steering-wheel angle per road-wheel angle.
    #[getter]
    fn steering_ratio(&self) -> f64 {
        self.inner.steering_ratio
    }
    /// CG height, m.
    #[getter]
    fn cg_height(&self) -> f64 {
        self.inner.cg_height
    }
    /// Largest road-wheel angle, rad.
    #[getter]
    fn max_steering_angle(&self) -> f64 {
        self.inner.max_steering_angle
    }
    /// Largest road-wheel angle rate, rad/s.
    #[getter]
    fn max_steering_rate(&self) -> f64 {
        self.inner.max_steering_rate
    }
    /// Front share of the braking force.
    #[getter]
    fn front_brake_share(&self) -> f64 {
        self.inner.front_brake_share
    }
    /// Largest commandable total brake torque, N·m.
    #[getter]
    fn max_brake_torque(&self) -> f64 {
        self.inner.max_brake_torque
    }
    /// Brake efficiency: the share of a commanded brake torque that reaches the road.
    #[getter]
    fn brake_efficiency(&self) -> f64 {
        self.inner.brake_efficiency
    }
    /// Largest deceleration the brakes can be commanded to give, m/s² (with the brake
    /// efficiency).
    #[getter]
    fn max_deceleration(&self) -> f64 {
        self.inner.max_deceleration()
    }
    /// Wheelbase a + b, m.
    #[getter]
    fn wheelbase(&self) -> f64 {
        self.inner.wheelbase()
    }
    /// Understeer gradient, rad·s²/m.
    #[getter]
    fn understeer_gradient(&self) -> f64 {
        self.inner.understeer_gradient()
    }
    /// Static axle loads (front, rear), N.
    #[getter]
    fn static_axle_loads(&self) -> (f64, f64) {
        self.inner.static_axle_loads()
    }

    /// All parameters as a dict (the constructor's keywords).
    fn as_dict(&self) -> Vec<(&'static str, f64)> {
        fields(&self.inner).to_vec()
    }

    fn __repr__(&self) -> String {
        let body: Vec<String> = fields(&self.inner)
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        format!("Vehicle({})", body.join(", "))
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let values: Vec<f64> = fields(&slf.get().inner).iter().map(|(_, v)| *v).collect();
        Ok((slf.get_type().into_any(), PyTuple::new(slf.py(), values)?))
    }
}

fn fields(v: &CoreVehicle) -> [(&'static str, f64); 14] {
    v.parameters()
}

/// The vehicle of an optional `vehicle=` argument (MKZ when None).
pub fn or_mkz(vehicle: Option<&PyVehicle>) -> CoreVehicle {
    vehicle.map_or(MKZ, |v| v.inner)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVehicle>()
}
