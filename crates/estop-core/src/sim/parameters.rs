//! The simulated vehicle's true parameters and the Monte Carlo draws of section 4.3 (Table 3).
//!
//! A [`PlantParameters`] is everything the plant needs that the controller may not know exactly:
//! the true [`Vehicle`], the road friction μ, the brake efficiency, the tyre model, the two
//! actuators and the integration settings. [`Table3::sample`] draws a trial's plant from the
//! paper's Gaussians while the controller keeps the nominal vehicle.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use super::actuator::ActuatorSettings;
use super::draws::Interval;
use super::tire::TireModel;
use crate::error::{Domain, Error, Result, finite, positive};
use crate::planning::friction::MAX_MU;
use crate::vehicle::Vehicle;

/// How the plant integrates, and how it hands over to the kinematic model near standstill.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Integration {
    /// Longest Runge-Kutta sub-step, s. A step of `dt` is split into ⌈dt / h⌉ equal sub-steps,
    /// more if the lateral dynamics are stiff (see `stiffness_step`). Default 0.002 s: one
    /// sub-step per 500 Hz control period.
    pub max_substep: f64,
    /// Sub-steps are also shortened so that h·λ ≤ this, with λ the bound
    /// (C_αf + C_αr)/(m v) + (a² C_αf + b² C_αr)/(I_z v) on the lateral eigenvalues (v no
    /// lower than `dynamic_speed`) plus 1/`kinematic_relaxation`. RK4 is stable up to 2.78;
    /// the default 0.5 keeps its error per step below 10⁻⁴ of the transient. At 500 Hz and
    /// the nominal MKZ this is one sub-step per control period at every speed.
    pub stiffness_step: f64,
    /// Below this speed the lateral dynamics are purely kinematic, m/s (default 0.5).
    pub kinematic_speed: f64,
    /// Above this speed they are purely dynamic (eq. 1-4), m/s (default 1.5). In between the
    /// two models' derivatives are blended linearly in v_x.
    pub dynamic_speed: f64,
    /// Time constant with which the kinematic model pulls v_y and ψ̇ to their no-slip values,
    /// s (default 0.05).
    pub kinematic_relaxation: f64,
}

impl Default for Integration {
    fn default() -> Self {
        Integration {
            max_substep: 0.002,
            stiffness_step: 0.5,
            kinematic_speed: 0.5,
            dynamic_speed: 1.5,
            kinematic_relaxation: 0.05,
        }
    }
}

impl Integration {
    /// Checks every field, naming it.
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Simulation;
        positive(d, "max_substep", self.max_substep)?;
        positive(d, "stiffness_step", self.stiffness_step)?;
        if self.stiffness_step > 2.5 {
            return Err(Error::invalid(
                d,
                "stiffness_step",
                format!(
                    "must be at most 2.5 (RK4 is unstable beyond 2.78), got {}",
                    self.stiffness_step
                ),
            ));
        }
        positive(d, "kinematic_speed", self.kinematic_speed)?;
        positive(d, "dynamic_speed", self.dynamic_speed)?;
        if self.dynamic_speed <= self.kinematic_speed {
            return Err(Error::invalid(
                d,
                "dynamic_speed",
                format!(
                    "must exceed kinematic_speed ({}), got {}",
                    self.kinematic_speed, self.dynamic_speed
                ),
            ));
        }
        positive(d, "kinematic_relaxation", self.kinematic_relaxation)?;
        Ok(())
    }
}

/// The simulated vehicle: true parameters, road, tyres, actuators, integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParameters {
    /// The true vehicle (the controller may use another). Its `brake_efficiency` is the
    /// fraction of the commanded brake torque that reaches the road (Table 3: 1.0 in design,
    /// 0.85 in the Monte Carlo); the controller's vehicle carries the efficiency it assumes.
    pub vehicle: Vehicle,
    /// Road friction coefficient μ (eq. 20); used by the Fiala tyre and for utilisation.
    pub mu: f64,
    /// Tyre model.
    pub tire: TireModel,
    /// Road-wheel angle actuator (rad, rad/s, s).
    pub steering: ActuatorSettings,
    /// Wheel-torque actuator (N·m, N·m/s, s).
    pub torque: ActuatorSettings,
    /// Integration settings.
    pub integration: Integration,
}

impl Default for PlantParameters {
    fn default() -> Self {
        Self::nominal(Vehicle::mkz())
    }
}

impl PlantParameters {
    /// The paper's nominal plant for `vehicle` (section 4.1: the controller's exact
    /// parameters, its brake efficiency included): μ = 1, linear tyres, ideal actuators (the
    /// steering still clamped to the vehicle's largest road-wheel angle) and the default
    /// integration.
    pub fn nominal(vehicle: Vehicle) -> Self {
        PlantParameters {
            vehicle,
            mu: 1.0,
            tire: TireModel::Linear,
            steering: ActuatorSettings::IDEAL,
            torque: ActuatorSettings::IDEAL,
            integration: Integration::default(),
        }
    }

    /// The nominal realistic plant for `vehicle`: Fiala tyres (they saturate at the friction
    /// circle), μ = 1, and the documented drive-by-wire estimates of the actuators
    /// ([`ActuatorSettings::dbw_steering`] at the vehicle's rate, [`ActuatorSettings::DBW_BRAKE`]).
    pub fn dbw(vehicle: Vehicle) -> Self {
        PlantParameters {
            tire: TireModel::Fiala,
            steering: ActuatorSettings::dbw_steering(vehicle.max_steering_rate),
            torque: ActuatorSettings::DBW_BRAKE,
            ..Self::nominal(vehicle)
        }
    }

    /// The same plant with the true vehicle's brake efficiency set to `brake_efficiency`.
    pub fn with_brake_efficiency(self, brake_efficiency: f64) -> Self {
        PlantParameters {
            vehicle: Vehicle {
                brake_efficiency,
                ..self.vehicle
            },
            ..self
        }
    }

    /// Checks every parameter, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Simulation;
        // The plant's own setting (a simulation error), before the rest of its vehicle.
        let eta = self.vehicle.brake_efficiency;
        positive(d, "brake_efficiency", eta)?;
        if eta > 1.0 {
            return Err(Error::invalid(
                d,
                "brake_efficiency",
                format!("must lie in (0, 1], got {eta}"),
            ));
        }
        self.vehicle.validate()?;
        positive(d, "mu", self.mu)?;
        if self.mu > MAX_MU {
            return Err(Error::invalid(
                d,
                "mu",
                format!("{} is above {MAX_MU}, beyond any tyre on any road", self.mu),
            ));
        }
        self.steering.validate([
            "steering_time_constant",
            "steering_rate_limit",
            "steering_delay",
        ])?;
        self.torque
            .validate(["torque_time_constant", "torque_rate_limit", "torque_delay"])?;
        self.integration.validate()
    }
}

/// One parameter's Gaussian N(mean, σ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (≥ 0; 0 fixes the parameter at its mean).
    pub std_dev: f64,
}

/// The Monte Carlo distributions of Table 3.
///
/// Draws are Gaussian, truncated below at [`Table3::FLOOR`] × the mean: a draw under the floor
/// (a non-physical vehicle: a CG outside the wheelbase, a mass or stiffness near zero) is
/// redrawn. At Table 3's spreads the nearest floor is 4.7 σ away (a, b), so on average one draw
/// in about 800 000 is redrawn and the distribution is Table 3's to that precision. Everything
/// the table does not randomise (wheel radius, CG height, limits, brake share) keeps the
/// nominal vehicle's value; μ and the actuators are not drawn either.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table3 {
    /// CG to front axle, m: N(1.257, 0.2).
    pub a: Gaussian,
    /// CG to rear axle, m: N(1.593, 0.2).
    pub b: Gaussian,
    /// Mass, kg: N(1857, 100).
    pub m: Gaussian,
    /// Yaw inertia, kg·m²: N(4292, 200).
    pub iz: Gaussian,
    /// Front cornering stiffness, N/rad: N(120 000, 12 000).
    pub c_af: Gaussian,
    /// Rear cornering stiffness, N/rad: N(184 600, 18 500).
    pub c_ar: Gaussian,
    /// Brake efficiency of every trial (Table 3: 0.85, not randomised).
    pub brake_efficiency: f64,
}

impl Default for Table3 {
    fn default() -> Self {
        Self::around(&Vehicle::mkz())
    }
}

impl Table3 {
    /// Draws below this fraction of the mean are redrawn.
    pub const FLOOR: f64 = 0.25;

    /// Redraws allowed per parameter before sampling gives up. A guard only: with a positive
    /// mean and a finite spread each draw clears the floor with probability above 1/2.
    pub const MAX_REDRAWS: usize = 1000;

    /// Table 3's spreads around `vehicle`'s values, brake efficiency 0.85.
    pub fn around(vehicle: &Vehicle) -> Self {
        let g = |mean, std_dev| Gaussian { mean, std_dev };
        Table3 {
            a: g(vehicle.a, 0.2),
            b: g(vehicle.b, 0.2),
            m: g(vehicle.m, 100.0),
            iz: g(vehicle.iz, 200.0),
            c_af: g(vehicle.c_af, 12_000.0),
            c_ar: g(vehicle.c_ar, 18_500.0),
            brake_efficiency: 0.85,
        }
    }

    /// The six distributions in draw order, with their names and units.
    pub fn fields(&self) -> [(&'static str, &'static str, Gaussian); 6] {
        [
            ("a", "m", self.a),
            ("b", "m", self.b),
            ("m", "kg", self.m),
            ("iz", "kg·m²", self.iz),
            ("c_af", "N/rad", self.c_af),
            ("c_ar", "N/rad", self.c_ar),
        ]
    }

    /// Checks the distributions: finite positive means, finite non-negative spreads, brake
    /// efficiency in (0, 1].
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Simulation;
        for (name, _, g) in self.fields() {
            positive(d, name, g.mean)?;
            finite(d, name, g.std_dev)?;
            if g.std_dev < 0.0 {
                return Err(Error::invalid(
                    d,
                    name,
                    format!("standard deviation must be >= 0, got {}", g.std_dev),
                ));
            }
        }
        positive(d, "brake_efficiency", self.brake_efficiency)?;
        if self.brake_efficiency > 1.0 {
            return Err(Error::invalid(
                d,
                "brake_efficiency",
                format!("must lie in (0, 1], got {}", self.brake_efficiency),
            ));
        }
        Ok(())
    }

    /// One trial's plant: `nominal` with a, b, m, I_z, C_αf, C_αr drawn (in that order, one
    /// standard normal each, plus any redraws) and the table's brake efficiency.
    pub fn sample<R: Rng + ?Sized>(
        &self,
        nominal: &PlantParameters,
        rng: &mut R,
    ) -> Result<PlantParameters> {
        self.sample_from(nominal, &mut RngSource(rng))
    }

    /// [`Table3::sample`] with the six values taken from `source` (a random stream, or a
    /// point of the standard-normal input space: [`super::inputs`]).
    pub(crate) fn sample_from<S: Source + ?Sized>(
        &self,
        nominal: &PlantParameters,
        source: &mut S,
    ) -> Result<PlantParameters> {
        self.validate()?;
        let mut values = [0.0; 6];
        for ((name, unit, g), value) in self.fields().into_iter().zip(values.iter_mut()) {
            *value = source.gaussian(name, unit, g)?;
        }
        let [a, b, m, iz, c_af, c_ar] = values;
        let vehicle = Vehicle {
            a,
            b,
            m,
            iz,
            c_af,
            c_ar,
            brake_efficiency: self.brake_efficiency,
            ..nominal.vehicle
        };
        Ok(PlantParameters {
            vehicle,
            ..*nominal
        })
    }
}

/// Where a trial's random inputs come from, in the fixed order of [`super::draws`]: a random
/// stream ([`RngSource`]) or a point of the standard-normal input space
/// ([`super::inputs`]). Each call names the input and its unit.
pub(crate) trait Source {
    /// One of Table 3's Gaussians, truncated below at [`Table3::FLOOR`] × its mean.
    fn gaussian(&mut self, name: &'static str, unit: &'static str, g: Gaussian) -> Result<f64>;
    /// One uniform draw on `interval`.
    fn uniform(
        &mut self,
        name: &'static str,
        unit: &'static str,
        interval: Interval,
    ) -> Result<f64>;
    /// A uniform draw on `interval` when the campaign draws this input, else `default`.
    fn optional_uniform(
        &mut self,
        name: &'static str,
        unit: &'static str,
        interval: Option<Interval>,
        default: f64,
    ) -> Result<f64>;
}

/// A random stream as a [`Source`]: each Gaussian by [`StandardNormal`] with redraws below the
/// floor, each uniform one 53-bit draw (also for a single value or an input not drawn, so
/// that fixing one range leaves the later draws unchanged).
pub(crate) struct RngSource<'a, R: Rng + ?Sized>(pub &'a mut R);

impl<R: Rng + ?Sized> Source for RngSource<'_, R> {
    fn gaussian(&mut self, name: &'static str, _: &'static str, g: Gaussian) -> Result<f64> {
        draw(name, g, self.0)
    }

    fn uniform(&mut self, _: &'static str, _: &'static str, interval: Interval) -> Result<f64> {
        Ok(interval.draw(self.0))
    }

    fn optional_uniform(
        &mut self,
        _: &'static str,
        _: &'static str,
        interval: Option<Interval>,
        default: f64,
    ) -> Result<f64> {
        Ok(interval.unwrap_or(Interval::fixed(default)).draw(self.0))
    }
}

fn draw<R: Rng + ?Sized>(name: &'static str, g: Gaussian, rng: &mut R) -> Result<f64> {
    for _ in 0..Table3::MAX_REDRAWS {
        let z: f64 = StandardNormal.sample(rng);
        let value = g.mean + g.std_dev * z;
        if value >= Table3::FLOOR * g.mean {
            return Ok(value);
        }
    }
    Err(Error::invalid(
        Domain::Simulation,
        name,
        format!(
            "N({}, {}) gave {} draws below {} × its mean",
            g.mean,
            g.std_dev,
            Table3::MAX_REDRAWS,
            Table3::FLOOR
        ),
    ))
}

/// Independent random streams of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// The trial's plant parameters.
    Parameters,
    /// The trial's sensor noise.
    Sensors,
    /// Whether the trial's trace is in a campaign's uniform sample
    /// ([`super::monte_carlo::MonteCarlo::sample_key`]).
    Selection,
}

/// The random generator of `trial`'s `stream` for a campaign `seed`: ChaCha8 keyed by the seed,
/// the trial as its 64-bit stream number, and each [`Stream`] starting 2⁶⁴ words apart. The
/// numbers depend only on (seed, trial, stream), never on which thread runs the trial or in
/// what order, and ChaCha and the `libm`-based normal sampler give the same numbers on every
/// platform.
pub fn trial_rng(seed: u64, trial: u64, stream: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(trial);
    let offset: u128 = match stream {
        Stream::Parameters => 0,
        Stream::Sensors => 1 << 64,
        Stream::Selection => 2 << 64,
    };
    rng.set_word_pos(offset);
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn nominal_is_valid_and_table_3_is_the_paper() {
        let p = PlantParameters::default();
        assert!(p.validate().is_ok());
        let t = Table3::default();
        assert_eq!((t.a.mean, t.a.std_dev), (1.257, 0.2));
        assert_eq!((t.b.mean, t.b.std_dev), (1.593, 0.2));
        assert_eq!((t.m.mean, t.m.std_dev), (1857.0, 100.0));
        assert_eq!((t.iz.mean, t.iz.std_dev), (4292.0, 200.0));
        assert_eq!((t.c_af.mean, t.c_af.std_dev), (120_000.0, 12_000.0));
        assert_eq!((t.c_ar.mean, t.c_ar.std_dev), (184_600.0, 18_500.0));
        assert_eq!(t.brake_efficiency, 0.85);
    }

    #[test]
    fn bad_parameters_are_named() {
        let cases: [(PlantParameters, &str); 5] = [
            (
                PlantParameters {
                    mu: 0.0,
                    ..PlantParameters::default()
                },
                "mu",
            ),
            (
                PlantParameters::default().with_brake_efficiency(1.2),
                "brake_efficiency",
            ),
            (
                PlantParameters {
                    steering: ActuatorSettings {
                        delay: -0.1,
                        ..ActuatorSettings::IDEAL
                    },
                    ..PlantParameters::default()
                },
                "steering_delay",
            ),
            (
                PlantParameters {
                    integration: Integration {
                        dynamic_speed: 0.4,
                        ..Integration::default()
                    },
                    ..PlantParameters::default()
                },
                "dynamic_speed",
            ),
            (
                PlantParameters {
                    vehicle: Vehicle {
                        m: f64::NAN,
                        ..Vehicle::mkz()
                    },
                    ..PlantParameters::default()
                },
                "m",
            ),
        ];
        for (p, name) in cases {
            assert_eq!(p.validate().unwrap_err().argument(), Some(name));
        }
    }

    #[test]
    fn draws_have_table_3_moments() {
        // 20 000 draws: the standard error of a mean is σ/141, of a σ about σ/200.
        let table = Table3::default();
        let nominal = PlantParameters::default();
        let n = 20_000;
        let mut rng = trial_rng(7, 0, Stream::Parameters);
        let draws: Vec<PlantParameters> = (0..n)
            .map(|_| table.sample(&nominal, &mut rng).unwrap())
            .collect();
        let stats = |f: fn(&PlantParameters) -> f64| {
            let mean = draws.iter().map(f).sum::<f64>() / n as f64;
            let var = draws.iter().map(|p| (f(p) - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (mean, var.sqrt())
        };
        type Getter = fn(&PlantParameters) -> f64;
        let cases: [(Getter, Gaussian); 6] = [
            (|p| p.vehicle.a, table.a),
            (|p| p.vehicle.b, table.b),
            (|p| p.vehicle.m, table.m),
            (|p| p.vehicle.iz, table.iz),
            (|p| p.vehicle.c_af, table.c_af),
            (|p| p.vehicle.c_ar, table.c_ar),
        ];
        for (f, g) in cases {
            let (mean, sd) = stats(f);
            // 4 standard errors.
            assert!((mean - g.mean).abs() < 4.0 * g.std_dev / (n as f64).sqrt());
            assert!((sd / g.std_dev - 1.0).abs() < 4.0 / (2.0 * n as f64).sqrt());
        }
        assert!(draws.iter().all(|p| p.vehicle.brake_efficiency == 0.85));
        assert!(draws.iter().all(|p| p.validate().is_ok()));
        // What Table 3 does not draw stays nominal.
        assert!(
            draws
                .iter()
                .all(|p| p.vehicle.cg_height == 0.55 && p.mu == 1.0)
        );
    }

    #[test]
    fn wide_spreads_are_truncated_and_impossible_ones_fail() {
        let nominal = PlantParameters::default();
        let mut table = Table3::default();
        table.m.std_dev = 2000.0;
        let mut rng = trial_rng(1, 0, Stream::Parameters);
        for _ in 0..2000 {
            let p = table.sample(&nominal, &mut rng).unwrap();
            assert!(p.vehicle.m >= Table3::FLOOR * 1857.0);
        }
        // With a finite spread and a positive mean a draw clears the floor with probability
        // above 1/2, so running out of redraws (2⁻¹⁰⁰⁰) is unreachable; bad spreads are errors.
        table.iz = Gaussian {
            mean: 1.0,
            std_dev: f64::INFINITY,
        };
        assert_eq!(
            table.sample(&nominal, &mut rng).unwrap_err().argument(),
            Some("iz")
        );
        table.iz.std_dev = -1.0;
        assert!(table.sample(&nominal, &mut rng).is_err());
    }

    #[test]
    fn streams_are_reproducible_and_independent() {
        let mut a = trial_rng(3, 5, Stream::Sensors);
        let mut b = trial_rng(3, 5, Stream::Sensors);
        let xa: Vec<u64> = (0..8).map(|_| a.random()).collect();
        let xb: Vec<u64> = (0..8).map(|_| b.random()).collect();
        assert_eq!(xa, xb);
        for other in [
            trial_rng(3, 6, Stream::Sensors),
            trial_rng(3, 5, Stream::Parameters),
            trial_rng(4, 5, Stream::Sensors),
        ] {
            let mut o = other;
            let xo: Vec<u64> = (0..8).map(|_| o.random()).collect();
            assert_ne!(xa, xo);
        }
    }

    #[test]
    fn the_first_draws_of_seed_0_are_pinned() {
        // Guards seed reproducibility across platforms and dependency updates: these numbers
        // change only if rand_chacha or rand_distr change their algorithms, which would change
        // every published campaign of a seed.
        let p = Table3::default()
            .sample(
                &PlantParameters::default(),
                &mut trial_rng(0, 0, Stream::Parameters),
            )
            .unwrap();
        let got = [
            p.vehicle.a,
            p.vehicle.b,
            p.vehicle.m,
            p.vehicle.iz,
            p.vehicle.c_af,
            p.vehicle.c_ar,
        ];
        assert_eq!(got, PINNED);
    }

    const PINNED: [f64; 6] = [
        1.3969921589253629,
        1.5641876729144304,
        1887.2886280245586,
        4017.0972200340057,
        134404.0999429734,
        186649.45508295015,
    ];
}
