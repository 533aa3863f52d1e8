//! Actuators between the controller's command and the plant: a pure delay, then a rate-limited
//! first-order lag, then the position limit.
//!
//! ```text
//! command u(t) ──▶ clamp(±limit) ──▶ delay τ_d ──▶ ẋ = clamp((u(t − τ_d) − x)/T, ±ṙ_max) ──▶ x
//! ```
//!
//! The paper's live test was dominated by the steering actuator's bandwidth (section 5), so the
//! three numbers are explicit settings: the time constant T (−3 dB bandwidth 1/(2π T)), the rate
//! limit ṙ_max and the delay τ_d. The plant uses one actuator for the road-wheel angle and one
//! for the wheel torque.
//!
//! The lag is integrated in closed form, not by the plant's Runge-Kutta steps: between two
//! changes of its delayed input the actuator ramps at the rate limit until it is within
//! ṙ_max T of the target, then decays exponentially. That is exact for a piecewise-constant
//! command, stable for any T ≥ 0 (T = 0 is a pure rate limiter, T = 0 with an infinite rate
//! limit an ideal actuator) and costs one `exp` per evaluation.
//!
//! The plant's Runge-Kutta stages sample the actuator at the start, middle and end of each
//! sub-step. A pure rate limiter (T = 0, finite ṙ_max) whose ramp ends inside a sub-step has a
//! kink there that RK4 resolves only to first order; a small T > 0 removes it (the ramp joins
//! the exponential with a continuous rate).
//!
//! The delay holds the commands of the last τ_d seconds in a fixed ring of
//! [`DELAY_CAPACITY`] entries (no allocation): τ_d / dt must stay below it.

use crate::error::{Domain, Error, Result, finite, non_negative};

/// Commands a delay line can hold: τ_d / dt must stay below this (0.5 s at 2 kHz).
pub const DELAY_CAPACITY: usize = 1024;

/// Largest delay accepted, s.
pub const MAX_DELAY: f64 = 0.5;

/// Times closer than this are equal when the delay line decides which command is due, s. It
/// makes a delay of k control periods exact despite rounding in the running time.
const TIME_TOLERANCE: f64 = 1e-9;

/// Dynamics of one actuator. Every field is public: the bandwidth, rate limit and delay are the
/// knobs the paper's live test turned out to depend on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorSettings {
    /// First-order time constant T, s (≥ 0; 0 is infinitely fast). Bandwidth 1/(2π T) Hz.
    pub time_constant: f64,
    /// Largest rate of the actuator's output, units/s (> 0; `f64::INFINITY` for none).
    pub rate_limit: f64,
    /// Pure delay τ_d between a command and the start of its effect, s (0 ≤ τ_d ≤
    /// [`MAX_DELAY`]).
    pub delay: f64,
}

impl ActuatorSettings {
    /// An actuator that follows its command instantly (no lag, no rate limit, no delay). The
    /// simulator's default for both actuators: the paper's simulations (section 4), which the
    /// closed loop is compared with, model none, and the controller's command already respects
    /// the steering angle and rate limits. See [`ActuatorSettings::dbw_steering`] and
    /// [`ActuatorSettings::DBW_BRAKE`] for slower, vehicle-like settings.
    pub const IDEAL: Self = ActuatorSettings {
        time_constant: 0.0,
        rate_limit: f64::INFINITY,
        delay: 0.0,
    };

    /// An estimate of the MKZ's Dataspeed steering as seen from the CAN bus: a 0.05 s time
    /// constant (3.2 Hz bandwidth, typical of electric power-steering position loops), the
    /// vehicle's rate limit and a 0.02 s delay (one period of the 50 Hz steering command).
    /// These are assumptions, not measurements: identify them on the vehicle before trusting
    /// a study that depends on them.
    pub const fn dbw_steering(rate_limit: f64) -> Self {
        ActuatorSettings {
            time_constant: 0.05,
            rate_limit,
            delay: 0.02,
        }
    }

    /// An estimate of a hydraulic brake seen from the CAN bus: a 0.1 s time constant (pressure
    /// build-up), no rate limit of its own and a 0.02 s delay (one period of the 50 Hz brake
    /// command). An assumption, as for [`ActuatorSettings::dbw_steering`].
    pub const DBW_BRAKE: Self = ActuatorSettings {
        time_constant: 0.1,
        rate_limit: f64::INFINITY,
        delay: 0.02,
    };

    /// Checks the settings; `names` are the argument names of (time constant, rate limit,
    /// delay) in the caller's vocabulary.
    pub fn validate(&self, names: [&'static str; 3]) -> Result<()> {
        let [time_constant, rate_limit, delay] = names;
        let d = Domain::Simulation;
        non_negative(d, time_constant, self.time_constant)?;
        if self.rate_limit.is_nan() || self.rate_limit <= 0.0 {
            return Err(Error::invalid(
                d,
                rate_limit,
                format!(
                    "must be > 0 (or infinite for none), got {}",
                    self.rate_limit
                ),
            ));
        }
        non_negative(d, delay, self.delay)?;
        if self.delay > MAX_DELAY {
            return Err(Error::invalid(
                d,
                delay,
                format!("must be at most {MAX_DELAY} s, got {}", self.delay),
            ));
        }
        Ok(())
    }

    /// Output x and rate ẋ a time `t` ≥ 0 after starting from `x0` with a constant delayed
    /// input `target`: the exact solution of ẋ = clamp((target − x)/T, ±ṙ_max).
    pub fn response(&self, x0: f64, target: f64, t: f64) -> (f64, f64) {
        let error = target - x0;
        let direction = error.signum();
        let mut gap = error.abs();
        if gap == 0.0 {
            return (target, 0.0);
        }
        let rate = self.rate_limit;
        let t_c = self.time_constant;
        // Within `band` of the target the lag's own rate gap/T is below the limit.
        let band = if t_c == 0.0 { 0.0 } else { rate * t_c };
        let mut t_lag = t;
        if gap > band {
            // Zero for an infinite rate limit: an ideal actuator jumps at once.
            let ramp_time = (gap - band) / rate;
            if t < ramp_time {
                return (x0 + direction * rate * t, direction * rate);
            }
            t_lag = t - ramp_time;
            gap = band;
        }
        if t_c == 0.0 {
            return (target, 0.0);
        }
        let e = direction * gap * (-t_lag / t_c).exp();
        (target - e, e / t_c)
    }
}

/// The commands of the last τ_d seconds, oldest first, in a fixed ring.
#[derive(Debug, Clone, Copy)]
pub struct DelayLine {
    times: [f64; DELAY_CAPACITY],
    values: [f64; DELAY_CAPACITY],
    head: usize,
    len: usize,
    /// The latest command that is due (older than τ_d).
    active: f64,
}

impl DelayLine {
    /// An empty line whose output is `initial` until the first command is due.
    pub fn new(initial: f64) -> Self {
        DelayLine {
            times: [0.0; DELAY_CAPACITY],
            values: [0.0; DELAY_CAPACITY],
            head: 0,
            len: 0,
            active: initial,
        }
    }

    /// Fails when the line is full (τ_d / dt ≥ [`DELAY_CAPACITY`]); the error names `dt`.
    pub fn check_room(&self) -> Result<()> {
        if self.len >= DELAY_CAPACITY {
            return Err(Error::invalid(
                Domain::Simulation,
                "dt",
                format!(
                    "too small for the actuator delay: more than {DELAY_CAPACITY} commands \
                     would be in flight"
                ),
            ));
        }
        Ok(())
    }

    /// Records `value`, commanded at `time`. Fails when the line is full.
    pub fn push(&mut self, time: f64, value: f64) -> Result<()> {
        self.check_room()?;
        let slot = (self.head + self.len) % DELAY_CAPACITY;
        if let (Some(t), Some(v)) = (self.times.get_mut(slot), self.values.get_mut(slot)) {
            *t = time;
            *v = value;
        }
        self.len += 1;
        Ok(())
    }

    /// The command in effect at `time` for a delay `delay`: the latest one commanded at or
    /// before `time − delay`; commands older than it are dropped.
    pub fn output(&mut self, time: f64, delay: f64) -> f64 {
        let due = time - delay + TIME_TOLERANCE;
        while self.len > 0 {
            match (self.times.get(self.head), self.values.get(self.head)) {
                (Some(&t), Some(&v)) if t <= due => {
                    self.active = v;
                    self.head = (self.head + 1) % DELAY_CAPACITY;
                    self.len -= 1;
                }
                _ => break,
            }
        }
        self.active
    }

    /// Commands waiting to become due.
    pub fn pending(&self) -> usize {
        self.len
    }
}

/// One actuator: settings, delay line and output.
#[derive(Debug, Clone, Copy)]
pub struct Actuator {
    settings: ActuatorSettings,
    /// Largest |command| (the position limit), `f64::INFINITY` for none.
    limit: f64,
    line: DelayLine,
    /// The latest (clamped) command, used directly when there is no delay.
    command: f64,
    /// Output x.
    output: f64,
}

impl Actuator {
    /// An actuator at rest at `initial` (its command is `initial` too), with commands clamped to
    /// ±`limit`. The settings must have been validated.
    pub fn new(settings: ActuatorSettings, limit: f64, initial: f64) -> Self {
        let initial = initial.clamp(-limit, limit);
        Actuator {
            settings,
            limit,
            line: DelayLine::new(initial),
            command: initial,
            output: initial,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &ActuatorSettings {
        &self.settings
    }

    /// The output x.
    pub fn output(&self) -> f64 {
        self.output
    }

    /// The latest command received (after clamping to the limit).
    pub fn command(&self) -> f64 {
        self.command
    }

    /// Fails if the delay line cannot take another command (see [`DelayLine::check_room`]).
    pub fn check_room(&self) -> Result<()> {
        if self.settings.delay > 0.0 {
            self.line.check_room()
        } else {
            Ok(())
        }
    }

    /// Receives a new command at `time` (clamped to ±limit).
    pub fn command_at(&mut self, time: f64, command: f64) -> Result<()> {
        let command =
            finite(Domain::Simulation, "command", command)?.clamp(-self.limit, self.limit);
        self.command = command;
        if self.settings.delay > 0.0 {
            self.line.push(time, command)?;
        }
        Ok(())
    }

    /// The delayed command in effect at `time` (constant over the sub-step that starts there).
    pub fn target(&mut self, time: f64) -> f64 {
        if self.settings.delay > 0.0 {
            self.line.output(time, self.settings.delay)
        } else {
            self.command
        }
    }

    /// Output and rate a time `t` after the current output, for a constant `target`.
    pub fn response(&self, target: f64, t: f64) -> (f64, f64) {
        self.settings.response(self.output, target, t)
    }

    /// Sets the output (after a sub-step).
    pub fn set_output(&mut self, output: f64) {
        self.output = output;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// Reference: forward Euler of ẋ = clamp((u − x)/T, ±r) with a tiny step.
    fn euler(s: &ActuatorSettings, x0: f64, u: f64, t: f64) -> f64 {
        let n = 200_000;
        let h = t / n as f64;
        let mut x = x0;
        for _ in 0..n {
            let rate = if s.time_constant == 0.0 {
                ((u - x) / h).clamp(-s.rate_limit, s.rate_limit)
            } else {
                ((u - x) / s.time_constant).clamp(-s.rate_limit, s.rate_limit)
            };
            x += h * rate;
        }
        x
    }

    #[test]
    fn response_matches_a_fine_euler_integration() {
        for (t_c, rate) in [(0.05, 0.59), (0.05, f64::INFINITY), (0.0, 0.59), (0.2, 0.1)] {
            let s = ActuatorSettings {
                time_constant: t_c,
                rate_limit: rate,
                delay: 0.0,
            };
            for t in [0.01, 0.1, 0.3, 1.0] {
                let (x, _) = s.response(-0.05, 0.2, t);
                assert_relative_eq!(x, euler(&s, -0.05, 0.2, t), epsilon = 1e-5);
            }
        }
    }

    #[test]
    fn first_order_lag_closed_form_and_bandwidth() {
        let s = ActuatorSettings {
            time_constant: 0.1,
            rate_limit: f64::INFINITY,
            delay: 0.0,
        };
        let (x, xdot) = s.response(0.0, 1.0, 0.1);
        assert_relative_eq!(x, 1.0 - (-1.0f64).exp(), epsilon = 1e-15);
        assert_relative_eq!(xdot, (-1.0f64).exp() / 0.1, epsilon = 1e-12);
        // The ideal actuator jumps.
        assert_eq!(ActuatorSettings::IDEAL.response(0.0, 0.3, 1e-6), (0.3, 0.0));
    }

    #[test]
    fn rate_limit_ramps_then_settles() {
        let s = ActuatorSettings {
            rate_limit: 0.5,
            ..ActuatorSettings::IDEAL
        };
        // 0.2 rad at 0.5 rad/s takes 0.4 s.
        assert_relative_eq!(s.response(0.0, 0.2, 0.2).0, 0.1);
        assert_eq!(s.response(0.0, 0.2, 0.2).1, 0.5);
        assert_eq!(s.response(0.0, 0.2, 0.5), (0.2, 0.0));
    }

    #[test]
    fn delay_line_releases_commands_after_the_delay() {
        let settings = ActuatorSettings {
            delay: 0.006,
            ..ActuatorSettings::IDEAL
        };
        let mut act = Actuator::new(settings, f64::INFINITY, 0.0);
        let dt = 0.002;
        let mut seen = Vec::new();
        for k in 0..8 {
            let t = k as f64 * dt;
            act.command_at(t, 1.0 + k as f64).unwrap();
            seen.push(act.target(t));
        }
        // Three periods late, and the initial value before that.
        assert_eq!(seen, [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(act.line.pending(), 3);
    }

    #[test]
    fn a_full_delay_line_is_an_error_naming_dt() {
        let mut line = DelayLine::new(0.0);
        for k in 0..DELAY_CAPACITY {
            line.push(k as f64 * 1e-6, 0.0).unwrap();
        }
        assert_eq!(line.push(1.0, 0.0).unwrap_err().argument(), Some("dt"));
    }

    #[test]
    fn commands_are_clamped_and_settings_validated() {
        let mut act = Actuator::new(ActuatorSettings::IDEAL, 0.5, 0.0);
        act.command_at(0.0, 2.0).unwrap();
        assert_eq!(act.target(0.0), 0.5);
        assert!(act.command_at(0.0, f64::NAN).is_err());
        let names = ["tc", "rate", "delay"];
        assert!(ActuatorSettings::IDEAL.validate(names).is_ok());
        for (bad, name) in [
            (
                ActuatorSettings {
                    time_constant: -1.0,
                    ..ActuatorSettings::IDEAL
                },
                "tc",
            ),
            (
                ActuatorSettings {
                    rate_limit: 0.0,
                    ..ActuatorSettings::IDEAL
                },
                "rate",
            ),
            (
                ActuatorSettings {
                    delay: 0.6,
                    ..ActuatorSettings::IDEAL
                },
                "delay",
            ),
            (
                ActuatorSettings {
                    delay: f64::NAN,
                    ..ActuatorSettings::IDEAL
                },
                "delay",
            ),
        ] {
            assert_eq!(bad.validate(names).unwrap_err().argument(), Some(name));
        }
    }

    proptest! {
        #[test]
        fn response_is_monotone_and_never_overshoots(
            x0 in -1.0f64..1.0, u in -1.0f64..1.0, t in 0.0f64..2.0,
            t_c in 0.0f64..0.5, rate in 0.01f64..10.0,
        ) {
            let s = ActuatorSettings { time_constant: t_c, rate_limit: rate, delay: 0.0 };
            let (x, xdot) = s.response(x0, u, t);
            prop_assert!(x.is_finite() && xdot.is_finite());
            let (lo, hi) = (x0.min(u), x0.max(u));
            prop_assert!(x >= lo - 1e-12 && x <= hi + 1e-12);
            prop_assert!(xdot.abs() <= rate * (1.0 + 1e-12));
            // Semigroup: two half steps equal one step.
            let (xh, _) = s.response(x0, u, t / 2.0);
            let (x2, _) = s.response(xh, u, t / 2.0);
            prop_assert!((x2 - x).abs() <= 1e-9);
        }
    }
}
