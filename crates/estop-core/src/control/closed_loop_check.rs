//! Closed-loop check of the controller on the paper's canonical lane change, with a plant of
//! this test's own (the full simulator lives elsewhere): the nonlinear-kinematics single-track
//! model of eq. (1)-(4) with linear tyres and the controller's exact parameters, integrated by
//! RK4 at 1 kHz, the controller stepped at 500 Hz (the paper's effective loop rate), an ideal
//! steering actuator behind the controller's rate limiter, and brakes that deliver the
//! commanded torque. Below 1 m/s the plant switches to the kinematic bicycle (the linear tyre
//! model is singular at standstill).
//!
//! These tests are what the default Q and R of [`super::lqr::LqrWeights::mkz`] were chosen by.

use std::f64::consts::PI;

use super::{Controller, ControllerConfig, GainSchedule, LqrWeights, Measurement, default_speeds};
use crate::planning::{Point, StopOptions, Trajectory, Waypoints, plan_stop};
use crate::vehicle::Vehicle;

/// The paper's single lane change (`estop.scenarios.lane_change()`): waypoints every 5 m to
/// x = 70 m, a 4 m offset over x ∈ [15, 40] m.
pub(crate) fn lane_change_waypoints() -> Waypoints {
    crate::scenario::lane_change(crate::scenario::LANE_CHANGE_WAYPOINTS).unwrap()
}

pub(crate) fn lane_change(speed: f64) -> Trajectory {
    plan_stop(&lane_change_waypoints(), speed, &StopOptions::paper())
        .unwrap()
        .trajectory
}

/// Plant state: x, y, ψ, v_x, v_y, r.
type State = [f64; 6];

fn derivative(v: &Vehicle, s: &State, delta: f64, brake: f64) -> State {
    let [_, _, psi, vx, vy, r] = *s;
    let (sin, cos) = psi.sin_cos();
    let ax_brake = if vx > 0.0 {
        -brake / (v.wheel_radius * v.m)
    } else {
        0.0
    };
    let (vy_dot, r_dot, vx_dot);
    if vx >= 1.0 {
        let alpha_f = (vy + v.a * r) / vx - delta;
        let alpha_r = (vy - v.b * r) / vx;
        let fyf = -v.c_af * alpha_f;
        let fyr = -v.c_ar * alpha_r;
        vy_dot = (fyf * delta.cos() + fyr) / v.m - vx * r;
        r_dot = (v.a * fyf * delta.cos() - v.b * fyr) / v.iz;
        vx_dot = ax_brake + vy * r;
    } else {
        // Kinematic bicycle: relax v_y and r to their kinematic values quickly.
        let r_kin = vx * delta.tan() / v.wheelbase();
        let vy_kin = v.b * r_kin;
        vy_dot = (vy_kin - vy) / 0.05;
        r_dot = (r_kin - r) / 0.05;
        vx_dot = ax_brake;
    }
    [
        vx * cos - vy * sin,
        vx * sin + vy * cos,
        r,
        vx_dot,
        vy_dot,
        r_dot,
    ]
}

fn rk4(v: &Vehicle, s: &State, delta: f64, brake: f64, h: f64) -> State {
    let add = |a: &State, k: &State, f: f64| -> State {
        let mut out = *a;
        for (o, ki) in out.iter_mut().zip(k) {
            *o += f * ki;
        }
        out
    };
    let k1 = derivative(v, s, delta, brake);
    let k2 = derivative(v, &add(s, &k1, h / 2.0), delta, brake);
    let k3 = derivative(v, &add(s, &k2, h / 2.0), delta, brake);
    let k4 = derivative(v, &add(s, &k3, h), delta, brake);
    let mut out = *s;
    for i in 0..6 {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    if out[3] < 0.0 {
        out[3] = 0.0;
    }
    out
}

/// Small deterministic Gaussian generator (xorshift64* + Box-Muller) for sensor noise.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gaussian(&mut self) -> f64 {
        (-2.0 * self.uniform().ln()).sqrt() * (2.0 * PI * self.uniform()).cos()
    }
}

/// What one closed-loop run gives.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Summary {
    pub peak_e1: f64,
    pub peak_e2: f64,
    pub peak_steering: f64,
    pub peak_steering_rate: f64,
    pub stop_error: f64,
    pub stop_time: f64,
    pub fallbacks: usize,
    pub rms_vy_error: f64,
    pub rms_steering_rate: f64,
}

pub(crate) fn simulate(weights: &LqrWeights, speed: f64, noise: bool) -> Summary {
    simulate_with(weights, speed, noise, &Vehicle::mkz(), 1.0)
}

/// A run with the plant's own parameters `plant` and brake efficiency (the controller keeps the
/// MKZ design values).
pub(crate) fn simulate_with(
    weights: &LqrWeights,
    speed: f64,
    noise: bool,
    plant: &Vehicle,
    brake_efficiency: f64,
) -> Summary {
    simulate_full(weights, speed, noise, plant, brake_efficiency, 0.0)
}

/// As [`simulate_with`] with a first-order steering actuator of time constant `lag` (s).
pub(crate) fn simulate_full(
    weights: &LqrWeights,
    speed: f64,
    noise: bool,
    plant: &Vehicle,
    brake_efficiency: f64,
    lag: f64,
) -> Summary {
    let vehicle = Vehicle::mkz();
    let schedule = GainSchedule::with_weights(&vehicle, &default_speeds(), weights).unwrap();
    let trajectory = lane_change(speed);
    let end = trajectory.state(trajectory.end_time()).position;
    let mut controller = Controller::new(
        vehicle,
        schedule,
        trajectory.clone(),
        ControllerConfig::default(),
    )
    .unwrap();
    let mut state: State = [0.0, 0.0, 0.0, speed, 0.0, 0.0];
    let mut rng = Noise(0x9E37_79B9_7F4A_7C15);
    let (h, per_control) = (0.001, 2usize);
    let mut command = None;
    let mut summary = Summary {
        peak_e1: 0.0,
        peak_e2: 0.0,
        peak_steering: 0.0,
        peak_steering_rate: 0.0,
        stop_error: 0.0,
        stop_time: f64::NAN,
        fallbacks: 0,
        rms_vy_error: 0.0,
        rms_steering_rate: 0.0,
    };
    let (mut rate_sq, mut rate_n) = (0.0, 0usize);
    let (mut delta, mut commanded, mut brake) = (0.0, 0.0, 0.0);
    let (mut vy_sq, mut vy_n) = (0.0, 0usize);
    let steps = ((trajectory.end_time() + 4.0) / h) as usize;
    for k in 0..steps {
        let t = k as f64 * h;
        if k % per_control == 0 {
            let (n_psi, n_r) = if noise {
                (0.004 * rng.gaussian(), 0.000_192 * rng.gaussian())
            } else {
                (0.0, 0.0)
            };
            let m = Measurement {
                position: Point::new(state[0], state[1]),
                heading: state[2] + n_psi,
                yaw_rate: state[5] + n_r,
                speed: state[3],
                steering_angle: delta,
            };
            let c = controller.step(t, &m);
            if c.status.is_fallback() {
                summary.fallbacks += 1;
            }
            if state[3] > 0.5 {
                summary.peak_e1 = summary.peak_e1.max(c.tracking.e1.abs());
                summary.peak_e2 = summary.peak_e2.max(c.tracking.e2.abs());
                vy_sq += (c.tracking.lateral_velocity - state[4]).powi(2);
                vy_n += 1;
            }
            summary.peak_steering = summary.peak_steering.max(c.steering_angle.abs());
            if let Some(previous) = command {
                let rate: f64 = (c.steering_angle - previous) / (h * per_control as f64);
                summary.peak_steering_rate = summary.peak_steering_rate.max(rate.abs());
                rate_sq += rate * rate;
                rate_n += 1;
            }
            command = Some(c.steering_angle);
            commanded = c.steering_angle;
            brake = c.brake_torque;
        }
        delta = if lag > 0.0 {
            delta + (commanded - delta) * (h / (lag + h))
        } else {
            commanded
        };
        state = rk4(plant, &state, delta, brake_efficiency * brake, h);
        if state[3] == 0.0 && summary.stop_time.is_nan() {
            summary.stop_time = t;
        }
    }
    summary.stop_error = (Point::new(state[0], state[1]) - end).norm();
    summary.rms_vy_error = (vy_sq / vy_n.max(1) as f64).sqrt();
    summary.rms_steering_rate = (rate_sq / rate_n.max(1) as f64).sqrt();
    summary
}

#[test]
fn lane_change_at_15_m_s_tracks_within_two_centimetres() {
    let s = simulate(&LqrWeights::mkz(), 15.0, false);
    eprintln!("15 m/s, exact parameters, no noise: {s:?}");
    assert_eq!(s.fallbacks, 0);
    assert!(s.peak_e1 <= 0.02, "peak |e1| = {} m", s.peak_e1);
    assert!(
        s.stop_error < 0.5,
        "stopped {} m from the end",
        s.stop_error
    );
    assert!(s.peak_steering < Vehicle::mkz().max_steering_angle);
}

#[test]
fn lane_change_with_sensor_noise_and_other_speeds() {
    let s = simulate(&LqrWeights::mkz(), 15.0, true);
    eprintln!("15 m/s with the paper's sensor noise: {s:?}");
    assert_eq!(s.fallbacks, 0);
    assert!(s.peak_e1 <= 0.05, "peak |e1| = {} m", s.peak_e1);
    for speed in [5.0, 10.0] {
        let s = simulate(&LqrWeights::mkz(), speed, false);
        eprintln!("{speed} m/s: {s:?}");
        assert!(s.peak_e1 <= 0.02 && s.stop_error < 0.5, "{speed}: {s:?}");
    }
}

/// The ±2σ corners of the paper's Table 3 Monte Carlo spread: CG moved 0.4 m forward with a
/// stiffer front and softer rear axle, heavier (turns the MKZ oversteer, critical speed ≈ 37
/// m/s), and the opposite corner (strong understeer, lighter).
fn corners() -> [Vehicle; 2] {
    let n = Vehicle::mkz();
    [
        Vehicle {
            a: n.a + 0.4,
            b: n.b - 0.4,
            c_af: 144_000.0,
            c_ar: 147_600.0,
            m: 2057.0,
            iz: 4692.0,
            ..n
        },
        Vehicle {
            a: n.a - 0.4,
            b: n.b + 0.4,
            c_af: 96_000.0,
            c_ar: 221_600.0,
            m: 1657.0,
            iz: 3892.0,
            ..n
        },
    ]
}

#[test]
fn robust_to_parameter_error_brake_efficiency_and_actuator_lag() {
    let w = LqrWeights::mkz();
    for plant in corners() {
        // The paper's brake efficiency 0.85 in the plant, sensor noise on.
        let s = simulate_with(&w, 15.0, true, &plant, 0.85);
        eprintln!("2σ corner {plant:?}: {s:?}");
        // The paper's Monte Carlo worst case was ≈ 10 cm.
        assert!(s.peak_e1 <= 0.08 && s.stop_error < 0.5, "{s:?}");
        // And a 0.1 s first-order steering actuator.
        let s = simulate_full(&w, 15.0, true, &plant, 0.85, 0.1);
        eprintln!("  with 0.1 s steering lag: {s:?}");
        assert!(s.peak_e1 <= 0.08, "{s:?}");
    }
    for lag in [0.1, 0.15] {
        let s = simulate_full(&w, 15.0, true, &Vehicle::mkz(), 1.0, lag);
        eprintln!("nominal with {lag} s steering lag: {s:?}");
        assert!(s.peak_e1 <= 0.02, "{s:?}");
    }
}
