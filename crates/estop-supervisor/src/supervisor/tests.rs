use super::*;
use crate::codec::dbw_command::{
    BrakeCmd, COUNT_BYTE, GearCmd, PEDAL_PER_BIT, SteeringCmd, ThrottleCmd,
};
use crate::codec::dbw_report::{Gyro, SteeringReport};
use crate::codec::estop::TriggerSource;
use crate::stop::{ReadyPlan, StopController};
use estop_core::control::{Measurement, Status};
use estop_core::planning::Point;
use proptest::prelude::*;

const MS: Duration = Duration::from_millis(1);

struct Harness {
    sup: Supervisor,
    now: Duration,
    counts: [u8; 3],
    outputs: Vec<(Duration, Output)>,
}

impl Harness {
    fn new() -> Self {
        Self::with(Settings::default())
    }

    fn with(settings: Settings) -> Self {
        let mut sup = Supervisor::new(settings).unwrap();
        sup.handle_tick(Duration::ZERO);
        let mut h = Harness {
            sup,
            now: Duration::ZERO,
            counts: [10, 100, 250],
            outputs: Vec::new(),
        };
        h.drain();
        h
    }

    fn drain(&mut self) -> Vec<Output> {
        let mut new = Vec::new();
        while let Some(o) = self.sup.poll_output() {
            self.outputs.push((self.now, o.clone()));
            new.push(o);
        }
        new
    }

    fn frame(&mut self, bus: Bus, frame: CanFrame) -> Vec<Output> {
        self.sup.handle_frame(self.now, bus, frame);
        self.drain()
    }

    /// Advances time in control-period ticks.
    fn advance(&mut self, d: Duration) -> Vec<Output> {
        let end = self.now + d;
        let mut out = Vec::new();
        while self.now < end {
            self.now = (self.now + self.sup.settings().control_period).min(end);
            self.sup.handle_tick(self.now);
            out.extend(self.drain());
        }
        out
    }

    fn autonomy_commands(&mut self, enable: bool) -> Vec<Output> {
        let [b, t, s] = self.counts;
        let frames = [
            BrakeCmd {
                enable,
                count: b,
                ..BrakeCmd::torque_request(0.0, b).unwrap()
            }
            .encode()
            .unwrap(),
            ThrottleCmd {
                enable,
                ..ThrottleCmd::percent(0.2, t).unwrap()
            }
            .encode()
            .unwrap(),
            SteeringCmd {
                angle: 0.3,
                enable,
                count: s,
                ..Default::default()
            }
            .encode()
            .unwrap(),
        ];
        for c in &mut self.counts {
            *c = c.wrapping_add(1);
        }
        let mut out = Vec::new();
        for f in frames {
            out.extend(self.frame(Bus::Autonomy, f));
        }
        out
    }

    fn wheel_speed(&mut self, v: f64) -> Vec<Output> {
        let w = v / self.sup.settings().vehicle.wheel_radius;
        let f = WheelSpeed {
            front_left: w,
            front_right: w,
            rear_left: w,
            rear_right: w,
        }
        .encode()
        .unwrap();
        self.frame(Bus::Vehicle, f)
    }

    /// Drives in PASSIVE with the autonomy at 50 Hz for `d`.
    fn drive(&mut self, d: Duration, speed: f64) {
        let end = self.now + d;
        while self.now < end {
            self.autonomy_commands(true);
            self.wheel_speed(speed);
            self.advance(20 * MS);
        }
    }

    fn own(&self, id: u16) -> Vec<(Duration, CanFrame)> {
        self.outputs
            .iter()
            .filter_map(|(t, o)| match o {
                Output::Transmit {
                    bus: Bus::Vehicle,
                    frame,
                } if frame.standard_data_id() == Some(id) => Some((*t, *frame)),
                _ => None,
            })
            .collect()
    }

    fn events(&self) -> Vec<Event> {
        self.outputs
            .iter()
            .filter_map(|(_, o)| match o {
                Output::Event(e) => Some(e.clone()),
                _ => None,
            })
            .collect()
    }
}

fn reset_frame(token: u32) -> CanFrame {
    EstopReset { token }.encode().unwrap()
}

fn trigger_frame() -> CanFrame {
    EstopTrigger {
        source: TriggerSource::Remote,
        reason: 7,
    }
    .encode()
    .unwrap()
}

#[test]
fn passive_forwards_everything_unchanged_and_in_order() {
    let mut h = Harness::new();
    let frames: Vec<(Bus, CanFrame)> = (0..200u16)
        .map(|i| {
            let bus = if i % 3 == 0 {
                Bus::Vehicle
            } else {
                Bus::Autonomy
            };
            let id = (i * 37) % 0x7FF;
            let id = if [0x050, 0x051].contains(&id) {
                0x123
            } else {
                id
            };
            (bus, CanFrame::standard(id, &[i as u8; 5]).unwrap())
        })
        .collect();
    let mut forwarded = Vec::new();
    for (bus, f) in &frames {
        for o in h.frame(*bus, *f) {
            if let Output::Forward { to, frame } = o {
                forwarded.push((to.other(), frame));
            }
        }
    }
    assert_eq!(forwarded, frames);
}

#[test]
fn a_silent_autonomy_never_arms() {
    let mut h = Harness::new();
    for _ in 0..100 {
        h.wheel_speed(10.0);
        h.advance(20 * MS);
    }
    assert_eq!(h.sup.state(), State::Passive);
    assert!(!h.sup.is_armed());
    // Commands with EN clear (the driver drives) do not arm either.
    h.autonomy_commands(false);
    h.advance(200 * MS);
    assert_eq!(h.sup.state(), State::Passive);
}

#[test]
fn silence_triggers_a_fallback_stop_that_continues_every_count() {
    let mut h = Harness::new();
    h.drive(200 * MS, 13.4);
    assert!(h.sup.is_armed());
    let last_autonomy = h.now - 20 * MS;
    let expected_counts = [h.counts[0], h.counts[1], h.counts[2]];
    // The autonomy falls silent; the car keeps reporting its speed.
    let mut t_trigger = None;
    for _ in 0..40 {
        h.wheel_speed(13.4);
        h.advance(MS);
        if h.sup.state() == State::Active && t_trigger.is_none() {
            t_trigger = Some(h.now);
        }
    }
    let t_trigger = t_trigger.unwrap();
    let s = h.sup.settings().clone();
    // Within command_timeout + one control period of the last autonomy command.
    assert!(t_trigger - last_autonomy <= s.command_timeout + s.control_period);
    assert_eq!(h.sup.cause(), Cause::CommandTimeout);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackNoPath);
    for (i, id) in WATCHED.iter().enumerate() {
        let own = h.own(*id);
        assert!(!own.is_empty());
        assert_eq!(own[0].0, t_trigger, "first command at the trigger");
        for (k, (_, f)) in own.iter().enumerate() {
            assert_eq!(f.dlc(), 8);
            assert_eq!(
                f.data()[COUNT_BYTE],
                expected_counts[i].wrapping_add(k as u8)
            );
        }
        for w in own.windows(2) {
            assert!(w[1].0 - w[0].0 <= s.command_period + s.control_period);
        }
    }
    let brake = BrakeCmd::decode(&h.own(BrakeCmd::ID)[0].1).unwrap();
    assert!(brake.enable && !brake.ignore && !brake.clear);
    // Autonomy commands that come back are blocked and cannot cancel the stop.
    let out = h.autonomy_commands(true);
    assert!(out.iter().all(|o| !matches!(o, Output::Forward { .. })));
    assert_eq!(h.sup.state(), State::Active);
    // Reports still reach the autonomy.
    let out = h.wheel_speed(13.0);
    assert!(matches!(
        out[0],
        Output::Forward {
            to: Bus::Autonomy,
            ..
        }
    ));
}

#[test]
fn the_fallback_stops_the_car_then_holds_and_parks_until_reset() {
    let mut h = Harness::new();
    h.drive(100 * MS, 10.0);
    h.frame(Bus::Autonomy, trigger_frame());
    assert_eq!(h.sup.state(), State::Active);
    assert_eq!(h.sup.cause(), Cause::TriggerFrame);
    // A crude plant: v' = -T / (m r) · η.
    let s = h.sup.settings().clone();
    let mut v: f64 = 10.0;
    for _ in 0..5000 {
        h.wheel_speed(v);
        h.advance(2 * MS);
        let torque = h.sup.command().brake_torque;
        v = (v - s.vehicle.deceleration_from(torque) * 0.002).max(0.0);
        if h.sup.state() == State::Stopped {
            break;
        }
    }
    assert_eq!(v, 0.0);
    assert_eq!(h.sup.state(), State::Stopped);
    h.wheel_speed(0.0);
    h.advance(100 * MS);
    assert_eq!(h.sup.command().brake_torque, s.hold_brake_torque);
    assert!(!h.own(GearCmd::ID).is_empty(), "Park requested");
    // Park engaged: no more gear commands.
    let park = GearReport {
        state: Gear::Park,
        ..Default::default()
    }
    .encode()
    .unwrap();
    h.frame(Bus::Vehicle, park);
    let before = h.own(GearCmd::ID).len();
    h.wheel_speed(0.0);
    h.advance(100 * MS);
    assert_eq!(h.own(GearCmd::ID).len(), before);
    // Wrong token: ignored.
    h.frame(Bus::Autonomy, reset_frame(1234));
    assert_eq!(h.sup.state(), State::Stopped);
    assert!(
        h.events()
            .contains(&Event::ResetRejected(ResetRejection::Token))
    );
    // Right token at standstill: PASSIVE, disarmed until the autonomy is back.
    h.wheel_speed(0.0);
    h.frame(Bus::Autonomy, reset_frame(s.reset_token));
    assert_eq!(h.sup.state(), State::Passive);
    assert!(!h.sup.is_armed());
    h.advance(500 * MS);
    assert_eq!(h.sup.state(), State::Passive);
}

#[test]
fn reset_is_refused_while_moving_and_before_stopped() {
    let mut h = Harness::new();
    let token = h.sup.settings().reset_token;
    h.drive(100 * MS, 5.0);
    h.frame(Bus::Vehicle, reset_frame(token));
    assert!(
        h.events()
            .contains(&Event::ResetRejected(ResetRejection::NotStopped))
    );
    h.sup.handle_local_trigger(h.now, LocalTrigger::Signal);
    assert_eq!(h.sup.cause(), Cause::LocalSignal);
    h.wheel_speed(5.0);
    h.frame(Bus::Vehicle, reset_frame(token));
    assert_eq!(h.sup.state(), State::Active);
    // Unknown speed is never standstill: no STOPPED without measurements.
    h.advance(Duration::from_secs(2));
    assert_eq!(h.sup.state(), State::Active);
    // STOPPED, then the car rolls: a reset is refused until it is still again.
    for _ in 0..200 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    assert_eq!(h.sup.state(), State::Stopped);
    h.wheel_speed(1.0);
    h.frame(Bus::Vehicle, reset_frame(token));
    assert_eq!(h.sup.state(), State::Stopped);
    assert!(
        h.events()
            .contains(&Event::ResetRejected(ResetRejection::Moving))
    );
    // Creeping while held: full brake.
    h.advance(4 * MS);
    assert_eq!(
        h.sup.command().brake_torque,
        h.sup.settings().max_brake_torque
    );
    // Resets from a bus that is not allowed are refused.
    let mut h2 = Harness::with(Settings {
        reset_from_autonomy: false,
        ..Settings::default()
    });
    h2.frame(Bus::Autonomy, trigger_frame());
    h2.frame(Bus::Autonomy, reset_frame(token));
    assert!(
        h2.events()
            .contains(&Event::ResetRejected(ResetRejection::Bus))
    );
}

#[test]
fn disarms_when_the_autonomy_disengages() {
    let mut h = Harness::new();
    h.drive(100 * MS, 5.0);
    assert!(h.sup.is_armed());
    h.autonomy_commands(false);
    assert!(!h.sup.is_armed());
    h.advance(300 * MS);
    assert_eq!(h.sup.state(), State::Passive);
    assert!(h.events().contains(&Event::Disarmed));
}

fn send_pose(h: &mut Harness, stamp: u8, x: f64, speed: f64) {
    let p = Pose {
        x,
        y: 0.0,
        stamp,
        valid: true,
    };
    let m = PoseMotion {
        heading: 0.0,
        speed,
        yaw_rate: 0.0,
        stamp,
    };
    h.frame(Bus::Autonomy, p.encode().unwrap());
    h.frame(Bus::Autonomy, m.encode().unwrap());
}

fn send_path(h: &mut Harness, seq: u8, stamp: u8, points: &[(f64, f64)]) {
    let header = SafePathHeader {
        seq,
        points: points.len() as u8,
        pose_stamp: stamp,
    };
    h.frame(Bus::Autonomy, header.encode().unwrap());
    for (i, (x, y)) in points.iter().enumerate() {
        let p = SafePathPoint {
            seq,
            index: i as u8,
            x: *x,
            y: *y,
        };
        h.frame(Bus::Autonomy, p.encode().unwrap());
    }
}

fn run_plans(h: &mut Harness, outs: &[Output]) {
    for o in outs {
        if let Output::Plan(req) = o {
            let outcome = req.execute();
            h.sup.handle_plan(h.now, outcome);
            h.drain();
        }
    }
}

struct Recording(std::sync::Arc<std::sync::atomic::AtomicUsize>);

struct Hold;
impl StopController for Hold {
    fn step(&mut self, _now: Duration, m: &Measurement) -> Command {
        Command {
            brake_torque: 1000.0,
            steering_wheel_angle: m.steering_angle * 14.8,
            ..Default::default()
        }
    }
}

impl TrackerFactory for Recording {
    fn tracker(
        &mut self,
        _plan: &ReadyPlan,
        _now: Duration,
        _m: &Measurement,
    ) -> Option<Box<dyn StopController>> {
        self.0.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Some(Box::new(Hold))
    }
}

#[test]
fn keeps_a_plan_ready_and_reports_the_source() {
    let mut h = Harness::new();
    send_pose(&mut h, 1, 100.0, 13.4);
    h.wheel_speed(13.4);
    let path: Vec<(f64, f64)> = (0..8).map(|i| (10.0 * f64::from(i), 0.0)).collect();
    send_path(&mut h, 5, 1, &path);
    assert!(
        h.events()
            .contains(&Event::PathReceived { seq: 5, points: 8 })
    );
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackPlanError);
    let outs = h.advance(2 * MS);
    let req = outs
        .iter()
        .find_map(|o| match o {
            Output::Plan(r) => Some((**r).clone()),
            _ => None,
        })
        .unwrap();
    // Planned from the vehicle's position (the pose carried forward 2 ms), world frame, along
    // the whole path. (WheelSpeed carries 0.01 rad/s: the speed is 13.4 m/s to 2e-3 m/s.)
    assert!((req.position - Point::new(100.0 + 13.4 * 0.002, 0.0)).norm() < 1e-5);
    assert!((req.points[0] - Point::new(100.0, 0.0)).norm() < 1e-9);
    assert!((req.points[1] - Point::new(110.0, 0.0)).norm() < 1e-9);
    run_plans(&mut h, &outs);
    assert!(h.sup.plan_ready(h.now));
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackNoTracker);
    // Status reports it.
    let outs = h.advance(100 * MS);
    let status = outs
        .iter()
        .rev()
        .find_map(|o| match o {
            Output::Transmit {
                bus: Bus::Autonomy,
                frame,
            } if EstopStatus::matches(frame) => EstopStatus::decode(frame).ok(),
            _ => None,
        })
        .unwrap();
    assert!(status.plan_ready);
    assert_eq!(status.plan_source, PlanSource::FallbackNoTracker);
    // With a tracker installed, the trigger uses it.
    let used = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut h2 = Harness::new();
    h2.sup =
        Supervisor::with_tracker(Settings::default(), Box::new(Recording(used.clone()))).unwrap();
    send_pose(&mut h2, 1, 100.0, 13.4);
    h2.wheel_speed(13.4);
    send_path(&mut h2, 5, 1, &path);
    let outs = h2.advance(2 * MS);
    run_plans(&mut h2, &outs);
    assert_eq!(h2.sup.plan_source(h2.now), PlanSource::SafePath);
    h2.frame(Bus::Vehicle, trigger_frame());
    assert_eq!(used.load(std::sync::atomic::Ordering::SeqCst), 1);
    assert_eq!(h2.sup.plan_source(h2.now), PlanSource::SafePath);
    assert_eq!(h2.sup.command().brake_torque, 1000.0);
    // The path goes stale after path_max_age.
    h.advance(Duration::from_millis(1100));
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackStalePath);
}

#[test]
fn bad_paths_fall_back_with_the_reason() {
    let mut h = Harness::new();
    send_pose(&mut h, 1, 0.0, 5.0);
    h.wheel_speed(5.0);
    // Unknown pose stamp.
    send_path(&mut h, 1, 9, &[(0.0, 0.0), (10.0, 0.0)]);
    assert!(h.events().contains(&Event::PathRejected { seq: 1 }));
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackNoPath);
    // A path with repeated points fails planning.
    send_path(&mut h, 2, 1, &[(10.0, 0.0), (10.0, 0.0), (20.0, 0.0)]);
    let outs = h.advance(2 * MS);
    run_plans(&mut h, &outs);
    assert!(
        h.events()
            .iter()
            .any(|e| matches!(e, Event::PlanFailed { .. }))
    );
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackPlanError);
    h.frame(Bus::Autonomy, trigger_frame());
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackPlanError);
    assert!(h.sup.command().brake_torque >= 0.0);
}

#[test]
fn status_heartbeat_and_deadline_misses() {
    let mut h = Harness::new();
    h.advance(Duration::from_secs(1));
    let on_both = |bus| {
        h.outputs
            .iter()
            .filter(|(_, o)| matches!(o, Output::Transmit { bus: b, frame } if *b == bus && EstopStatus::matches(frame)))
            .count()
    };
    assert!((10..=11).contains(&on_both(Bus::Autonomy)));
    assert_eq!(on_both(Bus::Autonomy), on_both(Bus::Vehicle));
    assert_eq!(h.sup.deadline_misses(), 0);
    // A tick 10 control periods late misses 9 deadlines.
    h.now += 20 * MS;
    h.sup.handle_tick(h.now);
    assert_eq!(h.sup.deadline_misses(), 9);
    assert!(h.sup.poll_timeout() > h.now);
}

#[test]
fn a_late_command_does_not_cancel_the_silence_it_ends() {
    let mut h = Harness::new();
    h.drive(100 * MS, 5.0);
    // No tick for 80 ms, then a command arrives: the deadline passed first.
    h.now += 80 * MS;
    let out = h.autonomy_commands(true);
    assert_eq!(h.sup.state(), State::Active);
    assert!(out.iter().all(|o| !matches!(
        o,
        Output::Forward {
            to: Bus::Vehicle,
            ..
        }
    )));
}

// ---------------------------------------------------------------------------------------------
// Properties.

#[derive(Debug, Clone)]
enum Action {
    Commands(bool),
    Random(bool, u16, Vec<u8>),
    Speed(f64),
    Steering(f64),
    Trigger(bool),
    Reset(bool, bool),
    Local,
    Tick,
}

fn action() -> impl Strategy<Value = Action> {
    let interesting = prop_oneof![
        Just(0x060u16),
        Just(0x062),
        Just(0x064),
        Just(0x066),
        Just(0x065),
        Just(0x06A),
        Just(0x050),
        Just(0x051),
        Just(0x0A0),
        Just(0x0A1),
        Just(0x0B0),
        Just(0x0B1),
        0u16..=0x7FF,
    ];
    prop_oneof![
        4 => any::<bool>().prop_map(Action::Commands),
        3 => (any::<bool>(), interesting, proptest::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(b, id, d)| Action::Random(b, id, d)),
        3 => (-5.0f64..40.0).prop_map(Action::Speed),
        1 => (-8.0f64..8.0).prop_map(Action::Steering),
        1 => any::<bool>().prop_map(Action::Trigger),
        1 => (any::<bool>(), any::<bool>()).prop_map(|(a, b)| Action::Reset(a, b)),
        1 => Just(Action::Local),
        3 => Just(Action::Tick),
    ]
}

/// Checks the invariants over everything the supervisor said so far.
struct Checker {
    taken_over: bool,
    last_forwarded: [Option<u8>; 3],
    last_own: [Option<(Duration, u8)>; 3],
    steering: Option<(Duration, f64)>,
}

impl Checker {
    fn new() -> Self {
        Checker {
            taken_over: false,
            last_forwarded: [None; 3],
            last_own: [None; 3],
            steering: None,
        }
    }

    fn check(&mut self, now: Duration, sup: &Supervisor, outputs: &[Output]) {
        let s = sup.settings();
        for o in outputs {
            match o {
                Output::Event(Event::Triggered { .. }) => self.taken_over = true,
                Output::Event(Event::Reset) => {
                    // EN may only stop at standstill.
                    let v = sup.speed(now).expect("reset with unknown speed");
                    assert!(v.abs() < s.standstill_speed, "reset at {v} m/s");
                    self.taken_over = false;
                    self.last_forwarded = [None; 3];
                    self.last_own = [None; 3];
                    self.steering = None;
                }
                Output::Forward {
                    to: Bus::Vehicle,
                    frame,
                } => {
                    assert!(
                        !self.taken_over,
                        "forwarded {frame} to the vehicle while stopping"
                    );
                    if let Some(i) = WATCHED
                        .iter()
                        .position(|&w| Some(w) == frame.standard_data_id())
                    {
                        let ok = match i {
                            0 => BrakeCmd::decode(frame).is_ok(),
                            1 => ThrottleCmd::decode(frame).is_ok(),
                            _ => SteeringCmd::decode(frame).is_ok(),
                        };
                        if ok {
                            self.last_forwarded[i] = Some(frame.data()[COUNT_BYTE]);
                        }
                    }
                }
                Output::Transmit {
                    bus: Bus::Vehicle,
                    frame,
                } => {
                    let Some(id) = frame.standard_data_id() else {
                        panic!("{frame}")
                    };
                    if id == EstopStatus::ID {
                        let st = EstopStatus::decode(frame).unwrap();
                        assert_eq!(st.state == StateCode::Passive, !self.taken_over);
                        continue;
                    }
                    if id == GearCmd::ID {
                        assert_eq!(GearCmd::decode(frame).unwrap().gear, Gear::Park);
                        continue;
                    }
                    assert!(self.taken_over, "own command while passive");
                    let i = WATCHED
                        .iter()
                        .position(|&w| w == id)
                        .expect("unexpected own frame");
                    assert_eq!(frame.dlc(), 8);
                    let count = frame.data()[COUNT_BYTE];
                    let expected = match self.last_own[i] {
                        Some((_, c)) => c.wrapping_add(1),
                        None => self.last_forwarded[i].map_or(0, |c| c.wrapping_add(1)),
                    };
                    assert_eq!(count, expected, "COUNT of {id:#x}");
                    self.last_own[i] = Some((now, count));
                    match i {
                        0 => {
                            let b = BrakeCmd::decode(frame).unwrap();
                            assert!(b.enable && !b.ignore && !b.clear);
                            let t = b.torque().unwrap();
                            assert!((0.0..=s.max_brake_torque).contains(&t));
                        }
                        1 => {
                            let t = ThrottleCmd::decode(frame).unwrap();
                            assert!(t.enable && !t.ignore && !t.clear);
                            assert!(t.fraction() <= PEDAL_PER_BIT);
                        }
                        _ => {
                            let c = SteeringCmd::decode(frame).unwrap();
                            assert!(c.enable && !c.ignore && !c.clear);
                            let q = 0.05_f64.to_radians() + 1e-9;
                            assert!(c.angle.abs() <= s.max_steering_wheel_angle + q);
                            if let Some((at, previous)) = self.steering {
                                let dt = (now - at).as_secs_f64();
                                assert!(
                                    (c.angle - previous).abs()
                                        <= s.max_steering_wheel_rate * dt + 2.0 * q,
                                    "steering rate"
                                );
                            }
                            self.steering = Some((now, c.angle));
                        }
                    }
                }
                _ => {}
            }
        }
        // The state machine and the checker agree.
        assert_eq!(self.taken_over, sup.state() != State::Passive);
    }
}

fn apply(h: &mut Harness, a: &Action) {
    match a {
        Action::Commands(en) => {
            h.autonomy_commands(*en);
        }
        Action::Random(vehicle, id, data) => {
            let bus = if *vehicle {
                Bus::Vehicle
            } else {
                Bus::Autonomy
            };
            h.frame(bus, CanFrame::standard(*id, data).unwrap());
        }
        Action::Speed(v) => {
            h.wheel_speed(*v);
        }
        Action::Steering(a) => {
            let r = SteeringReport {
                angle: Some(*a),
                speed: 1.0,
                ..Default::default()
            };
            h.frame(Bus::Vehicle, r.encode().unwrap());
        }
        Action::Trigger(vehicle) => {
            let bus = if *vehicle {
                Bus::Vehicle
            } else {
                Bus::Autonomy
            };
            h.frame(bus, trigger_frame());
        }
        Action::Reset(right, vehicle) => {
            let token = if *right {
                h.sup.settings().reset_token
            } else {
                99
            };
            let bus = if *vehicle {
                Bus::Vehicle
            } else {
                Bus::Autonomy
            };
            h.frame(bus, reset_frame(token));
        }
        Action::Local => {
            h.sup.handle_local_trigger(h.now, LocalTrigger::Gpio);
            h.drain();
        }
        Action::Tick => {
            h.sup.handle_tick(h.now);
            h.drain();
        }
    }
}

proptest! {
    #![proptest_config(estop_test_support::config(256))]

    /// For any frames at any times: no autonomy frame reaches the vehicle while the gateway
    /// drives, its commands keep EN set, IGNORE clear, COUNT continuous and every value inside
    /// the limits, it leaves a stop only at standstill, and nothing panics.
    #[test]
    fn supervisor_invariants(steps in proptest::collection::vec((0u64..30_000, action()), 1..300)) {
        let mut h = Harness::new();
        let mut checker = Checker::new();
        for (dt_us, a) in &steps {
            h.now += Duration::from_micros(*dt_us);
            let before = h.outputs.len();
            apply(&mut h, a);
            h.sup.handle_tick(h.now);
            h.drain();
            let new: Vec<Output> = h.outputs[before..].iter().map(|(_, o)| o.clone()).collect();
            checker.check(h.now, &h.sup, &new);
        }
    }

    /// With the loop ticking every few milliseconds, the gateway's commands never pause longer
    /// than one command period plus one tick while it drives, whatever arrives meanwhile.
    #[test]
    fn commands_never_pause_while_driving(
        steps in proptest::collection::vec((0u64..3_000, action()), 50..400),
    ) {
        let mut h = Harness::new();
        let mut checker = Checker::new();
        let first = h.frame(Bus::Autonomy, trigger_frame());
        checker.check(h.now, &h.sup, &first);
        let period = h.sup.settings().command_period;
        let mut last = [h.now; 3];
        for (dt_us, a) in &steps {
            h.now += Duration::from_micros(*dt_us);
            let before = h.outputs.len();
            // Never a reset here: the gateway drives throughout.
            if !matches!(a, Action::Reset(..)) {
                apply(&mut h, a);
            }
            h.sup.handle_tick(h.now);
            h.drain();
            let new: Vec<Output> = h.outputs[before..].iter().map(|(_, o)| o.clone()).collect();
            checker.check(h.now, &h.sup, &new);
            for o in &new {
                if let Output::Transmit { bus: Bus::Vehicle, frame } = o
                    && let Some(i) = WATCHED.iter().position(|&w| Some(w) == frame.standard_data_id())
                {
                    last[i] = h.now;
                }
            }
            for t in last {
                prop_assert!(h.now - t <= period + Duration::from_micros(3_000));
            }
        }
    }
}

/// A harness with the real path-tracking controller (estop-core's `Controller`), a pose at
/// x = 0 heading +x at 13.4 m/s and a straight 70 m SafePath, planned and ready.
fn tracking_harness() -> (Harness, PlanRequest) {
    let s = Settings::default();
    let tracking = crate::stop::tracking::PathTracking::from_settings(&s)
        .unwrap()
        .unwrap();
    let mut h = Harness::new();
    h.sup = Supervisor::with_tracker(s, Box::new(tracking)).unwrap();
    send_pose(&mut h, 1, 0.0, 13.4);
    h.wheel_speed(13.4);
    let path: Vec<(f64, f64)> = (0..15).map(|i| (5.0 * f64::from(i), 0.0)).collect();
    send_path(&mut h, 1, 1, &path);
    let outs = h.advance(2 * MS);
    let request = outs
        .iter()
        .find_map(|o| match o {
            Output::Plan(r) => Some((**r).clone()),
            _ => None,
        })
        .unwrap();
    run_plans(&mut h, &outs);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);
    (h, request)
}

fn plan_requests(outs: &[Output]) -> Vec<PlanRequest> {
    outs.iter()
        .filter_map(|o| match o {
            Output::Plan(r) => Some((**r).clone()),
            _ => None,
        })
        .collect()
}

/// A car that follows the plan exactly asks for no replan; one that does not slow down (the
/// brakes do nothing) does, from its actual state, on the tracker's clock, at most once per
/// `replan.interval`, and the tracker follows the new plan (REPLANS in EstopStatus).
#[test]
fn the_tracking_stop_replans_from_the_actual_state_when_it_differs_materially() {
    // On the plan: positions and speeds from the planned trajectory itself.
    let (mut h, request) = tracking_harness();
    let plan = request.execute().result.unwrap().trajectory;
    h.frame(Bus::Vehicle, trigger_frame());
    assert_eq!(h.sup.state(), State::Active);
    let mut stamp = 2u8;
    for _ in 0..150 {
        let t = (h.now - request.origin).as_secs_f64();
        let s = plan.state(t);
        send_pose(&mut h, stamp, s.position.x, s.speed());
        h.wheel_speed(s.speed());
        let outs = h.advance(10 * MS);
        assert!(plan_requests(&outs).is_empty(), "replan while on the plan");
        stamp = stamp.wrapping_add(1);
    }
    assert_eq!(h.sup.replans(), 0);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);

    // Not slowing down.
    let (mut h, request) = tracking_harness();
    let trigger = h.now;
    h.frame(Bus::Vehicle, trigger_frame());
    let mut requests = Vec::new();
    let mut stamp = 2u8;
    while h.now < trigger + Duration::from_millis(1500) {
        let x = 13.4 * h.now.as_secs_f64();
        send_pose(&mut h, stamp, x, 13.4);
        h.wheel_speed(13.4);
        let outs = h.advance(10 * MS);
        for r in plan_requests(&outs) {
            requests.push((h.now, r));
        }
        run_plans(&mut h, &outs);
        stamp = stamp.wrapping_add(1);
    }
    assert!(!requests.is_empty(), "no replan");
    for w in requests.windows(2) {
        assert!(w[1].0 - w[0].0 >= h.sup.settings().replan.interval);
    }
    let (at, first) = &requests[0];
    // From the measured state, on the clock of the plan followed since the trigger.
    assert!(
        (first.position.x - 13.4 * at.as_secs_f64()).abs() < 0.2,
        "{first:?}"
    );
    assert!((first.speed - 13.4).abs() < 0.01);
    assert_eq!(first.origin, request.origin);
    assert!(
        first.options.start_acceleration < 0.0,
        "starts braking as planned"
    );
    let events = h.events();
    let requested = events
        .iter()
        .filter_map(|e| match e {
            Event::ReplanRequested { speed_error, .. } => Some(*speed_error),
            _ => None,
        })
        .collect::<Vec<_>>();
    assert_eq!(requested.len(), requests.len());
    assert!(
        requested
            .iter()
            .all(|e| *e > h.sup.settings().replan.speed_error)
    );
    let followed = events
        .iter()
        .filter(|e| matches!(e, Event::Replanned { .. }))
        .count();
    assert_eq!(usize::from(h.sup.replans()), followed);
    assert_eq!(followed, requests.len());
    assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);
    let outs = h.advance(100 * MS);
    let status = outs
        .iter()
        .find_map(|o| match o {
            Output::Transmit {
                bus: Bus::Autonomy,
                frame,
            } if EstopStatus::matches(frame) => EstopStatus::decode(frame).ok(),
            _ => None,
        })
        .unwrap();
    assert_eq!(usize::from(status.replans), followed);
}

/// The INS falls silent during the stop: once its last pose is older than
/// `measurement_max_age` the tracker rejects the measurement, and the straight fallback takes
/// over for good, from the deceleration being commanded (the brake does not let go).
#[test]
fn a_lost_pose_hands_the_tracking_stop_over_to_the_fallback() {
    let (mut h, _) = tracking_harness();
    h.frame(Bus::Vehicle, trigger_frame());
    let mut stamp = 2u8;
    for _ in 0..50 {
        let x = 13.4 * h.now.as_secs_f64();
        send_pose(&mut h, stamp, x, 13.0);
        h.wheel_speed(13.0);
        h.advance(10 * MS);
        stamp = stamp.wrapping_add(1);
    }
    assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);
    let braking = h.sup.command().brake_torque;
    assert!(braking > 0.0);
    // No more poses; the wheel speed keeps coming.
    let mut brake = Vec::new();
    let mut source = Vec::new();
    for _ in 0..40 {
        h.wheel_speed(13.0);
        h.advance(10 * MS);
        brake.push(h.sup.command().brake_torque);
        source.push(h.sup.plan_source(h.now));
    }
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackTracker);
    // One braking model: the deceleration the tracker commanded is the one the fallback
    // continues from, so across the switch (and after it) the deceleration moves no faster
    // than the jerk limit allows over the 10 ms between samples.
    let s = h.sup.settings().clone();
    let switch = source
        .iter()
        .position(|p| *p == PlanSource::FallbackTracker)
        .unwrap();
    let mut previous = s.vehicle.deceleration_from(if switch == 0 {
        braking
    } else {
        brake[switch - 1]
    });
    for (k, torque) in brake.iter().enumerate().skip(switch) {
        let a = s.vehicle.deceleration_from(*torque);
        assert!(
            (a - previous).abs() <= s.fallback.jerk * 0.010 + 1e-9,
            "sample {k}: deceleration {previous} → {a} m/s² (switch at {switch})"
        );
        previous = a;
    }
    assert_eq!(h.sup.state(), State::Active);
    let fallbacks = h
        .events()
        .into_iter()
        .filter(|e| matches!(e, Event::TrackerFallback { .. }))
        .count();
    assert_eq!(fallbacks, 1);
    // The brake never dropped below half of what the tracker was braking with.
    assert!(
        brake.iter().all(|b| *b >= 0.5 * braking),
        "{braking} then {brake:?}"
    );
    // A pose coming back does not return to tracking.
    let x = 13.4 * h.now.as_secs_f64();
    send_pose(&mut h, stamp, x, 13.0);
    h.advance(10 * MS);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackTracker);
}

/// The INS pose jumps 2 m sideways during the stop and stays there (a GNSS correction or a
/// faulty INS): the jumped pose is not steered by; the straight fallback takes over once, for
/// good, and the brake does not let go.
#[test]
fn a_pose_jump_during_the_tracking_stop_hands_it_over_to_the_fallback() {
    let send = |h: &mut Harness, stamp: u8, y: f64| {
        let x = 13.0 * h.now.as_secs_f64();
        let p = Pose {
            x,
            y,
            stamp,
            valid: true,
        };
        let m = PoseMotion {
            heading: 0.0,
            speed: 13.0,
            yaw_rate: 0.0,
            stamp,
        };
        h.frame(Bus::Autonomy, p.encode().unwrap());
        h.frame(Bus::Autonomy, m.encode().unwrap());
        h.wheel_speed(13.0);
        h.advance(10 * MS);
    };
    let (mut h, _) = tracking_harness();
    h.frame(Bus::Vehicle, trigger_frame());
    let mut stamp = 2u8;
    for _ in 0..50 {
        send(&mut h, stamp, 0.0);
        stamp = stamp.wrapping_add(1);
    }
    // Driving on the path: the 10 ms poses agree with the carried-forward ones.
    assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);
    let braking = h.sup.command().brake_torque;
    let steering = h.sup.command().steering_wheel_angle;
    assert!(braking > 0.0);
    let mut brake = Vec::new();
    for _ in 0..100 {
        send(&mut h, stamp, 2.0);
        stamp = stamp.wrapping_add(1);
        brake.push(h.sup.command().brake_torque);
        // Straight ahead, steering held: never toward the jumped pose.
        assert!((h.sup.command().steering_wheel_angle - steering).abs() < 1e-9);
    }
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackTracker);
    assert_eq!(h.sup.state(), State::Active);
    let fallbacks: Vec<_> = h
        .events()
        .into_iter()
        .filter(|e| matches!(e, Event::TrackerFallback { .. }))
        .collect();
    assert_eq!(fallbacks, [Event::TrackerFallback { fault: "pose_jump" }]);
    assert!(
        brake.iter().all(|b| *b >= 0.5 * braking),
        "{braking} then {brake:?}"
    );
}

/// A pose jump while PASSIVE is a new pose like any other: it does not prevent tracking.
#[test]
fn a_pose_jump_before_the_trigger_is_not_held_against_the_stop() {
    let (mut h, _) = tracking_harness();
    send_pose(&mut h, 2, 3.0, 13.4);
    h.advance(10 * MS);
    h.frame(Bus::Vehicle, trigger_frame());
    send_pose(&mut h, 3, 3.0 + 0.134, 13.4);
    h.wheel_speed(13.4);
    h.advance(10 * MS);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);
}

/// python/estop/estop.dbc: any frame with EstopTrigger's ID triggers, however short or corrupt.
#[test]
fn a_malformed_trigger_frame_still_triggers() {
    for data in [&[][..], &[0xFF][..], &[0xFF; 8][..]] {
        let mut h = Harness::new();
        h.autonomy_commands(true);
        h.advance(5 * MS);
        assert!(h.sup.is_armed());
        let frame = CanFrame::new(crate::frame::CanId::Standard(EstopTrigger::ID), data).unwrap();
        h.frame(Bus::Autonomy, frame);
        assert_eq!(h.sup.state(), State::Active, "{data:?}");
    }
}

/// COUNT is optional: an autonomy that never rolls it is alive while its commands come.
#[test]
fn an_autonomy_without_rolling_counters_is_judged_by_its_frames() {
    let mut h = Harness::new();
    for _ in 0..100 {
        h.counts = [0; 3];
        h.autonomy_commands(true);
        h.advance(20 * MS);
    }
    assert!(h.sup.is_armed());
    assert_eq!(h.sup.state(), State::Passive);
}

/// Once the counter rolls, a frozen counter (a hung controller retransmitting its last frame)
/// is silence: the stop begins one command timeout after the last frame that rolled it.
#[test]
fn a_frozen_counter_is_silence() {
    let mut h = Harness::new();
    for _ in 0..10 {
        h.autonomy_commands(true);
        h.advance(20 * MS);
    }
    assert!(h.sup.is_armed());
    // The first frame below still rolls the counter; the ones after it repeat it.
    let last_rolled = h.now;
    let frozen = h.counts;
    for _ in 0..10 {
        h.counts = frozen;
        h.autonomy_commands(true);
        h.advance(10 * MS);
        if h.sup.state() == State::Active {
            break;
        }
    }
    assert_eq!(h.sup.state(), State::Active);
    assert_eq!(h.sup.cause(), Cause::CommandTimeout);
    let timeout = h.sup.settings().command_timeout;
    let triggered = h
        .outputs
        .iter()
        .find(|(_, o)| matches!(o, Output::Event(Event::Triggered { .. })))
        .map(|(t, _)| *t)
        .unwrap();
    assert!(triggered >= last_rolled + timeout && triggered <= last_rolled + timeout + 20 * MS);
}

/// A stop interrupted by a restart (the gateway's stop marker) resumes at once, unarmed and
/// without a plan: the straight fallback, cause Resumed, until a reset.
#[test]
fn a_resumed_stop_is_the_fallback_and_ends_like_any_other() {
    let mut h = Harness::new();
    assert!(!h.sup.is_armed());
    h.sup.handle_local_trigger(h.now, LocalTrigger::Resume);
    assert_eq!(h.sup.state(), State::Active);
    assert_eq!(h.sup.cause(), Cause::Resumed);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackNoPath);
    // Commands go out at once, with EN, before any report has arrived.
    let outs = h.drain();
    let brake: Vec<_> = outs
        .iter()
        .filter_map(|o| match o {
            Output::Transmit {
                bus: Bus::Vehicle,
                frame,
            } if BrakeCmd::matches(frame) => BrakeCmd::decode(frame).ok(),
            _ => None,
        })
        .collect();
    assert!(!brake.is_empty() && brake.iter().all(|b| b.enable));
    // The car slows to a standstill; the stop is then held until a reset as usual.
    let mut v = 11.6f64;
    while h.sup.state() == State::Active && h.now < Duration::from_secs(10) {
        h.wheel_speed(v);
        h.advance(10 * MS);
        v = (v - 0.06).max(0.0);
    }
    assert_eq!(h.sup.state(), State::Stopped);
}

// ---------------------------------------------------------------------------------------------
// Boundaries of the decisions: each test pins one that mutation testing (`make mutants`)
// found unchecked.

/// The gateway's own commands go out every command period, not on every tick.
#[test]
fn own_commands_go_out_once_per_command_period() {
    let mut h = Harness::new();
    h.drive(100 * MS, 10.0);
    h.frame(Bus::Autonomy, trigger_frame());
    let t0 = h.now;
    for _ in 0..500 {
        h.wheel_speed(10.0);
        h.advance(2 * MS);
    }
    let period = h.sup.settings().command_period;
    for id in WATCHED {
        let times: Vec<Duration> = h.own(id).into_iter().map(|(t, _)| t).collect();
        // At the trigger, then every 20 ms for 1 s.
        assert_eq!(times.len(), 51, "{id:#x}");
        assert_eq!(times[0], t0);
        assert!(
            times.windows(2).all(|w| w[1] - w[0] == period),
            "{id:#x}: {times:?}"
        );
    }
}

/// PASSIVE runs no control step: the stop controller's command stays the default, nothing of
/// the gateway's own reaches the vehicle; ACTIVE, the command is renewed every control period.
#[test]
fn passive_runs_no_control_step() {
    let mut h = Harness::new();
    h.drive(200 * MS, 10.0);
    assert_eq!(*h.sup.command(), Command::default());
    assert!(WATCHED.iter().all(|&id| h.own(id).is_empty()));
    h.frame(Bus::Autonomy, trigger_frame());
    let mut torques = Vec::new();
    for _ in 0..20 {
        h.wheel_speed(10.0);
        h.advance(2 * MS);
        torques.push(h.sup.command().brake_torque);
    }
    // The straight stop ramps its deceleration up at the jerk limit: a new torque each step.
    assert!(torques.windows(2).all(|w| w[1] > w[0]), "{torques:?}");
}

fn last_status(h: &Harness) -> EstopStatus {
    h.outputs
        .iter()
        .rev()
        .find_map(|(_, o)| match o {
            Output::Transmit {
                bus: Bus::Autonomy,
                frame,
            } if EstopStatus::matches(frame) => EstopStatus::decode(frame).ok(),
            _ => None,
        })
        .unwrap()
}

/// BLOCKED counts the autonomy's frames the takeover blocks; the DBW commands the vehicle bus
/// echoes are blocked too but are not the autonomy's. A reset clears it.
#[test]
fn only_the_autonomys_blocked_frames_are_counted() {
    let mut h = Harness::new();
    h.drive(100 * MS, 0.0);
    h.frame(Bus::Autonomy, trigger_frame());
    for i in 0..5u8 {
        let out = h.frame(Bus::Autonomy, CanFrame::standard(0x300, &[i]).unwrap());
        assert!(out.is_empty());
    }
    for i in 0..7u8 {
        let out = h.frame(
            Bus::Vehicle,
            CanFrame::standard(BrakeCmd::ID, &[i; 8]).unwrap(),
        );
        assert!(
            out.is_empty(),
            "a DBW command is never echoed to the autonomy"
        );
    }
    h.advance(100 * MS);
    assert_eq!(last_status(&h).blocked, 5);
    assert_eq!(h.sup.stats().blocked, 5);
    // PASSIVE blocks nothing and counts nothing.
    for _ in 0..200 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    assert_eq!(h.sup.state(), State::Stopped);
    h.frame(Bus::Vehicle, reset_frame(h.sup.settings().reset_token));
    assert_eq!(h.sup.state(), State::Passive);
    h.frame(Bus::Autonomy, CanFrame::standard(0x300, &[1]).unwrap());
    h.advance(100 * MS);
    assert_eq!(last_status(&h).blocked, 0);
}

/// Silence triggers strictly after `command_timeout` past the oldest watched command: not at
/// the timeout itself, one nanosecond after it; `poll_timeout` asks for the tick exactly then.
#[test]
fn silence_triggers_just_after_the_timeout_of_the_oldest_command() {
    let timeout = Settings::default().command_timeout;
    for late in [Duration::ZERO, Duration::from_nanos(1)] {
        let mut h = Harness::new();
        h.autonomy_commands(true);
        let seen = h.now;
        assert!(h.sup.is_armed());
        // The steering command keeps coming: the brake and throttle commands' silence counts.
        let steering = SteeringCmd {
            enable: true,
            ..Default::default()
        };
        h.advance(20 * MS);
        h.frame(Bus::Autonomy, steering.encode().unwrap());
        let deadline = seen + timeout + Duration::from_nanos(1);
        h.advance(deadline - Duration::from_nanos(1) - h.now);
        assert_eq!(h.sup.poll_timeout(), deadline);
        assert_eq!(h.sup.timers().get(Timer::Silence), Some(deadline));
        assert_eq!(h.sup.state(), State::Passive);
        h.now += Duration::from_nanos(1) + late;
        h.sup.handle_tick(h.now);
        assert_eq!(h.sup.state(), State::Active, "{late:?} after the deadline");
        assert_eq!(h.sup.cause(), Cause::CommandTimeout);
        assert_eq!(h.sup.timers().get(Timer::Silence), None);
    }
}

/// The clock starts at the first tick; a late tick counts every whole control period it
/// skipped and puts the next step back on the period grid.
#[test]
fn the_control_clock_starts_at_the_first_tick_and_keeps_its_grid() {
    let mut sup = Supervisor::new(Settings::default()).unwrap();
    assert_eq!(sup.poll_timeout(), Duration::ZERO);
    let t0 = 7 * MS;
    sup.handle_tick(t0);
    let period = sup.settings().control_period;
    assert_eq!(sup.timers().get(Timer::Control), Some(t0 + period));
    assert_eq!(
        sup.timers().get(Timer::Status),
        Some(t0 + sup.settings().status_period)
    );
    assert_eq!(sup.poll_timeout(), t0 + period);
    assert_eq!(sup.timers().get(Timer::Command), None);
    // On time: no miss. 7 periods and a half late: 7 misses, next step on the grid.
    sup.handle_tick(t0 + period);
    assert_eq!(sup.deadline_misses(), 0);
    let due = t0 + 2 * period;
    sup.handle_tick(due + 7 * period + period / 2);
    assert_eq!(sup.deadline_misses(), 7);
    assert_eq!(sup.timers().get(Timer::Control), Some(due + 8 * period));
    assert_eq!(sup.stats().deadline_misses, 7);
    // An early tick changes nothing.
    sup.handle_tick(due + 7 * period + period / 2 + Duration::from_nanos(1));
    assert_eq!(sup.timers().get(Timer::Control), Some(due + 8 * period));
    assert_eq!(sup.deadline_misses(), 7);
}

/// The heartbeat: one EstopStatus on each bus every status period, counter rolling, and the
/// status says what the supervisor is (armed only while PASSIVE).
#[test]
fn the_heartbeat_reports_the_state_every_status_period() {
    let mut h = Harness::new();
    h.drive(100 * MS, 5.0);
    let statuses = |h: &Harness| -> Vec<(Duration, EstopStatus)> {
        h.outputs
            .iter()
            .filter_map(|(t, o)| match o {
                Output::Transmit {
                    bus: Bus::Vehicle,
                    frame,
                } if EstopStatus::matches(frame) => Some((*t, EstopStatus::decode(frame).unwrap())),
                _ => None,
            })
            .collect()
    };
    let s = statuses(&h);
    assert_eq!(s.len(), 2, "at 0 and 100 ms");
    assert_eq!(s[1].0 - s[0].0, h.sup.settings().status_period);
    assert_eq!((s[0].1.counter, s[1].1.counter), (0, 1));
    assert!(s[1].1.armed && s[1].1.state == StateCode::Passive);
    h.frame(Bus::Autonomy, trigger_frame());
    h.advance(100 * MS);
    let last = statuses(&h).last().unwrap().1;
    assert_eq!(last.state, StateCode::Active);
    assert!(!last.armed, "armed is reported only while PASSIVE");
    assert_eq!(last.cause, Cause::TriggerFrame);
    assert_eq!(last.plan_source, PlanSource::FallbackNoPath);
}

/// A tracker that is always far off the plan (so the supervisor keeps asking for replans) and
/// takes or refuses the replans it is handed, counting them.
struct OffPlan {
    accept: bool,
    handed: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl StopController for OffPlan {
    fn step(&mut self, _now: Duration, m: &Measurement) -> Command {
        let mut c = Command {
            brake_torque: 800.0,
            status: Status::Tracking,
            ..Command::default()
        };
        c.tracking.reference_speed = m.speed - 1.0;
        c
    }

    fn replan(&mut self, _plan: ReadyPlan) -> bool {
        self.handed
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        self.accept
    }

    fn planned_acceleration(&self) -> Option<f64> {
        Some(-1.5)
    }
}

struct OffPlanFactory(bool, std::sync::Arc<std::sync::atomic::AtomicUsize>);

impl TrackerFactory for OffPlanFactory {
    fn tracker(
        &mut self,
        _plan: &ReadyPlan,
        _now: Duration,
        _m: &Measurement,
    ) -> Option<Box<dyn StopController>> {
        Some(Box::new(OffPlan {
            accept: self.0,
            handed: self.1.clone(),
        }))
    }
}

/// A harness whose trigger tracks a ready plan with `factory`'s tracker.
fn harness_with(factory: Box<dyn TrackerFactory>) -> Harness {
    let mut h = Harness::new();
    h.sup = Supervisor::with_tracker(Settings::default(), factory).unwrap();
    send_pose(&mut h, 1, 100.0, 13.4);
    h.wheel_speed(13.4);
    let path: Vec<(f64, f64)> = (0..8).map(|i| (100.0 + 10.0 * f64::from(i), 0.0)).collect();
    send_path(&mut h, 5, 1, &path);
    let outs = h.advance(2 * MS);
    run_plans(&mut h, &outs);
    h
}

/// A replan is handed to the tracker, and counted (REPLANS, the Replanned event) only when
/// the tracker follows it; a failed replan is reported and changes nothing.
#[test]
fn replans_are_counted_only_when_the_tracker_follows_them() {
    for accept in [true, false] {
        let handed = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut h = harness_with(Box::new(OffPlanFactory(accept, handed.clone())));
        assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);
        // Off the plan from the first step, at the trigger: a replan at once.
        let mut outs = h.frame(Bus::Vehicle, trigger_frame());
        send_pose(&mut h, 2, 100.1, 13.4);
        h.wheel_speed(13.4);
        outs.extend(h.advance(2 * MS));
        let requests = plan_requests(&outs);
        assert_eq!(requests.len(), 1, "off the plan: one replan");
        assert_eq!(requests[0].options.start_acceleration, -1.5);
        run_plans(&mut h, &outs);
        assert_eq!(handed.load(std::sync::atomic::Ordering::SeqCst), 1);
        let followed = h
            .events()
            .iter()
            .filter(|e| matches!(e, Event::Replanned { .. }))
            .count();
        assert_eq!(
            (h.sup.replans(), followed),
            if accept { (1, 1) } else { (0, 0) }
        );
        // A replan that fails is reported; the tracker keeps its plan.
        let request = PlanRequest {
            points: vec![Point::zeros(), Point::zeros()],
            ..requests[0].clone()
        };
        let mut h2 = harness_with(Box::new(OffPlanFactory(accept, handed.clone())));
        let outs = h2.frame(Bus::Vehicle, trigger_frame());
        let id = plan_requests(&outs)[0].id;
        h2.sup
            .handle_plan(h2.now, PlanRequest { id, ..request }.execute());
        h2.drain();
        assert!(
            h2.events()
                .iter()
                .any(|e| matches!(e, Event::PlanFailed { id: i, .. } if *i == id))
        );
        assert_eq!(h2.sup.replans(), 0);
        assert_eq!(h2.sup.plan_source(h2.now), PlanSource::SafePath);
    }
}

/// A tracker factory that cannot follow the ready plan: the trigger falls back, and says so.
#[test]
fn a_plan_the_tracker_cannot_follow_is_the_fallback_no_tracker() {
    struct Refuses;
    impl TrackerFactory for Refuses {
        fn tracker(
            &mut self,
            _plan: &ReadyPlan,
            _now: Duration,
            _m: &Measurement,
        ) -> Option<Box<dyn StopController>> {
            None
        }
    }
    let mut h = harness_with(Box::new(Refuses));
    assert_eq!(h.sup.plan_source(h.now), PlanSource::SafePath);
    h.frame(Bus::Vehicle, trigger_frame());
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackNoTracker);
    assert!(h.events().contains(&Event::Triggered {
        cause: Cause::TriggerFrame,
        source: PlanSource::FallbackNoTracker
    }));
}

/// A stop is committed to the SafePath it started with: paths arriving during the stop are not
/// taken in, and the autonomy's commands blocked during it are neither signs of life nor the
/// steering held at the next stop.
#[test]
fn nothing_from_the_autonomy_is_taken_in_during_a_stop() {
    let mut h = Harness::new();
    h.drive(100 * MS, 0.0);
    let armed = h.events().iter().filter(|e| **e == Event::Armed).count();
    assert_eq!(armed, 1, "armed once");
    send_pose(&mut h, 1, 0.0, 0.0);
    h.frame(Bus::Autonomy, trigger_frame());
    send_path(&mut h, 9, 1, &[(0.0, 0.0), (10.0, 0.0), (20.0, 0.0)]);
    assert!(
        !h.events()
            .iter()
            .any(|e| matches!(e, Event::PathReceived { .. }))
    );
    // The autonomy steers hard while blocked.
    let steer = SteeringCmd {
        angle: 4.0,
        enable: true,
        count: h.counts[2],
        ..Default::default()
    };
    h.frame(Bus::Autonomy, steer.encode().unwrap());
    assert_eq!(h.events().iter().filter(|e| **e == Event::Armed).count(), 1);
    for _ in 0..200 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    assert_eq!(h.sup.state(), State::Stopped);
    h.frame(Bus::Vehicle, reset_frame(h.sup.settings().reset_token));
    assert_eq!(h.sup.state(), State::Passive);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackNoPath);
    // The next stop holds the last forwarded steering command (0.3 rad at the wheel), not the
    // blocked one.
    h.sup.handle_local_trigger(h.now, LocalTrigger::Signal);
    let held = h.sup.command().steering_wheel_angle;
    assert!((held - 0.3).abs() < 1e-3, "{held}");
}

/// What the shell logs: the measured speed (None until a source is fresh, None again once it
/// is stale), and the counters.
#[test]
fn the_accessors_report_the_measured_state() {
    let mut h = Harness::new();
    assert_eq!(h.sup.speed(h.now), None);
    h.wheel_speed(12.5);
    let v = h.sup.speed(h.now).unwrap();
    assert!((v - 12.5).abs() < 0.01, "{v}");
    h.advance(h.sup.settings().measurement_max_age + 10 * MS);
    assert_eq!(h.sup.speed(h.now), None);
    assert_eq!(*h.sup.stats(), Stats::default());
    assert_eq!(h.sup.settings(), &Settings::default());
}

/// The measured road-wheel angle (SteeringReport) is what the fallback holds, before the
/// autonomy's last command; the Gyro's yaw rate is what carries the pose forward.
#[test]
fn the_reports_are_the_measurement() {
    let mut h = Harness::new();
    h.drive(60 * MS, 10.0);
    let ratio = h.sup.settings().vehicle.steering_ratio;
    let report = SteeringReport {
        angle: Some(1.2),
        speed: 10.0,
        ..Default::default()
    };
    h.frame(Bus::Vehicle, report.encode().unwrap());
    h.frame(Bus::Autonomy, trigger_frame());
    let held = h.sup.command().steering_wheel_angle;
    assert!(
        (held - 1.2).abs() < 1e-3,
        "{held} (the autonomy's last command was 0.3)"
    );
    assert!((h.sup.command().steering_angle - 1.2 / ratio).abs() < 1e-4);
    // The Gyro: a plan asked for 22 ms after a pose with no yaw rate starts turned by the
    // Gyro's yaw rate times 22 ms (the INS's own yaw rate, 0, is overridden).
    let mut h = Harness::new();
    send_pose(&mut h, 1, 100.0, 13.4);
    let pose_time = h.now;
    h.wheel_speed(13.4);
    let gyro = Gyro {
        roll_rate: 0.0,
        yaw_rate: 0.5,
    };
    h.frame(Bus::Vehicle, gyro.encode().unwrap());
    h.now += 20 * MS;
    let path: Vec<(f64, f64)> = (0..8).map(|i| (110.0 + 10.0 * f64::from(i), 0.0)).collect();
    send_path(&mut h, 5, 1, &path);
    let request = plan_requests(&h.advance(2 * MS)).remove(0);
    let dt = (request.start - pose_time).as_secs_f64();
    assert!(dt > 0.02, "{dt}");
    assert!(
        (request.heading - 0.5 * dt).abs() < 1e-4,
        "{} vs {}",
        request.heading,
        0.5 * dt
    );
}

/// Park is asked for once STOPPED, never while the car is still being braked.
#[test]
fn park_is_asked_for_only_when_stopped() {
    let mut h = Harness::new();
    h.drive(100 * MS, 3.0);
    h.frame(Bus::Autonomy, trigger_frame());
    for _ in 0..100 {
        h.wheel_speed(3.0);
        h.advance(2 * MS);
    }
    assert_eq!(h.sup.state(), State::Active);
    assert!(h.own(GearCmd::ID).is_empty(), "no Park while braking");
    for _ in 0..200 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    assert_eq!(h.sup.state(), State::Stopped);
    assert!(!h.own(GearCmd::ID).is_empty());
}

/// A reset ends the takeover: no more commands of the gateway's own, no command timer, and
/// the supervisor's debug view says so.
#[test]
fn a_reset_ends_the_takeover() {
    let mut h = Harness::new();
    h.drive(100 * MS, 0.0);
    h.frame(Bus::Autonomy, trigger_frame());
    assert!(
        format!("{:?}", h.sup).contains("state: Active"),
        "{:?}",
        h.sup
    );
    assert!(
        format!("{:?}", h.sup).contains("source: FallbackNoPath"),
        "{:?}",
        h.sup
    );
    for _ in 0..200 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    h.frame(Bus::Vehicle, reset_frame(h.sup.settings().reset_token));
    assert_eq!(h.sup.state(), State::Passive);
    assert_eq!(h.sup.timers().get(Timer::Command), None);
    let before = h.own(BrakeCmd::ID).len();
    for _ in 0..100 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    assert_eq!(
        h.own(BrakeCmd::ID).len(),
        before,
        "commands after the reset"
    );
    let debug = format!("{:?}", h.sup);
    assert!(
        debug.contains("state: Passive") && debug.contains("source: None"),
        "{debug}"
    );
    assert!(debug.contains("armed: false"), "{debug}");
}

/// The settings the supervisor was made with are the ones it reports.
#[test]
fn the_settings_are_the_ones_given() {
    let s = Settings {
        reset_token: 0x1234_5678,
        command_timeout: Duration::from_millis(40),
        ..Settings::default()
    };
    let sup = Supervisor::new(s.clone()).unwrap();
    assert_eq!(sup.settings(), &s);
    assert!(
        Supervisor::new(Settings {
            command_timeout: Duration::ZERO,
            ..Settings::default()
        })
        .is_err()
    );
}

/// Jobs of a stop are forgotten when it ends: the answer to a replan asked for before the
/// hand-over to the fallback is neither followed nor reported, and after the reset a new path
/// is planned at once.
#[test]
fn a_stops_jobs_end_with_it() {
    let handed = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut h = harness_with(Box::new(OffPlanFactory(true, handed.clone())));
    let outs = h.frame(Bus::Vehicle, trigger_frame());
    let replan = plan_requests(&outs).remove(0);
    // The INS pose jumps: the fallback takes over.
    send_pose(&mut h, 2, 130.0, 13.4);
    h.wheel_speed(13.4);
    h.advance(2 * MS);
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackTracker);
    let failed = PlanRequest {
        points: vec![Point::zeros(), Point::zeros()],
        ..replan.clone()
    };
    h.sup.handle_plan(h.now, failed.execute());
    h.sup.handle_plan(h.now, replan.execute());
    let outs = h.drain();
    assert!(outs.is_empty(), "{outs:?}");
    assert_eq!(handed.load(std::sync::atomic::Ordering::SeqCst), 0);
    // A job asked for during a stop still running at the reset is not waited for.
    let mut h = harness_with(Box::new(OffPlanFactory(true, handed.clone())));
    let outs = h.frame(Bus::Vehicle, trigger_frame());
    assert_eq!(plan_requests(&outs).len(), 1, "a replan under way");
    for _ in 0..200 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    assert_eq!(h.sup.state(), State::Stopped);
    h.frame(Bus::Vehicle, reset_frame(h.sup.settings().reset_token));
    send_pose(&mut h, 3, 100.0, 0.0);
    h.wheel_speed(0.0);
    let path: Vec<(f64, f64)> = (0..8).map(|i| (100.0 + 10.0 * f64::from(i), 0.0)).collect();
    send_path(&mut h, 6, 3, &path);
    let outs = h.advance(2 * MS);
    assert_eq!(
        plan_requests(&outs).len(),
        1,
        "the new path is planned at once"
    );
}

/// PLAN_READY: no before a plan is back, yes once it is, no again once the path is stale.
#[test]
fn plan_ready_says_whether_a_fresh_plan_is_ready() {
    let mut h = Harness::new();
    h.advance(100 * MS);
    assert!(!h.sup.plan_ready(h.now));
    assert!(!last_status(&h).plan_ready);
    send_pose(&mut h, 1, 100.0, 13.4);
    h.wheel_speed(13.4);
    let path: Vec<(f64, f64)> = (0..8).map(|i| (100.0 + 10.0 * f64::from(i), 0.0)).collect();
    send_path(&mut h, 5, 1, &path);
    assert!(!h.sup.plan_ready(h.now), "asked for, not back yet");
    let outs = h.advance(2 * MS);
    run_plans(&mut h, &outs);
    assert!(h.sup.plan_ready(h.now));
    h.advance(100 * MS);
    assert!(last_status(&h).plan_ready);
    h.advance(Duration::from_secs(1));
    assert!(!h.sup.plan_ready(h.now), "the path went stale");
    assert!(!last_status(&h).plan_ready);
}

/// A SafePath header sent during a stop opens nothing: its points after the reset complete no
/// path (a stop takes in no part of a path).
#[test]
fn a_path_header_during_a_stop_opens_nothing() {
    let mut h = Harness::new();
    send_pose(&mut h, 1, 0.0, 0.0);
    h.wheel_speed(0.0);
    h.frame(Bus::Autonomy, trigger_frame());
    let header = SafePathHeader {
        seq: 4,
        points: 2,
        pose_stamp: 1,
    };
    h.frame(Bus::Autonomy, header.encode().unwrap());
    for _ in 0..200 {
        h.wheel_speed(0.0);
        h.advance(2 * MS);
    }
    h.frame(Bus::Vehicle, reset_frame(h.sup.settings().reset_token));
    assert_eq!(h.sup.state(), State::Passive);
    send_pose(&mut h, 1, 0.0, 0.0);
    for (index, x) in [(0u8, 0.0), (1, 10.0)] {
        let p = SafePathPoint {
            seq: 4,
            index,
            x,
            y: 0.0,
        };
        h.frame(Bus::Autonomy, p.encode().unwrap());
    }
    assert!(
        !h.events()
            .iter()
            .any(|e| matches!(e, Event::PathReceived { .. })),
        "{:?}",
        h.events()
    );
    // The same path sent whole in PASSIVE is taken.
    send_path(&mut h, 5, 1, &[(0.0, 0.0), (10.0, 0.0)]);
    assert!(
        h.events()
            .contains(&Event::PathReceived { seq: 5, points: 2 })
    );
}

/// The points of a SafePath whose header came before the trigger, arriving during the stop,
/// complete nothing: the stop keeps the path it started with.
#[test]
fn a_paths_points_during_a_stop_complete_nothing() {
    let mut h = Harness::new();
    send_pose(&mut h, 1, 0.0, 5.0);
    h.wheel_speed(5.0);
    let header = SafePathHeader {
        seq: 8,
        points: 2,
        pose_stamp: 1,
    };
    h.frame(Bus::Autonomy, header.encode().unwrap());
    h.frame(Bus::Autonomy, trigger_frame());
    for (index, x) in [(0u8, 0.0), (1, 10.0)] {
        let p = SafePathPoint {
            seq: 8,
            index,
            x,
            y: 0.0,
        };
        h.frame(Bus::Autonomy, p.encode().unwrap());
    }
    assert!(
        !h.events()
            .iter()
            .any(|e| matches!(e, Event::PathReceived { .. })),
        "{:?}",
        h.events()
    );
    assert_eq!(h.sup.plan_source(h.now), PlanSource::FallbackNoPath);
}
