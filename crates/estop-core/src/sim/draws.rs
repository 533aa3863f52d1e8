//! What a Monte Carlo trial draws: the paper's Table 3 alone, or the realistic plant.
//!
//! # The paper's draws ([`Draws::Table3`])
//!
//! Section 4.3: a, b, m, I_z, C_αf, C_αr from Table 3's Gaussians ([`Table3`]), brake
//! efficiency 0.85; everything else is the nominal plant's (by default the paper's: linear
//! tyres, ideal actuators, μ as planned) and the campaign's sensor noise, entry speed and
//! trigger point.
//!
//! # The realistic plant ([`Draws::Realistic`])
//!
//! The same Table 3 vehicle (the same numbers: the vehicle draws come first in the trial's
//! stream), and on top of it, each uniform on a documented interval ([`Realistic`]):
//!
//! | draw | default | around |
//! |---|---|---|
//! | tyre | Fiala (saturating, friction circle) | — |
//! | μ | [0.8, 1.0] (dry asphalt) | the planner's μ (the plan does not know the road's) |
//! | brake efficiency η | 0.85 ± 0.05 | Table 3's 0.85; the controller assumes its vehicle's |
//! | steering lag T | 0.05 ± 0.02 s | `ActuatorSettings::dbw_steering`: 0.05 s |
//! | steering delay | 0.02 ± 0.01 s | 0.02 s (one 50 Hz command period) |
//! | steering rate limit | [0.8, 1.0] × the vehicle's | the vehicle's `max_steering_rate` |
//! | brake lag T | 0.10 ± 0.04 s | `ActuatorSettings::DBW_BRAKE`: 0.1 s |
//! | brake delay | 0.02 ± 0.01 s | 0.02 s |
//! | each sensor σ | [0.5, 2] × the campaign's | the paper's σ_ψ, σ_ψ̇ (the rest exact) |
//! | entry speed | the campaign's (optionally an interval) | — |
//! | trigger point | the path's start (optionally an interval of arc length) | — |
//!
//! The actuator ranges are the documented estimates ± a spread (the rate limit only downwards:
//! the vehicle's is the most its steering gives). These ranges are assumptions about a
//! drive-by-wire car like the MKZ, as the nominal DBW estimates are: identify the actuators on
//! the vehicle before trusting a study that depends on them. Today's LQR (the core's default
//! weights) is sensitive to the steering delay above the nominal 20 ms: the campaign shows it.
//!
//! # Reproducibility
//!
//! Every draw of trial i comes from `trial_rng(seed, i, Stream::Parameters)` in a fixed order:
//! the six Table 3 parameters (plus any redraws), then η, μ, the steering's T, rate and delay,
//! the brake's T and delay, the five sensor scales (position, heading, yaw rate, speed,
//! steering), the entry speed and the trigger point. Each interval draw takes one uniform
//! whether or not the interval is a single value, so fixing one range leaves every other draw
//! unchanged.

use rand::{Rng, RngExt};

use super::actuator::{ActuatorSettings, MAX_DELAY};
use super::parameters::{PlantParameters, RngSource, Source, Table3};
use super::sensors::SensorNoise;
use super::tire::TireModel;
use crate::error::{Domain, Error, Result};
use crate::planning::friction::MAX_MU;
use crate::planning::{MAX_SPEED, Point, Waypoints};

const D: Domain = Domain::Simulation;

/// A closed interval [lo, hi] drawn uniformly (lo = hi fixes the value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end (≥ lo).
    pub hi: f64,
}

impl Interval {
    /// [lo, hi].
    pub const fn new(lo: f64, hi: f64) -> Self {
        Interval { lo, hi }
    }

    /// The single value `x`.
    pub const fn fixed(x: f64) -> Self {
        Interval { lo: x, hi: x }
    }

    /// Checks lo ≤ hi, both finite, and `min` < lo (or ≤ with `inclusive`), hi ≤ `max`; the
    /// error names `name`.
    fn validate(&self, name: &'static str, min: f64, inclusive: bool, max: f64) -> Result<()> {
        let Interval { lo, hi } = *self;
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(Error::invalid(
                D,
                name,
                format!("must be finite, got [{lo}, {hi}]"),
            ));
        }
        if lo > hi {
            return Err(Error::invalid(
                D,
                name,
                format!("lower end {lo} is above the upper end {hi}"),
            ));
        }
        let low_ok = if inclusive { lo >= min } else { lo > min };
        if !low_ok || hi > max {
            let open = if inclusive { "[" } else { "(" };
            return Err(Error::invalid(
                D,
                name,
                format!("must lie in {open}{min}, {max}], got [{lo}, {hi}]"),
            ));
        }
        Ok(())
    }

    /// One uniform draw: lo + (hi − lo) u with u in [0, 1) (53 bits).
    pub(crate) fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let u: f64 = rng.random();
        self.at(u)
    }

    /// The point a fraction `f` ∈ [0, 1] of the way from lo to hi (lo itself when lo = hi).
    pub(crate) fn at(&self, f: f64) -> f64 {
        if self.lo == self.hi {
            self.lo
        } else {
            self.lo + (self.hi - self.lo) * f
        }
    }

    /// The midpoint.
    pub fn mid(&self) -> f64 {
        0.5 * (self.lo + self.hi)
    }
}

/// Largest spread of the brake efficiency accepted.
pub const MAX_BRAKE_EFFICIENCY_SPREAD: f64 = 0.5;

/// Largest sensor-noise scale accepted.
pub const MAX_NOISE_SCALE: f64 = 100.0;

/// The realistic plant's draws (see the module documentation for the defaults and why).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realistic {
    /// Tyre model of every trial (default Fiala).
    pub tire: TireModel,
    /// Road friction μ of the plant, in (0, 2] (default [0.8, 1.0]).
    pub mu: Interval,
    /// Centre of the brake efficiency η (default 0.85, Table 3).
    pub brake_efficiency: f64,
    /// Half-width of η's interval (default 0.05): η ∈ [0.80, 0.90]; the interval must stay in
    /// (0, 1].
    pub brake_efficiency_spread: f64,
    /// Steering first-order lag T, s (default [0.03, 0.07]).
    pub steering_time_constant: Interval,
    /// Steering delay, s (default [0.01, 0.03]).
    pub steering_delay: Interval,
    /// Steering rate limit as a fraction of the vehicle's `max_steering_rate` (default
    /// [0.8, 1.0]).
    pub steering_rate_factor: Interval,
    /// Brake (wheel-torque) lag T, s (default [0.06, 0.14]).
    pub torque_time_constant: Interval,
    /// Brake delay, s (default [0.01, 0.03]).
    pub torque_delay: Interval,
    /// Scale of each sensor σ against the campaign's noise (default [0.5, 2.0]).
    pub noise_scale: Interval,
    /// Entry speed, m/s (None: the campaign's speed).
    pub speed: Option<Interval>,
    /// Trigger point, m of arc length along the path from its first waypoint (None: the first
    /// waypoint).
    pub trigger: Option<Interval>,
}

impl Default for Realistic {
    fn default() -> Self {
        Realistic {
            tire: TireModel::Fiala,
            mu: Interval::new(0.8, 1.0),
            brake_efficiency: 0.85,
            brake_efficiency_spread: 0.05,
            steering_time_constant: Interval::new(0.03, 0.07),
            steering_delay: Interval::new(0.01, 0.03),
            steering_rate_factor: Interval::new(0.8, 1.0),
            torque_time_constant: Interval::new(0.06, 0.14),
            torque_delay: Interval::new(0.01, 0.03),
            noise_scale: Interval::new(0.5, 2.0),
            speed: None,
            trigger: None,
        }
    }
}

impl Realistic {
    /// Checks every range; errors name the argument as the Python API spells it
    /// (`mu_range`, `brake_efficiency_spread`, `speed_range`, …).
    pub fn validate(&self) -> Result<()> {
        self.mu.validate("mu_range", 0.0, false, MAX_MU)?;
        let (eta, spread) = (self.brake_efficiency, self.brake_efficiency_spread);
        if !(eta.is_finite() && eta > 0.0 && eta <= 1.0) {
            return Err(Error::invalid(
                D,
                "brake_efficiency",
                format!("must lie in (0, 1], got {eta}"),
            ));
        }
        if !(spread.is_finite() && (0.0..=MAX_BRAKE_EFFICIENCY_SPREAD).contains(&spread)) {
            return Err(Error::invalid(
                D,
                "brake_efficiency_spread",
                format!("must lie in [0, {MAX_BRAKE_EFFICIENCY_SPREAD}], got {spread}"),
            ));
        }
        if eta - spread <= 0.0 || eta + spread > 1.0 {
            return Err(Error::invalid(
                D,
                "brake_efficiency_spread",
                format!(
                    "{eta} ± {spread} leaves (0, 1]: [{}, {}]",
                    eta - spread,
                    eta + spread
                ),
            ));
        }
        self.steering_time_constant
            .validate("steering_time_constant_range", 0.0, true, 10.0)?;
        self.steering_delay
            .validate("steering_delay_range", 0.0, true, MAX_DELAY)?;
        self.steering_rate_factor
            .validate("steering_rate_range", 0.0, false, 10.0)?;
        self.torque_time_constant
            .validate("torque_time_constant_range", 0.0, true, 10.0)?;
        self.torque_delay
            .validate("torque_delay_range", 0.0, true, MAX_DELAY)?;
        self.noise_scale
            .validate("noise_scale_range", 0.0, true, MAX_NOISE_SCALE)?;
        if let Some(speed) = self.speed {
            speed.validate("speed_range", 0.0, false, MAX_SPEED)?;
        }
        if let Some(trigger) = self.trigger {
            trigger.validate("trigger_range", 0.0, true, 1e6)?;
        }
        Ok(())
    }
}

/// How the trials of a campaign differ from each other.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Draws {
    /// Section 4.3: Table 3's vehicle and brake efficiency only.
    #[default]
    Table3,
    /// Table 3's vehicle and the realistic plant's tyre, road, brakes, actuators and sensors.
    Realistic(Realistic),
}

impl Draws {
    /// The name of the plant kind as the Python API spells it (`"paper"` or `"realistic"`).
    pub fn name(&self) -> &'static str {
        match self {
            Draws::Table3 => "paper",
            Draws::Realistic(_) => "realistic",
        }
    }

    /// Checks the draws.
    pub fn validate(&self) -> Result<()> {
        match self {
            Draws::Table3 => Ok(()),
            Draws::Realistic(r) => r.validate(),
        }
    }
}

/// One trial's draw: its plant, its sensor noise, its entry speed and trigger point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialDraw {
    /// The true plant.
    pub plant: PlantParameters,
    /// The sensors' noise.
    pub noise: SensorNoise,
    /// Speed at the trigger, m/s.
    pub speed: f64,
    /// Trigger point, m along the path.
    pub trigger: f64,
}

/// Draws one trial from `rng` (the trial's parameter stream): Table 3's vehicle around
/// `nominal`, then (for the realistic plant) the rest, in the order of the module
/// documentation. `noise`, `speed` are the campaign's.
pub fn draw_trial<R: Rng + ?Sized>(
    draws: &Draws,
    table: &Table3,
    nominal: &PlantParameters,
    noise: &SensorNoise,
    speed: f64,
    rng: &mut R,
) -> Result<TrialDraw> {
    draw_from(draws, table, nominal, noise, speed, &mut RngSource(rng))
}

/// [`draw_trial`] with every input taken from `source`, in the order of the module
/// documentation (the one place that order is written down).
pub(crate) fn draw_from<S: Source + ?Sized>(
    draws: &Draws,
    table: &Table3,
    nominal: &PlantParameters,
    noise: &SensorNoise,
    speed: f64,
    source: &mut S,
) -> Result<TrialDraw> {
    let plant = table.sample_from(nominal, source)?;
    let Draws::Realistic(r) = draws else {
        return Ok(TrialDraw {
            plant,
            noise: *noise,
            speed,
            trigger: 0.0,
        });
    };
    let eta = source.uniform(
        "brake_efficiency",
        "1",
        Interval::new(
            r.brake_efficiency - r.brake_efficiency_spread,
            r.brake_efficiency + r.brake_efficiency_spread,
        ),
    )?;
    let mu = source.uniform("mu", "1", r.mu)?;
    let steering = ActuatorSettings {
        time_constant: source.uniform("steering_time_constant", "s", r.steering_time_constant)?,
        rate_limit: source.uniform("steering_rate_factor", "1", r.steering_rate_factor)?
            * plant.vehicle.max_steering_rate,
        delay: source.uniform("steering_delay", "s", r.steering_delay)?,
    };
    let torque = ActuatorSettings {
        time_constant: source.uniform("torque_time_constant", "s", r.torque_time_constant)?,
        rate_limit: f64::INFINITY,
        delay: source.uniform("torque_delay", "s", r.torque_delay)?,
    };
    let mut scale = [0.0; 5];
    for (s, name) in scale.iter_mut().zip(NOISE_SCALES) {
        *s = source.uniform(name, "1", r.noise_scale)?;
    }
    let [sp, sh, sr, sv, sd] = scale;
    let noise = SensorNoise {
        position: noise.position * sp,
        heading: noise.heading * sh,
        yaw_rate: noise.yaw_rate * sr,
        speed: noise.speed * sv,
        steering_angle: noise.steering_angle * sd,
        // Not drawn: a sixth scale would move every later draw of the trial.
        acceleration: noise.acceleration,
    };
    let speed = source.optional_uniform("speed", "m/s", r.speed, speed)?;
    let trigger = source.optional_uniform("trigger", "m", r.trigger, 0.0)?;
    let plant = PlantParameters {
        mu,
        tire: r.tire,
        steering,
        torque,
        ..plant.with_brake_efficiency(eta)
    };
    plant.validate()?;
    Ok(TrialDraw {
        plant,
        noise,
        speed,
        trigger,
    })
}

/// The five sensor-noise scales, in draw order (position, heading, yaw rate, speed, steering).
const NOISE_SCALES: [&str; 5] = [
    "position_noise_scale",
    "heading_noise_scale",
    "yaw_rate_noise_scale",
    "speed_noise_scale",
    "steering_noise_scale",
];

/// The path from `distance` metres of arc length along `waypoints` to its end: the point at
/// that distance on the polyline, then the later waypoints (one closer than
/// [`Waypoints::MIN_SPACING`] to it is dropped). Errors name `trigger_range` when fewer than
/// two waypoints would remain.
pub fn path_from(waypoints: &Waypoints, distance: f64) -> Result<Waypoints> {
    let cumulative = waypoints.cumulative_distance();
    let points = waypoints.points();
    let too_far = || {
        Error::invalid(
            D,
            "trigger_range",
            format!(
                "a trigger {distance} m along a {} m path leaves less than one segment",
                waypoints.length()
            ),
        )
    };
    if !(distance.is_finite() && distance >= 0.0) {
        return Err(too_far());
    }
    // The segment [i, i + 1] holding `distance`.
    let i = cumulative.iter().rposition(|&c| c <= distance).unwrap_or(0);
    let (Some(&p), Some(&q), Some(&c0), Some(&c1)) = (
        points.get(i),
        points.get(i + 1),
        cumulative.get(i),
        cumulative.get(i + 1),
    ) else {
        return Err(too_far());
    };
    let f = ((distance - c0) / (c1 - c0)).clamp(0.0, 1.0);
    let start: Point = p + (q - p) * f;
    let mut rest: Vec<Point> = Vec::with_capacity(points.len() - i);
    rest.push(start);
    for later in points.iter().skip(i + 1) {
        if (later - start).norm() >= Waypoints::MIN_SPACING {
            rest.push(*later);
        }
    }
    if rest.len() < 2 {
        return Err(too_far());
    }
    Waypoints::new(rest).map_err(|_| too_far())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::parameters::{Stream, trial_rng};
    use crate::vehicle::Vehicle;

    fn draw(draws: &Draws, trial: u64) -> TrialDraw {
        let nominal = PlantParameters::default();
        let table = Table3::around(&nominal.vehicle);
        let mut rng = trial_rng(4, trial, Stream::Parameters);
        draw_trial(draws, &table, &nominal, &SensorNoise::PAPER, 15.0, &mut rng).unwrap()
    }

    #[test]
    fn the_paper_draws_are_table_3_and_the_realistic_vehicle_is_the_same() {
        let realistic = Draws::Realistic(Realistic::default());
        for trial in 0..50 {
            let paper = draw(&Draws::Table3, trial);
            let r = draw(&realistic, trial);
            let nominal = PlantParameters::default();
            let table = Table3::around(&nominal.vehicle);
            let expected = table
                .sample(&nominal, &mut trial_rng(4, trial, Stream::Parameters))
                .unwrap();
            assert_eq!(paper.plant, expected);
            assert_eq!(
                (paper.noise, paper.speed, paper.trigger),
                (SensorNoise::PAPER, 15.0, 0.0)
            );
            // The realistic trial has the same vehicle, with its own brakes.
            let v = Vehicle {
                brake_efficiency: expected.vehicle.brake_efficiency,
                ..r.plant.vehicle
            };
            assert_eq!(v, expected.vehicle);
            assert_eq!(r.plant.tire, TireModel::Fiala);
        }
    }

    #[test]
    fn realistic_draws_cover_their_documented_ranges() {
        let d = Realistic::default();
        let draws = Draws::Realistic(d);
        let n = 4000;
        let all: Vec<TrialDraw> = (0..n).map(|i| draw(&draws, i)).collect();
        let within = |x: f64, i: Interval| x >= i.lo && x <= i.hi;
        let rate = Vehicle::mkz().max_steering_rate;
        for t in &all {
            let p = &t.plant;
            assert!(within(p.mu, d.mu));
            assert!((0.80..=0.90).contains(&p.vehicle.brake_efficiency));
            assert!(within(p.steering.time_constant, d.steering_time_constant));
            assert!(within(p.steering.delay, d.steering_delay));
            assert!(within(p.steering.rate_limit / rate, d.steering_rate_factor));
            assert!(within(p.torque.time_constant, d.torque_time_constant));
            assert!(within(p.torque.delay, d.torque_delay));
            assert_eq!(p.torque.rate_limit, f64::INFINITY);
            assert!(within(t.noise.heading / 0.004, d.noise_scale));
            assert!(within(t.noise.yaw_rate / 0.000192, d.noise_scale));
            assert_eq!((t.noise.position, t.noise.speed), (0.0, 0.0));
            assert_eq!((t.speed, t.trigger), (15.0, 0.0));
            assert!(p.validate().is_ok());
        }
        // Uniform: the mean of each draw is the interval's midpoint, its variance w²/12
        // (4 standard errors).
        let check = |values: Vec<f64>, i: Interval| {
            let m = values.iter().sum::<f64>() / n as f64;
            let w = i.hi - i.lo;
            let se = w / (12.0 * n as f64).sqrt();
            assert!((m - i.mid()).abs() < 4.0 * se, "{m} vs {i:?}");
            let var = values.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
            assert!((var / (w * w / 12.0) - 1.0).abs() < 4.0 * (0.8f64 / n as f64).sqrt());
        };
        check(all.iter().map(|t| t.plant.mu).collect(), d.mu);
        check(
            all.iter()
                .map(|t| t.plant.vehicle.brake_efficiency)
                .collect(),
            Interval::new(0.80, 0.90),
        );
        check(
            all.iter().map(|t| t.plant.steering.delay).collect(),
            d.steering_delay,
        );
    }

    #[test]
    fn fixing_one_range_leaves_the_other_draws_alone() {
        let base = Realistic::default();
        let fixed = Realistic {
            mu: Interval::fixed(0.9),
            speed: Some(Interval::fixed(15.0)),
            ..base
        };
        for trial in 0..20 {
            let a = draw(&Draws::Realistic(base), trial);
            let b = draw(&Draws::Realistic(fixed), trial);
            assert_eq!(b.plant.mu, 0.9);
            assert_eq!(a.plant.steering, b.plant.steering);
            assert_eq!(a.plant.torque, b.plant.torque);
            assert_eq!(a.noise, b.noise);
            assert_eq!(b.speed, 15.0);
        }
        // Entry speed and trigger point when asked for.
        let moving = Realistic {
            speed: Some(Interval::new(10.0, 20.0)),
            trigger: Some(Interval::new(0.0, 10.0)),
            ..base
        };
        let t = draw(&Draws::Realistic(moving), 3);
        assert!((10.0..=20.0).contains(&t.speed) && t.speed != 15.0);
        assert!((0.0..=10.0).contains(&t.trigger) && t.trigger > 0.0);
    }

    #[test]
    fn bad_ranges_are_named() {
        let base = Realistic::default();
        let cases: [(Realistic, &str); 9] = [
            (
                Realistic {
                    mu: Interval::new(0.0, 1.0),
                    ..base
                },
                "mu_range",
            ),
            (
                Realistic {
                    mu: Interval::new(0.5, 2.5),
                    ..base
                },
                "mu_range",
            ),
            (
                Realistic {
                    mu: Interval::new(1.0, 0.5),
                    ..base
                },
                "mu_range",
            ),
            (
                Realistic {
                    mu: Interval::new(f64::NAN, 1.0),
                    ..base
                },
                "mu_range",
            ),
            (
                Realistic {
                    brake_efficiency_spread: -0.01,
                    ..base
                },
                "brake_efficiency_spread",
            ),
            (
                Realistic {
                    brake_efficiency_spread: 0.2,
                    ..base
                },
                "brake_efficiency_spread",
            ),
            (
                Realistic {
                    steering_delay: Interval::new(0.0, 0.9),
                    ..base
                },
                "steering_delay_range",
            ),
            (
                Realistic {
                    speed: Some(Interval::new(-1.0, 10.0)),
                    ..base
                },
                "speed_range",
            ),
            (
                Realistic {
                    noise_scale: Interval::new(-1.0, 1.0),
                    ..base
                },
                "noise_scale_range",
            ),
        ];
        for (r, name) in cases {
            assert_eq!(r.validate().unwrap_err().argument(), Some(name), "{r:?}");
        }
        assert!(base.validate().is_ok());
    }

    #[test]
    fn the_path_from_a_trigger_point_starts_on_the_polyline() {
        let w = Waypoints::from_xy(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]).unwrap();
        let p = path_from(&w, 4.0).unwrap();
        assert_eq!(
            p.points(),
            &[
                Point::new(4.0, 0.0),
                Point::new(10.0, 0.0),
                Point::new(10.0, 10.0)
            ]
        );
        let q = path_from(&w, 15.0).unwrap();
        assert_eq!(q.points(), &[Point::new(10.0, 5.0), Point::new(10.0, 10.0)]);
        // On a waypoint: no duplicate.
        let r = path_from(&w, 10.0).unwrap();
        assert_eq!(r.points(), &[Point::new(10.0, 0.0), Point::new(10.0, 10.0)]);
        assert_eq!(path_from(&w, 0.0).unwrap(), w);
        for bad in [20.0, 25.0, f64::NAN, -1.0] {
            assert_eq!(
                path_from(&w, bad).unwrap_err().argument(),
                Some("trigger_range")
            );
        }
    }
}
