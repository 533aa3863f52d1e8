//! A trial as a function of independent standard normals: the input space of rare-event
//! estimation, and the limit-state margin of a run.
//!
//! # The input space
//!
//! Every random input of a trial is one coordinate of a point u ∈ ℝᵈ, u ~ N(0, I), through a
//! documented transform ([`Transform`]):
//!
//! | input | transform of its coordinate u |
//! |---|---|
//! | Table 3's a, b, m, I_z, C_αf, C_αr: N(μ, σ) truncated below at `FLOOR`·μ | x = μ + σ Φ⁻¹(Φ(α) + (1 − Φ(α)) Φ(u)), α = (`FLOOR`·μ − μ)/σ: the inverse CDF of the truncated Gaussian the random stream's redraws sample (σ = 0: x = μ) |
//! | each realistic draw on [lo, hi] ([`super::draws`]) | x = lo + (hi − lo) Φ(u) |
//! | the sensor noise | k = ⌊Φ(u) · 2⁵³⌋: the sensors of trial k of the campaign's seed, `trial_rng(seed, k, Sensors)` |
//!
//! The coordinates come in the order of the random stream ([`super::draws`]): the six Table 3
//! parameters; for the realistic plant η, μ, the steering's lag, rate factor and delay, the
//! brake's lag and delay, the five sensor-noise scales, then the entry speed and the trigger
//! point *only when the campaign draws them*; last, the sensor-noise stream. So the paper's
//! campaign has d = 7 and the realistic one d = 19 (20 or 21 with a drawn speed or trigger
//! point). A coordinate whose range is a single value (or whose noise σ is 0) is still there
//! and changes nothing.
//!
//! The law of the inputs is the random stream's: a uniform U is Φ(u) and a standard normal z
//! is u (above the floor), so a campaign of independent u has exactly the distribution of the
//! campaign of [`super::monte_carlo`] (the same trials are other numbers: the stream's normals
//! come from a ziggurat, not from Φ⁻¹). The sensor noise is a whole stream (six normals per
//! control step), so it enters as one coordinate that selects the stream: a run is a
//! deterministic function of u, but not a continuous one in that coordinate. Samplers that
//! move u (subset simulation's chains, cross-entropy's proposals) treat it like any other
//! input; the limit state is continuous in the others.
//!
//! # The margin
//!
//! [`margin`] maps a run to one number g with failure ⇔ g ≤ 0, where failure is the
//! campaign's [`failed`]: g = min((τ − e)/τ, L − U, (T − t)/T_out), with e the peak |e₁|, τ the
//! path tolerance, U the peak utilisation of the worse axle, L = `UTILIZATION_LIMIT`, t the
//! stop time, T the run's horizon (the plan's end + the timeout) and T_out the timeout. Each
//! term is 1 for a perfect stop (0 error, no force, instant stop) and 0 at its limit, so
//! levels of g between the nominal run and failure are meaningful (subset simulation's
//! intermediate events). On the boundary (a peak exactly at the tolerance, probability 0) g
//! follows [`failed`]. A run the core cannot complete (a solver or the integrator fails) is
//! not a pass: [`MonteCarlo::run_at`] reports it as an error, and the estimators count it as
//! a failure ([`NUMERICAL_FAILURE_MARGIN`]).

use rayon::prelude::*;

use super::closed_loop::Summary;
use super::draws::{Draws, Interval, TrialDraw, draw_from};
use super::monte_carlo::{MonteCarlo, TrialResult, UTILIZATION_LIMIT, failed};
use super::parameters::{Gaussian, PlantParameters, Source, Stream, Table3, trial_rng};
use super::sensors::{SensorNoise, Sensors};
use crate::error::{Domain, Error, Result};

const D: Domain = Domain::Simulation;

/// Sensor-noise streams a point can select: 2⁵³, the uniforms of 53 bits.
pub const STREAMS: f64 = 9_007_199_254_740_992.0;

/// The margin the estimators give a run the core could not complete: a failure.
pub const NUMERICAL_FAILURE_MARGIN: f64 = -1.0;

/// Most points of one call.
pub const MAX_POINTS: usize = 10_000_000;

/// Largest |u_i| of a point: beyond about 38, Φ(−|u|) underflows to 0 and a Gaussian input's
/// upper tail would be infinite (the probability of |u_i| > 37 is 10⁻²⁹⁹).
pub const MAX_COORDINATE: f64 = 37.0;

/// A point's coordinates must be finite and within ±[`MAX_COORDINATE`] (errors name `u`).
pub fn check_coordinates(u: &[f64]) -> Result<()> {
    match u.iter().find(|x| x.is_nan() || x.abs() > MAX_COORDINATE) {
        Some(bad) => Err(Error::invalid(
            D,
            "u",
            format!("coordinates must be finite and within ±{MAX_COORDINATE}, got {bad}"),
        )),
        None => Ok(()),
    }
}

/// The standard normal CDF Φ(x) = erfc(−x/√2)/2 (accurate in the lower tail).
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// The standard normal quantile Φ⁻¹(p), p ∈ (0, 1) (±∞ at 0 and 1, NaN outside): Acklam's
/// rational approximation (relative error 1.2·10⁻⁹) refined by one Halley step on
/// [`normal_cdf`], which brings it to rounding.
pub fn normal_quantile(p: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const E: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        let r = (-2.0 * q.ln()).sqrt();
        (((((C[0] * r + C[1]) * r + C[2]) * r + C[3]) * r + C[4]) * r + C[5])
            / ((((E[0] * r + E[1]) * r + E[2]) * r + E[3]) * r + 1.0)
    };
    let x = if p < 0.02425 {
        tail(p)
    } else if p > 1.0 - 0.02425 {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    };
    // Halley: e = Φ(x) − p, u = e/φ(x); in the upper tail from the survival side.
    let e = if x > 0.0 {
        (1.0 - p) - normal_cdf(-x)
    } else {
        normal_cdf(x) - p
    };
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// How one coordinate of u becomes an input (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transform {
    /// A Gaussian N(mean, std_dev) truncated below at `floor`.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (0 fixes the value).
        std_dev: f64,
        /// Lower truncation point.
        floor: f64,
    },
    /// Uniform on the interval.
    Uniform(Interval),
    /// The index of a sensor-noise stream, uniform on 0..2⁵³.
    Stream,
}

impl Transform {
    /// The input at coordinate `u` (a stream index as a float for [`Transform::Stream`]).
    pub fn apply(&self, u: f64) -> f64 {
        match *self {
            Transform::Normal {
                mean,
                std_dev,
                floor,
            } => {
                if std_dev == 0.0 {
                    return mean;
                }
                let alpha = (floor - mean) / std_dev;
                let below = normal_cdf(alpha);
                // Each side from its own tail, so that neither loses digits to 1 − p.
                let z = if u <= 0.0 {
                    normal_quantile(below + (1.0 - below) * normal_cdf(u))
                } else {
                    -normal_quantile((1.0 - below) * normal_cdf(-u))
                };
                (mean + std_dev * z).max(floor)
            }
            Transform::Uniform(interval) => interval.at(normal_cdf(u)),
            Transform::Stream => (normal_cdf(u) * STREAMS).floor().min(STREAMS - 1.0),
        }
    }

    /// The coordinate that gives input `x` (the inverse of [`Transform::apply`]; the stream
    /// index k maps to the middle of its cell; a fixed value to 0).
    pub fn coordinate(&self, x: f64) -> f64 {
        match *self {
            Transform::Normal {
                mean,
                std_dev,
                floor,
            } => {
                if std_dev == 0.0 {
                    return 0.0;
                }
                let below = normal_cdf((floor - mean) / std_dev);
                let z = (x - mean) / std_dev;
                let median = -normal_quantile(0.5 * (1.0 - below));
                if z >= median {
                    -normal_quantile(normal_cdf(-z) / (1.0 - below))
                } else {
                    normal_quantile((normal_cdf(z) - below) / (1.0 - below))
                }
            }
            Transform::Uniform(Interval { lo, hi }) => {
                if lo == hi {
                    0.0
                } else {
                    normal_quantile((x - lo) / (hi - lo))
                }
            }
            Transform::Stream => normal_quantile((x + 0.5) / STREAMS),
        }
    }
}

/// One coordinate of the input space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input {
    /// The input's name (the campaign's per-trial field, or `<sensor>_noise_scale`,
    /// `steering_rate_factor`, `sensor_stream`).
    pub name: &'static str,
    /// Its unit ("1" a ratio, "" an index).
    pub unit: &'static str,
    /// How u becomes it.
    pub transform: Transform,
}

/// Reads a point's coordinates in draw order.
struct Point<'a> {
    u: &'a [f64],
    next: usize,
}

impl Point<'_> {
    fn take(&mut self) -> Result<f64> {
        let u = self.u.get(self.next).copied().ok_or_else(|| {
            Error::invalid(D, "u", format!("has {} coordinates, too few", self.u.len()))
        })?;
        self.next += 1;
        Ok(u)
    }
}

impl Source for Point<'_> {
    fn gaussian(&mut self, _: &'static str, _: &'static str, g: Gaussian) -> Result<f64> {
        Ok(normal(g).apply(self.take()?))
    }

    fn uniform(&mut self, _: &'static str, _: &'static str, interval: Interval) -> Result<f64> {
        Ok(Transform::Uniform(interval).apply(self.take()?))
    }

    fn optional_uniform(
        &mut self,
        name: &'static str,
        unit: &'static str,
        interval: Option<Interval>,
        default: f64,
    ) -> Result<f64> {
        match interval {
            Some(i) => self.uniform(name, unit, i),
            None => Ok(default),
        }
    }
}

fn normal(g: Gaussian) -> Transform {
    Transform::Normal {
        mean: g.mean,
        std_dev: g.std_dev,
        floor: Table3::FLOOR * g.mean,
    }
}

/// Lists the inputs in draw order (a [`Source`] that records each call).
struct Recorder(Vec<Input>);

impl Source for Recorder {
    fn gaussian(&mut self, name: &'static str, unit: &'static str, g: Gaussian) -> Result<f64> {
        self.0.push(Input {
            name,
            unit,
            transform: normal(g),
        });
        Ok(g.mean)
    }

    fn uniform(
        &mut self,
        name: &'static str,
        unit: &'static str,
        interval: Interval,
    ) -> Result<f64> {
        self.0.push(Input {
            name,
            unit,
            transform: Transform::Uniform(interval),
        });
        Ok(interval.mid())
    }

    fn optional_uniform(
        &mut self,
        name: &'static str,
        unit: &'static str,
        interval: Option<Interval>,
        default: f64,
    ) -> Result<f64> {
        match interval {
            Some(i) => self.uniform(name, unit, i),
            None => Ok(default),
        }
    }
}

/// The input space of a campaign: its inputs, and the trial at any point.
#[derive(Debug, Clone, PartialEq)]
pub struct InputSpace {
    inputs: Vec<Input>,
    draws: Draws,
    table: Table3,
    nominal: PlantParameters,
    noise: SensorNoise,
    speed: f64,
}

impl InputSpace {
    /// The inputs of trials drawing `draws` and `table` around `nominal` with the campaign's
    /// `noise` and `speed` (the arguments of [`super::draws::draw_trial`]).
    pub fn new(
        draws: &Draws,
        table: &Table3,
        nominal: &PlantParameters,
        noise: &SensorNoise,
        speed: f64,
    ) -> Result<Self> {
        draws.validate()?;
        let mut recorder = Recorder(Vec::new());
        draw_from(draws, table, nominal, noise, speed, &mut recorder)?;
        let mut inputs = recorder.0;
        inputs.push(Input {
            name: "sensor_stream",
            unit: "",
            transform: Transform::Stream,
        });
        Ok(InputSpace {
            inputs,
            draws: *draws,
            table: *table,
            nominal: *nominal,
            noise: *noise,
            speed,
        })
    }

    /// The inputs, in coordinate order.
    pub fn inputs(&self) -> &[Input] {
        &self.inputs
    }

    /// The number of coordinates d.
    pub fn dimension(&self) -> usize {
        self.inputs.len()
    }

    /// The trial's draw at `u` and the index of its sensor-noise stream; `u` must have
    /// [`InputSpace::dimension`] finite coordinates (errors name `u`).
    pub fn draw(&self, u: &[f64]) -> Result<(TrialDraw, u64)> {
        if u.len() != self.dimension() {
            return Err(Error::invalid(
                D,
                "u",
                format!(
                    "must have {} coordinates (the campaign's inputs), got {}",
                    self.dimension(),
                    u.len()
                ),
            ));
        }
        check_coordinates(u)?;
        let mut point = Point { u, next: 0 };
        let draw = draw_from(
            &self.draws,
            &self.table,
            &self.nominal,
            &self.noise,
            self.speed,
            &mut point,
        )?;
        // The last coordinate selects the sensor stream (an integer below 2⁵³: exact).
        let stream = Transform::Stream.apply(point.take()?) as u64;
        Ok((draw, stream))
    }
}

/// The margin g of a run (see the module documentation): failure ⇔ g ≤ 0, consistent with
/// [`failed`] at `path_tolerance`; `horizon` is the run's timeout instant (the plan's end +
/// `timeout`), s.
pub fn margin(summary: &Summary, path_tolerance: f64, horizon: f64, timeout: f64) -> f64 {
    let path = (path_tolerance - summary.max_lateral_error) / path_tolerance;
    let friction = UTILIZATION_LIMIT - summary.max_utilization();
    let time = (horizon - summary.stop_time) / timeout;
    let g = path.min(friction).min(time);
    if failed(summary, path_tolerance) {
        g.min(0.0)
    } else {
        g.max(f64::MIN_POSITIVE)
    }
}

/// One run at a point of the input space.
#[derive(Debug, Clone, PartialEq)]
pub struct PointResult {
    /// The run, as a campaign reports a trial; its `trial` is the sensor-noise stream's index
    /// (the trial of the campaign's seed whose noise it has) and its `sample_key` 0.
    pub result: TrialResult,
    /// Its [`margin`].
    pub margin: f64,
}

impl MonteCarlo {
    /// The campaign's input space.
    pub fn inputs(&self) -> Result<InputSpace> {
        InputSpace::new(
            &self.draws,
            &self.table,
            &self.nominal,
            &self.noise,
            self.closed_loop().plan().speed,
        )
    }

    /// The run at `u` (see the module documentation), recording a trace when `trace` is true.
    /// Deterministic: the same `u` gives the same run on any thread.
    pub fn run_at(&self, space: &InputSpace, u: &[f64], trace: bool) -> Result<PointResult> {
        let (draw, stream) = space.draw(u)?;
        let sensors = Sensors::new(draw.noise, trial_rng(self.seed, stream, Stream::Sensors))?;
        let mut buffer = trace.then(|| self.closed_loop().trace_buffer());
        let (summary, horizon) = self.run_draw(&draw, sensors, buffer.as_mut())?;
        let settings = self.closed_loop().settings();
        Ok(PointResult {
            margin: margin(&summary, settings.path_tolerance, horizon, settings.timeout),
            result: TrialResult {
                trial: stream,
                plant: draw.plant,
                noise: draw.noise,
                speed: draw.speed,
                trigger: draw.trigger,
                sample_key: 0,
                failed: failed(&summary, settings.path_tolerance),
                summary,
                trace: buffer,
            },
        })
    }

    /// [`MonteCarlo::run_at`] for each of `points` (rows of [`InputSpace::dimension`]
    /// coordinates) in parallel on rayon's current pool, without traces; results in the
    /// order of `points`, each its own `Result` (a run the core could not complete does not
    /// stop the others).
    pub fn run_points(&self, space: &InputSpace, points: &[Vec<f64>]) -> Vec<Result<PointResult>> {
        points
            .par_iter()
            .map(|u| self.run_at(space, u, false))
            .collect()
    }
}

#[cfg(test)]
mod tests;
