//! The gateway's own control messages: EstopTrigger 0x050, EstopReset 0x051 and the EstopStatus
//! heartbeat 0x058. They sit below the DBW range so that a trigger wins arbitration against
//! any DBW frame.

use super::{CodecError, Message, Reader, Signal, Values, Writer};

/// Who sent an EstopTrigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum TriggerSource {
    /// Not given.
    #[default]
    Unspecified,
    /// The autonomy computer itself.
    Autonomy,
    /// A remote (radio) e-stop.
    Remote,
    /// A safety operator's tool.
    Operator,
}

impl TriggerSource {
    fn from_raw(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Unspecified,
            1 => Self::Autonomy,
            2 => Self::Remote,
            3 => Self::Operator,
            _ => return None,
        })
    }

    fn raw(self) -> u8 {
        match self {
            Self::Unspecified => 0,
            Self::Autonomy => 1,
            Self::Remote => 2,
            Self::Operator => 3,
        }
    }
}

/// EstopTrigger 0x050: stop now. Nothing but a valid reset at standstill ends the stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstopTrigger {
    /// Who triggered.
    pub source: TriggerSource,
    /// Sender-defined reason code (logged).
    pub reason: u8,
}

impl Message for EstopTrigger {
    const NAME: &'static str = "EstopTrigger";
    const ID: u16 = 0x050;
    const DLC: u8 = 2;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("SOURCE", 0, 4, 0.0, 3.0).with_choices(&[
            (0, "UNSPECIFIED"),
            (1, "AUTONOMY"),
            (2, "REMOTE"),
            (3, "OPERATOR"),
        ]),
        Signal::uint("REASON", 8, 8, 0.0, 255.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.source.raw()))
            .put(f64::from(self.reason))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(EstopTrigger {
            source: r.choice(TriggerSource::from_raw)?,
            reason: r.u8()?,
        })
    }
}

/// EstopReset 0x051: return to PASSIVE (accepted only while STOPPED, at standstill, with the
/// configured token).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstopReset {
    /// Must equal the configured reset token.
    pub token: u32,
}

impl Message for EstopReset {
    const NAME: &'static str = "EstopReset";
    const ID: u16 = 0x051;
    const DLC: u8 = 4;
    const SIGNALS: &'static [Signal] = &[Signal::uint("TOKEN", 0, 32, 0.0, 4_294_967_295.0)];

    fn to_values(&self) -> Values {
        Writer::new().put(f64::from(self.token)).done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(EstopReset { token: r.u32()? })
    }
}

/// Supervisor state as reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum StateCode {
    /// Transparent pass-through.
    #[default]
    Passive,
    /// Stopping the vehicle.
    Active,
    /// Holding the vehicle at standstill.
    Stopped,
}

impl StateCode {
    fn from_raw(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Passive,
            1 => Self::Active,
            2 => Self::Stopped,
            _ => return None,
        })
    }

    fn raw(self) -> u8 {
        match self {
            Self::Passive => 0,
            Self::Active => 1,
            Self::Stopped => 2,
        }
    }
}

/// What started the stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Cause {
    /// Not triggered.
    #[default]
    None,
    /// An EstopTrigger frame.
    TriggerFrame,
    /// The autonomy's DBW commands fell silent.
    CommandTimeout,
    /// SIGUSR1.
    LocalSignal,
    /// The GPIO trigger input.
    Gpio,
    /// A stop interrupted by a restart of the gateway, resumed at start-up.
    Resumed,
}

impl Cause {
    fn from_raw(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::TriggerFrame,
            2 => Self::CommandTimeout,
            3 => Self::LocalSignal,
            4 => Self::Gpio,
            5 => Self::Resumed,
            _ => return None,
        })
    }

    fn raw(self) -> u8 {
        match self {
            Self::None => 0,
            Self::TriggerFrame => 1,
            Self::CommandTimeout => 2,
            Self::LocalSignal => 3,
            Self::Gpio => 4,
            Self::Resumed => 5,
        }
    }

    /// Log name.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::TriggerFrame => "trigger_frame",
            Self::CommandTimeout => "command_timeout",
            Self::LocalSignal => "local_signal",
            Self::Gpio => "gpio",
            Self::Resumed => "resumed",
        }
    }
}

/// Which stop the gateway uses (or would use if triggered now).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum PlanSource {
    /// Nothing yet (PASSIVE before any decision).
    #[default]
    None,
    /// Path tracking of the planned stop along the latest SafePath.
    SafePath,
    /// Fallback: no SafePath received.
    FallbackNoPath,
    /// Fallback: the SafePath (or its pose) is older than the configured age.
    FallbackStalePath,
    /// Fallback: planning failed.
    FallbackPlanError,
    /// Fallback: a plan is ready but no path-tracking controller is installed.
    FallbackNoTracker,
    /// Fallback: the path-tracking controller rejected its measurements during the stop
    /// (stale or invalid pose, speed, yaw rate or steering angle) and the straight stop took
    /// over.
    FallbackTracker,
}

impl PlanSource {
    fn from_raw(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::SafePath,
            2 => Self::FallbackNoPath,
            3 => Self::FallbackStalePath,
            4 => Self::FallbackPlanError,
            5 => Self::FallbackNoTracker,
            6 => Self::FallbackTracker,
            _ => return None,
        })
    }

    fn raw(self) -> u8 {
        match self {
            Self::None => 0,
            Self::SafePath => 1,
            Self::FallbackNoPath => 2,
            Self::FallbackStalePath => 3,
            Self::FallbackPlanError => 4,
            Self::FallbackNoTracker => 5,
            Self::FallbackTracker => 6,
        }
    }

    /// True for the straight-ahead fallback stop.
    pub fn is_fallback(self) -> bool {
        !matches!(self, Self::None | Self::SafePath)
    }

    /// Log name.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::SafePath => "safe_path",
            Self::FallbackNoPath => "fallback_no_path",
            Self::FallbackStalePath => "fallback_stale_path",
            Self::FallbackPlanError => "fallback_plan_error",
            Self::FallbackNoTracker => "fallback_no_tracker",
            Self::FallbackTracker => "fallback_tracker",
        }
    }
}

/// EstopStatus 0x058: the gateway's 10 Hz heartbeat, sent on both buses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstopStatus {
    /// Supervisor state.
    pub state: StateCode,
    /// PASSIVE and armed: silence of the autonomy would trigger.
    pub armed: bool,
    /// A stop plan along the latest SafePath is ready.
    pub plan_ready: bool,
    /// What triggered the stop.
    pub cause: Cause,
    /// The stop in use (or that would be used).
    pub plan_source: PlanSource,
    /// Control periods missed since start (saturating).
    pub deadline_misses: u16,
    /// Autonomy frames blocked since the trigger (saturating).
    pub blocked: u16,
    /// Replans followed since the trigger (saturating).
    pub replans: u8,
    /// Rolling heartbeat counter.
    pub counter: u8,
}

impl Message for EstopStatus {
    const NAME: &'static str = "EstopStatus";
    const ID: u16 = 0x058;
    const DLC: u8 = 8;
    const SIGNALS: &'static [Signal] = &[
        Signal::uint("STATE", 0, 2, 0.0, 2.0).with_choices(&[
            (0, "PASSIVE"),
            (1, "ACTIVE"),
            (2, "STOPPED"),
        ]),
        Signal::flag("ARMED", 2),
        Signal::flag("PLAN_READY", 3),
        Signal::uint("CAUSE", 4, 4, 0.0, 5.0).with_choices(&[
            (0, "NONE"),
            (1, "TRIGGER_FRAME"),
            (2, "COMMAND_TIMEOUT"),
            (3, "LOCAL_SIGNAL"),
            (4, "GPIO"),
            (5, "RESUMED"),
        ]),
        Signal::uint("PLAN_SOURCE", 8, 4, 0.0, 6.0).with_choices(&[
            (0, "NONE"),
            (1, "SAFE_PATH"),
            (2, "FALLBACK_NO_PATH"),
            (3, "FALLBACK_STALE_PATH"),
            (4, "FALLBACK_PLAN_ERROR"),
            (5, "FALLBACK_NO_TRACKER"),
            (6, "FALLBACK_TRACKER"),
        ]),
        Signal::uint("DEADLINE_MISSES", 16, 16, 0.0, 65_535.0),
        Signal::uint("BLOCKED", 32, 16, 0.0, 65_535.0),
        Signal::uint("REPLANS", 48, 8, 0.0, 255.0),
        Signal::uint("COUNTER", 56, 8, 0.0, 255.0),
    ];

    fn to_values(&self) -> Values {
        Writer::new()
            .put(f64::from(self.state.raw()))
            .flag(self.armed)
            .flag(self.plan_ready)
            .put(f64::from(self.cause.raw()))
            .put(f64::from(self.plan_source.raw()))
            .put(f64::from(self.deadline_misses))
            .put(f64::from(self.blocked))
            .put(f64::from(self.replans))
            .put(f64::from(self.counter))
            .done()
    }

    fn from_values(v: &Values) -> Result<Self, CodecError> {
        let mut r = Reader::new::<Self>(v);
        Ok(EstopStatus {
            state: r.choice(StateCode::from_raw)?,
            armed: r.flag()?,
            plan_ready: r.flag()?,
            cause: r.choice(Cause::from_raw)?,
            plan_source: r.choice(PlanSource::from_raw)?,
            deadline_misses: r.u16()?,
            blocked: r.u16()?,
            replans: r.u8()?,
            counter: r.u8()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every cause and plan source the supervisor can report fits the status frame (a value
    /// outside a signal's range would make the heartbeat fail to encode).
    #[test]
    fn every_cause_and_plan_source_encodes() {
        let causes = (0..=u8::MAX)
            .filter_map(Cause::from_raw)
            .collect::<Vec<_>>();
        let sources = (0..=u8::MAX)
            .filter_map(PlanSource::from_raw)
            .collect::<Vec<_>>();
        assert_eq!(causes.len(), 6);
        assert_eq!(sources.len(), 7);
        for cause in causes {
            for plan_source in sources.iter().copied() {
                let s = EstopStatus {
                    state: StateCode::Active,
                    armed: false,
                    plan_ready: false,
                    cause,
                    plan_source,
                    deadline_misses: 0,
                    blocked: 0,
                    replans: 0,
                    counter: 0,
                };
                assert_eq!(EstopStatus::decode(&s.encode().unwrap()).unwrap(), s);
            }
        }
    }

    #[test]
    fn status_round_trips() {
        let s = EstopStatus {
            state: StateCode::Stopped,
            armed: false,
            plan_ready: true,
            cause: Cause::CommandTimeout,
            plan_source: PlanSource::FallbackNoPath,
            deadline_misses: 65_535,
            blocked: 3,
            replans: 2,
            counter: 200,
        };
        assert_eq!(EstopStatus::decode(&s.encode().unwrap()).unwrap(), s);
        assert!(PlanSource::FallbackNoTracker.is_fallback());
        assert!(PlanSource::FallbackTracker.is_fallback());
        let s = EstopStatus {
            plan_source: PlanSource::FallbackTracker,
            ..s
        };
        assert_eq!(EstopStatus::decode(&s.encode().unwrap()).unwrap(), s);
        assert!(!PlanSource::SafePath.is_fallback());
    }

    #[test]
    fn reset_token_is_32_bits() {
        let r = EstopReset { token: u32::MAX };
        assert_eq!(r.encode().unwrap().data(), &[0xFF; 4]);
        assert_eq!(EstopReset::decode(&r.encode().unwrap()).unwrap(), r);
    }
}
