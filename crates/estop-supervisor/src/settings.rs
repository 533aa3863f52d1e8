//! The supervisor's settings, with MKZ defaults and validation.
//!
//! Plain data: the stop controllers (`crate::stop`) and the state machine read these types;
//! this module imports neither of them.

use std::time::Duration;

use estop_core::Vehicle;
use estop_core::control::{ControllerConfig, Law, LqrWeights, StraightStopSettings};
use estop_core::planning::friction::check_mu;
use estop_core::planning::{FrictionInterval, StopOptions};

use crate::codec::dbw_command::MAX_BRAKE_TORQUE;
use crate::rules::is_dbw_id;

/// Parameters of the fallback stop: estop-core's straight-stop settings (`[fallback]`).
pub type FallbackSettings = StraightStopSettings;

/// Largest steering-wheel angle the DBW accepts, rad (470°).
pub const MAX_STEERING_WHEEL_ANGLE: f64 = 470.0 * std::f64::consts::PI / 180.0;
/// The DBW modules' own command timeout.
pub const DBW_COMMAND_TIMEOUT: Duration = Duration::from_millis(100);

/// Everything the supervisor needs to know.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Silence of any of the autonomy's brake, throttle or steering commands longer than this
    /// triggers the stop (must stay inside the DBW's 100 ms).
    pub command_timeout: Duration,
    /// Period of the gateway's own DBW commands while it drives (10-20 ms: 50-100 Hz).
    pub command_period: Duration,
    /// Control-loop period (≤ 2 ms: ≥ 500 Hz).
    pub control_period: Duration,
    /// EstopStatus heartbeat period.
    pub status_period: Duration,
    /// Replanning period in PASSIVE (a new SafePath also replans at once).
    pub replan_period: Duration,
    /// A SafePath (counted from its pose) older than this is stale.
    pub path_max_age: Duration,
    /// A measurement source older than this is not used.
    pub measurement_max_age: Duration,
    /// Arm only when at least one of the autonomy's commands has EN set (the car is under
    /// autonomous control); disarm when all three have EN clear.
    pub arm_requires_enable: bool,
    /// The EstopReset token.
    pub reset_token: u32,
    /// Accept EstopReset from the autonomy bus.
    pub reset_from_autonomy: bool,
    /// Accept EstopReset from the vehicle bus.
    pub reset_from_vehicle: bool,
    /// Request Park once STOPPED.
    pub park_when_stopped: bool,
    /// Below this speed, m/s, the vehicle is at standstill.
    pub standstill_speed: f64,
    /// ACTIVE becomes STOPPED after this long at standstill.
    pub standstill_time: Duration,
    /// Brake torque held while STOPPED, N·m.
    pub hold_brake_torque: f64,
    /// Largest brake torque the gateway commands, N·m (≤ 3250).
    pub max_brake_torque: f64,
    /// Largest steering-wheel angle the gateway commands, rad (≤ 470°).
    pub max_steering_wheel_angle: f64,
    /// Largest steering-wheel rate between two of the gateway's commands, rad/s.
    pub max_steering_wheel_rate: f64,
    /// SVEL sent with the gateway's steering commands (raw; 0 = the module's maximum).
    pub steering_rate_limit: u8,
    /// The straight-ahead fallback stop.
    pub fallback: FallbackSettings,
    /// Vehicle parameters.
    pub vehicle: Vehicle,
    /// Options of the pre-planned stop.
    pub plan_options: StopOptions,
    /// The path-tracking controller.
    pub control: ControlSettings,
    /// Replanning after the trigger.
    pub replan: ReplanSettings,
    /// Standard IDs still forwarded from the autonomy while the gateway drives (never DBW or
    /// estop IDs).
    pub forward_when_active: Vec<u16>,
}

impl Default for Settings {
    fn default() -> Self {
        let vehicle = Vehicle::mkz();
        Settings {
            command_timeout: Duration::from_millis(50),
            command_period: Duration::from_millis(20),
            control_period: Duration::from_millis(2),
            status_period: Duration::from_millis(100),
            replan_period: Duration::from_millis(200),
            path_max_age: Duration::from_secs(1),
            measurement_max_age: Duration::from_millis(200),
            arm_requires_enable: true,
            reset_token: 0x5AFE_57A2,
            reset_from_autonomy: true,
            reset_from_vehicle: true,
            park_when_stopped: true,
            standstill_speed: 0.05,
            standstill_time: Duration::from_millis(300),
            hold_brake_torque: 1500.0,
            max_brake_torque: MAX_BRAKE_TORQUE,
            max_steering_wheel_angle: MAX_STEERING_WHEEL_ANGLE,
            max_steering_wheel_rate: vehicle.max_steering_rate * vehicle.steering_ratio,
            steering_rate_limit: 0,
            fallback: FallbackSettings::default(),
            vehicle,
            plan_options: StopOptions {
                vehicle,
                ..StopOptions::default()
            },
            forward_when_active: Vec::new(),
            control: ControlSettings::default(),
            replan: ReplanSettings::default(),
        }
    }
}

/// Replanning after the trigger: while the path-tracking stop runs, the supervisor asks for a
/// new plan from the measured state along the SafePath held at the trigger when the state
/// differs materially from the plan at its closest point (any threshold exceeded). The plan is
/// made on the planner thread and swapped in by the tracker; failures keep the current plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplanSettings {
    /// Replan at all.
    pub enabled: bool,
    /// |measured − planned speed|, m/s.
    pub speed_error: f64,
    /// |e₁|, m.
    pub lateral_error: f64,
    /// |e₂|, rad.
    pub heading_error: f64,
    /// Shortest time between two replans.
    pub interval: Duration,
    /// No replans below this speed, m/s (the stop is nearly over).
    pub min_speed: f64,
}

impl Default for ReplanSettings {
    /// A 0.3 m/s speed error is what a plan one PASSIVE replanning period old (0.2 s) leaves
    /// at a 1.5 m/s² deceleration; 0.3 m and 0.1 rad are several times the tracking errors
    /// of the lane change.
    fn default() -> Self {
        ReplanSettings {
            enabled: true,
            speed_error: 0.3,
            lateral_error: 0.3,
            heading_error: 0.1,
            interval: Duration::from_millis(500),
            min_speed: 2.0,
        }
    }
}
/// Settings of the path-tracking controller (the `[control]` section).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlSettings {
    /// Follow the planned stop along the SafePath; false makes every stop the fallback.
    pub path_tracking: bool,
    /// The path-tracking law (`control.law`, default [`Law::default`]).
    pub law: Law,
    /// LQR weights of eq. (15) (see [`GATEWAY_LQR_Q`]): the LQR law's, and the
    /// model-predictive law's fallback.
    pub weights: LqrWeights,
    /// Below this speed the steering is held, m/s.
    pub steering_hold_speed: f64,
}

/// Diagonal of the gateway's LQR state weight Q on [e₁, ė₁, e₂, ė₂], with R = 1.
///
/// estop-core's default, diag(30, 0, 1, 1), was chosen with measurements and commands at
/// 500 Hz. Through the drive-by-wire the loop has more lag: commands at 50 Hz (held for
/// 20 ms), the INS and the DBW reports at 100 Hz and 50 Hz, and the steering actuator of
/// `ActuatorSettings::dbw_steering` (0.05 s lag, 0.02 s delay). With those, runs of the
/// canonical lane change at 13.4 m/s (estop's plant, Fiala tyres, 1 cm position and the
/// paper's heading noise) gave a peak distance to the path of:
///
/// | Q diag | nominal DBW | lag 0.15 s + delay 0.04 s | lag 0.1 s + delay 0.06 s |
/// |---|---|---|---|
/// | (30, 0, 1, 1) (core default) | diverges | diverges | diverges |
/// | (1, 0, 1, 0.3) | 0.017 m | diverges | diverges |
/// | (0.5, 0, 1, 0.5) | 0.011 m | 0.25 m | 0.073 m |
/// | **(0.3, 0, 1, 0.5)** | **0.018 m** | **0.15 m** | **0.051 m** |
/// | (0.2, 0, 1, 0.5) | 0.023 m | 0.094 m | 0.051 m |
///
/// The feed-forward does most of the tracking; the low e₁ weight keeps the loop's crossover
/// below the actuator's bandwidth, and the ė₂ weight adds yaw damping. The gateway's
/// software-in-the-loop test (`tests/sil/test_gateway_sil.py`) runs this pipeline on that
/// plant through the real binary.
pub const GATEWAY_LQR_Q: [f64; 4] = [0.3, 0.0, 1.0, 0.5];
/// The gateway's LQR steering weight R.
pub const GATEWAY_LQR_R: f64 = 1.0;

impl ControlSettings {
    /// The LQR weights of [`GATEWAY_LQR_Q`] and [`GATEWAY_LQR_R`].
    pub fn gateway_weights() -> LqrWeights {
        let [q1, q2, q3, q4] = GATEWAY_LQR_Q;
        LqrWeights {
            q: nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(q1, q2, q3, q4)),
            r: GATEWAY_LQR_R,
        }
    }
}

/// The gateway's path-tracking law (`control.law`) and braking profile (`planning.profile`):
/// estop-core's defaults, [`Law::default`] (the model-predictive law, this LQR as its fallback)
/// and [`estop_core::planning::Profile::default`] (friction-aware), one configuration in the
/// core, the CLI and the gateway.
///
/// Chosen from campaigns through this supervisor (the gateway loop of `estop-gateway-loop`:
/// realistic draws, Fiala tyres, the DBW actuators, brake efficiency 0.85 ± 0.05, μ 0.8-1.0,
/// 1 cm INS position noise, the SafePath at 20 Hz, heartbeat silence at the first waypoint;
/// failed = more than 0.3 m off the path, an axle at its circle or not at rest in 15 s):
///
/// | law, profile | 13.4 m/s | 15 m/s | 17 m/s | 18 m/s |
/// |---|---|---|---|---|
/// | LQR ([`GATEWAY_LQR_Q`]), constant | 0 / 200 | 54 / 200 | 200 / 200 | 200 / 200 |
/// | **MPC, friction_aware** | **0 / 200** | **0 / 200** | **1 / 200** | **27 / 200** |
///
/// (`cargo run --release -p estop-gateway-loop --example gateway_campaign -- 200 SPEED [law]
/// [profile]`; the full table is in RELIABILITY.md.)
impl Default for ControlSettings {
    fn default() -> Self {
        ControlSettings {
            path_tracking: true,
            law: Law::default(),
            weights: Self::gateway_weights(),
            steering_hold_speed: ControllerConfig::default().steering_hold_speed,
        }
    }
}

/// A setting outside its domain.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid `{field}`: {reason}")]
pub struct SettingsError {
    /// The setting, as the configuration file spells it.
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

fn bad(field: &'static str, reason: impl Into<String>) -> SettingsError {
    SettingsError {
        field,
        reason: reason.into(),
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("must be finite and > 0, got {v}")))
    }
}

impl Settings {
    /// Checks every setting; the error names the first offending one.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        if self.command_timeout.is_zero() || self.command_timeout >= DBW_COMMAND_TIMEOUT {
            return Err(bad(
                "timing.command_timeout",
                format!(
                    "must be in (0, 100) ms (inside the DBW's own timeout), got {} ms",
                    ms(self.command_timeout)
                ),
            ));
        }
        if !(Duration::from_millis(10)..=Duration::from_millis(20)).contains(&self.command_period) {
            return Err(bad(
                "timing.command_rate",
                format!(
                    "must be 50-100 Hz, got a period of {} ms",
                    ms(self.command_period)
                ),
            ));
        }
        if self.control_period.is_zero() || self.control_period > Duration::from_millis(2) {
            return Err(bad(
                "timing.control_rate",
                format!(
                    "must be at least 500 Hz, got a period of {} ms",
                    ms(self.control_period)
                ),
            ));
        }
        if self.command_timeout + self.control_period >= DBW_COMMAND_TIMEOUT {
            return Err(bad(
                "timing.command_timeout",
                "command_timeout plus one control period must stay under 100 ms",
            ));
        }
        for (field, d) in [
            ("timing.status_period", self.status_period),
            ("planning.replan_period", self.replan_period),
            ("planning.path_max_age", self.path_max_age),
            ("timing.measurement_max_age", self.measurement_max_age),
        ] {
            if d.is_zero() {
                return Err(bad(field, "must be > 0"));
            }
        }
        positive("stop.standstill_speed", self.standstill_speed)?;
        positive("stop.max_brake_torque", self.max_brake_torque)?;
        if self.max_brake_torque > MAX_BRAKE_TORQUE {
            return Err(bad(
                "stop.max_brake_torque",
                format!(
                    "must be ≤ {MAX_BRAKE_TORQUE} N·m, got {}",
                    self.max_brake_torque
                ),
            ));
        }
        positive("stop.hold_brake_torque", self.hold_brake_torque)?;
        if self.hold_brake_torque > self.max_brake_torque {
            return Err(bad(
                "stop.hold_brake_torque",
                "must not exceed stop.max_brake_torque",
            ));
        }
        positive(
            "stop.max_steering_wheel_angle",
            self.max_steering_wheel_angle,
        )?;
        if self.max_steering_wheel_angle > MAX_STEERING_WHEEL_ANGLE + 1e-12 {
            return Err(bad("stop.max_steering_wheel_angle", "must be ≤ 470°"));
        }
        positive("stop.max_steering_wheel_rate", self.max_steering_wheel_rate)?;
        self.fallback
            .validate([
                "fallback.deceleration",
                "fallback.jerk",
                "fallback.max_deceleration",
                "fallback.speed_gain",
            ])
            .map_err(|e| bad(e.argument().unwrap_or("fallback"), e.to_string()))?;
        self.vehicle
            .validate()
            .map_err(|e| bad("vehicle", e.to_string()))?;
        let (mu, nominal) = (self.plan_options.mu, self.plan_options.mu_nominal);
        match nominal {
            None => check_mu(mu).map_err(|e| bad("planning.mu", e.to_string()))?,
            Some(nominal) => {
                check_mu(nominal).map_err(|e| bad("planning.mu", e.to_string()))?;
                check_mu(mu).map_err(|e| bad("planning.mu_min", e.to_string()))?;
                FrictionInterval::new(mu, nominal)
                    .map_err(|_| {
                        bad(
                            "planning.mu_min",
                            format!("must not exceed planning.mu ({nominal}), got {mu}"),
                        )
                    })?
                    .minimum()
            }
        };
        self.control.weights.validate().map_err(|e| {
            let field = if e.argument() == Some("r") {
                "control.lqr_r"
            } else {
                "control.lqr_q"
            };
            bad(field, e.to_string())
        })?;
        let hold = self.control.steering_hold_speed;
        if !(hold.is_finite() && hold >= 0.0) {
            return Err(bad(
                "control.steering_hold_speed",
                format!("must be finite and ≥ 0, got {hold}"),
            ));
        }
        let r = &self.replan;
        positive("replan.speed_error", r.speed_error)?;
        positive("replan.lateral_error_m", r.lateral_error)?;
        positive("replan.heading_error_rad", r.heading_error)?;
        if !(r.min_speed.is_finite() && r.min_speed >= 0.0) {
            return Err(bad("replan.min_speed", "must be finite and ≥ 0"));
        }
        for &id in &self.forward_when_active {
            if id > 0x7FF || is_dbw_id(id) || crate::codec::REGISTRY.iter().any(|c| c.id == id) {
                return Err(bad(
                    "active.forward_ids",
                    format!("{id:#x} is not allowed (DBW, estop or beyond 11 bits)"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        Settings::default().validate().unwrap();
        let cases: Vec<(&str, Settings)> = vec![
            (
                "timing.command_timeout",
                Settings {
                    command_timeout: Duration::from_millis(100),
                    ..Settings::default()
                },
            ),
            (
                "timing.command_rate",
                Settings {
                    command_period: Duration::from_millis(30),
                    ..Settings::default()
                },
            ),
            (
                "timing.control_rate",
                Settings {
                    control_period: Duration::from_millis(3),
                    ..Settings::default()
                },
            ),
            (
                "stop.max_brake_torque",
                Settings {
                    max_brake_torque: 4000.0,
                    ..Settings::default()
                },
            ),
            (
                "stop.hold_brake_torque",
                Settings {
                    hold_brake_torque: f64::NAN,
                    ..Settings::default()
                },
            ),
            (
                "active.forward_ids",
                Settings {
                    forward_when_active: vec![0x064],
                    ..Settings::default()
                },
            ),
            (
                "replan.speed_error",
                Settings {
                    replan: ReplanSettings {
                        speed_error: 0.0,
                        ..ReplanSettings::default()
                    },
                    ..Settings::default()
                },
            ),
            (
                "control.lqr_r",
                Settings {
                    control: ControlSettings {
                        weights: LqrWeights {
                            r: -1.0,
                            ..ControlSettings::gateway_weights()
                        },
                        ..ControlSettings::default()
                    },
                    ..Settings::default()
                },
            ),
            (
                "fallback.max_deceleration",
                Settings {
                    fallback: FallbackSettings {
                        max_deceleration: 1.0,
                        ..FallbackSettings::default()
                    },
                    ..Settings::default()
                },
            ),
        ];
        for (field, s) in cases {
            assert_eq!(s.validate().unwrap_err().field, field);
        }
    }
}
