//! Sensors: what the controller sees of the plant, with seeded Gaussian noise (section 4.3).
//!
//! The paper adds noise to the yaw (σ_ψ = 0.004 rad) and yaw-rate (σ_ψ̇ = 0.000192 rad/s)
//! measurements; speed, position and the measured steering angle are exact in its simulations
//! and have configurable noise here. Every measurement draws six standard normals in a fixed
//! order (x, y, ψ, ψ̇, v_x, δ), whether or not their σ is zero, so a seed gives the same numbers
//! whatever noise is switched on, on any platform and thread.
//!
//! The accelerometer (the DBW Accel report: a_x, a_y) draws from its own stream, 2⁶³ words
//! further along the same generator, two normals per reading: reading it or not never changes
//! the other measurements. Nothing in the paper's loop reads it; the friction estimator does.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::parameters::{Stream, trial_rng};
use super::plant::PlantState;
use crate::angle::wrap_angle;
use crate::control::Measurement;
use crate::error::{Domain, Result, non_negative};
use crate::planning::Point;

/// Standard deviations of the measurement noise (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    /// Position, each axis, m (paper: none).
    pub position: f64,
    /// Heading ψ, rad (paper: 0.004).
    pub heading: f64,
    /// Yaw rate ψ̇, rad/s (paper: 0.000192).
    pub yaw_rate: f64,
    /// Longitudinal speed v_x, m/s (paper: none).
    pub speed: f64,
    /// Measured road-wheel angle δ, rad (paper: none).
    pub steering_angle: f64,
    /// Accelerometer, each axis, m/s² (the paper has none; 0.05 by default: five counts of
    /// the DBW Accel report's 0.01 m/s² resolution).
    pub acceleration: f64,
}

impl Default for SensorNoise {
    fn default() -> Self {
        Self::PAPER
    }
}

impl SensorNoise {
    /// Section 4.3: σ_ψ = 0.004 rad, σ_ψ̇ = 0.000192 rad/s, the rest exact.
    pub const PAPER: Self = SensorNoise {
        position: 0.0,
        heading: 0.004,
        yaw_rate: 0.000192,
        speed: 0.0,
        steering_angle: 0.0,
        acceleration: ACCELEROMETER_NOISE,
    };

    /// Exact measurements.
    pub const NONE: Self = SensorNoise {
        position: 0.0,
        heading: 0.0,
        yaw_rate: 0.0,
        speed: 0.0,
        steering_angle: 0.0,
        acceleration: 0.0,
    };

    /// Checks every σ (finite, ≥ 0), naming it as `<field>_noise`.
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Simulation;
        non_negative(d, "position_noise", self.position)?;
        non_negative(d, "heading_noise", self.heading)?;
        non_negative(d, "yaw_rate_noise", self.yaw_rate)?;
        non_negative(d, "speed_noise", self.speed)?;
        non_negative(d, "steering_noise", self.steering_angle)?;
        non_negative(d, "acceleration_noise", self.acceleration)?;
        Ok(())
    }
}

/// The accelerometer's σ by default (see [`SensorNoise::acceleration`]), m/s².
pub const ACCELEROMETER_NOISE: f64 = 0.05;

/// How far along the sensors' generator the accelerometer's numbers start, in 32-bit words.
const ACCELEROMETER_OFFSET: u128 = 1 << 63;

/// The sensor suite: noise levels and their random streams.
#[derive(Debug, Clone)]
pub struct Sensors {
    noise: SensorNoise,
    rng: ChaCha8Rng,
    accelerometer: ChaCha8Rng,
}

impl Sensors {
    /// Sensors drawing from `rng` (the accelerometer 2⁶³ words further along it).
    pub fn new(noise: SensorNoise, rng: ChaCha8Rng) -> Result<Self> {
        noise.validate()?;
        let mut accelerometer = rng.clone();
        accelerometer.set_word_pos(rng.get_word_pos().wrapping_add(ACCELEROMETER_OFFSET));
        Ok(Sensors {
            noise,
            rng,
            accelerometer,
        })
    }

    /// The accelerometer's reading of the specific force `(a_x, a_y)` (m/s², body axes).
    pub fn measure_acceleration(&mut self, specific_force: (f64, f64)) -> (f64, f64) {
        let sigma = self.noise.acceleration;
        let zx = standard_normal(&mut self.accelerometer);
        let zy = standard_normal(&mut self.accelerometer);
        (specific_force.0 + sigma * zx, specific_force.1 + sigma * zy)
    }

    /// Sensors of `trial` in a campaign seeded `seed` (the [`Stream::Sensors`] stream of
    /// [`trial_rng`]); a single simulation is trial 0.
    pub fn seeded(noise: SensorNoise, seed: u64, trial: u64) -> Result<Self> {
        Self::new(noise, trial_rng(seed, trial, Stream::Sensors))
    }

    /// The noise levels.
    pub fn noise(&self) -> &SensorNoise {
        &self.noise
    }

    /// Measures the plant. The heading is wrapped to (−π, π] as an INS reports it; the speed,
    /// a wheel-speed magnitude, is clamped at 0.
    pub fn measure(&mut self, state: &PlantState) -> Measurement {
        let n = &self.noise;
        let mut z = [0.0; 6];
        for value in &mut z {
            *value = standard_normal(&mut self.rng);
        }
        let [zx, zy, zpsi, zr, zv, zd] = z;
        Measurement {
            position: Point::new(
                state.position.x + n.position * zx,
                state.position.y + n.position * zy,
            ),
            heading: wrap_angle(state.heading + n.heading * zpsi),
            yaw_rate: state.yaw_rate + n.yaw_rate * zr,
            speed: (state.vx + n.speed * zv).max(0.0),
            steering_angle: state.steering_angle + n.steering_angle * zd,
        }
    }
}

fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    fn state() -> PlantState {
        PlantState {
            position: Point::new(10.0, -2.0),
            heading: 7.0,
            yaw_rate: 0.1,
            vx: 12.0,
            vy: 0.2,
            steering_angle: 0.05,
            ..PlantState::default()
        }
    }

    #[test]
    fn exact_sensors_report_the_state() {
        let mut s = Sensors::seeded(SensorNoise::NONE, 1, 0).unwrap();
        let m = s.measure(&state());
        assert_eq!(m.position, Point::new(10.0, -2.0));
        assert!((m.heading - (7.0 - TAU)).abs() < 1e-15);
        assert_eq!((m.yaw_rate, m.speed, m.steering_angle), (0.1, 12.0, 0.05));
    }

    #[test]
    fn same_seed_same_numbers_other_seed_other_numbers() {
        let noise = SensorNoise {
            position: 0.02,
            speed: 0.05,
            ..SensorNoise::PAPER
        };
        let run = |seed, trial| {
            let mut s = Sensors::seeded(noise, seed, trial).unwrap();
            (0..100).map(|_| s.measure(&state())).collect::<Vec<_>>()
        };
        assert_eq!(run(9, 3), run(9, 3));
        assert_ne!(run(9, 3), run(9, 4));
        assert_ne!(run(9, 3), run(10, 3));
    }

    #[test]
    fn noise_has_the_paper_spread() {
        // 40 000 samples: the sample σ is within 4 standard errors (σ/√(2n)) of the setting.
        let mut s = Sensors::seeded(SensorNoise::PAPER, 2, 0).unwrap();
        let n = 40_000;
        let st = PlantState {
            heading: 0.3,
            ..state()
        };
        let (mut heading, mut rate) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let m = s.measure(&st);
            heading.push(m.heading - 0.3);
            rate.push(m.yaw_rate - 0.1);
            assert_eq!(m.position, st.position);
            assert_eq!(m.speed, st.vx);
        }
        for (samples, sigma) in [(heading, 0.004), (rate, 0.000192)] {
            let mean = samples.iter().sum::<f64>() / n as f64;
            let sd = (samples.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
            assert!(mean.abs() < 4.0 * sigma / (n as f64).sqrt());
            assert!((sd / sigma - 1.0).abs() < 4.0 / (2.0 * n as f64).sqrt());
        }
    }

    #[test]
    fn speed_never_reads_negative_and_bad_noise_is_named() {
        let noise = SensorNoise {
            speed: 1.0,
            ..SensorNoise::NONE
        };
        let mut s = Sensors::seeded(noise, 0, 0).unwrap();
        let st = PlantState::default();
        assert!((0..1000).all(|_| s.measure(&st).speed >= 0.0));
        let bad = SensorNoise {
            yaw_rate: -1.0,
            ..SensorNoise::NONE
        };
        let err = Sensors::seeded(bad, 0, 0).unwrap_err();
        assert_eq!(err.argument(), Some("yaw_rate_noise"));
        let bad = SensorNoise {
            acceleration: f64::NAN,
            ..SensorNoise::NONE
        };
        let err = Sensors::seeded(bad, 0, 0).unwrap_err();
        assert_eq!(err.argument(), Some("acceleration_noise"));
    }

    #[test]
    fn the_accelerometer_leaves_the_other_measurements_alone() {
        // Reading the accelerometer between measurements changes none of them; its own noise
        // has the stated spread.
        let st = state();
        let mut plain = Sensors::seeded(SensorNoise::PAPER, 4, 2).unwrap();
        let mut with = Sensors::seeded(SensorNoise::PAPER, 4, 2).unwrap();
        let n = 20_000;
        let mut errors = Vec::with_capacity(2 * n);
        for _ in 0..n {
            assert_eq!(plain.measure(&st), with.measure(&st));
            let (ax, ay) = with.measure_acceleration((1.0, -2.0));
            errors.extend([ax - 1.0, ay + 2.0]);
        }
        let sd = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        assert!((sd / ACCELEROMETER_NOISE - 1.0).abs() < 4.0 / (2.0 * errors.len() as f64).sqrt());
        let mut exact = Sensors::seeded(SensorNoise::NONE, 4, 2).unwrap();
        assert_eq!(exact.measure_acceleration((1.0, -2.0)), (1.0, -2.0));
    }
}
