//! Longitudinal braking control, eq. (12):
//!
//! ```text
//!     τ = R_w m a_cmd + k_p e_v + k_d ė_v + k_i ∫ e_v dt,      e_v = v_ref − v
//! ```
//!
//! τ is the total wheel torque (negative when braking). a_cmd is the planned tangential
//! acceleration and v_ref the planned speed at the closest point of the trajectory, so the
//! reference is spatial: a vehicle ahead of its plan sees a lower planned speed and brakes
//! harder. R_w is the vehicle's tyre rolling radius (0.334 m for the MKZ's 235/45 R18) and m its
//! mass; R_w m = 620 N·m per m/s² for the MKZ. The feed-forward divides by the brake efficiency
//! η the vehicle assumes ([`Vehicle::brake_torque_for`], the one braking model): 730 N·m per
//! m/s² at the MKZ's η = 0.85. A plant whose true η differs leaves a speed error that the
//! integral removes.
//!
//! An e-stop never accelerates: the throttle is zero and only the braking part of τ is
//! commanded, brake torque = clamp(−τ, 0, `max_brake_torque`). The output's `wheel_torque` is
//! therefore the torque actually commanded, −brake torque (never positive), so that a simulator
//! applying it and a gateway sending the brake command act alike; eq. (12)'s raw τ is kept as
//! `demanded_torque`.
//!
//! # Gains (MKZ defaults, [`SpeedPidGains::mkz`])
//!
//! With the feed-forward cancelling the planned deceleration, the speed error obeys
//! m ė_v ≈ −(k_p/R_w) e_v − (k_i/R_w) ∫e_v, a second-order loop with
//! ω_n = √(k_i/(R_w m)) and 2ζω_n = k_p/(R_w m). k_p = 1240 N·m/(m/s) gives a 2 rad/s speed
//! loop (time constant 0.5 s, well below the 2-5 s of a stop's deceleration changes and well
//! above the brake actuator's bandwidth limits); k_i = 620 N·m/m puts ω_n = 1 rad/s with
//! ζ = 1 (no overshoot). k_d = 0: the derivative of a measured speed is noisy and the
//! feed-forward already supplies the planned acceleration; the term is implemented (filtered)
//! for vehicles that need it.
//!
//! # Anti-windup
//!
//! Conditional integration: the integral is frozen while the output is saturated (brake off
//! because τ ≥ 0, or at `max_brake_torque`) and the error would drive it further into
//! saturation, and it is clamped to ±`integral_limit` (N·m).
//!
//! # Standstill
//!
//! Once the vehicle is slower than `standstill_speed` and the plan is at its end (or its speed
//! there is below `standstill_speed`), at least `standstill_brake_torque` is applied so an
//! automatic transmission in drive cannot creep.

use crate::error::{Domain, Result, non_negative, positive};
use crate::vehicle::Vehicle;

/// Gains of eq. (12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedPidGains {
    /// k_p, N·m per m/s.
    pub kp: f64,
    /// k_i, N·m per m.
    pub ki: f64,
    /// k_d, N·m per m/s².
    pub kd: f64,
    /// Time constant of the first-order filter on ė_v, s.
    pub derivative_filter: f64,
    /// Largest |k_i ∫e_v|, N·m.
    pub integral_limit: f64,
}

impl SpeedPidGains {
    /// MKZ defaults (see the module documentation).
    pub const fn mkz() -> Self {
        SpeedPidGains {
            kp: 1240.0,
            ki: 620.0,
            kd: 0.0,
            derivative_filter: 0.05,
            integral_limit: 1000.0,
        }
    }

    /// Checks the gains (names are the field names).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        non_negative(d, "kp", self.kp)?;
        non_negative(d, "ki", self.ki)?;
        non_negative(d, "kd", self.kd)?;
        positive(d, "derivative_filter", self.derivative_filter)?;
        non_negative(d, "integral_limit", self.integral_limit)?;
        Ok(())
    }
}

impl Default for SpeedPidGains {
    fn default() -> Self {
        Self::mkz()
    }
}

/// Settings of the longitudinal controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LongitudinalConfig {
    /// PID gains.
    pub gains: SpeedPidGains,
    /// Largest brake torque commanded, N·m. Default 3250 N·m, the top of the DBW's open-loop
    /// torque range (the firmware maximum is 3412 N·m).
    pub max_brake_torque: f64,
    /// Speed below which the vehicle counts as stopped, m/s. Default 0.1 m/s.
    pub standstill_speed: f64,
    /// Brake torque held at standstill, N·m. Default 1000 N·m (about 1.6 m/s² worth of
    /// torque, several times an automatic's idle creep).
    pub standstill_brake_torque: f64,
}

impl LongitudinalConfig {
    /// MKZ defaults (see the fields).
    pub const fn mkz() -> Self {
        LongitudinalConfig {
            gains: SpeedPidGains::mkz(),
            max_brake_torque: 3250.0,
            standstill_speed: 0.1,
            standstill_brake_torque: 1000.0,
        }
    }

    /// Checks the settings (names are the field names).
    pub fn validate(&self) -> Result<()> {
        self.gains.validate()?;
        let d = Domain::Control;
        positive(d, "max_brake_torque", self.max_brake_torque)?;
        non_negative(d, "standstill_speed", self.standstill_speed)?;
        non_negative(d, "standstill_brake_torque", self.standstill_brake_torque)?;
        if self.standstill_brake_torque > self.max_brake_torque {
            return Err(crate::Error::invalid(
                d,
                "standstill_brake_torque",
                "must not exceed max_brake_torque",
            ));
        }
        Ok(())
    }
}

impl Default for LongitudinalConfig {
    fn default() -> Self {
        Self::mkz()
    }
}

/// Output of one longitudinal step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LongitudinalCommand {
    /// τ of eq. (12) before the brake-only limit, N·m (negative when braking).
    pub demanded_torque: f64,
    /// Wheel torque actually commanded, N·m: −`brake_torque` (throttle is zero in a stop).
    pub wheel_torque: f64,
    /// Brake torque, N·m, in [0, max_brake_torque].
    pub brake_torque: f64,
    /// Throttle, always 0 during a stop.
    pub throttle: f64,
    /// The standstill hold is active.
    pub standstill: bool,
}

/// Eq. (12) with anti-windup and the standstill hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LongitudinalController {
    config: LongitudinalConfig,
    /// The vehicle whose braking model ([`Vehicle::brake_torque_for`]) gives the feed-forward.
    vehicle: Vehicle,
    integral: f64,
    previous_error: Option<f64>,
    derivative: f64,
}

impl LongitudinalController {
    /// A controller for `vehicle` (its mass, tyre radius and assumed brake efficiency).
    pub fn new(config: LongitudinalConfig, vehicle: &Vehicle) -> Result<Self> {
        config.validate()?;
        vehicle.validate()?;
        Ok(LongitudinalController {
            config,
            vehicle: *vehicle,
            integral: 0.0,
            previous_error: None,
            derivative: 0.0,
        })
    }

    /// The integral term k_i ∫e_v, N·m.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Forgets the integral and the derivative's history (when eq. (12) takes over the
    /// braking from another law, its integral of a speed error it did not act on is
    /// meaningless).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.previous_error = None;
        self.derivative = 0.0;
    }

    /// One step: planned speed `reference_speed` and acceleration `reference_acceleration` at
    /// the closest point, measured `speed`, time since the last step `dt` (s, ≥ 0), and whether
    /// the reference has reached the end of the plan. Inputs must be finite.
    pub fn step(
        &mut self,
        dt: f64,
        reference_speed: f64,
        reference_acceleration: f64,
        speed: f64,
        at_end: bool,
    ) -> LongitudinalCommand {
        let g = self.config.gains;
        let dt = dt.max(0.0);
        let error = reference_speed - speed;
        if let Some(previous) = self.previous_error
            && dt > 0.0
        {
            let raw = (error - previous) / dt;
            let alpha = dt / (g.derivative_filter + dt);
            self.derivative += alpha * (raw - self.derivative);
        }
        self.previous_error = Some(error);
        // Eq. (12)'s R_w m a_cmd, with the brake efficiency (a_cmd < 0 when braking).
        let feedforward = -self.vehicle.brake_torque_for(-reference_acceleration);
        let unintegrated = feedforward + g.kp * error + g.kd * self.derivative;
        let candidate =
            (self.integral + g.ki * error * dt).clamp(-g.integral_limit, g.integral_limit);
        let torque_with = unintegrated + candidate;
        // Saturated above (τ ≥ 0: brake released) with a positive error, or below (at the
        // brake limit) with a negative error: do not integrate further.
        let max = self.config.max_brake_torque;
        let winding_up =
            (torque_with >= 0.0 && error > 0.0) || (torque_with <= -max && error < 0.0);
        if !winding_up {
            self.integral = candidate;
        }
        let demanded_torque = unintegrated + self.integral;
        let mut brake_torque = (-demanded_torque).clamp(0.0, max);
        let stopped = speed.abs() < self.config.standstill_speed
            && (at_end || reference_speed < self.config.standstill_speed);
        if stopped {
            brake_torque = brake_torque.max(self.config.standstill_brake_torque);
        }
        LongitudinalCommand {
            demanded_torque,
            wheel_torque: -brake_torque,
            brake_torque,
            throttle: 0.0,
            standstill: stopped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feedforward_tracks_a_constant_deceleration() {
        // Point mass m v̇ = −η brake / R_w with the plan v_ref = 15 − 2 t and the efficiency
        // the controller assumes: the error stays ~0.
        let vehicle = Vehicle::mkz();
        let (m, rw, eta) = (vehicle.m, vehicle.wheel_radius, vehicle.brake_efficiency);
        let mut c = LongitudinalController::new(LongitudinalConfig::mkz(), &vehicle).unwrap();
        let dt = 0.01;
        let mut v = 15.0;
        let mut worst: f64 = 0.0;
        for k in 0..900 {
            let t = k as f64 * dt;
            let v_ref = (15.0 - 2.0 * t).max(0.0);
            let a_ref = if v_ref > 0.0 { -2.0 } else { 0.0 };
            let cmd = c.step(dt, v_ref, a_ref, v, v_ref == 0.0);
            assert_eq!(cmd.throttle, 0.0);
            assert!(cmd.brake_torque >= 0.0 && cmd.brake_torque <= 3250.0);
            v = (v - eta * cmd.brake_torque / (rw * m) * dt).max(0.0);
            worst = worst.max((v - v_ref).abs());
        }
        assert!(worst < 0.05, "{worst}");
        assert!(v == 0.0);
    }

    #[test]
    fn integral_removes_a_brake_efficiency_error_and_does_not_wind_up() {
        // Brakes 15 % weaker than the controller assumes (the paper's design efficiency 1.0,
        // its simulated 0.85).
        let vehicle = Vehicle::paper();
        let (m, rw) = (vehicle.m, vehicle.wheel_radius);
        let mut c = LongitudinalController::new(LongitudinalConfig::mkz(), &vehicle).unwrap();
        let dt = 0.01;
        let mut v = 15.0;
        for k in 0..600 {
            let v_ref = 15.0 - 2.0 * k as f64 * dt;
            let cmd = c.step(dt, v_ref, -2.0, v, false);
            v -= 0.85 * cmd.brake_torque / (rw * m) * dt;
        }
        let v_ref = 15.0 - 2.0 * 6.0;
        assert!((v - v_ref).abs() < 0.05, "{v} {v_ref}");
        // A long stretch where the vehicle is slower than planned (brake released): the
        // integral does not grow.
        let before = c.integral();
        for _ in 0..1000 {
            let cmd = c.step(dt, 10.0, 0.0, 5.0, false);
            assert_eq!(cmd.brake_torque, 0.0);
            // Eq. (12) asks for drive torque, but an e-stop never drives: nothing is commanded.
            assert!(cmd.demanded_torque > 0.0);
            assert_eq!(cmd.wheel_torque, 0.0);
        }
        assert!(c.integral() <= before.max(0.0) + 1e-9);
        assert!(c.integral().abs() <= SpeedPidGains::mkz().integral_limit);
    }

    #[test]
    fn holds_at_standstill_and_checks_config() {
        let mut c =
            LongitudinalController::new(LongitudinalConfig::mkz(), &Vehicle::mkz()).unwrap();
        let cmd = c.step(0.01, 0.0, 0.0, 0.0, true);
        assert!(cmd.standstill && cmd.brake_torque == 1000.0);
        // The hold reaches whoever applies the wheel torque.
        assert_eq!(cmd.wheel_torque, -1000.0);
        let bad = LongitudinalConfig {
            max_brake_torque: -1.0,
            ..LongitudinalConfig::mkz()
        };
        assert_eq!(
            LongitudinalController::new(bad, &Vehicle::mkz())
                .unwrap_err()
                .argument(),
            Some("max_brake_torque")
        );
    }
}
