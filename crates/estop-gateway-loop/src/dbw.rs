//! The drive-by-wire modules (Dataspeed DBW1 on the MKZ, `reference/dbw-mkz.md`): the commands
//! they act on, the rules they check, the plant's input and their reports.
//!
//! * A module acts on its latest command while it is enabled (EN) and at most
//!   [`DBW_COMMAND_TIMEOUT`] old; a module without one brakes nothing, drives nothing and
//!   leaves the steering where it is.
//! * Brake: a torque request (CMD_TYPE 3, 4) is its PCMD in N·m; a pedal command 0.15-0.50
//!   maps to 0-[`MAX_BRAKE_TORQUE`], a percent command to a share of it.
//! * Throttle: pedal 0.15-0.80 or percent 0-1 of [`MAX_DRIVE_ACCELERATION`].
//! * Steering: the steering-wheel angle over the true vehicle's steering ratio is the
//!   road-wheel command; the plant's actuator adds its lag, delay and rate limit.
//! * Rules (the modules' watchdog): each command's COUNT goes up by one, EN never drops while
//!   moving, IGNORE is never set, and no enabled module goes [`DBW_COMMAND_TIMEOUT`] without a
//!   command while moving. Breaches are counted in [`DbwFaults`].
//! * Reports: WheelSpeed and Gyro, Accel and BrakeInfo, the brake, throttle and steering
//!   reports and GearReport, from a measurement (their noise) and the modules' state.

use estop_core::Vehicle;
use estop_core::control::Measurement;
use estop_core::sim::{PlantInput, PlantState};
use estop_supervisor::CanFrame;
use estop_supervisor::codec::dbw_command::{
    BrakeCmd, BrakeCmdType, GearCmd, SteeringCmd, ThrottleCmd, ThrottleCmdType,
};
use estop_supervisor::codec::dbw_report::{
    Accel, BrakeInfo, BrakeReport, GearReport, Gyro, ModuleFlags, SteeringReport, ThrottleReport,
    WheelSpeed,
};
use estop_supervisor::codec::{Gear, Message};

/// The modules' command timeout, µs (Dataspeed: 100 ms).
pub const DBW_COMMAND_TIMEOUT: u64 = 100_000;
/// Brake torque at full pedal, N·m (Dataspeed's maximum).
pub const MAX_BRAKE_TORQUE: f64 = 3412.0;
/// Acceleration at full throttle on a level road, m/s² (an MKZ's order of magnitude; only the
/// nonsense fault asks for it).
pub const MAX_DRIVE_ACCELERATION: f64 = 3.0;
/// Below this speed the car is at standstill (Park is accepted), m/s.
const STANDSTILL: f64 = 0.05;
/// Largest |yaw rate| Gyro carries, rad/s.
const MAX_GYRO: f64 = 6.5534;
/// Largest |wheel speed| WheelSpeed carries, rad/s.
const MAX_WHEEL: f64 = 327.67;
/// Largest |specific force| Accel carries, m/s².
const MAX_ACCEL: f64 = 327.67;
/// Largest brake torque BrakeInfo carries, N·m.
const MAX_BRAKE_INFO_TORQUE: f64 = 16_380.0;
/// Largest |steering-wheel angle| SteeringReport carries, rad.
const MAX_REPORTED_ANGLE: f64 = 3276.7 * std::f64::consts::PI / 180.0;

/// Breaches of the modules' rules (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DbwFaults {
    /// A COUNT that did not go up by one.
    pub count: u32,
    /// EN dropped while moving.
    pub enable_dropped: u32,
    /// IGNORE set.
    pub ignore: u32,
    /// An enabled module left without a command for the timeout while moving.
    pub timeout: u32,
}

impl DbwFaults {
    /// Every breach.
    pub fn total(&self) -> u32 {
        self.count + self.enable_dropped + self.ignore + self.timeout
    }
}

/// What one module last received.
#[derive(Debug, Clone, Copy, Default)]
struct Last {
    at: u64,
    count: u8,
    enabled: bool,
}

/// The three modules and the gear (see the module documentation).
#[derive(Debug, Clone)]
pub struct Dbw {
    steering_ratio: f64,
    wheel_radius: f64,
    drive_torque: f64,
    brake: Option<(u64, BrakeCmd)>,
    throttle: Option<(u64, ThrottleCmd)>,
    steering: Option<(u64, SteeringCmd)>,
    last: [Option<Last>; 3],
    gear: Gear,
    faults: DbwFaults,
}

impl Dbw {
    /// The modules of the true vehicle `vehicle`, in Drive.
    pub fn new(vehicle: &Vehicle) -> Self {
        Dbw {
            steering_ratio: vehicle.steering_ratio,
            wheel_radius: vehicle.wheel_radius,
            drive_torque: vehicle.m * MAX_DRIVE_ACCELERATION * vehicle.wheel_radius,
            brake: None,
            throttle: None,
            steering: None,
            last: [None; 3],
            gear: Gear::Drive,
            faults: DbwFaults::default(),
        }
    }

    /// The breaches so far.
    pub fn faults(&self) -> DbwFaults {
        self.faults
    }

    /// The current gear.
    pub fn gear(&self) -> Gear {
        self.gear
    }

    /// A frame received at `now` (µs) on the vehicle bus; `speed` is the car's (the rules
    /// and Park depend on it). Frames the modules do not take are ignored.
    pub fn receive(&mut self, now: u64, frame: &CanFrame, speed: f64) {
        let moving = speed > STANDSTILL;
        if let Ok(b) = BrakeCmd::decode(frame) {
            self.check(0, now, b.count, b.enable, b.ignore, moving);
            self.brake = Some((now, b));
        } else if let Ok(t) = ThrottleCmd::decode(frame) {
            self.check(1, now, t.count, t.enable, t.ignore, moving);
            self.throttle = Some((now, t));
        } else if let Ok(s) = SteeringCmd::decode(frame) {
            self.check(2, now, s.count, s.enable, s.ignore, moving);
            self.steering = Some((now, s));
        } else if let Ok(g) = GearCmd::decode(frame)
            && g.gear == Gear::Park
            && !moving
        {
            self.gear = Gear::Park;
        }
    }

    fn check(
        &mut self,
        module: usize,
        now: u64,
        count: u8,
        enabled: bool,
        ignore: bool,
        moving: bool,
    ) {
        let Some(slot) = self.last.get_mut(module) else {
            return;
        };
        if let Some(previous) = *slot {
            if count != previous.count.wrapping_add(1) {
                self.faults.count += 1;
            }
            if previous.enabled && !enabled && moving {
                self.faults.enable_dropped += 1;
            }
            if previous.enabled && moving && now.saturating_sub(previous.at) > DBW_COMMAND_TIMEOUT {
                self.faults.timeout += 1;
            }
        }
        if ignore {
            self.faults.ignore += 1;
        }
        *slot = Some(Last {
            at: now,
            count,
            enabled,
        });
    }

    fn active<T: Copy>(
        now: u64,
        command: Option<(u64, T)>,
        enabled: impl Fn(&T) -> bool,
    ) -> Option<T> {
        command
            .filter(|(at, c)| enabled(c) && now.saturating_sub(*at) <= DBW_COMMAND_TIMEOUT)
            .map(|(_, c)| c)
    }

    /// The brake torque the module applies at `now`, N·m.
    pub fn brake_torque(&self, now: u64) -> f64 {
        let Some(b) = Self::active(now, self.brake, |b: &BrakeCmd| b.enable) else {
            return 0.0;
        };
        let pedal = f64::from(b.pcmd) / 65_535.0;
        match b.cmd_type {
            BrakeCmdType::Torque | BrakeCmdType::TorqueRequest => f64::from(b.pcmd),
            BrakeCmdType::Pedal => ((pedal - 0.15) / 0.35).clamp(0.0, 1.0) * MAX_BRAKE_TORQUE,
            BrakeCmdType::Percent => pedal.clamp(0.0, 1.0) * MAX_BRAKE_TORQUE,
            BrakeCmdType::None => 0.0,
        }
    }

    /// The throttle at `now`, 0-1.
    pub fn throttle(&self, now: u64) -> f64 {
        let Some(t) = Self::active(now, self.throttle, |t: &ThrottleCmd| t.enable) else {
            return 0.0;
        };
        let f = t.fraction();
        match t.cmd_type {
            ThrottleCmdType::Pedal => ((f - 0.15) / 0.65).clamp(0.0, 1.0),
            ThrottleCmdType::Percent => f.clamp(0.0, 1.0),
            ThrottleCmdType::None => 0.0,
        }
    }

    /// The plant's input at `now`: the steering module's road-wheel command (the current
    /// angle `actual` without one) and the wheel torque (drive minus brake).
    pub fn input(&self, now: u64, actual: f64) -> PlantInput {
        let steering_angle = Self::active(now, self.steering, |s: &SteeringCmd| s.enable)
            .map_or(actual, |s| s.angle / self.steering_ratio);
        PlantInput {
            steering_angle,
            wheel_torque: self.throttle(now) * self.drive_torque - self.brake_torque(now),
        }
    }

    /// WheelSpeed and Gyro from `m` (every wheel turning at the measured speed).
    pub fn wheel_frames(&self, m: &Measurement) -> Vec<CanFrame> {
        let w = (m.speed / self.wheel_radius).clamp(-MAX_WHEEL, MAX_WHEEL);
        let wheels = WheelSpeed {
            front_left: w,
            front_right: w,
            rear_left: w,
            rear_right: w,
        };
        let gyro = Gyro {
            roll_rate: 0.0,
            yaw_rate: m.yaw_rate.clamp(-MAX_GYRO, MAX_GYRO),
        };
        [wheels.encode(), gyro.encode()]
            .into_iter()
            .filter_map(Result::ok)
            .collect()
    }

    /// Accel from the accelerometer's `reading` (a_x, a_y, m/s²) and BrakeInfo with the
    /// brakes' applied torque in `state` (its wheel torque's braking part).
    pub fn motion_frames(&self, reading: (f64, f64), state: &PlantState) -> Vec<CanFrame> {
        let accel = Accel {
            longitudinal: reading.0.clamp(-MAX_ACCEL, MAX_ACCEL),
            lateral: reading.1.clamp(-MAX_ACCEL, MAX_ACCEL),
            vertical: 0.0,
        };
        let brake = BrakeInfo {
            torque_actual: (-state.wheel_torque).clamp(0.0, MAX_BRAKE_INFO_TORQUE),
            ..BrakeInfo::default()
        };
        [accel.encode(), brake.encode()]
            .into_iter()
            .filter_map(Result::ok)
            .collect()
    }

    /// The brake, throttle and steering reports at `now` from `m` and `state`.
    pub fn report_frames(&self, now: u64, m: &Measurement, state: &PlantState) -> Vec<CanFrame> {
        let brake_on = Self::active(now, self.brake, |b: &BrakeCmd| b.enable).is_some();
        let throttle_on = Self::active(now, self.throttle, |t: &ThrottleCmd| t.enable).is_some();
        let steering = Self::active(now, self.steering, |s: &SteeringCmd| s.enable);
        let brake = BrakeReport {
            pedal_output: (self.brake_torque(now) / MAX_BRAKE_TORQUE).clamp(0.0, 1.0),
            flags: flags(brake_on),
            ..BrakeReport::default()
        };
        let throttle = ThrottleReport {
            pedal_output: self.throttle(now),
            flags: flags(throttle_on),
            ..ThrottleReport::default()
        };
        let angle =
            (m.steering_angle * self.steering_ratio).clamp(-MAX_REPORTED_ANGLE, MAX_REPORTED_ANGLE);
        let steer = SteeringReport {
            angle: Some(angle),
            command: steering.map_or(state.steering_angle * self.steering_ratio, |s| s.angle),
            speed: m.speed.max(0.0),
            enabled: steering.is_some(),
            timeout: steering.is_none(),
            ..SteeringReport::default()
        };
        [brake.encode(), throttle.encode(), steer.encode()]
            .into_iter()
            .filter_map(Result::ok)
            .collect()
    }

    /// GearReport.
    pub fn gear_frame(&self) -> Option<CanFrame> {
        GearReport {
            state: self.gear,
            command: self.gear,
            ..GearReport::default()
        }
        .encode()
        .ok()
    }
}

/// The byte-7 flags of a module that is (or is not) under by-wire control.
fn flags(active: bool) -> ModuleFlags {
    ModuleFlags {
        enabled: active,
        timeout: !active,
        ..ModuleFlags::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steering(angle: f64, count: u8, enable: bool) -> CanFrame {
        SteeringCmd {
            angle,
            enable,
            count,
            ..SteeringCmd::default()
        }
        .encode()
        .unwrap()
    }

    #[test]
    fn commands_act_until_the_timeout_and_breaches_are_counted() {
        let v = Vehicle::mkz();
        let mut dbw = Dbw::new(&v);
        assert_eq!(
            dbw.input(0, 0.1).steering_angle,
            0.1,
            "no command: the wheels stay"
        );
        dbw.receive(0, &steering(1.48, 7, true), 10.0);
        dbw.receive(
            0,
            &BrakeCmd::torque_request(2000.0, 3)
                .unwrap()
                .encode()
                .unwrap(),
            10.0,
        );
        let input = dbw.input(50_000, 0.0);
        assert!((input.steering_angle - 1.48 / v.steering_ratio).abs() < 1e-3);
        assert!((input.wheel_torque + 2000.0).abs() < 1e-9);
        // 100 ms later the modules have timed out.
        let input = dbw.input(100_001, 0.02);
        assert_eq!((input.steering_angle, input.wheel_torque), (0.02, 0.0));
        // A counter that skips, EN dropped while moving, a late command: three breaches.
        dbw.receive(20_000, &steering(1.48, 9, true), 10.0);
        dbw.receive(40_000, &steering(1.48, 10, false), 10.0);
        dbw.receive(40_000, &steering(1.48, 11, true), 10.0);
        dbw.receive(200_000, &steering(1.48, 12, true), 10.0);
        let f = dbw.faults();
        assert_eq!((f.count, f.enable_dropped, f.timeout), (1, 1, 1));
        // Pedal-mode brake: 0.15 is released.
        let released = BrakeCmd {
            pcmd: (0.15 * 65_535.0) as u16,
            cmd_type: BrakeCmdType::Pedal,
            enable: true,
            count: 4,
            ..BrakeCmd::default()
        };
        dbw.receive(200_000, &released.encode().unwrap(), 10.0);
        assert!(dbw.brake_torque(200_000) < 1.0);
    }

    #[test]
    fn park_only_at_standstill() {
        let mut dbw = Dbw::new(&Vehicle::mkz());
        let park = GearCmd {
            gear: Gear::Park,
            clear: false,
        }
        .encode()
        .unwrap();
        dbw.receive(0, &park, 3.0);
        assert_eq!(dbw.gear(), Gear::Drive);
        dbw.receive(0, &park, 0.0);
        assert_eq!(dbw.gear(), Gear::Park);
    }
}
