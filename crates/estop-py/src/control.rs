//! Control: the path model, the LQR and its gain schedule, the feed-forward and the
//! step-at-a-time controller.

use estop_core::control::{
    self as core, Command, Controller, ControllerConfig, GainSchedule, Law, LqrWeights, Measurement,
};
use estop_core::planning::{Point, Trajectory};
use estop_core::{Domain, Vehicle};
use nalgebra::Matrix4;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{matrix, to_matrix};
use crate::errors::{IntoPyResult, invalid, type_error};
use crate::planning::{PyPlan, PyTrajectory};
use crate::vehicle::{PyVehicle, or_mkz};

const D: Domain = Domain::Control;

/// Two 2-D arrays.
type MatrixPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// The weights of `q=None, r=None` arguments (defaults: [`LqrWeights::mkz`]).
fn weights(q: Option<&Bound<'_, PyAny>>, r: Option<&Bound<'_, PyAny>>) -> PyResult<LqrWeights> {
    let default = LqrWeights::mkz();
    let q = match q {
        Some(q) => matrix::<4, 4>(q, "q", D)?,
        None => default.q,
    };
    let r = match r {
        Some(r) => matrix::<1, 1>(r, "r", D)?.x,
        None => default.r,
    };
    LqrWeights::new(q, r).py()
}

fn vehicle_of(vehicle: Option<&PyVehicle>) -> Vehicle {
    or_mkz(vehicle)
}

/// Eq. (9)-(10): A (4, 4) and B (4, 2) of the path-tracking error model at `speed` (m/s, > 0).
#[pyfunction]
fn path_model<'py>(py: Python<'py>, vehicle: PyVehicle, speed: f64) -> PyResult<MatrixPair<'py>> {
    let m = core::path_model(&vehicle.inner, speed).py()?;
    Ok((to_matrix(py, &m.a), to_matrix(py, &m.b)))
}

/// Eq. (15): the LQR gain K (1, 4) on [e1, ė1, e2, ė2] at `speed`.
#[pyfunction]
#[pyo3(signature = (vehicle, speed, q = None, r = None))]
fn lqr_gain<'py>(
    py: Python<'py>,
    vehicle: PyVehicle,
    speed: f64,
    q: Option<&Bound<'py, PyAny>>,
    r: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let w = weights(q, r)?;
    let k = core::lqr_gain(&vehicle.inner, speed, &w).py()?;
    Ok(to_matrix(py, &k))
}

/// The lag-augmented LQR gain K (1, 6) on [e1, ė1, e2, ė2, δ, δ_c] at `speed`: the steering
/// command's rate is −K (x − x_ss), designed with the steering actuator's lag
/// `steering_time_constant` + `steering_delay` (s) and the weights `q` (the diagonal, 6) and `r`
/// (defaults: the controller's).
#[pyfunction]
#[pyo3(signature = (
    vehicle, speed, *, steering_time_constant = 0.05, steering_delay = 0.02, q = None, r = None,
))]
fn lag_lqr_gain<'py>(
    py: Python<'py>,
    vehicle: PyVehicle,
    speed: f64,
    steering_time_constant: f64,
    steering_delay: f64,
    q: Option<&Bound<'py, PyAny>>,
    r: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let default = core::LagLqrWeights::mkz();
    let q = match q {
        Some(q) => {
            let m = matrix::<6, 1>(q, "q", D)?;
            let mut diagonal = [0.0; 6];
            for (d, v) in diagonal.iter_mut().zip(m.iter()) {
                *d = *v;
            }
            diagonal
        }
        None => default.q,
    };
    let weights = core::LagLqrWeights {
        q,
        r: r.unwrap_or(default.r),
    };
    // Named as this function spells them (the core's checks name `lag_lqr.q`, `lag_lqr.r`).
    let within = |w: f64| w.abs() <= estop_core::error::MAX_MAGNITUDE;
    if q.iter().any(|&w| !(w.is_finite() && w >= 0.0 && within(w))) {
        return Err(invalid(D, "q", "must be finite, >= 0 and at most 1e12"));
    }
    if !(weights.r.is_finite() && weights.r > 0.0 && within(weights.r)) {
        return Err(invalid(
            D,
            "r",
            format!("must be finite, > 0 and at most 1e12, got {}", weights.r),
        ));
    }
    let actuator = core::SteeringActuatorModel {
        time_constant: steering_time_constant,
        delay: steering_delay,
    };
    let k = py
        .detach(|| core::lag_lqr_gain(&vehicle.inner, speed, &actuator, &weights))
        .py()?;
    Ok(to_matrix(py, &k))
}

/// Eq. (18)-(19): feed-forward road-wheel angle, rad, at `speed` (m/s, >= 0) on a path of
/// signed `curvature` (1/m) with heading-error gain `k3`.
#[pyfunction]
fn steering_feedforward(vehicle: PyVehicle, speed: f64, curvature: f64, k3: f64) -> PyResult<f64> {
    core::steering_feedforward_checked(&vehicle.inner, speed, curvature, k3).py()
}

/// LQR gains precomputed over a speed grid and interpolated (cubic Hermite with exact slopes).
#[pyclass(module = "estop._core", name = "GainSchedule", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyGainSchedule {
    pub inner: GainSchedule,
}

#[pymethods]
impl PyGainSchedule {
    #[new]
    #[pyo3(signature = (vehicle = None, speeds = None, q = None, r = None))]
    fn new(
        py: Python<'_>,
        vehicle: Option<PyVehicle>,
        speeds: Option<&Bound<'_, PyAny>>,
        q: Option<&Bound<'_, PyAny>>,
        r: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let v = vehicle_of(vehicle.as_ref());
        let w = weights(q, r)?;
        let speeds = match speeds {
            Some(s) => crate::convert::vector(s, "speeds", D)?,
            None => core::default_speeds(),
        };
        let inner = py
            .detach(|| GainSchedule::with_weights(&v, &speeds, &w))
            .py()?;
        Ok(PyGainSchedule { inner })
    }

    /// The interpolated gain K (1, 4) at `speed` (held below the lowest and above the highest
    /// grid speed).
    fn gain<'py>(&self, py: Python<'py>, speed: f64) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if speed.is_nan() {
            return Err(invalid(D, "speed", "must not be NaN"));
        }
        Ok(to_matrix(py, &self.inner.gain(speed)))
    }

    /// Grid speeds, m/s.
    #[getter]
    fn speeds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let s: Vec<f64> = self.inner.speeds().collect();
        PyArray1::from_vec(py, s)
    }

    /// Exact gains at the grid speeds, shape (n, 4).
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .gains()
            .map(|k| k.iter().copied().collect())
            .collect();
        Ok(PyArray2::from_vec2(py, &rows)?)
    }

    /// State weight Q (4, 4).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_matrix(py, &self.inner.weights().q)
    }

    /// Steering weight R.
    #[getter]
    fn r(&self) -> f64 {
        self.inner.weights().r
    }

    /// Lowest grid speed (the low-speed clamp), m/s.
    #[getter]
    fn min_speed(&self) -> f64 {
        self.inner.min_speed()
    }

    /// Highest grid speed, m/s.
    #[getter]
    fn max_speed(&self) -> f64 {
        self.inner.max_speed()
    }

    fn __repr__(&self) -> String {
        format!(
            "GainSchedule({} speeds from {} to {} m/s)",
            self.inner.speeds().len(),
            self.inner.min_speed(),
            self.inner.max_speed()
        )
    }
}

/// One controller step's output: the actuator command and the tracking state behind it.
#[pyclass(module = "estop._core", name = "ControlCommand", frozen, get_all)]
pub struct PyCommand {
    /// Road-wheel angle, rad (positive left), after the angle and rate limits.
    steering_angle: f64,
    /// Steering-wheel angle, rad.
    steering_wheel_angle: f64,
    /// Eq. (12) wheel torque, N·m (negative when braking).
    wheel_torque: f64,
    /// Brake torque, N·m.
    brake_torque: f64,
    /// Throttle (0 during a stop).
    throttle: f64,
    /// "tracking", "standstill", "large_deviation", "estimator_fault", "fallback",
    /// "tracking_lost" or "solver_fallback".
    status: &'static str,
    /// Why: the rejected field of a fallback ("now", "position", …), the symptom of lost
    /// tracking ("deviation", "stalled", "overrun") or why the MPC's solve was not used
    /// ("iteration_limit", "numerical"), else None.
    fault: Option<&'static str>,
    /// Trajectory time of the closest point, s.
    reference_time: f64,
    /// Closest point, m.
    reference_position: (f64, f64),
    /// Reference heading, rad.
    reference_heading: f64,
    /// Signed path curvature at the closest point, 1/m.
    reference_curvature: f64,
    /// Planned speed at the closest point, m/s.
    reference_speed: f64,
    /// Lateral error, m (positive left of the path).
    e1: f64,
    /// Lateral error rate, m/s.
    e1_rate: f64,
    /// Heading error, rad.
    e2: f64,
    /// Heading error rate, rad/s.
    e2_rate: f64,
    /// Feed-forward steering, rad.
    feedforward: f64,
    /// Estimated lateral velocity, m/s.
    lateral_velocity: f64,
}

impl From<&Command> for PyCommand {
    fn from(c: &Command) -> Self {
        let t = &c.tracking;
        let fault = c.status.reason();
        PyCommand {
            steering_angle: c.steering_angle,
            steering_wheel_angle: c.steering_wheel_angle,
            wheel_torque: c.wheel_torque,
            brake_torque: c.brake_torque,
            throttle: c.throttle,
            status: c.status.name(),
            fault,
            reference_time: t.reference_time,
            reference_position: (t.reference_position.x, t.reference_position.y),
            reference_heading: t.reference_heading,
            reference_curvature: t.reference_curvature,
            reference_speed: t.reference_speed,
            e1: t.e1,
            e1_rate: t.e1_rate,
            e2: t.e2,
            e2_rate: t.e2_rate,
            feedforward: t.feedforward,
            lateral_velocity: t.lateral_velocity,
        }
    }
}

#[pymethods]
impl PyCommand {
    /// The float fields as a dict (status and fault excluded).
    fn as_dict(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("steering_angle", self.steering_angle),
            ("steering_wheel_angle", self.steering_wheel_angle),
            ("wheel_torque", self.wheel_torque),
            ("brake_torque", self.brake_torque),
            ("throttle", self.throttle),
            ("reference_time", self.reference_time),
            ("reference_heading", self.reference_heading),
            ("reference_curvature", self.reference_curvature),
            ("reference_speed", self.reference_speed),
            ("e1", self.e1),
            ("e1_rate", self.e1_rate),
            ("e2", self.e2),
            ("e2_rate", self.e2_rate),
            ("feedforward", self.feedforward),
            ("lateral_velocity", self.lateral_velocity),
        ]
    }

    fn __repr__(&self) -> String {
        format!(
            "ControlCommand(status={:?}, steering_angle={:.5}, brake_torque={:.1}, e1={:.4}, e2={:.4})",
            self.status, self.steering_angle, self.brake_torque, self.e1, self.e2
        )
    }
}

/// A `Plan` or a `Trajectory` argument as a trajectory.
fn trajectory_of(obj: &Bound<'_, PyAny>, argument: &'static str) -> PyResult<Trajectory> {
    if let Ok(plan) = obj.cast::<PyPlan>() {
        return Ok(plan.get().inner.trajectory.clone());
    }
    if let Ok(t) = obj.cast::<PyTrajectory>() {
        return Ok(t.get().inner.clone());
    }
    Err(type_error(argument, "expected a Plan or a Trajectory"))
}

/// The path-tracking and braking controller, one step at a time (time in seconds since the
/// trigger, the trajectory's t = 0).
#[pyclass(module = "estop._core", name = "Controller")]
pub struct PyController {
    inner: Controller,
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (
        trajectory, vehicle = None, schedule = None, *, kp = None, ki = None, kd = None,
        fallback_deceleration = None, steering_hold_speed = None, use_filtered_heading = true,
        law = "lqr", mu = 1.0,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        trajectory: &Bound<'_, PyAny>,
        vehicle: Option<PyVehicle>,
        schedule: Option<PyGainSchedule>,
        kp: Option<f64>,
        ki: Option<f64>,
        kd: Option<f64>,
        fallback_deceleration: Option<f64>,
        steering_hold_speed: Option<f64>,
        use_filtered_heading: bool,
        law: &str,
        mu: f64,
    ) -> PyResult<Self> {
        let trajectory = trajectory_of(trajectory, "trajectory")?;
        let v = vehicle_of(vehicle.as_ref());
        let schedule = match schedule {
            Some(s) => s.inner,
            None => py.detach(|| GainSchedule::for_vehicle(&v)).py()?,
        };
        let mut config = ControllerConfig::for_vehicle(&v);
        let gains = &mut config.longitudinal.gains;
        if let Some(kp) = kp {
            gains.kp = kp;
        }
        if let Some(ki) = ki {
            gains.ki = ki;
        }
        if let Some(kd) = kd {
            gains.kd = kd;
        }
        if let Some(d) = fallback_deceleration {
            config.fallback.deceleration = d;
            config.fallback.max_deceleration = config.fallback.max_deceleration.max(d);
        }
        if let Some(s) = steering_hold_speed {
            config.steering_hold_speed = s;
        }
        config.use_filtered_heading = use_filtered_heading;
        config.law = law.parse::<Law>().py()?;
        config.mu = mu;
        let inner = py
            .detach(|| Controller::new(v, schedule, trajectory, config))
            .py()?;
        Ok(PyController { inner })
    }

    /// One step at time `t` (s since the trigger) with the measured CG `position` (x, y), m,
    /// `heading` (rad), `yaw_rate` (rad/s), `speed` (m/s) and road-wheel `steering_angle`
    /// (rad). Never raises for bad values: they give a "fallback" command (see `fault`).
    fn step(
        &mut self,
        t: f64,
        position: &Bound<'_, PyAny>,
        heading: f64,
        yaw_rate: f64,
        speed: f64,
        steering_angle: f64,
    ) -> PyResult<PyCommand> {
        let position = crate::convert::pair(position, "position", D)?;
        let m = Measurement {
            position: Point::new(position.x, position.y),
            heading,
            yaw_rate,
            speed,
            steering_angle,
        };
        Ok(PyCommand::from(&self.inner.step(t, &m)))
    }

    /// Follows a new plan or trajectory from now on (a replan).
    fn replace_trajectory(&mut self, trajectory: &Bound<'_, PyAny>) -> PyResult<()> {
        let t = trajectory_of(trajectory, "trajectory")?;
        self.inner.replace_trajectory(t);
        Ok(())
    }

    /// The trajectory being followed.
    #[getter]
    fn trajectory(&self) -> PyTrajectory {
        PyTrajectory {
            inner: self.inner.trajectory().clone(),
        }
    }

    /// The gain schedule.
    #[getter]
    fn schedule(&self) -> PyGainSchedule {
        PyGainSchedule {
            inner: self.inner.schedule().clone(),
        }
    }

    /// The path-tracking law ("lqr", "lag_lqr" or "mpc").
    #[getter]
    fn law(&self) -> &'static str {
        self.inner.config().law.name()
    }

    /// The controller's vehicle.
    #[getter]
    fn vehicle(&self) -> PyVehicle {
        PyVehicle {
            inner: *self.inner.vehicle(),
        }
    }
}

/// The default LQR weights (Q (4, 4), R).
#[pyfunction]
fn default_lqr_weights<'py>(py: Python<'py>) -> (Bound<'py, PyArray2<f64>>, f64) {
    let w = LqrWeights::mkz();
    let q: Matrix4<f64> = w.q;
    (to_matrix(py, &q), w.r)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGainSchedule>()?;
    m.add_class::<PyCommand>()?;
    m.add_class::<PyController>()?;
    m.add_function(wrap_pyfunction!(path_model, m)?)?;
    m.add_function(wrap_pyfunction!(lqr_gain, m)?)?;
    m.add_function(wrap_pyfunction!(lag_lqr_gain, m)?)?;
    m.add_function(wrap_pyfunction!(steering_feedforward, m)?)?;
    m.add_function(wrap_pyfunction!(default_lqr_weights, m)?)?;
    Ok(())
}
