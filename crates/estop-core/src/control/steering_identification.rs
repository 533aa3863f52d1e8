//! The steering actuator's lag, identified during the stop from the commands sent and the
//! measured road-wheel angle.
//!
//! A drive-by-wire steering system's bandwidth is a property of the vehicle that is rarely
//! measured well: a retrofitted system may be several times slower than its estimate (the
//! MKZ's is 0.05 s lag and 0.02 s delay), and a model-predictive law that plans with the wrong
//! lag oscillates. The measured road-wheel angle tells how fast the actuator really is, so the
//! model-predictive law ([`super::mpc`]) plans with the lag that best explains it.
//!
//! # Method
//!
//! A bank of first-order models δ̇ = (δ_c − δ)/L, one per candidate lumped lag L in
//! [`CANDIDATE_LAGS`] (a delay τ_d acts, to first order, as L = T + τ_d), is driven by the
//! commands sent (each held until the next step, as the actuator holds it). Every
//! `window` seconds each model restarts from the measured angle, and its squared error to the
//! measured angle is accumulated with exponential forgetting (time constant `memory`). The
//! candidate with the least error is selected when it beats the selected one by the factor
//! `hysteresis`, and only while the commands have moved the actuator (the accumulated
//! (δ_c − δ)² exceeds `min_excitation`): on a straight, where nothing moves, the prior (the
//! configured actuator) stays. Deterministic, bounded (six first-order filters per step), no
//! allocation.

use crate::error::{Domain, Result, positive};

/// The candidate lumped lags T + τ_d, s.
pub const CANDIDATE_LAGS: [f64; 6] = [0.03, 0.07, 0.11, 0.16, 0.22, 0.30];

/// Settings of the identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentificationSettings {
    /// Identify the lag (false: always the configured actuator's).
    pub enabled: bool,
    /// Each model restarts from the measured angle this often, s.
    pub window: f64,
    /// Time constant of the forgetting of old errors, s.
    pub memory: f64,
    /// Least accumulated (δ_c − δ)² dt for a decision, rad²·s.
    pub min_excitation: f64,
    /// A candidate replaces the selected one when its error is below this share of the
    /// selected one's.
    pub hysteresis: f64,
}

impl Default for IdentificationSettings {
    /// Windows of 0.3 s, a memory of 1 s, a decision once the commands have led the wheels by
    /// about 5 mrad for 0.1 s, a switch at 80 % of the error.
    fn default() -> Self {
        IdentificationSettings {
            enabled: true,
            window: 0.3,
            memory: 1.0,
            min_excitation: 2.5e-6,
            hysteresis: 0.8,
        }
    }
}

impl IdentificationSettings {
    /// Checks the settings (names `mpc.identification.<field>`).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        positive(d, "mpc.identification.window", self.window)?;
        positive(d, "mpc.identification.memory", self.memory)?;
        positive(d, "mpc.identification.min_excitation", self.min_excitation)?;
        positive(d, "mpc.identification.hysteresis", self.hysteresis)?;
        if self.hysteresis > 1.0 {
            return Err(crate::Error::invalid(
                d,
                "mpc.identification.hysteresis",
                format!("must lie in (0, 1], got {}", self.hysteresis),
            ));
        }
        Ok(())
    }
}

/// The candidate nearest `lag` (s).
pub fn nearest_candidate(lag: f64) -> usize {
    let mut best = 0;
    for (i, c) in CANDIDATE_LAGS.iter().enumerate() {
        let current = CANDIDATE_LAGS.get(best).copied().unwrap_or(f64::INFINITY);
        if (c - lag).abs() < (current - lag).abs() {
            best = i;
        }
    }
    best
}

const K: usize = CANDIDATE_LAGS.len();

/// The identification's state (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringIdentifier {
    settings: IdentificationSettings,
    predictions: [f64; K],
    errors: [f64; K],
    excitation: f64,
    window_start: Option<f64>,
    selected: usize,
    /// (time, command) of the last command sent.
    last: Option<(f64, f64)>,
}

impl SteeringIdentifier {
    /// Starts at the candidate nearest the `prior` lumped lag (s).
    pub fn new(settings: IdentificationSettings, prior: f64) -> Self {
        SteeringIdentifier {
            settings,
            predictions: [0.0; K],
            errors: [0.0; K],
            excitation: 0.0,
            window_start: None,
            selected: nearest_candidate(prior),
            last: None,
        }
    }

    /// The selected candidate's index in [`CANDIDATE_LAGS`].
    pub fn selected(&self) -> usize {
        self.selected
    }

    /// The selected lumped lag, s.
    pub fn lag(&self) -> f64 {
        CANDIDATE_LAGS
            .get(self.selected)
            .copied()
            .unwrap_or(CANDIDATE_LAGS[1])
    }

    /// The models' accumulated errors (for tests and diagnostics).
    pub fn errors(&self) -> &[f64; K] {
        &self.errors
    }

    /// A step at `now` with the `measured` road-wheel angle (rad): the models advance under
    /// the command last sent and are compared with it. Non-finite inputs are ignored.
    pub fn observe(&mut self, now: f64, measured: f64) {
        if !(now.is_finite() && measured.is_finite()) {
            return;
        }
        let s = self.settings;
        if let Some((at, command)) = self.last {
            let dt = (now - at).max(0.0);
            let forget = (-dt / s.memory).exp();
            for (i, (p, e)) in self
                .predictions
                .iter_mut()
                .zip(self.errors.iter_mut())
                .enumerate()
            {
                let lag = CANDIDATE_LAGS.get(i).copied().unwrap_or(1.0);
                *p = command + (*p - command) * (-dt / lag).exp();
                let error = measured - *p;
                *e = *e * forget + error * error * dt;
            }
            let drive = command - measured;
            self.excitation = self.excitation * forget + drive * drive * dt;
            if s.enabled && self.excitation >= s.min_excitation {
                let mut best = self.selected;
                for (i, e) in self.errors.iter().enumerate() {
                    if *e < self.errors.get(best).copied().unwrap_or(f64::INFINITY) {
                        best = i;
                    }
                }
                let current = self.errors.get(self.selected).copied().unwrap_or(0.0);
                let candidate = self.errors.get(best).copied().unwrap_or(f64::INFINITY);
                if best != self.selected && candidate < s.hysteresis * current {
                    self.selected = best;
                }
            }
        }
        let restart = self
            .window_start
            .is_none_or(|start| now - start >= s.window);
        if restart {
            self.predictions = [measured; K];
            self.window_start = Some(now);
        }
    }

    /// The command sent at `now` (rad), held until the next step.
    pub fn sent(&mut self, now: f64, command: f64) {
        if now.is_finite() && command.is_finite() {
            self.last = Some((now, command));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An actuator with lag T and delay τ driven by a lane-change-like command at 500 Hz.
    fn identify(time_constant: f64, delay: f64, dt: f64) -> (usize, SteeringIdentifier) {
        let mut id = SteeringIdentifier::new(IdentificationSettings::default(), 0.07);
        let mut delta: f64 = 0.0;
        let mut history: Vec<(f64, f64)> = Vec::new();
        let steps = (3.0 / dt) as usize;
        for k in 0..steps {
            let t = k as f64 * dt;
            id.observe(t, delta);
            // A smooth left-right command after 1 s (amplitude 0.1 rad, 1.4 s).
            let s = ((t - 1.0) / 1.4).clamp(0.0, 1.0);
            let command = 0.1 * (2.0 * std::f64::consts::PI * s).sin();
            id.sent(t, command);
            history.push((t, command));
            // The actuator over [t, t + dt]: the command sent at t − τ (held).
            let acting = history
                .iter()
                .rev()
                .find(|(at, _)| *at <= t - delay + 1e-12)
                .map_or(0.0, |(_, c)| *c);
            if time_constant > 0.0 {
                delta = acting + (delta - acting) * (-dt / time_constant).exp();
            } else {
                delta = acting;
            }
        }
        (id.selected(), id)
    }

    #[test]
    fn picks_the_nearest_lumped_lag() {
        for (t, d) in [
            (0.05, 0.02),
            (0.0, 0.02),
            (0.15, 0.0),
            (0.2, 0.05),
            (0.1, 0.05),
        ] {
            for dt in [0.002, 0.02] {
                let (selected, id) = identify(t, d, dt);
                let lumped = t + d;
                let chosen = CANDIDATE_LAGS[selected];
                assert!(
                    (chosen - lumped).abs() <= 0.05 + 1e-9,
                    "T {t} τ {d} at dt {dt}: chose {chosen} ({:?})",
                    id.errors()
                );
            }
        }
    }

    #[test]
    fn no_excitation_keeps_the_prior_and_bad_values_are_ignored() {
        let mut id = SteeringIdentifier::new(IdentificationSettings::default(), 0.07);
        for k in 0..1000 {
            let t = k as f64 * 0.002;
            id.observe(t, 0.01);
            id.sent(t, 0.01);
        }
        assert_eq!(id.lag(), 0.07);
        id.observe(f64::NAN, 0.0);
        id.observe(3.0, f64::INFINITY);
        id.sent(3.0, f64::NAN);
        assert_eq!(id.lag(), 0.07);
        assert!(id.errors().iter().all(|e| e.is_finite()));
        assert_eq!(nearest_candidate(0.25), 4);
        assert_eq!(nearest_candidate(0.0), 0);
        let bad = IdentificationSettings {
            hysteresis: 1.5,
            ..IdentificationSettings::default()
        };
        assert_eq!(
            bad.validate().unwrap_err().argument(),
            Some("mpc.identification.hysteresis")
        );
    }
}
