//! Estimation: the lateral-velocity Kalman filter and the friction estimator, one step at a
//! time or over arrays.

use estop_core::Domain;
use estop_core::estimation::{
    FrictionEstimate, FrictionEstimator, FrictionEstimatorConfig, FrictionReading, KalmanConfig,
    LateralVelocityFilter,
};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{matrix, to_matrix, vector};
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

const FRICTION: FrictionEstimatorConfig = FrictionEstimatorConfig::DEFAULT;

/// The online friction estimator: an interval [lower, upper] on the road's μ from the
/// measured speed, yaw rate, road-wheel angle and accelerometer, for a vehicle known to within
/// `cg_uncertainty` (m, on a and b) and `stiffness_uncertainty` (relative, on each C_alpha).
/// `upper` is None while the tyres have been too far from their limit to tell.
#[pyclass(module = "estop._core", name = "FrictionEstimator")]
pub struct PyFrictionEstimator {
    inner: FrictionEstimator,
}

fn estimate_dict<'py>(py: Python<'py>, e: &FrictionEstimate) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("lower", e.lower)?;
    out.set_item("upper", e.upper)?;
    out.set_item("estimate", e.estimate)?;
    Ok(out)
}

#[pymethods]
impl PyFrictionEstimator {
    #[new]
    #[pyo3(signature = (
        vehicle = None, *, cg_uncertainty = FRICTION.cg_uncertainty,
        stiffness_uncertainty = FRICTION.stiffness_uncertainty,
        filter_time_constant = FRICTION.filter_time_constant,
        evidence_window = FRICTION.evidence_window, min_speed = FRICTION.min_speed,
        estimate_width = FRICTION.estimate_width,
        min_lateral_utilization = FRICTION.min_lateral_utilization,
        ratio_uncertainty = FRICTION.ratio_uncertainty,
        brake_efficiency_uncertainty = FRICTION.brake_efficiency_uncertainty,
        mass_uncertainty = FRICTION.mass_uncertainty, lateral_velocity = 0.0,
    ))]
    #[pyo3(
        text_signature = "(vehicle=None, *, cg_uncertainty=0.6, stiffness_uncertainty=0.3, \
        filter_time_constant=0.05, evidence_window=0.1, min_speed=5.0, estimate_width=0.2, \
        min_lateral_utilization=0.2, ratio_uncertainty=0.03, brake_efficiency_uncertainty=0.1, \
        mass_uncertainty=300.0, lateral_velocity=0.0)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: Option<PyVehicle>,
        cg_uncertainty: f64,
        stiffness_uncertainty: f64,
        filter_time_constant: f64,
        evidence_window: f64,
        min_speed: f64,
        estimate_width: f64,
        min_lateral_utilization: f64,
        ratio_uncertainty: f64,
        brake_efficiency_uncertainty: f64,
        mass_uncertainty: f64,
        lateral_velocity: f64,
    ) -> PyResult<Self> {
        let config = FrictionEstimatorConfig {
            cg_uncertainty,
            stiffness_uncertainty,
            filter_time_constant,
            evidence_window,
            min_speed,
            estimate_width,
            min_lateral_utilization,
            ratio_uncertainty,
            brake_efficiency_uncertainty,
            mass_uncertainty,
        };
        let inner = FrictionEstimator::new(or_mkz(vehicle.as_ref()), config)
            .and_then(|e| e.with_lateral_velocity(lateral_velocity))
            .py()?;
        Ok(PyFrictionEstimator { inner })
    }

    /// Takes one reading (s, m/s, rad/s, rad, m/s², m/s², N·m: the brakes' actual wheel
    /// torque, negative braking); returns the interval so far as a
    /// dict `lower`, `upper`, `estimate` (None where the evidence does not tell).
    #[allow(clippy::too_many_arguments)]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        time: f64,
        speed: f64,
        yaw_rate: f64,
        steering_angle: f64,
        longitudinal_acceleration: f64,
        lateral_acceleration: f64,
        wheel_torque: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let reading = FrictionReading {
            time,
            speed,
            yaw_rate,
            steering_angle,
            longitudinal_acceleration,
            lateral_acceleration,
            wheel_torque,
        };
        let e = self.inner.update(&reading).py()?;
        estimate_dict(py, &e)
    }

    /// Takes a whole series of readings (equal-length arrays); returns arrays `lower`,
    /// `upper` and `estimate` after each (NaN where the evidence does not tell).
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        time: &Bound<'py, PyAny>,
        speed: &Bound<'py, PyAny>,
        yaw_rate: &Bound<'py, PyAny>,
        steering_angle: &Bound<'py, PyAny>,
        longitudinal_acceleration: &Bound<'py, PyAny>,
        lateral_acceleration: &Bound<'py, PyAny>,
        wheel_torque: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let columns = [
            ("time", vector(time, "time", D)?),
            ("speed", vector(speed, "speed", D)?),
            ("yaw_rate", vector(yaw_rate, "yaw_rate", D)?),
            (
                "steering_angle",
                vector(steering_angle, "steering_angle", D)?,
            ),
            (
                "longitudinal_acceleration",
                vector(longitudinal_acceleration, "longitudinal_acceleration", D)?,
            ),
            (
                "lateral_acceleration",
                vector(lateral_acceleration, "lateral_acceleration", D)?,
            ),
            ("wheel_torque", vector(wheel_torque, "wheel_torque", D)?),
        ];
        let n = columns.first().map_or(0, |(_, c)| c.len());
        if let Some((name, c)) = columns.iter().find(|(_, c)| c.len() != n) {
            return Err(crate::errors::invalid(
                D,
                name,
                format!("has {} values, `time` has {n}", c.len()),
            ));
        }
        let [t, v, r, d, ax, ay, torque] = columns.map(|(_, c)| c);
        let (t, v, r, d, ax, ay, torque) = (&t, &v, &r, &d, &ax, &ay, &torque);
        let (mut lower, mut upper, mut estimate) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for k in 0..n {
            let at = |c: &[f64]| c.get(k).copied().unwrap_or(f64::NAN);
            let reading = FrictionReading {
                time: at(t),
                speed: at(v),
                yaw_rate: at(r),
                steering_angle: at(d),
                longitudinal_acceleration: at(ax),
                lateral_acceleration: at(ay),
                wheel_torque: at(torque),
            };
            let e = self.inner.update(&reading).py()?;
            lower.push(e.lower);
            upper.push(e.upper.unwrap_or(f64::NAN));
            estimate.push(e.estimate.unwrap_or(f64::NAN));
        }
        let out = PyDict::new(py);
        out.set_item("lower", PyArray1::from_vec(py, lower))?;
        out.set_item("upper", PyArray1::from_vec(py, upper))?;
        out.set_item("estimate", PyArray1::from_vec(py, estimate))?;
        Ok(out)
    }

    /// The interval so far (see `update`).
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        estimate_dict(py, &self.inner.estimate())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFilter>()?;
    m.add_class::<PyFrictionEstimator>()
}
