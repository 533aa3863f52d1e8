//! What a gateway-loop run simulates besides the plant: the rates and latencies of the frames,
//! how long the autonomy drives before the fault, what the fault is, and how long the planner
//! takes.
//!
//! Every time is kept as an integer number of microseconds, the resolution of the gateway's
//! clock (its candump log and journal are in microseconds too).

use estop_core::error::{Domain, Error, Result};

/// Microseconds in a second.
pub const MICROS: f64 = 1e6;

/// Longest drive before the fault, s.
pub const MAX_PRE_FAULT: f64 = 60.0;

/// Shortest drive before the fault, s: the autonomy's first commands arm the gateway, its
/// first SafePath is planned on and the plan comes back before the fault.
pub const MIN_PRE_FAULT: f64 = 0.2;

/// Longest misbehaviour before a fault (a stale path's age, the nonsense), s.
pub const MAX_LEAD: f64 = 10.0;

/// What goes wrong. The autonomy drives normally for `pre_fault` seconds; then, for the
/// faults with a lead ([`Fault::lead`]), it misbehaves for that long; then the fault: the car
/// is at the trigger point at the fault (where the autonomy's driving would have put it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// The autonomy falls silent: no more commands or SafePaths. The gateway's watchdog
    /// triggers after `command_timeout` (cause `command_timeout`).
    Silence,
    /// The autonomy sends an EstopTrigger frame and goes on commanding (cause
    /// `trigger_frame`): the reaction is the frame's latency.
    TriggerFrame,
    /// The gateway's local trigger (GPIO) fires; the autonomy goes on commanding.
    LocalTrigger,
    /// The autonomy stops sending SafePaths `age` seconds before it falls silent (it goes on
    /// driving well): a path older than `planning.path_max_age_s` at the trigger makes the
    /// stop the fallback.
    StalePath {
        /// Seconds between the last SafePath and the silence.
        age: f64,
    },
    /// The autonomy never sends a SafePath, then falls silent: the fallback stop.
    NoPath,
    /// The autonomy commands nonsense for `duration` seconds before it falls silent: the
    /// steering wheel to full left lock at the module's rate and full throttle. The gateway
    /// forwards it (it cannot tell it from a manoeuvre) until the silence triggers.
    Nonsense {
        /// Seconds of nonsense before the silence.
        duration: f64,
    },
}

impl Fault {
    /// The names the Python API and the CLI use, in the order of the variants.
    pub const NAMES: [&'static str; 6] = [
        "silence",
        "trigger_frame",
        "local_trigger",
        "stale_path",
        "no_path",
        "nonsense",
    ];

    /// Default age of a stale SafePath, s (twice the default `path_max_age_s` of 1 s).
    pub const DEFAULT_STALE_AGE: f64 = 2.0;

    /// Default duration of the nonsense before the silence, s.
    pub const DEFAULT_NONSENSE: f64 = 0.1;

    /// This fault's name.
    pub fn name(&self) -> &'static str {
        match self {
            Fault::Silence => "silence",
            Fault::TriggerFrame => "trigger_frame",
            Fault::LocalTrigger => "local_trigger",
            Fault::StalePath { .. } => "stale_path",
            Fault::NoPath => "no_path",
            Fault::Nonsense { .. } => "nonsense",
        }
    }

    /// The fault called `name`, with its duration (`duration`: a stale path's age or the
    /// nonsense's length, s; None takes the default). Errors name `fault` or
    /// `fault_duration`.
    pub fn from_name(name: &str, duration: Option<f64>) -> Result<Fault> {
        let d = Domain::Simulation;
        let fault = match name.replace('-', "_").as_str() {
            "silence" => Fault::Silence,
            "trigger_frame" => Fault::TriggerFrame,
            "local_trigger" => Fault::LocalTrigger,
            "no_path" => Fault::NoPath,
            "stale_path" => Fault::StalePath {
                age: duration.unwrap_or(Self::DEFAULT_STALE_AGE),
            },
            "nonsense" => Fault::Nonsense {
                duration: duration.unwrap_or(Self::DEFAULT_NONSENSE),
            },
            _ => {
                return Err(Error::invalid(
                    d,
                    "fault",
                    format!(
                        "unknown fault {name:?}; expected one of {}",
                        Self::NAMES.join(", ")
                    ),
                ));
            }
        };
        if duration.is_some() && !matches!(fault, Fault::StalePath { .. } | Fault::Nonsense { .. })
        {
            return Err(Error::invalid(
                d,
                "fault_duration",
                format!("the fault {name:?} has no duration (only stale_path and nonsense do)"),
            ));
        }
        Ok(fault)
    }

    /// How long before the fault the autonomy misbehaves, s (the stale path's age, the
    /// nonsense's length; 0 otherwise).
    pub fn lead(&self) -> f64 {
        match *self {
            Fault::StalePath { age } => age,
            Fault::Nonsense { duration } => duration,
            _ => 0.0,
        }
    }
}

/// How a gateway-loop run is driven (see the fields for the defaults and their sources).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatewayLoopSettings {
    /// Seconds the autonomy drives well (along the path, at the entry speed) before the fault
    /// or, for a fault with a lead, before its misbehaviour. Default 0.5 s: the gateway has
    /// armed, received SafePaths and re-planned twice (every 0.2 s) when the fault comes, so
    /// the plan in use is as old as it is in steady driving.
    pub pre_fault: f64,
    /// The fault (default [`Fault::Silence`]).
    pub fault: Fault,
    /// Latency of every frame on either bus, s: an 8-byte frame's 111-135 bits at 500 kbit/s
    /// (default 270 µs). A frame the gateway forwards crosses both buses.
    pub bus_latency: f64,
    /// Time a planning job takes on the gateway's planner thread, s: its plan is handed back
    /// this long after it was asked for. Default 20 ms, an estimate of the slowest plan on
    /// the Pi Zero 2's Cortex-A53 (13-17× this machine's x86 time).
    pub plan_latency: f64,
    /// INS rate (Pose and PoseMotion), Hz. Default 50.
    pub ins_rate: f64,
    /// WheelSpeed and Gyro rate, Hz. Default 100 (Dataspeed: about 100 Hz).
    pub wheel_rate: f64,
    /// Brake, throttle and steering report rate, Hz. Default 50 (Dataspeed).
    pub report_rate: f64,
    /// GearReport rate, Hz. Default 20.
    pub gear_rate: f64,
    /// Rate of the autonomy's DBW commands, Hz. Default 50 (what the modules expect).
    pub command_rate: f64,
    /// Rate of the autonomy's SafePath, Hz. Default 20.
    pub path_rate: f64,
}

impl Default for GatewayLoopSettings {
    fn default() -> Self {
        GatewayLoopSettings {
            pre_fault: 0.5,
            fault: Fault::Silence,
            bus_latency: 270e-6,
            plan_latency: 0.02,
            ins_rate: 50.0,
            wheel_rate: 100.0,
            report_rate: 50.0,
            gear_rate: 20.0,
            command_rate: 50.0,
            path_rate: 20.0,
        }
    }
}

/// Seconds as whole microseconds (the value is validated finite and bounded first).
pub fn micros(seconds: f64) -> u64 {
    (seconds * MICROS).round().max(0.0) as u64
}

impl GatewayLoopSettings {
    /// Checks every field; errors name it (`pre_fault`, `fault_duration`, `bus_latency`, …).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Simulation;
        let range = |name: &'static str, value: f64, lo: f64, hi: f64, unit: &str| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(Error::invalid(
                    d,
                    name,
                    format!("must lie in [{lo}, {hi}] {unit}, got {value}"),
                ))
            }
        };
        range(
            "pre_fault",
            self.pre_fault,
            MIN_PRE_FAULT,
            MAX_PRE_FAULT,
            "s",
        )?;
        if let Fault::Nonsense { duration: lead } | Fault::StalePath { age: lead } = self.fault {
            range("fault_duration", lead, 1e-3, MAX_LEAD, "s")?;
        }
        range("bus_latency", self.bus_latency, 0.0, 0.01, "s")?;
        range("plan_latency", self.plan_latency, 0.0, 1.0, "s")?;
        for (name, rate) in [
            ("ins_rate", self.ins_rate),
            ("wheel_rate", self.wheel_rate),
            ("report_rate", self.report_rate),
            ("gear_rate", self.gear_rate),
            ("command_rate", self.command_rate),
            ("path_rate", self.path_rate),
        ] {
            range(name, rate, 1.0, 1000.0, "Hz")?;
        }
        Ok(())
    }

    /// Seconds from the start of a run to the fault.
    pub fn fault_time(&self) -> f64 {
        self.pre_fault + self.fault.lead()
    }

    /// A rate's period, µs.
    pub fn period(rate: f64) -> u64 {
        micros(1.0 / rate).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argument(e: Error) -> &'static str {
        match e {
            Error::InvalidArgument { argument, .. } => argument,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn faults_by_name_and_bad_ones_name_their_argument() {
        for name in Fault::NAMES {
            assert_eq!(Fault::from_name(name, None).unwrap().name(), name);
        }
        assert_eq!(
            Fault::from_name("nonsense", Some(0.2)).unwrap(),
            Fault::Nonsense { duration: 0.2 }
        );
        assert_eq!(
            Fault::from_name("stale-path", None).unwrap(),
            Fault::StalePath { age: 2.0 }
        );
        assert_eq!(
            argument(Fault::from_name("sleep", None).unwrap_err()),
            "fault"
        );
        assert_eq!(
            argument(Fault::from_name("silence", Some(1.0)).unwrap_err()),
            "fault_duration"
        );
    }

    #[test]
    fn settings_a_run_cannot_honour_are_errors_naming_them() {
        assert!(GatewayLoopSettings::default().validate().is_ok());
        let bad = |s: GatewayLoopSettings| argument(s.validate().unwrap_err());
        let d = GatewayLoopSettings::default();
        assert_eq!(
            bad(GatewayLoopSettings {
                pre_fault: 0.05,
                ..d
            }),
            "pre_fault"
        );
        assert_eq!(
            bad(GatewayLoopSettings {
                pre_fault: f64::NAN,
                ..d
            }),
            "pre_fault"
        );
        let long_nonsense = GatewayLoopSettings {
            fault: Fault::Nonsense { duration: 11.0 },
            ..d
        };
        assert_eq!(bad(long_nonsense), "fault_duration");
        let nan_age = GatewayLoopSettings {
            fault: Fault::StalePath { age: f64::NAN },
            ..d
        };
        assert_eq!(bad(nan_age), "fault_duration");
        assert_eq!(bad(GatewayLoopSettings { ins_rate: 0.0, ..d }), "ins_rate");
        assert_eq!(
            bad(GatewayLoopSettings {
                bus_latency: -1.0,
                ..d
            }),
            "bus_latency"
        );
        assert_eq!(
            bad(GatewayLoopSettings {
                plan_latency: 5.0,
                ..d
            }),
            "plan_latency"
        );
    }
}
