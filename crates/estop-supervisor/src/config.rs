//! The gateway's configuration (TOML), with MKZ defaults for everything: the schema, parsing
//! from text and validation into [`Settings`]. Reading the file (and checking who may write it)
//! is the gateway's; the same text gives the same settings wherever it is parsed (the binary,
//! or a replay of its log).
//!
//! Every key is optional; unknown keys are errors (a typo must never silently fall back to a
//! default). Units are SI and spelled in the key (`_s`, `_hz`, `_rad`, `_nm`). See
//! `deploy/estop-gateway.toml` for a commented example with every key. Every error names the
//! key it is about.

use std::time::Duration;

use estop_core::control::Law;
use estop_core::planning::Profile;
use serde::Deserialize;

use crate::settings::{
    ControlSettings, FallbackSettings, GATEWAY_LQR_Q, GATEWAY_LQR_R, ReplanSettings, Settings,
    SettingsError,
};

/// The whole file.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// CAN interfaces.
    pub buses: Buses,
    /// Rates and timeouts.
    pub timing: Timing,
    /// Arming.
    pub arming: Arming,
    /// EstopReset.
    pub reset: Reset,
    /// The stop and its limits.
    pub stop: Stop,
    /// The straight-ahead fallback stop.
    pub fallback: Fallback,
    /// Pre-planning.
    pub planning: Planning,
    /// The path-tracking controller.
    pub control: Control,
    /// Replanning after the trigger.
    pub replan: Replan,
    /// Vehicle parameters (defaults: estop-core's `Vehicle::mkz()`).
    pub vehicle: VehicleParams,
    /// Forwarding while the gateway drives.
    pub active: Active,
    /// Local trigger inputs.
    pub trigger: Trigger,
    /// Logging.
    pub log: Log,
    /// The socketcand server of `--sil`.
    pub sil: Sil,
}

/// `[buses]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Buses {
    /// SocketCAN interface of the autonomy side.
    pub autonomy: String,
    /// SocketCAN interface of the vehicle side.
    pub vehicle: String,
    /// Try to restart a bus-off controller through netlink after this long, s (0: rely on the
    /// kernel's restart-ms).
    pub restart_after_s: f64,
}

impl Default for Buses {
    fn default() -> Self {
        Buses {
            autonomy: "can0".into(),
            vehicle: "can1".into(),
            restart_after_s: 0.1,
        }
    }
}

/// `[timing]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// Silence of the autonomy's commands that triggers, s.
    pub command_timeout_s: f64,
    /// Rate of the gateway's own commands, Hz (50-100).
    pub command_rate_hz: f64,
    /// Control-loop rate, Hz (≥ 500).
    pub control_rate_hz: f64,
    /// EstopStatus rate, Hz.
    pub status_rate_hz: f64,
    /// Largest age of a measurement source, s.
    pub measurement_max_age_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            command_timeout_s: 0.05,
            command_rate_hz: 50.0,
            control_rate_hz: 500.0,
            status_rate_hz: 10.0,
            measurement_max_age_s: 0.2,
        }
    }
}

/// `[arming]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Arming {
    /// Arm only when the autonomy's commands have EN set.
    pub require_enable: bool,
}

impl Default for Arming {
    fn default() -> Self {
        Arming {
            require_enable: true,
        }
    }
}

/// `[reset]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Reset {
    /// The 32-bit token an EstopReset must carry.
    pub token: u32,
    /// Accept resets from the autonomy bus.
    pub from_autonomy: bool,
    /// Accept resets from the vehicle bus.
    pub from_vehicle: bool,
}

impl Default for Reset {
    fn default() -> Self {
        let s = Settings::default();
        Reset {
            token: s.reset_token,
            from_autonomy: s.reset_from_autonomy,
            from_vehicle: s.reset_from_vehicle,
        }
    }
}

/// `[stop]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stop {
    /// Standstill threshold, m/s.
    pub standstill_speed: f64,
    /// Time at standstill before STOPPED, s.
    pub standstill_time_s: f64,
    /// Brake torque held while STOPPED, N·m.
    pub hold_brake_torque_nm: f64,
    /// Largest brake torque commanded, N·m.
    pub max_brake_torque_nm: f64,
    /// Largest steering-wheel angle commanded, rad.
    pub max_steering_wheel_angle_rad: f64,
    /// Largest steering-wheel rate commanded, rad/s.
    pub max_steering_wheel_rate_rad_s: f64,
    /// SVEL sent with the gateway's steering commands (raw).
    pub steering_rate_limit_raw: u8,
    /// Request Park once STOPPED.
    pub park_when_stopped: bool,
    /// The marker file of a stop under way (the gateway's `resume` module): a restarted
    /// gateway that finds it resumes the stop. Empty disables resuming.
    pub resume_file: String,
}

impl Default for Stop {
    fn default() -> Self {
        let s = Settings::default();
        Stop {
            standstill_speed: s.standstill_speed,
            standstill_time_s: s.standstill_time.as_secs_f64(),
            hold_brake_torque_nm: s.hold_brake_torque,
            max_brake_torque_nm: s.max_brake_torque,
            max_steering_wheel_angle_rad: s.max_steering_wheel_angle,
            max_steering_wheel_rate_rad_s: s.max_steering_wheel_rate,
            steering_rate_limit_raw: s.steering_rate_limit,
            park_when_stopped: s.park_when_stopped,
            resume_file: String::new(),
        }
    }
}

/// `[fallback]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fallback {
    /// Target deceleration, m/s².
    pub deceleration: f64,
    /// Jerk limit, m/s³.
    pub jerk: f64,
    /// Largest deceleration of the speed correction, m/s².
    pub max_deceleration: f64,
    /// Speed-error gain, 1/s.
    pub speed_gain: f64,
}

impl Default for Fallback {
    fn default() -> Self {
        let f = FallbackSettings::default();
        Fallback {
            deceleration: f.deceleration,
            jerk: f.jerk,
            max_deceleration: f.max_deceleration,
            speed_gain: f.speed_gain,
        }
    }
}

/// `[planning]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Planning {
    /// Replanning period in PASSIVE, s.
    pub replan_period_s: f64,
    /// Largest age of a SafePath, s.
    pub path_max_age_s: f64,
    /// Road friction coefficient: the nominal μ, the top of the road's friction interval.
    pub mu: f64,
    /// The lowest road μ expected, the bottom of the interval [`mu_min`, `mu`]: every plan is
    /// judged at it (None: the road is exactly `mu`).
    ///
    /// [`mu_min`]: Planning::mu_min
    pub mu_min: Option<f64>,
    /// "constant", "friction_aware" or "optimal".
    pub profile: String,
}

impl Default for Planning {
    fn default() -> Self {
        Planning {
            replan_period_s: 0.2,
            path_max_age_s: 1.0,
            mu: estop_core::planning::DEFAULT_MU,
            mu_min: None,
            profile: Profile::default().name().into(),
        }
    }
}

/// `[control]`: the path-tracking controller (estop-core's `Controller`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// Follow the planned stop along the SafePath (false: every stop is the fallback).
    pub path_tracking: bool,
    /// The path-tracking law: "lqr", "lag_lqr" or "mpc" (estop-core's `Law`).
    pub law: String,
    /// Diagonal of the LQR weight Q on [e₁, ė₁, e₂, ė₂] (eq. 15).
    pub lqr_q: [f64; 4],
    /// LQR weight R on the steering angle.
    pub lqr_r: f64,
    /// Below this speed the steering is held, m/s.
    pub steering_hold_speed: f64,
}

impl Default for Control {
    fn default() -> Self {
        Control {
            path_tracking: true,
            law: Law::default().name().into(),
            lqr_q: GATEWAY_LQR_Q,
            lqr_r: GATEWAY_LQR_R,
            steering_hold_speed: ControlSettings::default().steering_hold_speed,
        }
    }
}

/// `[replan]`: replanning from the measured state after the trigger.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Replan {
    /// Replan at all.
    pub enabled: bool,
    /// Speed difference from the plan that asks for a replan, m/s.
    pub speed_error: f64,
    /// Lateral error that asks for a replan, m.
    pub lateral_error_m: f64,
    /// Heading error that asks for a replan, rad.
    pub heading_error_rad: f64,
    /// Shortest time between two replans, s.
    pub interval_s: f64,
    /// No replans below this speed, m/s.
    pub min_speed: f64,
}

impl Default for Replan {
    fn default() -> Self {
        let r = ReplanSettings::default();
        Replan {
            enabled: r.enabled,
            speed_error: r.speed_error,
            lateral_error_m: r.lateral_error,
            heading_error_rad: r.heading_error,
            interval_s: r.interval.as_secs_f64(),
            min_speed: r.min_speed,
        }
    }
}

/// `[vehicle]`: each key overrides the MKZ value of estop-core's `Vehicle`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// CG to front axle, m.
    pub a: Option<f64>,
    /// CG to rear axle, m.
    pub b: Option<f64>,
    /// Mass, kg.
    pub m: Option<f64>,
    /// Yaw inertia, kg·m².
    pub iz: Option<f64>,
    /// Front cornering stiffness, N/rad.
    pub c_af: Option<f64>,
    /// Rear cornering stiffness, N/rad.
    pub c_ar: Option<f64>,
    /// Wheel radius, m.
    pub wheel_radius: Option<f64>,
    /// Steering ratio.
    pub steering_ratio: Option<f64>,
    /// CG height, m.
    pub cg_height: Option<f64>,
    /// Largest road-wheel angle, rad.
    pub max_steering_angle: Option<f64>,
    /// Largest road-wheel rate, rad/s.
    pub max_steering_rate: Option<f64>,
    /// Front brake share.
    pub front_brake_share: Option<f64>,
    /// Largest total brake torque the brakes can apply, N·m: the planner's brake limit
    /// (`Vehicle::max_deceleration`). Default: estop-core's `Vehicle` value, 3250 N·m.
    pub max_brake_torque: Option<f64>,
    /// Brake efficiency in (0, 1], the one braking model's η: the planner's brake limit, the
    /// tracker's feed-forward, the fallback's torque and the hand-over between them all use
    /// it. Default: estop-core's `Vehicle` value, 0.85.
    pub brake_efficiency: Option<f64>,
}

/// `[active]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Active {
    /// Standard IDs still forwarded from the autonomy while the gateway drives.
    pub forward_ids: Vec<u16>,
}

/// `[trigger]`: the GPIO hook.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Trigger {
    /// A sysfs GPIO value file (e.g. `/sys/class/gpio/gpio17/value`) polled for the trigger
    /// input; empty disables the hook.
    pub gpio_path: String,
    /// The input triggers when it reads 0 (a normally-closed loop to ground opening reads 1
    /// with `false`).
    pub gpio_active_low: bool,
    /// Polling period, s.
    pub gpio_poll_s: f64,
}

impl Default for Trigger {
    fn default() -> Self {
        Trigger {
            gpio_path: String::new(),
            gpio_active_low: true,
            gpio_poll_s: 0.005,
        }
    }
}

/// `seconds` s as a duration; where it is not one (a text `Config::from_toml` did not check),
/// `default` s, the setting's one default.
fn duration_or(seconds: f64, default: f64) -> Duration {
    Duration::try_from_secs_f64(seconds)
        .or_else(|_| Duration::try_from_secs_f64(default))
        .unwrap_or(Duration::ZERO)
}

impl Trigger {
    /// The polling period (`gpio_poll_s`).
    pub fn gpio_poll(&self) -> Duration {
        duration_or(self.gpio_poll_s, Trigger::default().gpio_poll_s)
    }
}

impl Sil {
    /// The handshake delay (`handshake_delay_s`).
    pub fn handshake_delay(&self) -> Duration {
        duration_or(self.handshake_delay_s, Sil::default().handshake_delay_s)
    }
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Log {
    /// "error", "warn", "info" or "debug".
    pub level: String,
    /// Write every frame in and out to this file in candump format; empty disables.
    pub candump: String,
}

impl Default for Log {
    fn default() -> Self {
        Log {
            level: "info".into(),
            candump: String::new(),
        }
    }
}

/// `[sil]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sil {
    /// Delay between a client's `< ok >` to `rawmode` and its first frame, s.
    pub handshake_delay_s: f64,
    /// Frames queued per client before a stalled client is disconnected.
    pub client_queue: usize,
}

impl Default for Sil {
    fn default() -> Self {
        Sil {
            handshake_delay_s: 0.02,
            client_queue: 4096,
        }
    }
}

/// Why a configuration text could not be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The text is not valid TOML for this schema.
    #[error("{message}")]
    Parse {
        /// toml's message (with line and column).
        message: String,
    },
    /// A value is outside its domain.
    #[error("{}{source}", line.map_or_else(String::new, |n| format!("line {n}: ")))]
    Invalid {
        /// The setting and why.
        source: SettingsError,
        /// The line of the text that sets it (1-based), when the text sets it.
        line: Option<usize>,
    },
}

impl From<SettingsError> for ConfigError {
    fn from(source: SettingsError) -> Self {
        ConfigError::Invalid { source, line: None }
    }
}

/// The line (1-based) of `text` that sets the setting `field` (`table.key` as the errors name
/// it, the key possibly without its unit suffix: `timing.command_timeout` is set by
/// `command_timeout_s` under `[timing]`); None when the text leaves it at its default.
pub fn line_of(text: &str, field: &str) -> Option<usize> {
    let (table, key) = field.split_once('.').unwrap_or(("", field));
    let mut current = "";
    let mut suffixed = None;
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if let Some(header) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = header.trim();
            continue;
        }
        let Some((name, _)) = line.split_once('=') else {
            continue;
        };
        let name = name.trim();
        if current != table {
            continue;
        }
        if name == key {
            return Some(n + 1);
        }
        // `mu` must not be found on `mu_min`'s line: a suffixed name only when no exact one.
        if suffixed.is_none() && name.strip_prefix(key).is_some_and(|r| r.starts_with('_')) {
            suffixed = Some(n + 1);
        }
    }
    if suffixed.is_some() {
        return suffixed;
    }
    // A whole table's error (`control`, `buses`): its header.
    text.lines()
        .position(|l| l.trim() == format!("[{field}]"))
        .map(|n| n + 1)
}

fn seconds(field: &'static str, s: f64) -> Result<Duration, SettingsError> {
    if (0.0..1e6).contains(&s) {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(SettingsError {
            field,
            reason: format!("must be a finite, non-negative number of seconds, got {s}"),
        })
    }
}

fn period(field: &'static str, hz: f64) -> Result<Duration, SettingsError> {
    if hz.is_finite() && hz > 0.0 {
        seconds(field, 1.0 / hz)
    } else {
        Err(SettingsError {
            field,
            reason: format!("must be a finite rate > 0 Hz, got {hz}"),
        })
    }
}

impl Config {
    /// Parses and checks TOML text: the schema, then every setting ([`Config::settings`] and
    /// the shell's sections).
    pub fn from_toml(text: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            message: e.to_string().trim_end().to_owned(),
        })?;
        let at_line = |source: SettingsError| ConfigError::Invalid {
            line: line_of(text, source.field),
            source,
        };
        config.settings().map_err(at_line)?;
        config.check_shell().map_err(at_line)?;
        Ok(config)
    }

    /// Checks the sections only the shell reads (buses, log, GPIO trigger, SIL server).
    fn check_shell(&self) -> Result<(), SettingsError> {
        let bad = |field, reason: &str| {
            Err(SettingsError {
                field,
                reason: reason.into(),
            })
        };
        if !matches!(self.log.level.as_str(), "error" | "warn" | "info" | "debug") {
            return bad("log.level", "must be error, warn, info or debug");
        }
        if self.buses.autonomy.is_empty() || self.buses.vehicle.is_empty() {
            return bad("buses", "both interfaces must be named");
        }
        if self.buses.autonomy == self.buses.vehicle {
            return bad("buses", "autonomy and vehicle must be different interfaces");
        }
        seconds("buses.restart_after_s", self.buses.restart_after_s)?;
        seconds("sil.handshake_delay_s", self.sil.handshake_delay_s)?;
        if self.sil.handshake_delay_s > 1.0 {
            return bad("sil.handshake_delay_s", "must be at most 1 s");
        }
        if self.sil.client_queue == 0 {
            return bad("sil.client_queue", "must be > 0");
        }
        let poll = seconds("trigger.gpio_poll_s", self.trigger.gpio_poll_s)?;
        if !self.trigger.gpio_path.is_empty()
            && (poll.is_zero() || poll > Duration::from_millis(50))
        {
            return bad("trigger.gpio_poll_s", "must be in (0, 0.05] s");
        }
        Ok(())
    }

    /// The supervisor's settings (validated).
    pub fn settings(&self) -> Result<Settings, SettingsError> {
        let d = Settings::default();
        let v = &self.vehicle;
        let mut vehicle = d.vehicle;
        for (slot, value) in [
            (&mut vehicle.a, v.a),
            (&mut vehicle.b, v.b),
            (&mut vehicle.m, v.m),
            (&mut vehicle.iz, v.iz),
            (&mut vehicle.c_af, v.c_af),
            (&mut vehicle.c_ar, v.c_ar),
            (&mut vehicle.wheel_radius, v.wheel_radius),
            (&mut vehicle.steering_ratio, v.steering_ratio),
            (&mut vehicle.cg_height, v.cg_height),
            (&mut vehicle.max_steering_angle, v.max_steering_angle),
            (&mut vehicle.max_steering_rate, v.max_steering_rate),
            (&mut vehicle.front_brake_share, v.front_brake_share),
            (&mut vehicle.max_brake_torque, v.max_brake_torque),
            (&mut vehicle.brake_efficiency, v.brake_efficiency),
        ] {
            if let Some(value) = value {
                *slot = value;
            }
        }
        let profile: Profile = self
            .planning
            .profile
            .parse()
            .map_err(|e: estop_core::Error| SettingsError {
                field: "planning.profile",
                reason: e.to_string(),
            })?;
        let law: Law = self
            .control
            .law
            .parse()
            .map_err(|e: estop_core::Error| SettingsError {
                field: "control.law",
                reason: e.to_string(),
            })?;
        let f = &self.fallback;
        let s = Settings {
            command_timeout: seconds("timing.command_timeout_s", self.timing.command_timeout_s)?,
            command_period: period("timing.command_rate_hz", self.timing.command_rate_hz)?,
            control_period: period("timing.control_rate_hz", self.timing.control_rate_hz)?,
            status_period: period("timing.status_rate_hz", self.timing.status_rate_hz)?,
            replan_period: seconds("planning.replan_period_s", self.planning.replan_period_s)?,
            path_max_age: seconds("planning.path_max_age_s", self.planning.path_max_age_s)?,
            measurement_max_age: seconds(
                "timing.measurement_max_age_s",
                self.timing.measurement_max_age_s,
            )?,
            arm_requires_enable: self.arming.require_enable,
            reset_token: self.reset.token,
            reset_from_autonomy: self.reset.from_autonomy,
            reset_from_vehicle: self.reset.from_vehicle,
            park_when_stopped: self.stop.park_when_stopped,
            standstill_speed: self.stop.standstill_speed,
            standstill_time: seconds("stop.standstill_time_s", self.stop.standstill_time_s)?,
            hold_brake_torque: self.stop.hold_brake_torque_nm,
            max_brake_torque: self.stop.max_brake_torque_nm,
            max_steering_wheel_angle: self.stop.max_steering_wheel_angle_rad,
            max_steering_wheel_rate: self.stop.max_steering_wheel_rate_rad_s,
            steering_rate_limit: self.stop.steering_rate_limit_raw,
            fallback: FallbackSettings {
                deceleration: f.deceleration,
                jerk: f.jerk,
                max_deceleration: f.max_deceleration,
                speed_gain: f.speed_gain,
            },
            vehicle,
            plan_options: estop_core::planning::StopOptions {
                profile,
                // Judged at the bottom of the friction interval; shaped and tracked at the
                // nominal μ.
                mu: self.planning.mu_min.unwrap_or(self.planning.mu),
                mu_nominal: self.planning.mu_min.map(|_| self.planning.mu),
                vehicle,
                ..d.plan_options
            },
            forward_when_active: self.active.forward_ids.clone(),
            control: ControlSettings {
                path_tracking: self.control.path_tracking,
                law,
                weights: estop_core::control::LqrWeights {
                    q: nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::from(
                        self.control.lqr_q,
                    )),
                    r: self.control.lqr_r,
                },
                steering_hold_speed: self.control.steering_hold_speed,
            },
            replan: ReplanSettings {
                enabled: self.replan.enabled,
                speed_error: self.replan.speed_error,
                lateral_error: self.replan.lateral_error_m,
                heading_error: self.replan.heading_error_rad,
                interval: seconds("replan.interval_s", self.replan.interval_s)?,
                min_speed: self.replan.min_speed,
            },
        };
        s.validate()?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estop_core::Vehicle;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::from_toml(text)
    }

    #[test]
    fn empty_file_is_the_defaults() {
        let c = parse("").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.settings().unwrap(), Settings::default());
    }

    #[test]
    fn the_shipped_example_is_valid_and_complete() {
        let text = include_str!("../../../deploy/estop-gateway.toml");
        let c = parse(text).unwrap();
        assert_eq!(c.settings().unwrap(), Settings::default());
        assert_eq!(c.buses, Buses::default());
    }

    #[test]
    fn overrides_apply() {
        let c = parse(
            "[timing]\ncommand_rate_hz = 100\n[reset]\ntoken = 0xDEADBEEF\n[vehicle]\nm = 2000.0\n",
        )
        .unwrap();
        let s = c.settings().unwrap();
        assert_eq!(s.command_period, Duration::from_millis(10));
        let c = parse(
            "[control]\nlqr_q = [2.0, 0.0, 1.0, 0.5]\nlqr_r = 3.0\n[replan]\ninterval_s = 1.0\n",
        )
        .unwrap();
        let s2 = c.settings().unwrap();
        assert_eq!(s2.control.weights.q[(0, 0)], 2.0);
        assert_eq!(s2.control.weights.r, 3.0);
        assert_eq!(s2.replan.interval, Duration::from_secs(1));
        assert_eq!(s.control.law, Law::default());
        for (text, law) in [
            ("lqr", Law::Lqr),
            ("LAG-LQR", Law::LagLqr),
            ("mpc", Law::Mpc),
        ] {
            let c = parse(&format!("[control]\nlaw = \"{text}\"\n")).unwrap();
            assert_eq!(c.settings().unwrap().control.law, law);
        }
        assert_eq!(s.reset_token, 0xDEAD_BEEF);
        assert_eq!(s.vehicle.m, 2000.0);
        assert_eq!(s.plan_options.vehicle.m, 2000.0);
        // The brake capability defaults to the Vehicle's and reaches the planner.
        assert_eq!(
            s.vehicle.max_brake_torque,
            Vehicle::default().max_brake_torque
        );
        let s = parse("[vehicle]\nmax_brake_torque = 2800.0\n")
            .unwrap()
            .settings()
            .unwrap();
        assert_eq!(s.vehicle.max_brake_torque, 2800.0);
        assert_eq!(s.plan_options.vehicle.max_brake_torque, 2800.0);
        // Every profile of the planner is accepted, the optimal one too.
        for (name, profile) in [
            ("constant", Profile::Constant),
            ("friction_aware", Profile::FrictionAware),
            ("optimal", Profile::Optimal),
        ] {
            let s = parse(&format!("[planning]\nprofile = \"{name}\"\n"))
                .unwrap()
                .settings()
                .unwrap();
            assert_eq!(s.plan_options.profile, profile);
        }
    }

    #[test]
    fn errors_are_clear() {
        let e = parse("[timing]\ncommand_timeout_s = 0.2\n").unwrap_err();
        assert!(e.to_string().contains("timing.command_timeout"), "{e}");
        let e = parse("[timing]\ncomand_timeout_s = 0.02\n").unwrap_err();
        assert!(e.to_string().contains("unknown field"), "{e}");
        let e = parse("[timing\n").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
        let e = parse("[timing]\ncontrol_rate_hz = 100\n").unwrap_err();
        assert!(e.to_string().contains("timing.control_rate"), "{e}");
        let e = parse("[planning]\nprofile = \"wild\"\n").unwrap_err();
        assert!(e.to_string().contains("planning.profile"), "{e}");
        for bad in ["\"pid\"", "\"\"", "1"] {
            let e = parse(&format!("[control]\nlaw = {bad}\n")).unwrap_err();
            assert!(
                e.to_string().contains("control.law") || bad == "1",
                "{bad}: {e}"
            );
        }
        let e = parse("[control]\nlqr_q = [1.0, 0.0, -1.0, 0.0]\n").unwrap_err();
        assert!(e.to_string().contains("control.lqr_q"), "{e}");
        let e = parse("[control]\nlqr_q = [1.0, 0.0]\n").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
        let e = parse("[replan]\nlateral_error_m = 0.0\n").unwrap_err();
        assert!(e.to_string().contains("replan.lateral_error_m"), "{e}");
        let e = parse("[vehicle]\nm = -1.0\n").unwrap_err();
        assert!(e.to_string().contains("vehicle"), "{e}");
        for bad in ["0.0", "-5.0", "nan", "inf"] {
            let e = parse(&format!("[vehicle]\nmax_brake_torque = {bad}\n")).unwrap_err();
            assert!(e.to_string().contains("max_brake_torque"), "{bad}: {e}");
        }
        let e = parse("[buses]\nautonomy = \"can0\"\nvehicle = \"can0\"\n").unwrap_err();
        assert!(e.to_string().contains("buses"), "{e}");
        let e = parse("[reset]\ntoken = -1\n").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
    }
}

#[cfg(test)]
mod line_tests {
    use super::*;

    #[test]
    fn an_invalid_value_is_reported_at_its_line() {
        let text = "# comment\n[timing]\ncommand_rate_hz = 50.0\ncommand_timeout_s = 0.5\n\n[planning]\nprofile = \"fast\" # no\n";
        assert_eq!(line_of(text, "timing.command_timeout"), Some(4));
        assert_eq!(line_of(text, "planning.profile"), Some(7));
        assert_eq!(line_of(text, "planning.mu"), None);
        match Config::from_toml(&text.replace("fast", "constant")) {
            Err(e @ ConfigError::Invalid { line: Some(4), .. }) => {
                assert!(
                    e.to_string()
                        .starts_with("line 4: invalid `timing.command_timeout`"),
                    "{e}"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_shells_durations_read_the_settings_or_their_one_default() {
        let c =
            Config::from_toml("[trigger]\ngpio_poll_s = 0.01\n[sil]\nhandshake_delay_s = 0.5\n")
                .unwrap();
        assert_eq!(c.trigger.gpio_poll(), Duration::from_millis(10));
        assert_eq!(c.sil.handshake_delay(), Duration::from_millis(500));
        // An unchecked value (a Config built in code) reads as the default, not a panic.
        let bad = Trigger {
            gpio_poll_s: f64::NAN,
            ..Trigger::default()
        };
        assert_eq!(bad.gpio_poll(), Trigger::default().gpio_poll());
        let bad = Sil {
            handshake_delay_s: -1.0,
            ..Sil::default()
        };
        assert_eq!(bad.handshake_delay(), Duration::from_millis(20));
    }

    #[test]
    fn the_friction_interval_is_planned_at_its_bottom_and_checked_at_its_line() {
        let ok = Config::from_toml("[planning]\nmu_min = 0.5\nmu = 0.9\n").unwrap();
        let s = ok.settings().unwrap();
        assert_eq!(s.plan_options.mu, 0.5);
        assert_eq!(s.plan_options.mu_nominal, Some(0.9));
        // Without mu_min the road is exactly mu (the plan's options as before).
        let exact = Config::from_toml("[planning]\nmu = 0.9\n").unwrap();
        let s = exact.settings().unwrap();
        assert_eq!((s.plan_options.mu, s.plan_options.mu_nominal), (0.9, None));
        for (text, field, line) in [
            (
                "[planning]\nmu_min = 0.95\nmu = 0.9\n",
                "planning.mu_min",
                2,
            ),
            ("[planning]\nmu = 0.9\nmu_min = 0.0\n", "planning.mu_min", 3),
            ("[planning]\nmu = 0.9\nmu_min = nan\n", "planning.mu_min", 3),
            ("[planning]\nmu_min = 0.5\nmu = 3.0\n", "planning.mu", 3),
            ("[planning]\nmu_min = 0.5\nmu = -1.0\n", "planning.mu", 3),
        ] {
            match Config::from_toml(text) {
                Err(e @ ConfigError::Invalid { line: Some(l), .. }) => {
                    assert_eq!(l, line, "{text}: {e}");
                    assert!(
                        e.to_string().contains(&format!("invalid `{field}`")),
                        "{text}: {e}"
                    );
                }
                other => panic!("{text}: {other:?}"),
            }
        }
    }
}
