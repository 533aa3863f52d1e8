//! Estimation: the lateral-velocity Kalman filter, one step at a time.

use estop_core::Domain;
use estop_core::estimation::{KalmanConfig, LateralVelocityFilter};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{matrix, to_matrix};
use crate::errors::IntoPyResult;
use crate::vehicle::{PyVehicle, or_mkz};

const D: Domain = Domain::Estimation;
const DEFAULTS: KalmanConfig = KalmanConfig::mkz();

type Pair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// The linear Kalman filter for the lateral velocity: state [v_y, yaw rate, yaw], driven by
/// the road-wheel angle and the speed, measuring yaw and yaw rate.
#[pyclass(module = "estop._core", name = "LateralVelocityFilter")]
pub struct PyFilter {
    inner: LateralVelocityFilter,
}

fn to_vector<'py>(py: Python<'py>, v: &Vector3<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

#[pymethods]
impl PyFilter {
    #[new]
    #[pyo3(signature = (
        vehicle = None, *, lateral_acceleration_noise = DEFAULTS.lateral_acceleration_noise,
        yaw_acceleration_noise = DEFAULTS.yaw_acceleration_noise, yaw_noise = DEFAULTS.yaw_noise,
        yaw_rate_noise = DEFAULTS.yaw_rate_noise, min_model_speed = DEFAULTS.min_model_speed,
        initial_lateral_velocity_std = DEFAULTS.initial_lateral_velocity_std,
    ))]
    #[pyo3(text_signature = "(vehicle=None, *, lateral_acceleration_noise=0.5, \
        yaw_acceleration_noise=0.2, yaw_noise=0.004, yaw_rate_noise=0.000192, \
        min_model_speed=1.0, initial_lateral_velocity_std=0.5)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: Option<PyVehicle>,
        lateral_acceleration_noise: f64,
        yaw_acceleration_noise: f64,
        yaw_noise: f64,
        yaw_rate_noise: f64,
        min_model_speed: f64,
        initial_lateral_velocity_std: f64,
    ) -> PyResult<Self> {
        let config = KalmanConfig {
            lateral_acceleration_noise,
            yaw_acceleration_noise,
            yaw_noise,
            yaw_rate_noise,
            min_model_speed,
            initial_lateral_velocity_std,
        };
        let inner = LateralVelocityFilter::new(&or_mkz(vehicle.as_ref()), config).py()?;
        Ok(PyFilter { inner })
    }

    /// Time update over `dt` s at `speed` (m/s) with road-wheel angle `steering_angle` (rad).
    fn predict(&mut self, dt: f64, speed: f64, steering_angle: f64) -> PyResult<()> {
        self.inner
            .predict(dt, speed, steering_angle)
            .map_err(|f| match f {
                estop_core::estimation::FilterFault::InvalidInput("steering") => {
                    estop_core::Error::invalid(D, "steering_angle", "must be finite")
                }
                other => other.into(),
            })
            .py()
    }

    /// Measurement update with `yaw` (rad) and `yaw_rate` (rad/s); returns the normalised
    /// innovation squared (0 for the initialising first update).
    fn update(&mut self, yaw: f64, yaw_rate: f64) -> PyResult<f64> {
        let innovation = self
            .inner
            .update(yaw, yaw_rate)
            .map_err(estop_core::Error::from)
            .py()?;
        Ok(innovation.nis)
    }

    /// Sets the state [v_y, yaw rate, yaw] and its (3, 3) covariance.
    fn reset(&mut self, state: &Bound<'_, PyAny>, covariance: &Bound<'_, PyAny>) -> PyResult<()> {
        let x = matrix::<3, 1>(state, "state", D)?;
        let p = matrix::<3, 3>(covariance, "covariance", D)?;
        self.inner.reset(x, p).py()
    }

    /// The exact discrete model over `dt` at `speed`: (Phi (3, 3), Gamma (3,), Qd (3, 3)).
    #[allow(clippy::type_complexity)]
    fn discretize<'py>(
        &self,
        py: Python<'py>,
        speed: f64,
        dt: f64,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<f64>>,
    )> {
        let d = self
            .inner
            .discretize(speed, dt)
            .map_err(estop_core::Error::from)
            .py()?;
        Ok((
            to_matrix(py, &d.phi),
            to_vector(py, &d.gamma),
            to_matrix(py, &d.qd),
        ))
    }

    /// The continuous model at `speed`: (A (3, 3), B (3, 1)).
    fn continuous_model<'py>(&self, py: Python<'py>, speed: f64) -> PyResult<Pair<'py>> {
        if !speed.is_finite() {
            return Err(crate::errors::invalid(D, "speed", "must be finite"));
        }
        let (a, b) = self.inner.continuous_model(speed);
        Ok((to_matrix(py, &a), to_matrix(py, &b)))
    }

    /// The estimate [v_y, yaw rate, yaw].
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_vector(py, &self.inner.state())
    }

    /// The estimate's covariance (3, 3).
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let p: Matrix3<f64> = self.inner.covariance();
        to_matrix(py, &p)
    }

    /// Estimated lateral velocity, m/s.
    #[getter]
    fn lateral_velocity(&self) -> f64 {
        self.inner.lateral_velocity()
    }

    /// Whether a measurement (or `reset`) has initialised the filter.
    #[getter]
    fn is_initialized(&self) -> bool {
        self.inner.is_initialized()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFilter>()
}
