//! A simulated world around the sans-IO supervisor, on a simulated clock: the autonomy
//! (DBW commands at 50 Hz, SafePath at 5 Hz), the INS (Pose and PoseMotion at 50 Hz), the
//! DBW modules (reports at their real rates, the 100 ms command timeout) and a kinematic
//! vehicle with a first-order brake. The world plays the shell's part — it timestamps frames,
//! calls `handle_tick` by `poll_timeout`, runs planning jobs with a latency — and checks the
//! takeover invariants on every output:
//!
//! * while ACTIVE or STOPPED no autonomy DBW command reaches the vehicle bus;
//! * every command the vehicle bus carries has EN set and IGNORE and CLEAR clear, and stays
//!   inside the configured limits;
//! * each command ID's COUNT goes up by one per frame on the vehicle bus, across the takeover;
//! * while the gateway drives, no command ID goes silent for 100 ms (the DBW's timeout);
//! * pass-through frames (sequence-numbered, both directions) arrive once and in order.
//!
//! Scheduling stalls (the gateway descheduled for some milliseconds: frames queue and are
//! handled late, ticks are late) can be injected with a seeded generator.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::collections::VecDeque;
use std::time::Duration;

use estop_supervisor::codec::Message;
use estop_supervisor::codec::dbw_command::{BrakeCmd, BrakeCmdType, SteeringCmd, ThrottleCmd};
use estop_supervisor::codec::dbw_report::{Gyro, SteeringReport, WheelSpeed};
use estop_supervisor::codec::estop::{EstopReset, EstopTrigger, TriggerSource};
use estop_supervisor::codec::pose::{Pose, PoseMotion};
use estop_supervisor::codec::safe_path::{SafePathHeader, SafePathPoint};
use estop_supervisor::planning::PlanRequest;
use estop_supervisor::rules::is_dbw_command_id;
use estop_supervisor::stop::tracking::PathTracking;
use estop_supervisor::supervisor::{Event, LocalTrigger, Output, Settings, State, Supervisor};
use estop_supervisor::{Bus, CanFrame};

pub const MS: Duration = Duration::from_millis(1);
/// The DBW modules' command timeout.
pub const DBW_TIMEOUT: Duration = Duration::from_millis(100);
/// Pass-through test frames: a u64 sequence number, autonomy → vehicle and back.
pub const SEQ_A2V: u16 = 0x300;
pub const SEQ_V2A: u16 = 0x301;
/// Latency of a planning job.
pub const PLAN_LATENCY: Duration = Duration::from_millis(30);
pub const CRUISE: f64 = 13.4;
pub const TOKEN: u32 = 0x5AFE_57A2;
const COMMAND_IDS: [u16; 3] = [BrakeCmd::ID, ThrottleCmd::ID, SteeringCmd::ID];

/// The vehicle: kinematic single track, first-order brake (0.1 s).
#[derive(Debug, Clone, Copy)]
pub struct Car {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed: f64,
    pub brake: f64,
    pub road_wheel: f64,
}

/// Counters of everything checked.
#[derive(Debug, Default, Clone)]
pub struct Stats {
    pub violations: u64,
    pub first_violations: Vec<String>,
    pub autonomy_commands_in_takeover: u64,
    pub commands_delivered: u64,
    pub gateway_commands: u64,
    pub count_faults: u64,
    pub max_takeover_gap: Duration,
    pub a2v_sent_passive: u64,
    pub a2v_received: u64,
    pub v2a_sent: u64,
    pub v2a_received: u64,
    pub order_faults: u64,
    pub triggers: u64,
    pub stops: u64,
    pub resets: u64,
    pub plans: u64,
    pub stalls: u64,
    pub stalled_time: Duration,
    pub max_brake: f64,
    pub max_abs_steering_wheel: f64,
    pub distance: f64,
    /// Largest distance from the (straight) road's centre line y = 20 m, m.
    pub max_lateral: f64,
    pub frames_in: u64,
}

impl Stats {
    fn violation(&mut self, what: String) {
        self.violations += 1;
        if self.first_violations.len() < 10 {
            self.first_violations.push(what);
        }
    }
}

/// What the DBW modules last received per command ID.
#[derive(Debug, Clone, Copy, Default)]
struct Module {
    at: Option<Duration>,
    count: Option<u8>,
    frame: Option<CanFrame>,
}

/// A seeded xorshift generator (no dependency needed for a test's dice).
#[derive(Debug, Clone)]
pub struct Dice(u64);

impl Dice {
    pub fn new(seed: u64) -> Self {
        Dice(seed.max(1))
    }
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Scheduling stalls: each millisecond the gateway stalls with `probability` for 1 to
/// `max_ms` ms.
#[derive(Debug, Clone)]
pub struct Stalls {
    pub probability: f64,
    pub max_ms: u64,
    pub dice: Dice,
}

pub struct World {
    pub sup: Supervisor,
    pub now: Duration,
    pub car: Car,
    pub stats: Stats,
    /// The autonomy sends its commands.
    pub autonomy_alive: bool,
    /// The autonomy sends a SafePath (straight ahead).
    pub send_path: bool,
    /// The vehicle bus is bus-off: frames to and from the DBW side are lost.
    pub vehicle_bus_off: bool,
    /// The autonomy bus is bus-off: nothing from the autonomy side arrives (INS included).
    pub autonomy_bus_off: bool,
    pub stalls: Option<Stalls>,
    /// A babbling autonomy: every millisecond, each DBW command ID with a random COUNT and
    /// random content, EN set.
    pub babble: Option<Dice>,
    autonomy_counts: [u8; 3],
    stamp: u8,
    path_seq: u8,
    modules: [Module; 3],
    queue: VecDeque<(Bus, CanFrame)>,
    stall_until: Duration,
    plans: VecDeque<(Duration, PlanRequest)>,
    a2v_seq: u64,
    v2a_seq: u64,
    a2v_last_received: Option<u64>,
    v2a_expected: u64,
    mass: f64,
    wheel_radius: f64,
    steering_ratio: f64,
    wheelbase: f64,
    max_brake: f64,
    max_steering_wheel: f64,
}

impl World {
    pub fn new(settings: Settings) -> Self {
        let vehicle = settings.vehicle;
        let max_brake = settings.max_brake_torque;
        let max_steering_wheel = settings.max_steering_wheel_angle;
        World {
            // As the shell builds it: the path-tracking stop when the settings enable it.
            sup: match PathTracking::from_settings(&settings).unwrap() {
                Some(tracking) => Supervisor::with_tracker(settings, Box::new(tracking)).unwrap(),
                None => Supervisor::new(settings).unwrap(),
            },
            now: Duration::ZERO,
            car: Car {
                x: 0.0,
                y: 20.0,
                heading: 0.0,
                speed: CRUISE,
                brake: 0.0,
                road_wheel: 0.0,
            },
            stats: Stats::default(),
            autonomy_alive: true,
            send_path: false,
            vehicle_bus_off: false,
            autonomy_bus_off: false,
            stalls: None,
            babble: None,
            autonomy_counts: [17, 200, 254],
            stamp: 0,
            path_seq: 0,
            modules: [Module::default(); 3],
            queue: VecDeque::new(),
            stall_until: Duration::ZERO,
            plans: VecDeque::new(),
            a2v_seq: 0,
            v2a_seq: 0,
            a2v_last_received: None,
            v2a_expected: 0,
            mass: vehicle.m,
            wheel_radius: vehicle.wheel_radius,
            steering_ratio: vehicle.steering_ratio,
            wheelbase: vehicle.a + vehicle.b,
            max_brake,
            max_steering_wheel,
        }
    }

    pub fn state(&self) -> State {
        self.sup.state()
    }

    /// Advances the world by `d` in 1 ms steps.
    pub fn run(&mut self, d: Duration) {
        let end = self.now + d;
        while self.now < end {
            self.step();
        }
    }

    /// Runs until `done` or `limit` passes; true if `done`.
    pub fn run_until(&mut self, limit: Duration, done: impl Fn(&World) -> bool) -> bool {
        let end = self.now + limit;
        while self.now < end {
            if done(self) {
                return true;
            }
            self.step();
        }
        done(self)
    }

    /// Moves the car back to the start of the road (between cycles, at standstill): the INS's
    /// local frame spans ±83 km, a long soak drives further.
    pub fn relocate(&mut self) {
        self.car.x = 0.0;
        self.car.y = 20.0;
        self.car.heading = 0.0;
    }

    /// A frame from a device outside the world's model (faults, junk).
    pub fn inject(&mut self, bus: Bus, frame: CanFrame) {
        self.receive(bus, frame);
    }

    pub fn local_trigger(&mut self) {
        self.sup
            .handle_local_trigger(self.now, LocalTrigger::Signal);
        self.drain();
    }

    pub fn trigger_frame(&mut self) {
        let f = EstopTrigger {
            source: TriggerSource::Remote,
            reason: 1,
        }
        .encode()
        .unwrap();
        self.receive(Bus::Autonomy, f);
    }

    pub fn reset(&mut self, token: u32) {
        let f = EstopReset { token }.encode().unwrap();
        self.receive(Bus::Autonomy, f);
    }

    /// A frame arrives at the gateway (queued while it is stalled).
    fn receive(&mut self, bus: Bus, frame: CanFrame) {
        let lost = match bus {
            Bus::Autonomy => self.autonomy_bus_off,
            Bus::Vehicle => self.vehicle_bus_off,
        };
        if lost {
            return;
        }
        // Behind the frames still queued from a stall, in order.
        if self.now < self.stall_until || !self.queue.is_empty() {
            self.queue.push_back((bus, frame));
        } else {
            self.handle(bus, frame);
        }
    }

    fn handle(&mut self, bus: Bus, frame: CanFrame) {
        self.stats.frames_in += 1;
        let seq_a2v = bus == Bus::Autonomy && frame.standard_data_id() == Some(SEQ_A2V);
        self.sup.handle_frame(self.now, bus, frame);
        if seq_a2v && self.sup.state() == State::Passive {
            self.stats.a2v_sent_passive += 1;
        }
        self.drain();
    }

    fn step(&mut self) {
        self.now += MS;
        let k = self.now.as_millis() as u64;
        self.physics(0.001);
        // A stall starts: the gateway is descheduled.
        if let Some(s) = &mut self.stalls
            && self.now >= self.stall_until
            && s.dice.uniform() < s.probability
        {
            let ms = 1 + s.dice.next() % s.max_ms;
            self.stall_until = self.now + Duration::from_millis(ms);
            self.stats.stalls += 1;
            self.stats.stalled_time += Duration::from_millis(ms);
        }
        self.sources(k);
        if self.now >= self.stall_until {
            while let Some((bus, frame)) = self.queue.pop_front() {
                self.handle(bus, frame);
            }
            while self.plans.front().is_some_and(|(at, _)| *at <= self.now) {
                let (_, request) = self.plans.pop_front().unwrap();
                self.sup.handle_plan(self.now, request.execute());
                self.stats.plans += 1;
                self.drain();
            }
            if self.now >= self.sup.poll_timeout() {
                self.sup.handle_tick(self.now);
                self.drain();
            }
        }
    }

    /// The devices on both buses, at their real rates.
    fn sources(&mut self, k: u64) {
        if let Some(d) = &mut self.babble {
            let r = [d.next(), d.next(), d.next()];
            let brake = BrakeCmd {
                pcmd: (r[0] % 65536) as u16,
                cmd_type: BrakeCmdType::Pedal,
                enable: true,
                count: (r[0] >> 32) as u8,
                ..Default::default()
            }
            .encode()
            .unwrap();
            let throttle = ThrottleCmd {
                count: (r[1] >> 32) as u8,
                ..ThrottleCmd::percent((r[1] % 1000) as f64 / 1000.0, 0).unwrap()
            }
            .encode()
            .unwrap();
            let steering = SteeringCmd {
                angle: ((r[2] % 9401) as f64 - 4700.0) * 0.1f64.to_radians(),
                enable: true,
                quiet: true,
                count: (r[2] >> 32) as u8,
                ..Default::default()
            }
            .encode()
            .unwrap();
            for f in [brake, throttle, steering] {
                self.receive(Bus::Autonomy, f);
            }
        }
        if self.autonomy_alive && k.is_multiple_of(20) {
            let [b, t, s] = self.autonomy_counts;
            self.autonomy_counts = [b, t, s].map(|c| c.wrapping_add(1));
            let frames = [
                BrakeCmd {
                    pcmd: 9830,
                    cmd_type: BrakeCmdType::Pedal,
                    enable: true,
                    count: b,
                    ..Default::default()
                }
                .encode()
                .unwrap(),
                ThrottleCmd {
                    count: t,
                    ..ThrottleCmd::percent(0.1, t).unwrap()
                }
                .encode()
                .unwrap(),
                SteeringCmd {
                    angle: 0.0,
                    enable: true,
                    quiet: true,
                    count: s,
                    ..Default::default()
                }
                .encode()
                .unwrap(),
            ];
            for f in frames {
                self.receive(Bus::Autonomy, f);
            }
        }
        if k % 10 == 5 {
            let f = CanFrame::standard(SEQ_A2V, &self.a2v_seq.to_le_bytes()).unwrap();
            self.a2v_seq += 1;
            self.receive(Bus::Autonomy, f);
            let f = CanFrame::standard(SEQ_V2A, &self.v2a_seq.to_le_bytes()).unwrap();
            if !self.vehicle_bus_off {
                self.v2a_seq += 1;
                self.stats.v2a_sent += 1;
            }
            self.receive(Bus::Vehicle, f);
        }
        let c = self.car;
        if k % 10 == 3 {
            let w = c.speed / self.wheel_radius;
            let ws = WheelSpeed {
                front_left: w,
                front_right: w,
                rear_left: w,
                rear_right: w,
            };
            self.receive(Bus::Vehicle, ws.encode().unwrap());
            let yaw = c.speed * c.road_wheel.tan() / self.wheelbase;
            let g = Gyro {
                roll_rate: 0.0,
                yaw_rate: yaw.clamp(-6.5, 6.5),
            };
            self.receive(Bus::Vehicle, g.encode().unwrap());
        }
        if k % 20 == 7 {
            let angle = c.road_wheel * self.steering_ratio;
            let r = SteeringReport {
                angle: Some(angle),
                command: angle,
                speed: c.speed,
                enabled: self.module_active(2),
                timeout: !self.module_active(2),
                ..Default::default()
            };
            self.receive(Bus::Vehicle, r.encode().unwrap());
        }
        if k % 20 == 11 {
            self.stamp = self.stamp.wrapping_add(1);
            let p = Pose {
                x: c.x,
                y: c.y,
                stamp: self.stamp,
                valid: true,
            };
            self.receive(Bus::Autonomy, p.encode().unwrap());
            let m = PoseMotion {
                heading: estop_core::angle::wrap_angle(c.heading),
                speed: c.speed,
                yaw_rate: 0.0,
                stamp: self.stamp,
            };
            self.receive(Bus::Autonomy, m.encode().unwrap());
        }
        if self.send_path && self.autonomy_alive && k % 200 == 13 {
            self.path_seq = self.path_seq.wrapping_add(1);
            let n = 31u8;
            let h = SafePathHeader {
                seq: self.path_seq,
                points: n,
                pose_stamp: self.stamp,
            };
            self.receive(Bus::Autonomy, h.encode().unwrap());
            for i in 0..n {
                let p = SafePathPoint {
                    seq: self.path_seq,
                    index: i,
                    x: 4.0 * f64::from(i),
                    y: 0.0,
                };
                self.receive(Bus::Autonomy, p.encode().unwrap());
            }
        }
    }

    fn module_active(&self, i: usize) -> bool {
        self.modules
            .get(i)
            .and_then(|m| m.at)
            .is_some_and(|at| self.now.saturating_sub(at) <= DBW_TIMEOUT)
    }

    /// The DBW modules apply their latest fresh command; the autonomy's mean "hold the cruise
    /// speed" (its own speed controller), the gateway's are applied as they are.
    fn physics(&mut self, dt: f64) {
        let mut target_brake = 0.0;
        let mut cruise = false;
        if self.module_active(0)
            && let Some(f) = self.modules[0].frame
            && let Ok(b) = BrakeCmd::decode(&f)
            && b.enable
        {
            match b.cmd_type {
                BrakeCmdType::TorqueRequest | BrakeCmdType::Torque => {
                    target_brake = f64::from(b.pcmd)
                }
                _ => cruise = true,
            }
        }
        if self.module_active(2)
            && let Some(f) = self.modules[2].frame
            && let Ok(s) = SteeringCmd::decode(&f)
            && s.enable
        {
            self.car.road_wheel = s.angle / self.steering_ratio;
        }
        let c = &mut self.car;
        c.brake += (dt / 0.1).min(1.0) * (target_brake - c.brake);
        let mut accel = -c.brake * 0.85 / (self.mass * self.wheel_radius);
        if cruise {
            accel += (CRUISE - c.speed).clamp(-2.0, 2.0);
        }
        c.speed = (c.speed + accel * dt).max(0.0);
        let yaw = c.speed * c.road_wheel.tan() / self.wheelbase;
        c.heading += yaw * dt;
        c.x += c.speed * c.heading.cos() * dt;
        c.y += c.speed * c.heading.sin() * dt;
        self.stats.distance += c.speed * dt;
        self.stats.max_lateral = self.stats.max_lateral.max((c.y - 20.0).abs());
    }

    fn drain(&mut self) {
        let takeover = self.sup.state() != State::Passive;
        while let Some(o) = self.sup.poll_output() {
            match o {
                Output::Forward { to, frame } => self.forwarded(to, frame, takeover),
                Output::Transmit { bus, frame } => {
                    if bus == Bus::Vehicle && !self.vehicle_bus_off {
                        self.deliver(frame, true, takeover);
                    }
                }
                Output::Plan(request) => self.plans.push_back((self.now + PLAN_LATENCY, request)),
                Output::Event(e) => match e {
                    Event::Triggered { .. } => self.stats.triggers += 1,
                    Event::Stopped => self.stats.stops += 1,
                    Event::Reset => {
                        self.stats.resets += 1;
                        // The autonomy resumes with its own counters: the handback restarts
                        // the continuity check.
                        for m in &mut self.modules {
                            m.count = None;
                        }
                    }
                    _ => {}
                },
            }
        }
    }

    fn forwarded(&mut self, to: Bus, frame: CanFrame, takeover: bool) {
        let id = frame.standard_data_id();
        match (to, id) {
            (Bus::Vehicle, Some(SEQ_A2V)) => {
                let n = u64::from_le_bytes(frame.payload());
                if self.a2v_last_received.is_some_and(|l| n <= l) {
                    self.stats.order_faults += 1;
                }
                self.a2v_last_received = Some(n);
                self.stats.a2v_received += 1;
            }
            (Bus::Autonomy, Some(SEQ_V2A)) => {
                let n = u64::from_le_bytes(frame.payload());
                if n != self.v2a_expected {
                    self.stats.order_faults += 1;
                }
                self.v2a_expected = n + 1;
                self.stats.v2a_received += 1;
            }
            (Bus::Vehicle, Some(i)) if is_dbw_command_id(i) => {
                if takeover || self.sup.state() != State::Passive {
                    self.stats.autonomy_commands_in_takeover += 1;
                    self.stats
                        .violation(format!("{:?}: autonomy {i:#x} forwarded", self.now));
                }
                if !self.vehicle_bus_off {
                    self.deliver(frame, false, takeover);
                }
            }
            _ => {}
        }
    }

    /// A command reaches the DBW modules.
    fn deliver(&mut self, frame: CanFrame, own: bool, takeover: bool) {
        let Some(id) = frame.standard_data_id() else {
            return;
        };
        let Some(i) = COMMAND_IDS.iter().position(|&c| c == id) else {
            return;
        };
        self.stats.commands_delivered += 1;
        let now = self.now;
        let (enable, ignore, clear) = match id {
            BrakeCmd::ID => {
                let b = BrakeCmd::decode(&frame).unwrap();
                if own {
                    let t = f64::from(b.pcmd);
                    self.stats.max_brake = self.stats.max_brake.max(t);
                    if t > self.max_brake + 1.0 || b.cmd_type != BrakeCmdType::TorqueRequest {
                        self.stats.violation(format!("{now:?}: brake {b:?}"));
                    }
                }
                (b.enable, b.ignore, b.clear)
            }
            ThrottleCmd::ID => {
                let t = ThrottleCmd::decode(&frame).unwrap();
                if own && t.fraction() > 0.0 {
                    self.stats.violation(format!("{now:?}: throttle {t:?}"));
                }
                (t.enable, t.ignore, t.clear)
            }
            _ => {
                let s = SteeringCmd::decode(&frame).unwrap();
                if own {
                    self.stats.max_abs_steering_wheel =
                        self.stats.max_abs_steering_wheel.max(s.angle.abs());
                    if s.angle.abs() > self.max_steering_wheel + 1e-3 {
                        self.stats.violation(format!("{now:?}: steering {s:?}"));
                    }
                }
                (s.enable, s.ignore, s.clear)
            }
        };
        if own {
            self.stats.gateway_commands += 1;
            if !takeover {
                self.stats
                    .violation(format!("{now:?}: command {id:#x} sent while PASSIVE"));
            }
        }
        if !enable || ignore || clear {
            self.stats.violation(format!(
                "{now:?}: {id:#x} EN {enable} IGNORE {ignore} CLEAR {clear}"
            ));
        }
        let count = frame.data().get(7).copied();
        let m = &mut self.modules[i];
        // The autonomy's own counters are its business; the gateway's continue from the last
        // frame the DBW saw.
        if own
            && let (Some(prev), Some(c)) = (m.count, count)
            && c != prev.wrapping_add(1)
        {
            self.stats.count_faults += 1;
            self.stats
                .violation(format!("{now:?}: {id:#x} COUNT {prev} -> {c}"));
        }
        if takeover && let Some(at) = m.at {
            let gap = now.saturating_sub(at);
            if gap > self.stats.max_takeover_gap {
                self.stats.max_takeover_gap = gap;
            }
        }
        *m = Module {
            at: Some(now),
            count,
            frame: Some(frame),
        };
    }

    /// The checks of the module docs that hold at any time.
    pub fn assert_invariants(&self) {
        let s = &self.stats;
        assert_eq!(s.violations, 0, "{:?}", s.first_violations);
        assert_eq!(s.autonomy_commands_in_takeover, 0);
        assert_eq!(s.count_faults, 0);
        assert_eq!(s.order_faults, 0);
        assert!(
            s.max_takeover_gap < DBW_TIMEOUT,
            "gap {:?}",
            s.max_takeover_gap
        );
    }
}

/// Resident set size of this process, KiB.
pub fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}
