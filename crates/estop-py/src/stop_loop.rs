//! The `loop=` arguments of `run_closed_loop`, `run_monte_carlo` and `run_trial`: which loop
//! runs the stop — the core loop (estop-core's `ClosedLoop`) or the gateway loop (the gateway's
//! own supervisor, configured by a gateway TOML, driving the plant through both buses:
//! `estop_gateway_loop::GatewayLoop`) — and the gateway loop's configuration and fault.
//!
//! With the gateway loop the configuration gives the controller's vehicle, the plan's
//! profile and μ and the tracking law; `vehicle=`, `profile=`, `mu=` and `law=` given
//! explicitly override it (as a command line overrides a configuration file). The control
//! rate is the configuration's (`[timing] control_rate_hz`): `control_rate=` is an error there.

use estop_core::Domain;
use estop_core::planning::{Profile, Waypoints};
use estop_core::sim::{ClosedLoop, LoopSettings, StopLoop};
use estop_gateway_loop::{Fault, GatewayLoop, GatewayLoopSettings, GatewayRun};
use estop_supervisor::config::{Config, ConfigError};
use estop_supervisor::supervisor::Settings;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::closed_loop::plan_closed_loop;
use crate::errors::{IntoPyResult, invalid};
use crate::planning::waypoints;

const D: Domain = Domain::Simulation;

/// The names `loop=` accepts, the default first.
pub const LOOPS: [&str; 2] = ["core", "gateway"];

/// What the `loop=`, `gateway_config=`, `fault=` and `fault_duration=` arguments say.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoopArgs<'a> {
    /// "core" or "gateway" (None: "core").
    pub kind: Option<&'a str>,
    /// The gateway's TOML text (None: the shipped defaults).
    pub gateway_config: Option<&'a str>,
    /// Where the text came from, for messages.
    pub gateway_config_file: Option<&'a str>,
    /// The fault's name (None: silence).
    pub fault: Option<&'a str>,
    /// The fault's lead, s.
    pub fault_duration: Option<f64>,
}

/// The loop that runs the stop.
#[derive(Debug, Clone)]
pub enum Chosen {
    /// The core loop.
    Core(Box<ClosedLoop>),
    /// The gateway loop.
    Gateway(Box<GatewayLoop>),
}

impl Chosen {
    /// The nominal e-stop (the plan a report shows).
    pub fn nominal(&self) -> &ClosedLoop {
        match self {
            Chosen::Core(c) => c,
            Chosen::Gateway(g) => g.nominal(),
        }
    }

    /// "core" or "gateway".
    pub fn name(&self) -> &'static str {
        match self {
            Chosen::Core(_) => "core",
            Chosen::Gateway(_) => "gateway",
        }
    }

    /// The loop as a campaign runs it.
    pub fn into_stop_loop(self) -> std::sync::Arc<dyn StopLoop> {
        match self {
            Chosen::Core(c) => std::sync::Arc::new(*c),
            Chosen::Gateway(g) => std::sync::Arc::new(*g),
        }
    }
}

/// The supervisor's settings of a gateway TOML text (None: the shipped defaults); errors name
/// `gateway_config`, the file and the key or line.
pub fn gateway_settings(text: Option<&str>, file: Option<&str>) -> PyResult<Settings> {
    let Some(text) = text else {
        return Ok(Settings::default());
    };
    let file = file.unwrap_or("<gateway_config>");
    // The binary's own message: the file, the line and the key.
    let message = |e: ConfigError| match e {
        ConfigError::Invalid {
            source,
            line: Some(n),
        } => format!("{file}:{n}: {source}"),
        other => format!("{file}: {other}"),
    };
    Config::from_toml(text)
        .and_then(|c| c.settings().map_err(Into::into))
        .map_err(|e| invalid(D, "gateway_config", message(e)))
}

/// The loop of the arguments (see the module documentation). `default_profile` is the core
/// loop's profile when `profile` is None; `control_rate_given` says whether `control_rate=`
/// was passed.
#[allow(clippy::too_many_arguments)]
pub fn choose(
    py: Python<'_>,
    waypoints_arg: &Bound<'_, PyAny>,
    speed: f64,
    profile: Option<&str>,
    default_profile: Profile,
    mu: Option<crate::arguments::Mu>,
    vehicle: Option<estop_core::Vehicle>,
    law: Option<&str>,
    settings: LoopSettings,
    control_rate_given: bool,
    args: &LoopArgs<'_>,
) -> PyResult<Chosen> {
    match args.kind.unwrap_or("core") {
        "core" => {
            for (given, name) in [
                (args.gateway_config.is_some(), "gateway_config"),
                (args.fault.is_some(), "fault"),
                (args.fault_duration.is_some(), "fault_duration"),
            ] {
                if given {
                    return Err(invalid(
                        D,
                        name,
                        "only the gateway loop (loop=\"gateway\") takes it",
                    ));
                }
            }
            let v = vehicle.unwrap_or_else(estop_core::Vehicle::mkz);
            plan_closed_loop(
                py,
                waypoints_arg,
                speed,
                profile,
                default_profile,
                mu,
                v,
                law,
                settings,
            )
            .map(|c| Chosen::Core(Box::new(c)))
        }
        "gateway" => {
            if control_rate_given {
                return Err(invalid(
                    D,
                    "control_rate",
                    "the gateway loop runs at its configuration's [timing] control_rate_hz",
                ));
            }
            let mut s = gateway_settings(args.gateway_config, args.gateway_config_file)?;
            if let Some(p) = profile {
                s.plan_options.profile = p.parse::<Profile>().py()?;
            }
            if let Some(mu) = mu {
                s.plan_options.mu = mu.minimum;
                s.plan_options.mu_nominal = mu.nominal;
            }
            if let Some(law) = law {
                s.control.law = law.parse().py()?;
            }
            if let Some(v) = vehicle {
                s.vehicle = v;
                s.plan_options.vehicle = v;
            }
            let fault = match args.fault {
                Some(name) => Fault::from_name(name, args.fault_duration).py()?,
                None if args.fault_duration.is_some() => {
                    Fault::from_name("silence", args.fault_duration).py()?
                }
                None => Fault::Silence,
            };
            let run = GatewayLoopSettings {
                fault,
                ..GatewayLoopSettings::default()
            };
            let w: Waypoints = waypoints(waypoints_arg)?;
            py.detach(|| GatewayLoop::new(s, run, &w, speed, settings))
                .py()
                .map(|g| Chosen::Gateway(Box::new(g)))
        }
        other => Err(invalid(
            D,
            "loop",
            format!(
                "unknown loop {other:?}; expected {}",
                LOOPS.map(|l| format!("{l:?}")).join(" or ")
            ),
        )),
    }
}

/// What a gateway-loop run adds to a single run's dict: the cause, the plan source, when the
/// supervisor triggered, why the tracker handed over, the plans and replans, and the DBW
/// modules' rule breaches.
pub fn gateway_dict<'py>(py: Python<'py>, r: &GatewayRun) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("cause", r.cause.name())?;
    d.set_item("plan_source", r.source.name())?;
    d.set_item("trigger_time", r.trigger_time)?;
    d.set_item("tracker_fault", r.tracker_fault)?;
    d.set_item("plans_ready", r.plans_ready)?;
    d.set_item("replans_requested", r.replans_requested)?;
    d.set_item("deadline_misses", r.deadline_misses)?;
    d.set_item("dbw_faults", r.dbw_faults.total())?;
    d.set_item("state", format!("{:?}", r.state).to_lowercase())?;
    Ok(d)
}
