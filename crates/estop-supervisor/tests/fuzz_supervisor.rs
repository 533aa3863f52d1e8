//! Fuzz target: the supervisor under random frame and time sequences, its invariants checked
//! after every step.
//!
//! Invariants, on every output of every step:
//! * no autonomy DBW command (Brake/Throttle/Steering/GearCmd) is forwarded to the vehicle
//!   once the gateway has taken over (ACTIVE or STOPPED);
//! * every command the gateway sends itself has EN set (and IGNORE clear), and is sent only
//!   while it has taken over;
//! * the state only moves PASSIVE → ACTIVE → STOPPED → (reset) PASSIVE, and the supervisor's
//!   state always equals the one the events describe;
//! * a reset happens only in a step that delivered an EstopReset with the configured token on
//!   a bus allowed to reset, at standstill (the supervisor's own speed below the threshold);
//! * nothing panics.
//!
//! One execution is one sequence of up to 64 steps. `ESTOP_FUZZ_CASES` sets the executions.

mod fuzz_common;

use std::time::Duration;

use estop_supervisor::codec::dbw_command::{BrakeCmd, GearCmd, SteeringCmd, ThrottleCmd};
use estop_supervisor::codec::estop::{EstopReset, EstopTrigger};
use estop_supervisor::codec::{MAX_SIGNALS, Message, by_name};
use estop_supervisor::frame::{Bus, CanFrame};
use estop_supervisor::supervisor::{Event, LocalTrigger, Output, Settings, State, Supervisor};
use proptest::prelude::*;

#[derive(Debug, Clone)]
enum Action {
    /// Any frame (mostly well-formed messages) on a bus.
    Frame(Bus, CanFrame),
    /// EstopReset with the configured token (or a wrong one).
    Reset(Bus, bool),
    /// EstopTrigger.
    Trigger(Bus),
    /// All four wheels at rest (so that stops complete and resets can succeed).
    Standstill,
    /// The autonomy's three commands with EN set (arms the gateway) or clear.
    Commands(bool, u8),
    /// SIGUSR1 / GPIO.
    Local,
    /// Only time passes.
    Tick,
}

fn bus() -> impl Strategy<Value = Bus> {
    prop_oneof![Just(Bus::Autonomy), Just(Bus::Vehicle)]
}

fn action() -> impl Strategy<Value = Action> {
    prop_oneof![
        10 => (bus(), fuzz_common::any_frame()).prop_map(|(b, f)| Action::Frame(b, f)),
        2 => (bus(), any::<bool>()).prop_map(|(b, ok)| Action::Reset(b, ok)),
        1 => bus().prop_map(Action::Trigger),
        4 => Just(Action::Standstill),
        4 => (any::<bool>(), any::<u8>()).prop_map(|(en, c)| Action::Commands(en, c)),
        1 => Just(Action::Local),
        3 => Just(Action::Tick),
    ]
}

/// Time between steps: mostly a few milliseconds, sometimes long silences.
fn delay() -> impl Strategy<Value = Duration> {
    prop_oneof![
        8 => (0u64..20_000).prop_map(Duration::from_micros),
        2 => (0u64..400).prop_map(Duration::from_millis),
        1 => (0u64..5_000).prop_map(Duration::from_millis),
    ]
}

const DBW_COMMANDS: [u16; 4] = [BrakeCmd::ID, ThrottleCmd::ID, SteeringCmd::ID, GearCmd::ID];

fn zero_frame(name: &str) -> Option<CanFrame> {
    by_name(name).and_then(|c| (c.encode)(&[0.0; MAX_SIGNALS]).ok())
}

fn commands(enable: bool, count: u8) -> Vec<CanFrame> {
    let brake = BrakeCmd {
        enable,
        count,
        ..BrakeCmd::default()
    };
    let throttle = ThrottleCmd {
        enable,
        count,
        ..ThrottleCmd::default()
    };
    let steering = SteeringCmd {
        enable,
        count,
        ..SteeringCmd::default()
    };
    [brake.encode(), throttle.encode(), steering.encode()]
        .into_iter()
        .filter_map(Result::ok)
        .collect()
}

/// The state the events describe, and the checks on each output.
struct Model {
    state: State,
}

impl Model {
    fn check(
        &mut self,
        now: Duration,
        sup: &Supervisor,
        reset_ok: bool,
        outputs: &[Output],
    ) -> Result<(), TestCaseError> {
        let s = sup.settings();
        for o in outputs {
            match o {
                Output::Event(Event::Triggered { .. }) => {
                    prop_assert_eq!(
                        self.state,
                        State::Passive,
                        "triggered while {:?}",
                        self.state
                    );
                    self.state = State::Active;
                }
                Output::Event(Event::Stopped) => {
                    prop_assert_eq!(self.state, State::Active, "stopped while {:?}", self.state);
                    self.state = State::Stopped;
                }
                Output::Event(Event::Reset) => {
                    prop_assert_eq!(self.state, State::Stopped, "reset while {:?}", self.state);
                    prop_assert!(reset_ok, "reset without a valid EstopReset in this step");
                    let v = sup.speed(now);
                    prop_assert!(
                        v.is_some_and(|v| v.abs() < s.standstill_speed),
                        "reset at speed {:?}",
                        v
                    );
                    self.state = State::Passive;
                }
                Output::Forward {
                    to: Bus::Vehicle,
                    frame,
                } => {
                    let dbw = frame
                        .standard_data_id()
                        .is_some_and(|id| DBW_COMMANDS.contains(&id));
                    prop_assert!(
                        !(dbw && self.state != State::Passive),
                        "autonomy command {} forwarded while {:?}",
                        frame,
                        self.state
                    );
                }
                Output::Transmit {
                    bus: Bus::Vehicle,
                    frame,
                } => {
                    let id = frame.standard_data_id();
                    let enabled = match id {
                        Some(BrakeCmd::ID) => {
                            BrakeCmd::decode(frame).map(|c| c.enable && !c.ignore)
                        }
                        Some(ThrottleCmd::ID) => {
                            ThrottleCmd::decode(frame).map(|c| c.enable && !c.ignore)
                        }
                        Some(SteeringCmd::ID) => {
                            SteeringCmd::decode(frame).map(|c| c.enable && !c.ignore)
                        }
                        _ => continue,
                    };
                    prop_assert!(
                        matches!(enabled, Ok(true)),
                        "own command {} without EN: {:?}",
                        frame,
                        enabled
                    );
                    prop_assert!(
                        self.state != State::Passive,
                        "own command {} while PASSIVE",
                        frame
                    );
                }
                _ => {}
            }
        }
        prop_assert_eq!(self.state, sup.state());
        Ok(())
    }
}

fn run(steps: &[(Duration, Action)]) -> Result<(), TestCaseError> {
    let settings = Settings::default();
    let token = settings.reset_token;
    let mut sup = Supervisor::new(settings)
        .map_err(|e| TestCaseError::fail(format!("default settings: {e}")))?;
    let mut now = Duration::ZERO;
    let mut model = Model {
        state: State::Passive,
    };
    let mut outputs = Vec::new();
    for (dt, action) in steps {
        now += *dt;
        let mut reset_ok = false;
        match action {
            Action::Frame(bus, frame) => {
                if let Ok(r) = EstopReset::decode(frame) {
                    reset_ok = r.token == token;
                }
                sup.handle_frame(now, *bus, *frame);
            }
            Action::Reset(bus, right) => {
                let t = if *right { token } else { token ^ 0x0100_0001 };
                if let Ok(frame) = (EstopReset { token: t }).encode() {
                    reset_ok = *right;
                    sup.handle_frame(now, *bus, frame);
                }
            }
            Action::Trigger(bus) => {
                if let Ok(frame) = EstopTrigger::default().encode() {
                    sup.handle_frame(now, *bus, frame);
                }
            }
            Action::Standstill => {
                if let Some(frame) = zero_frame("WheelSpeed") {
                    sup.handle_frame(now, Bus::Vehicle, frame);
                }
            }
            Action::Commands(enable, count) => {
                for frame in commands(*enable, *count) {
                    sup.handle_frame(now, Bus::Autonomy, frame);
                }
            }
            Action::Local => sup.handle_local_trigger(now, LocalTrigger::Signal),
            Action::Tick => {}
        }
        sup.handle_tick(now);
        outputs.clear();
        // Planning requests are left unanswered: the supervisor must then stop on its fallback.
        while let Some(o) = sup.poll_output() {
            outputs.push(o);
        }
        model.check(now, &sup, reset_ok, &outputs)?;
    }
    Ok(())
}

proptest! {
    #![proptest_config(fuzz_common::config(2_000))]

    #[test]
    fn fuzz_supervisor(steps in proptest::collection::vec((delay(), action()), 1..64)) {
        run(&steps)?;
    }
}

/// The invariants are reachable: a scripted sequence triggers, stops, is refused a reset with
/// the wrong token and accepts the right one, under the same checker.
#[test]
fn the_checker_sees_a_whole_cycle() {
    let ms = Duration::from_millis;
    let mut steps = vec![(ms(0), Action::Commands(true, 0))];
    steps.push((ms(10), Action::Trigger(Bus::Autonomy)));
    for _ in 0..400 {
        steps.push((ms(10), Action::Standstill));
    }
    steps.push((ms(10), Action::Reset(Bus::Vehicle, false)));
    steps.push((ms(10), Action::Reset(Bus::Vehicle, true)));
    run(&steps).unwrap();
    // And the same run ends PASSIVE: replay it and look.
    let settings = Settings::default();
    let token = settings.reset_token;
    let mut sup = Supervisor::new(settings).unwrap();
    let mut now = Duration::ZERO;
    let mut seen = Vec::new();
    for (dt, a) in &steps {
        now += *dt;
        match a {
            Action::Commands(en, c) => commands(*en, *c)
                .into_iter()
                .for_each(|f| sup.handle_frame(now, Bus::Autonomy, f)),
            Action::Trigger(b) => {
                sup.handle_frame(now, *b, EstopTrigger::default().encode().unwrap())
            }
            Action::Standstill => {
                sup.handle_frame(now, Bus::Vehicle, zero_frame("WheelSpeed").unwrap())
            }
            Action::Reset(b, right) => {
                let t = if *right { token } else { 1 };
                sup.handle_frame(now, *b, EstopReset { token: t }.encode().unwrap());
            }
            _ => {}
        }
        sup.handle_tick(now);
        while let Some(o) = sup.poll_output() {
            if let Output::Event(e) = o {
                seen.push(e);
            }
        }
    }
    assert!(
        seen.iter().any(|e| matches!(e, Event::Triggered { .. })),
        "{seen:?}"
    );
    assert!(seen.contains(&Event::Stopped), "{seen:?}");
    assert!(seen.contains(&Event::Reset), "{seen:?}");
    assert_eq!(sup.state(), State::Passive);
}
