//! Planning: waypoint timing, minimum-jerk and cubic trajectories, `plan_stop`.

use estop_core::Domain;
use estop_core::planning::{
    self as core, BoundaryConditions, FrictionAwareDetails, Point, Profile, Solver, StopOptions,
    StopPlan, Trajectory, Waypoints, friction,
};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;

use crate::convert::{pair, points, to_array1, to_array2, vector};
use crate::errors::IntoPyResult;
use crate::vehicle::{PyVehicle, or_mkz};

const D: Domain = Domain::Planning;

/// Two 1-D arrays (front, rear).
type ArrayPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

pub(crate) fn waypoints(obj: &Bound<'_, PyAny>) -> PyResult<Waypoints> {
    Waypoints::new(points(obj, "waypoints", D)?).py()
}

/// Constant acceleration that takes the vehicle from `speed` to `final_speed` over `distance`.
///
/// Eq. (11) of the specification:
///
/// .. math:: a = \frac{v_f^2 - v_0^2}{2 \Delta x}
///
/// Parameters
/// ----------
/// speed : float
///     Initial speed :math:`v_0`, m/s, in (0, 100].
/// distance : float
///     Path length :math:`\Delta x`, m, > 0 (the sum of the waypoint distances).
/// final_speed : float, default 0
///     Final speed :math:`v_f`, m/s (0 for a stop).
///
/// Returns
/// -------
/// float
///     Acceleration, m/s²; negative when braking.
///
/// Raises
/// ------
/// PlanningError
///     If an argument is non-finite or out of range; the message names it.
#[pyfunction]
#[pyo3(signature = (speed, distance, final_speed = 0.0))]
fn constant_acceleration(speed: f64, distance: f64, final_speed: f64) -> PyResult<f64> {
    core::constant_acceleration(speed, distance, final_speed).py()
}

/// Arrival time at each waypoint under constant acceleration.
///
/// Eq. (14): :math:`\tfrac12 a t_k^2 + v_0 t_k - d_k = 0` with :math:`d_k` the cumulative chord
/// distance to waypoint k, solved as :math:`t_k = 2 d_k / (v_0 + \sqrt{v_0^2 + 2 a d_k})`, exact at
/// :math:`a = 0` and at the stopping point.
///
/// Parameters
/// ----------
/// waypoints : array_like, shape (n, 2)
///     Waypoints, m; at least 2, finite, no consecutive duplicates.
/// speed : float
///     Initial speed, m/s.
/// acceleration : float
///     Constant acceleration, m/s² (negative when braking).
///
/// Returns
/// -------
/// ndarray, shape (n,)
///     Times, s, starting at 0.
///
/// Raises
/// ------
/// PlanningError
///     On bad input, or if the vehicle stops before the last waypoint.
#[pyfunction]
fn arrival_times<'py>(
    py: Python<'py>,
    waypoints: &Bound<'py, PyAny>,
    speed: f64,
    acceleration: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let w = self::waypoints(waypoints)?;
    let t = core::arrival_times(&w, speed, acceleration).py()?;
    Ok(to_array1(py, &t))
}

/// Minimum-jerk piecewise-quintic trajectory through the waypoints (eq. 13).
///
/// Solves, independently for x and y with the same segment times,
///
/// .. math:: \min \sum_i \int_0^{T_i} \dddot p_i(\tau)^2 d\tau
///
/// subject to interpolation of every waypoint, C² continuity at the interior waypoints and the
/// prescribed velocity and acceleration at both ends.
///
/// Parameters
/// ----------
/// waypoints : array_like, shape (n, 2)
///     Waypoints, m.
/// knot_times : array_like, shape (n,)
///     Time at each waypoint, s, strictly increasing.
/// start_velocity : array_like, shape (2,)
///     Velocity at the first waypoint, m/s.
/// start_acceleration, end_velocity, end_acceleration : array_like, shape (2,), optional
///     Boundary states; None means zero (a stop).
/// solver : {"banded", "clarabel"}
///     "banded" eliminates the constraints exactly and solves the block-tridiagonal system in
///     O(n); "clarabel" solves the QP as posed with clarabel (any status but Solved raises
///     SolverError).
///
/// Returns
/// -------
/// Trajectory
#[pyfunction]
#[pyo3(signature = (
    waypoints, knot_times, start_velocity, start_acceleration = None, end_velocity = None,
    end_acceleration = None, *, solver = "banded",
))]
#[allow(clippy::too_many_arguments)]
fn min_jerk(
    py: Python<'_>,
    waypoints: &Bound<'_, PyAny>,
    knot_times: &Bound<'_, PyAny>,
    start_velocity: &Bound<'_, PyAny>,
    start_acceleration: Option<&Bound<'_, PyAny>>,
    end_velocity: Option<&Bound<'_, PyAny>>,
    end_acceleration: Option<&Bound<'_, PyAny>>,
    solver: &str,
) -> PyResult<PyTrajectory> {
    let solver = solver.parse::<Solver>().py()?;
    // None means the zero vector (a stop: at rest with no acceleration at the end).
    let optional = |obj: Option<&Bound<'_, PyAny>>, name| match obj {
        Some(o) => pair(o, name, D),
        None => Ok(Point::zeros()),
    };
    let w = self::waypoints(waypoints)?;
    let t = vector(knot_times, "knot_times", D)?;
    let bc = BoundaryConditions {
        start_velocity: pair(start_velocity, "start_velocity", D)?,
        start_acceleration: optional(start_acceleration, "start_acceleration")?,
        end_velocity: optional(end_velocity, "end_velocity")?,
        end_acceleration: optional(end_acceleration, "end_acceleration")?,
    };
    let inner = py
        .detach(|| core::min_jerk_with(&w, &t, &bc, solver))
        .py()?;
    Ok(PyTrajectory { inner })
}

/// Natural cubic spline through the waypoints at the given knot times, each axis separately.
///
/// The paper's baseline in Figure 5 (zero second derivative at both ends).
///
/// Parameters
/// ----------
/// waypoints : array_like, shape (n, 2)
///     Waypoints, m.
/// knot_times : array_like, shape (n,)
///     Time at each waypoint, s, strictly increasing.
///
/// Returns
/// -------
/// Trajectory
#[pyfunction]
fn cubic_spline(
    waypoints: &Bound<'_, PyAny>,
    knot_times: &Bound<'_, PyAny>,
) -> PyResult<PyTrajectory> {
    let w = self::waypoints(waypoints)?;
    let t = vector(knot_times, "knot_times", D)?;
    Ok(PyTrajectory {
        inner: core::cubic_spline(&w, &t).py()?,
    })
}

/// Plans a stop along the waypoints from the given speed.
///
/// The knot times come from the braking profile: "constant" is eq. (11) with eq. (14);
/// "friction_aware" splits the braking at the constant plan's peak lateral demand so that the
/// acceleration magnitude is balanced across both phases (section 4.2). The friction-aware plan
/// never has a higher peak acceleration than the constant one: where the split does not help,
/// a searched transition speed is used ("refined") or the constant plan is kept
/// ("constant_fallback"); `plan.friction_aware.outcome` says which.
///
/// A path too short for the speed is planned and flagged (`plan.exceeds_friction`), not
/// rejected: an e-stop must always have a plan.
///
/// Parameters
/// ----------
/// waypoints : array_like, shape (n, 2)
///     The safe path, m; the vehicle starts at the first waypoint and stops at the last.
///     Consecutive duplicates (closer than 1 mm) are rejected.
/// speed : float
///     Speed at the trigger, m/s, in (0, 100].
/// heading : float, optional
///     Heading at the trigger, rad; default: direction of the first segment.
/// acceleration : float, default 0
///     Longitudinal acceleration at the trigger, m/s².
/// profile : {"constant", "friction_aware"}
/// mu : float or (float, float), optional
///     Road friction coefficient, in (0, 2] (default ``estop.DEFAULTS["mu"]``, 1), or the
///     interval ``(mu_min, mu)`` the road's friction is known to lie in: the plan is judged at
///     ``mu_min`` (``plan.verdict_statement`` says "at μ_min"), so that a feasible one holds
///     on every road of the interval; its shape is the nominal road's (each profile asks the
///     least it can of the circles, which scale as 1/μ); ``plan.worse_axle_at_nominal`` is its
///     demand at ``mu``.
/// vehicle : Vehicle, optional
///     Default: ``Vehicle.mkz()``.
/// solver : {"banded", "clarabel"}
///     Solver of eq. (13).
///
/// Returns
/// -------
/// Plan
///
/// Raises
/// ------
/// PlanningError
///     On bad input; the message names the argument.
/// SolverError
///     If the QP solver does not reach a verified solution.
#[pyfunction]
#[pyo3(signature = (
    waypoints, speed, *, heading = None, acceleration = 0.0, profile = "constant", mu = None,
    vehicle = None, solver = "banded", margin = 0.9,
))]
#[allow(clippy::too_many_arguments)]
fn plan_stop(
    py: Python<'_>,
    waypoints: &Bound<'_, PyAny>,
    speed: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = crate::arguments::heading)] heading: Option<f64>,
    #[pyo3(from_py_with = crate::arguments::acceleration)] acceleration: f64,
    #[pyo3(from_py_with = crate::arguments::profile)] profile: &str,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    #[pyo3(from_py_with = crate::arguments::vehicle)] vehicle: Option<PyVehicle>,
    #[pyo3(from_py_with = crate::arguments::solver)] solver: &str,
    #[pyo3(from_py_with = crate::arguments::margin)] margin: f64,
) -> PyResult<PyPlan> {
    let speed = crate::convert::real(speed, "speed")?;
    let w = self::waypoints(waypoints)?;
    let mu = mu.unwrap_or(crate::arguments::Mu::ROAD);
    let options = StopOptions {
        heading,
        start_acceleration: acceleration,
        profile: profile.parse::<Profile>().py()?,
        mu: mu.minimum,
        mu_nominal: mu.nominal,
        vehicle: or_mkz(vehicle.as_ref()),
        solver: solver.parse::<Solver>().py()?,
        margin,
        ..StopOptions::default()
    };
    let inner = py.detach(|| core::plan_stop(&w, speed, &options)).py()?;
    Ok(PyPlan {
        inner,
        vehicle: options.vehicle,
    })
}

/// The lowest peak utilisation any speed profile reaches while stopping by the end of the
/// path through `waypoints` from `speed`: (worse axle loaded, point mass ‖a‖/μg), by bisection
/// on a forward max-braking pass (independent of the optimal profile). Infinite when the
/// brakes cannot stop the vehicle within the path.
///
/// Raises
/// ------
/// PlanningError
///     On bad input; the message names the argument.
#[pyfunction]
#[pyo3(signature = (waypoints, speed, *, mu = None, vehicle = None))]
fn utilization_bound(
    py: Python<'_>,
    waypoints: &Bound<'_, PyAny>,
    speed: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    vehicle: Option<PyVehicle>,
) -> PyResult<(f64, f64)> {
    let speed = crate::convert::real(speed, "speed")?;
    let w = self::waypoints(waypoints)?;
    let vehicle = or_mkz(vehicle.as_ref());
    let b = py
        .detach(|| {
            let mu = mu.unwrap_or(crate::arguments::Mu::ROAD).minimum;
            core::utilization_bound(&w, speed, mu, &vehicle)
        })
        .py()?;
    Ok((b.axle, b.point_mass))
}

/// The highest entry speed, m/s, from which a stop along `waypoints` keeps the worse axle
/// inside its circle: of any profile (`profile=None`, the bound) or of `profile`'s plan.
///
/// Raises
/// ------
/// PlanningError
///     On bad input; the message names the argument.
#[pyfunction]
#[pyo3(signature = (waypoints, *, mu = None, vehicle = None, profile = None))]
fn max_entry_speed(
    py: Python<'_>,
    waypoints: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = crate::arguments::optional_mu)] mu: Option<crate::arguments::Mu>,
    vehicle: Option<PyVehicle>,
    profile: Option<&str>,
) -> PyResult<f64> {
    let w = self::waypoints(waypoints)?;
    let vehicle = or_mkz(vehicle.as_ref());
    let profile = profile.map(|p| p.parse::<Profile>()).transpose().py()?;
    let mu = mu.unwrap_or(crate::arguments::Mu::ROAD).minimum;
    py.detach(|| core::max_entry_speed(&w, mu, &vehicle, profile))
        .py()
}

/// Eq. (20) for one axle: √(fx² + fy²) / (μ fz).
#[pyfunction]
fn axle_utilization(fx: f64, fy: f64, fz: f64, mu: f64) -> PyResult<f64> {
    friction::axle_utilization_checked(fx, fy, fz, mu).py()
}

/// Front and rear utilisation of a planned acceleration with static loads.
#[pyfunction]
#[pyo3(signature = (vehicle, longitudinal, lateral, mu = 1.0))]
fn static_axle_utilization(
    vehicle: PyVehicle,
    longitudinal: f64,
    lateral: f64,
    mu: f64,
) -> PyResult<(f64, f64)> {
    let u = friction::static_axle_utilization_checked(&vehicle.inner, longitudinal, lateral, mu)
        .py()?;
    Ok((u.front, u.rear))
}

/// Front and rear utilisation of a planned acceleration with the longitudinal load transfer.
#[pyfunction]
#[pyo3(signature = (vehicle, longitudinal, lateral, mu = 1.0))]
fn loaded_axle_utilization(
    vehicle: PyVehicle,
    longitudinal: f64,
    lateral: f64,
    mu: f64,
) -> PyResult<(f64, f64)> {
    let u = friction::loaded_axle_utilization_checked(&vehicle.inner, longitudinal, lateral, mu)
        .py()?;
    Ok((u.front, u.rear))
}

/// A piecewise-polynomial 2-D trajectory (piecewise quintic for min-jerk, cubic for the spline).
#[pyclass(module = "estop._core", name = "Trajectory", frozen)]
pub struct PyTrajectory {
    pub inner: Trajectory,
}

/// Samples of a trajectory at given times: arrays of shape (len(t), 2) in the world frame.
#[pyclass(module = "estop._core", name = "TrajectorySample", frozen, get_all)]
pub struct PySample {
    /// Times, s.
    t: Py<PyArray1<f64>>,
    /// Positions, m.
    position: Py<PyArray2<f64>>,
    /// Velocities, m/s.
    velocity: Py<PyArray2<f64>>,
    /// Accelerations, m/s².
    acceleration: Py<PyArray2<f64>>,
    /// Jerks, m/s³.
    jerk: Py<PyArray2<f64>>,
}

impl PyTrajectory {
    fn map_times<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        f: impl Fn(&core::TrajectoryState) -> f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let times = checked_times(t)?;
        let values: Vec<f64> = times.iter().map(|&ti| f(&self.inner.state(ti))).collect();
        Ok(to_array1(py, &values))
    }
}

fn checked_times(t: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let times = vector(t, "t", D)?;
    if let Some(bad) = times.iter().find(|x| !x.is_finite()) {
        return Err(crate::errors::invalid(
            D,
            "t",
            format!("times must be finite, got {bad}"),
        ));
    }
    Ok(times)
}

#[pymethods]
impl PyTrajectory {
    /// Knot times (one per waypoint), s.
    #[getter]
    fn knot_times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, self.inner.knot_times())
    }

    /// Duration from the first to the last knot, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }

    /// Time of the first knot, s.
    #[getter]
    fn start_time(&self) -> f64 {
        self.inner.start_time()
    }

    /// Time of the last knot, s.
    #[getter]
    fn end_time(&self) -> f64 {
        self.inner.end_time()
    }

    /// Sum over both axes of ∫ jerk² dt (exact).
    #[getter]
    fn jerk_cost(&self) -> f64 {
        self.inner.jerk_cost()
    }

    /// Total arc length, m.
    #[getter]
    fn length(&self) -> f64 {
        self.inner.length()
    }

    /// Coefficients, shape (segments, 2, 6): axis x/y, ascending powers of local time.
    #[getter]
    fn coefficients<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let segments = self.inner.segments();
        let flat: Vec<f64> = segments
            .iter()
            .flat_map(|s| s.x.iter().chain(s.y.iter()).copied())
            .collect();
        PyArray1::from_vec(py, flat).reshape([segments.len(), 2, 6])
    }

    /// Position, velocity, acceleration and jerk at times `t` (clamped to the span).
    fn sample(&self, py: Python<'_>, t: &Bound<'_, PyAny>) -> PyResult<PySample> {
        let times = checked_times(t)?;
        let states: Vec<core::TrajectoryState> =
            times.iter().map(|&ti| self.inner.state(ti)).collect();
        let column = |f: fn(&core::TrajectoryState) -> Point| -> Py<PyArray2<f64>> {
            let pts: Vec<Point> = states.iter().map(f).collect();
            to_array2(py, &pts).unbind()
        };
        Ok(PySample {
            t: to_array1(py, &times).unbind(),
            position: column(|s| s.position),
            velocity: column(|s| s.velocity),
            acceleration: column(|s| s.acceleration),
            jerk: column(|s| s.jerk),
        })
    }

    /// Signed lateral (normal) acceleration at `t`, positive to the left, m/s².
    fn lateral_acceleration<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.map_times(py, t, core::TrajectoryState::lateral_acceleration)
    }

    /// Tangential acceleration at `t` (negative when braking), m/s².
    fn tangential_acceleration<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.map_times(py, t, core::TrajectoryState::tangential_acceleration)
    }

    /// Signed curvature at `t`, 1/m.
    fn curvature<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.map_times(py, t, core::TrajectoryState::curvature)
    }

    /// Speed at `t`, m/s.
    fn speed<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.map_times(py, t, core::TrajectoryState::speed)
    }

    /// Arc length from the start to `t`, m.
    fn arc_length<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let times = checked_times(t)?;
        let values: Vec<f64> = times.iter().map(|&ti| self.inner.arc_length(ti)).collect();
        Ok(to_array1(py, &values))
    }

    fn __repr__(&self) -> String {
        format!(
            "Trajectory(segments={}, duration={:.3} s, length={:.3} m)",
            self.inner.segments().len(),
            self.inner.duration(),
            self.inner.length()
        )
    }
}

/// Details of a friction-aware plan (section 4.2).
#[pyclass(module = "estop._core", name = "FrictionAwareDetails", frozen, get_all)]
pub struct PyFrictionAware {
    /// "split", "refined" or "constant_fallback".
    outcome: &'static str,
    /// Why the constant plan was kept (None unless the outcome is "constant_fallback").
    reason: Option<&'static str>,
    /// Time of the constant plan's peak lateral acceleration, s.
    critical_time: f64,
    /// Position of that peak, m.
    critical_point: (f64, f64),
    /// Distance along the waypoints to the split, m.
    critical_distance: f64,
    /// Curvature at the critical point, 1/m.
    critical_curvature: f64,
    /// Speed at the split, m/s.
    transition_speed: f64,
    /// First-phase acceleration, m/s².
    first_acceleration: f64,
    /// Second-phase acceleration, m/s².
    second_acceleration: f64,
    /// Peak |a| of the constant plan, m/s².
    constant_peak_acceleration: f64,
    /// Peak |a| of the paper's balanced split, m/s².
    balanced_peak_acceleration: Option<f64>,
}

impl From<&FrictionAwareDetails> for PyFrictionAware {
    fn from(d: &FrictionAwareDetails) -> Self {
        let reason = match d.outcome {
            core::FrictionAwareOutcome::ConstantFallback(r) => Some(r.describe()),
            _ => None,
        };
        PyFrictionAware {
            outcome: d.outcome.name(),
            reason,
            critical_time: d.critical_time,
            critical_point: (d.critical_point.x, d.critical_point.y),
            critical_distance: d.critical_distance,
            critical_curvature: d.critical_curvature,
            transition_speed: d.transition_speed,
            first_acceleration: d.first_acceleration,
            second_acceleration: d.second_acceleration,
            constant_peak_acceleration: d.constant_peak_acceleration,
            balanced_peak_acceleration: d.balanced_peak_acceleration,
        }
    }
}

#[pymethods]
impl PyFrictionAware {
    fn __repr__(&self) -> String {
        format!(
            "FrictionAwareDetails(outcome={:?}, transition_speed={:.3}, first_acceleration={:.3}, second_acceleration={:.3})",
            self.outcome, self.transition_speed, self.first_acceleration, self.second_acceleration
        )
    }
}

/// A planned stop: the trajectory, its braking profile and its friction demands.
#[pyclass(module = "estop._core", name = "Plan", frozen)]
pub struct PyPlan {
    pub inner: StopPlan,
    pub vehicle: estop_core::Vehicle,
}

#[pymethods]
impl PyPlan {
    /// The stopping trajectory (t = 0 at the trigger).
    #[getter]
    fn trajectory(&self) -> PyTrajectory {
        PyTrajectory {
            inner: self.inner.trajectory.clone(),
        }
    }
    /// "constant" or "friction_aware".
    #[getter]
    fn profile(&self) -> &'static str {
        self.inner.profile.name()
    }
    /// Speed at the trigger, m/s.
    #[getter]
    fn speed(&self) -> f64 {
        self.inner.speed
    }
    /// Heading at the trigger, rad.
    #[getter]
    fn heading(&self) -> f64 {
        self.inner.heading
    }
    /// Knot times, s.
    #[getter]
    fn knot_times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, self.inner.trajectory.knot_times())
    }
    /// Eq. (11) acceleration of the constant plan, m/s².
    #[getter]
    fn constant_acceleration(&self) -> f64 {
        self.inner.constant_acceleration
    }
    /// Braking phases as (end distance m, acceleration m/s²).
    #[getter]
    fn phases(&self) -> Vec<(f64, f64)> {
        self.inner
            .speed_profile
            .phases()
            .iter()
            .map(|p| (p.end_distance, p.acceleration))
            .collect()
    }
    /// Friction coefficient the plan was made and checked at (the interval's minimum when
    /// ``mu=(mu_min, mu)`` was given).
    #[getter]
    fn mu(&self) -> f64 {
        self.inner.friction.mu
    }
    /// The friction interval (mu_min, mu) the plan holds over; (mu, mu) for a single μ.
    #[getter]
    fn mu_interval(&self) -> (f64, f64) {
        let i = self.inner.friction_interval;
        (i.minimum(), i.nominal())
    }
    /// The worse axle's peak utilisation on the road of the interval's nominal μ.
    #[getter]
    fn worse_axle_at_nominal(&self) -> f64 {
        self.inner
            .friction_interval
            .at_nominal(self.inner.friction.worse_axle_loaded())
    }
    /// The lowest road μ at which the worse axle stays within the verdict's margin.
    #[getter]
    fn feasible_down_to(&self) -> f64 {
        self.inner.feasible_down_to()
    }
    /// The verdict in words: its name, the μ it is judged at ("at μ_min" for an interval),
    /// the worse axle's demand and, when not feasible, the lowest μ that would carry it.
    #[getter]
    fn verdict_statement(&self) -> String {
        self.inner.verdict_statement()
    }
    /// Peak |a(t)| / (μ g), eq. (20) for the whole vehicle.
    #[getter]
    fn peak_friction_utilization(&self) -> f64 {
        self.inner.friction.peak_utilization
    }
    /// Peak |a(t)|, m/s².
    #[getter]
    fn peak_acceleration(&self) -> f64 {
        self.inner.friction.peak_acceleration
    }
    /// Peak |lateral acceleration|, m/s².
    #[getter]
    fn peak_lateral_acceleration(&self) -> f64 {
        self.inner.friction.peak_lateral_acceleration
    }
    /// Peak |tangential acceleration|, m/s².
    #[getter]
    fn peak_longitudinal_acceleration(&self) -> f64 {
        self.inner.friction.peak_longitudinal_acceleration
    }
    /// Peak front-axle utilisation with static loads.
    #[getter]
    fn peak_front_utilization(&self) -> f64 {
        self.inner.friction.peak_axle.front
    }
    /// Peak rear-axle utilisation with static loads.
    #[getter]
    fn peak_rear_utilization(&self) -> f64 {
        self.inner.friction.peak_axle.rear
    }
    /// True if the plan asks for more than μ g somewhere.
    #[getter]
    fn exceeds_friction(&self) -> bool {
        self.inner.exceeds_friction()
    }
    /// True if a braking phase needs more deceleration than the vehicle's brakes can give
    /// (`Vehicle.max_deceleration`).
    #[getter]
    fn exceeds_brake_limit(&self) -> bool {
        self.inner.exceeds_brake_limit(&self.vehicle)
    }
    /// Peak front-axle utilisation with the longitudinal load transfer.
    #[getter]
    fn peak_loaded_front_utilization(&self) -> f64 {
        self.inner.friction.peak_axle_loaded.front
    }
    /// Peak rear-axle utilisation with the longitudinal load transfer.
    #[getter]
    fn peak_loaded_rear_utilization(&self) -> f64 {
        self.inner.friction.peak_axle_loaded.rear
    }
    /// Peak utilisation of the worse axle with the longitudinal load transfer.
    #[getter]
    fn peak_worse_axle_utilization(&self) -> f64 {
        self.inner.friction.worse_axle_loaded()
    }
    /// Peak road-wheel steering angle the plan demands, rad.
    #[getter]
    fn peak_steering_angle(&self) -> f64 {
        self.inner.steering.peak_angle
    }
    /// Peak road-wheel steering rate the plan demands, rad/s.
    #[getter]
    fn peak_steering_rate(&self) -> f64 {
        self.inner.steering.peak_rate
    }
    /// "feasible" (worse axle within the margin), "marginal" (within its circle) or
    /// "infeasible" (beyond it, or beyond the steering limits).
    #[getter]
    fn verdict(&self) -> &'static str {
        self.inner.verdict.name()
    }
    /// Friction-aware details (None for the constant profile).
    #[getter]
    fn friction_aware(&self) -> Option<PyFrictionAware> {
        self.inner
            .friction_aware
            .as_ref()
            .map(PyFrictionAware::from)
    }

    /// |a(t)| / (μ g) at times `t`: eq. (20) for the whole vehicle, whose peak is
    /// `peak_friction_utilization`.
    fn friction_utilization<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mu = self.inner.friction.mu;
        let utilization: Vec<f64> = checked_times(t)?
            .iter()
            .map(|&ti| {
                let s = self.inner.trajectory.state(ti);
                friction::vehicle_utilization(s.acceleration_magnitude(), mu)
            })
            .collect();
        Ok(to_array1(py, &utilization))
    }

    /// Per-axle utilisation (front, rear) at times `t`, with static loads or, with
    /// `load_transfer=True`, with the longitudinal load transfer.
    #[pyo3(signature = (t, *, load_transfer = false))]
    fn axle_utilization<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        load_transfer: bool,
    ) -> PyResult<ArrayPair<'py>> {
        let times = checked_times(t)?;
        let (front, rear): (Vec<f64>, Vec<f64>) = times
            .iter()
            .map(|&ti| {
                let s = self.inner.trajectory.state(ti);
                let axle = if load_transfer {
                    friction::loaded_axle_utilization
                } else {
                    friction::static_axle_utilization
                };
                let u = axle(
                    &self.vehicle,
                    s.tangential_acceleration(),
                    s.lateral_acceleration(),
                    self.inner.friction.mu,
                );
                (u.front, u.rear)
            })
            .unzip();
        Ok((to_array1(py, &front), to_array1(py, &rear)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Plan(profile={:?}, speed={}, duration={:.3} s, peak_acceleration={:.3} m/s², peak_friction_utilization={:.3})",
            self.inner.profile.name(),
            self.inner.speed,
            self.inner.trajectory.duration(),
            self.inner.friction.peak_acceleration,
            self.inner.friction.peak_utilization
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTrajectory>()?;
    m.add_class::<PySample>()?;
    m.add_class::<PyPlan>()?;
    m.add_class::<PyFrictionAware>()?;
    m.add_function(wrap_pyfunction!(constant_acceleration, m)?)?;
    m.add_function(wrap_pyfunction!(arrival_times, m)?)?;
    m.add_function(wrap_pyfunction!(min_jerk, m)?)?;
    m.add_function(wrap_pyfunction!(cubic_spline, m)?)?;
    m.add_function(wrap_pyfunction!(plan_stop, m)?)?;
    m.add_function(wrap_pyfunction!(utilization_bound, m)?)?;
    m.add_function(wrap_pyfunction!(max_entry_speed, m)?)?;
    m.add_function(wrap_pyfunction!(axle_utilization, m)?)?;
    m.add_function(wrap_pyfunction!(static_axle_utilization, m)?)?;
    m.add_function(wrap_pyfunction!(loaded_axle_utilization, m)?)?;
    Ok(())
}
