//! The simulated vehicle and its sensors: `estop.Plant`, `estop.Sensors` and the Table 3 draws
//! of `estop.sample_plant_parameters`. Every default is the core's (`PlantParameters::default`,
//! `ActuatorSettings::IDEAL`, `Integration::default`, `SensorNoise::default`).

use estop_core::Domain;
use estop_core::planning::Point;
use estop_core::sim::schema::PLANT_COLUMNS;
use estop_core::sim::{
    ActuatorSettings, AxleForces, Integration, Plant, PlantInput, PlantParameters, PlantState,
    SensorNoise, Sensors, Stream, Table3, TireForces, TireModel, trial_rng,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{pair, to_array1, vector};
use crate::errors::{IntoPyResult, invalid};
use crate::vehicle::{PyVehicle, or_mkz};

const D: Domain = Domain::Simulation;

/// Largest number of Monte Carlo draws returned at once.
const MAX_SAMPLES: i128 = 10_000_000;

/// The plant's state after a step.
#[pyclass(module = "estop._core", name = "PlantState", frozen, get_all)]
pub struct PyPlantState {
    /// Simulation time, s.
    time: f64,
    /// Position (x, y) of the centre of gravity, m.
    position: (f64, f64),
    /// Heading, rad, counter-clockwise from +x (continuous, not wrapped).
    heading: f64,
    /// Longitudinal body velocity, m/s.
    vx: f64,
    /// Lateral body velocity, m/s.
    vy: f64,
    /// Yaw rate, rad/s.
    yaw_rate: f64,
    /// Actual road-wheel angle, rad.
    steering_angle: f64,
    /// Actual road-wheel angle rate, rad/s.
    steering_rate: f64,
    /// Actual wheel torque, N·m.
    wheel_torque: f64,
    /// True once the vehicle is at rest.
    stopped: bool,
}

impl From<&PlantState> for PyPlantState {
    fn from(s: &PlantState) -> Self {
        PyPlantState {
            time: s.time,
            position: (s.position.x, s.position.y),
            heading: s.heading,
            vx: s.vx,
            vy: s.vy,
            yaw_rate: s.yaw_rate,
            steering_angle: s.steering_angle,
            steering_rate: s.steering_rate,
            wheel_torque: s.wheel_torque,
            stopped: s.stopped,
        }
    }
}

#[pymethods]
impl PyPlantState {
    fn __repr__(&self) -> String {
        format!(
            "PlantState(time={}, position=({}, {}), heading={}, vx={}, vy={}, yaw_rate={}, \
             steering_angle={}, wheel_torque={}, stopped={})",
            self.time,
            self.position.0,
            self.position.1,
            self.heading,
            self.vx,
            self.vy,
            self.yaw_rate,
            self.steering_angle,
            self.wheel_torque,
            if self.stopped { "True" } else { "False" },
        )
    }
}

/// Forces on one axle (body frame, N) and its friction-circle utilisation (eq. 20).
#[pyclass(module = "estop._core", name = "AxleForces", frozen, get_all)]
pub struct PyAxleForces {
    /// Longitudinal force, N (negative when braking).
    fx: f64,
    /// Lateral force, N (positive left).
    fy: f64,
    /// Normal load, N.
    fz: f64,
    /// Slip angle of eq. (1-2), rad (0 in the kinematic regime).
    slip_angle: f64,
    /// sqrt(fx² + fy²) / (mu fz).
    utilization: f64,
}

impl From<&AxleForces> for PyAxleForces {
    fn from(a: &AxleForces) -> Self {
        PyAxleForces {
            fx: a.fx,
            fy: a.fy,
            fz: a.fz,
            slip_angle: a.slip_angle,
            utilization: a.utilization,
        }
    }
}

#[pymethods]
impl PyAxleForces {
    fn __repr__(&self) -> String {
        format!(
            "AxleForces(fx={}, fy={}, fz={}, slip_angle={}, utilization={})",
            self.fx, self.fy, self.fz, self.slip_angle, self.utilization
        )
    }
}

/// Forces on the front and rear axles.
#[pyclass(module = "estop._core", name = "TireForces", frozen, get_all)]
pub struct PyTireForces {
    /// Front axle.
    front: Py<PyAxleForces>,
    /// Rear axle.
    rear: Py<PyAxleForces>,
}

fn tire_forces(py: Python<'_>, f: &TireForces) -> PyResult<PyTireForces> {
    Ok(PyTireForces {
        front: Py::new(py, PyAxleForces::from(&f.front))?,
        rear: Py::new(py, PyAxleForces::from(&f.rear))?,
    })
}

/// The simulated vehicle: dynamic bicycle model (eq. 1-4) with tangent-frame mechanization,
/// brakes with an efficiency factor, longitudinal load transfer, linear or Fiala tyres,
/// delayed rate-limited first-order actuators, and a kinematic model near standstill.
#[pyclass(module = "estop._core", name = "Plant")]
pub struct PyPlant {
    inner: Plant,
}

#[pymethods]
impl PyPlant {
    #[new]
    #[pyo3(signature = (
        vehicle = None, *, speed = 0.0, position = None, heading = 0.0, lateral_velocity = 0.0,
        yaw_rate = 0.0, mu = None, brake_efficiency = None, tire = None,
        steering_time_constant = None, steering_rate_limit = None, steering_delay = None,
        torque_time_constant = None, torque_rate_limit = None, torque_delay = None,
        max_substep = None, kinematic_speed = None, dynamic_speed = None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        vehicle: Option<PyVehicle>,
        speed: f64,
        position: Option<&Bound<'_, PyAny>>,
        heading: f64,
        lateral_velocity: f64,
        yaw_rate: f64,
        mu: Option<f64>,
        brake_efficiency: Option<f64>,
        tire: Option<&str>,
        steering_time_constant: Option<f64>,
        steering_rate_limit: Option<f64>,
        steering_delay: Option<f64>,
        torque_time_constant: Option<f64>,
        torque_rate_limit: Option<f64>,
        torque_delay: Option<f64>,
        max_substep: Option<f64>,
        kinematic_speed: Option<f64>,
        dynamic_speed: Option<f64>,
    ) -> PyResult<Self> {
        let vehicle = or_mkz(vehicle.as_ref());
        let defaults = PlantParameters::nominal(vehicle);
        let ideal = ActuatorSettings::IDEAL;
        let integration = Integration::default();
        let params = PlantParameters {
            vehicle: estop_core::Vehicle {
                brake_efficiency: brake_efficiency.unwrap_or(vehicle.brake_efficiency),
                ..vehicle
            },
            mu: mu.unwrap_or(defaults.mu),
            tire: tire_model(tire)?,
            steering: ActuatorSettings {
                time_constant: steering_time_constant.unwrap_or(ideal.time_constant),
                rate_limit: steering_rate_limit.unwrap_or(ideal.rate_limit),
                delay: steering_delay.unwrap_or(ideal.delay),
            },
            torque: ActuatorSettings {
                time_constant: torque_time_constant.unwrap_or(ideal.time_constant),
                rate_limit: torque_rate_limit.unwrap_or(ideal.rate_limit),
                delay: torque_delay.unwrap_or(ideal.delay),
            },
            integration: Integration {
                max_substep: max_substep.unwrap_or(integration.max_substep),
                kinematic_speed: kinematic_speed.unwrap_or(integration.kinematic_speed),
                dynamic_speed: dynamic_speed.unwrap_or(integration.dynamic_speed),
                ..integration
            },
        };
        let position = match position {
            Some(p) => pair(p, "position", D)?,
            None => Point::zeros(),
        };
        let initial = PlantState {
            vy: lateral_velocity,
            yaw_rate,
            ..PlantState::moving(position, heading, speed)
        };
        Ok(PyPlant {
            inner: Plant::new(params, &initial).py()?,
        })
    }

    /// Advances the plant by `dt` seconds with the commanded road-wheel angle `steering` (rad)
    /// and total wheel torque `wheel_torque` (N·m, negative when braking); returns the new state.
    fn step(&mut self, dt: f64, steering: f64, wheel_torque: f64) -> PyResult<PyPlantState> {
        let input = PlantInput {
            steering_angle: steering,
            wheel_torque,
        };
        Ok(PyPlantState::from(self.inner.step(dt, &input).py()?))
    }

    /// Steps through the commands `steering[k]`, `wheel_torque[k]` (equal lengths) with step
    /// `dt` and returns a dict of arrays, one row per step (the state after it and the tyre
    /// forces there), keyed by `PLANT_COLUMNS`. Releases the GIL.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        dt: f64,
        steering: &Bound<'py, PyAny>,
        wheel_torque: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let steering = vector(steering, "steering", D)?;
        let torque = vector(wheel_torque, "wheel_torque", D)?;
        if steering.len() != torque.len() {
            return Err(invalid(
                D,
                "wheel_torque",
                format!(
                    "must have the length of `steering` ({}), got {}",
                    steering.len(),
                    torque.len()
                ),
            ));
        }
        let plant = &mut self.inner;
        let columns = py.detach(|| -> estop_core::Result<Vec<Vec<f64>>> {
            let mut columns = vec![Vec::with_capacity(steering.len()); PLANT_COLUMNS.len()];
            for (&s, &q) in steering.iter().zip(&torque) {
                let input = PlantInput {
                    steering_angle: s,
                    wheel_torque: q,
                };
                let state = *plant.step(dt, &input)?;
                let forces = plant.forces();
                for (column, spec) in columns.iter_mut().zip(PLANT_COLUMNS) {
                    column.push((spec.read)(&state, &forces));
                }
            }
            Ok(columns)
        });
        let columns = columns.py()?;
        let out = PyDict::new(py);
        for (spec, column) in PLANT_COLUMNS.iter().zip(&columns) {
            out.set_item(spec.name, to_array1(py, column))?;
        }
        Ok(out)
    }

    /// The current state.
    #[getter]
    fn state(&self) -> PyPlantState {
        PyPlantState::from(self.inner.state())
    }

    /// Tyre forces and utilisation at the current state.
    #[getter]
    fn forces(&self, py: Python<'_>) -> PyResult<PyTireForces> {
        tire_forces(py, &self.inner.forces())
    }

    /// The specific force an accelerometer at the CG reads: (a_x, a_y), m/s², body axes.
    #[getter]
    fn specific_force(&self) -> (f64, f64) {
        self.inner.specific_force()
    }

    /// True once the vehicle is at rest.
    #[getter]
    fn stopped(&self) -> bool {
        self.inner.is_stopped()
    }

    /// When the vehicle came to rest, s (None while moving).
    #[getter]
    fn stop_time(&self) -> Option<f64> {
        self.inner.stop_time()
    }

    /// The true vehicle.
    #[getter]
    fn vehicle(&self) -> PyVehicle {
        PyVehicle {
            inner: self.inner.parameters().vehicle,
        }
    }

    /// Road friction coefficient.
    #[getter]
    fn mu(&self) -> f64 {
        self.inner.parameters().mu
    }

    /// Brake efficiency of the true vehicle.
    #[getter]
    fn brake_efficiency(&self) -> f64 {
        self.inner.parameters().vehicle.brake_efficiency
    }

    /// Tyre model name, "linear" or "fiala".
    #[getter]
    fn tire(&self) -> &'static str {
        self.inner.parameters().tire.name()
    }

    fn __repr__(&self) -> String {
        let p = self.inner.parameters();
        let actuator = |a: &ActuatorSettings| {
            format!(
                "(time_constant={}, rate_limit={}, delay={})",
                a.time_constant, a.rate_limit, a.delay
            )
        };
        format!(
            "Plant(tire={:?}, mu={}, brake_efficiency={}, steering={}, torque={}, time={}, \
             speed={})",
            p.tire.name(),
            p.mu,
            p.vehicle.brake_efficiency,
            actuator(&p.steering),
            actuator(&p.torque),
            self.inner.state().time,
            self.inner.state().vx
        )
    }
}

/// Seeded sensors with Gaussian noise. Defaults are the paper's (section 4.3,
/// `SensorNoise::default`): heading σ = 0.004 rad, yaw rate σ = 0.000192 rad/s, the rest exact;
/// the accelerometer (not in the paper) σ = 0.05 m/s².
#[pyclass(module = "estop._core", name = "Sensors")]
pub struct PySensors {
    inner: Sensors,
}

/// A tyre-model argument: None is the core's default (the paper's linear tyre).
pub fn tire_model(tire: Option<&str>) -> PyResult<TireModel> {
    tire.map_or(Ok(TireModel::default()), |t| t.parse::<TireModel>().py())
}

/// A non-negative integer argument that fits in u64, as a simulation error otherwise.
pub fn index(value: i128, argument: &'static str) -> PyResult<u64> {
    u64::try_from(value).map_err(|_| {
        invalid(
            D,
            argument,
            format!("must be an integer in [0, 2**64), got {value}"),
        )
    })
}

#[pymethods]
impl PySensors {
    #[new]
    #[pyo3(signature = (
        seed = 0, *, trial = 0, position_noise = None, heading_noise = None,
        yaw_rate_noise = None, speed_noise = None, steering_noise = None,
        acceleration_noise = None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = crate::convert::integer)] seed: i128,
        #[pyo3(from_py_with = crate::convert::integer)] trial: i128,
        position_noise: Option<f64>,
        heading_noise: Option<f64>,
        yaw_rate_noise: Option<f64>,
        speed_noise: Option<f64>,
        steering_noise: Option<f64>,
        acceleration_noise: Option<f64>,
    ) -> PyResult<Self> {
        let d = SensorNoise::default();
        let noise = SensorNoise {
            position: position_noise.unwrap_or(d.position),
            heading: heading_noise.unwrap_or(d.heading),
            yaw_rate: yaw_rate_noise.unwrap_or(d.yaw_rate),
            speed: speed_noise.unwrap_or(d.speed),
            steering_angle: steering_noise.unwrap_or(d.steering_angle),
            acceleration: acceleration_noise.unwrap_or(d.acceleration),
        };
        let inner = Sensors::seeded(noise, index(seed, "seed")?, index(trial, "trial")?).py()?;
        Ok(PySensors { inner })
    }

    /// Measures `plant`: a dict with `x`, `y` (m), `heading` (rad, wrapped to (-pi, pi]),
    /// `yaw_rate` (rad/s), `speed` (m/s, >= 0) and `steering_angle` (rad).
    fn measure<'py>(&mut self, py: Python<'py>, plant: &PyPlant) -> PyResult<Bound<'py, PyDict>> {
        let m = self.inner.measure(plant.inner.state());
        let out = PyDict::new(py);
        out.set_item("x", m.position.x)?;
        out.set_item("y", m.position.y)?;
        out.set_item("heading", m.heading)?;
        out.set_item("yaw_rate", m.yaw_rate)?;
        out.set_item("speed", m.speed)?;
        out.set_item("steering_angle", m.steering_angle)?;
        Ok(out)
    }

    /// The accelerometer's reading of `plant`: (a_x, a_y), m/s², body axes (the specific force
    /// plus its own noise stream, which leaves `measure` unchanged).
    fn measure_acceleration(&mut self, plant: &PyPlant) -> (f64, f64) {
        self.inner
            .measure_acceleration(plant.inner.specific_force())
    }
}

/// Draws `n` Monte Carlo plants from Table 3 (section 4.3): a dict of arrays `a`, `b`, `m`,
/// `iz`, `c_af`, `c_ar` (the `Vehicle` keywords) and `brake_efficiency` (0.85). Trial `i` uses
/// its own ChaCha8 stream of `seed`, so draws do not depend on `n`: the first k of n draws
/// are the k draws. The means are `vehicle`'s (MKZ by default).
#[pyfunction]
#[pyo3(signature = (n, seed = 0, *, vehicle = None))]
fn sample_plant_parameters<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = crate::convert::integer)] n: i128,
    #[pyo3(from_py_with = crate::convert::integer)] seed: i128,
    vehicle: Option<PyVehicle>,
) -> PyResult<Bound<'py, PyDict>> {
    if !(0..=MAX_SAMPLES).contains(&n) {
        return Err(invalid(
            D,
            "n",
            format!("must lie in [0, {MAX_SAMPLES}], got {n}"),
        ));
    }
    let seed = index(seed, "seed")?;
    let nominal = PlantParameters::nominal(or_mkz(vehicle.as_ref()));
    let table = Table3::around(&nominal.vehicle);
    let draws = py.detach(|| -> estop_core::Result<Vec<PlantParameters>> {
        (0..n as u64)
            .map(|i| table.sample(&nominal, &mut trial_rng(seed, i, Stream::Parameters)))
            .collect()
    });
    let draws = draws.py()?;
    let column = |f: fn(&PlantParameters) -> f64| -> Bound<'py, PyArray1<f64>> {
        let values: Vec<f64> = draws.iter().map(f).collect();
        to_array1(py, &values)
    };
    let out = PyDict::new(py);
    out.set_item("a", column(|p| p.vehicle.a))?;
    out.set_item("b", column(|p| p.vehicle.b))?;
    out.set_item("m", column(|p| p.vehicle.m))?;
    out.set_item("iz", column(|p| p.vehicle.iz))?;
    out.set_item("c_af", column(|p| p.vehicle.c_af))?;
    out.set_item("c_ar", column(|p| p.vehicle.c_ar))?;
    out.set_item("brake_efficiency", column(|p| p.vehicle.brake_efficiency))?;
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlant>()?;
    m.add_class::<PyPlantState>()?;
    m.add_class::<PyAxleForces>()?;
    m.add_class::<PyTireForces>()?;
    m.add_class::<PySensors>()?;
    m.add_function(wrap_pyfunction!(sample_plant_parameters, m)?)?;
    Ok(())
}
