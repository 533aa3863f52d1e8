//! The Monte Carlo robustness study of section 4.3: N closed-loop runs of one e-stop, each on a
//! plant drawn from Table 3 while the controller keeps the nominal values.
//!
//! Trial i draws its plant from [`trial_rng`]`(seed, i, Parameters)` ([`Table3::sample`]: a, b,
//! m, I_z, C_αf, C_αr Gaussian, brake efficiency 0.85) and its sensor noise from
//! `trial_rng(seed, i, Sensors)`. A trial's result therefore depends only on (seed, i) and the
//! scenario: never on the number of threads, the order trials run in, or which other trials are
//! in the same call. Running trials 0..500 and 500..1000 in two calls (or on two machines) and
//! concatenating gives exactly the result of one call over 0..1000.
//!
//! [`MonteCarlo::run`] spreads trials over rayon's current thread pool (the global one, or a
//! pool the caller installs) and returns them in the order asked for.

use rayon::prelude::*;

use super::closed_loop::{ClosedLoop, Summary, Trace};
use super::parameters::{PlantParameters, Stream, Table3, trial_rng};
use super::sensors::{SensorNoise, Sensors};
use crate::error::Result;

/// The campaign: one e-stop, the nominal plant around which trials are drawn, the draws, the
/// sensor noise and the seed.
#[derive(Debug, Clone)]
pub struct MonteCarlo {
    /// The e-stop (plan, nominal controller, loop settings).
    pub closed_loop: ClosedLoop,
    /// The plant each trial perturbs (its tyre model, μ, actuators, integration are kept).
    pub nominal: PlantParameters,
    /// The distributions (Table 3 by default).
    pub table: Table3,
    /// Sensor noise of every trial.
    pub noise: SensorNoise,
    /// Campaign seed.
    pub seed: u64,
}

/// One trial's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialResult {
    /// The trial's index in the campaign.
    pub trial: u64,
    /// The plant it ran on.
    pub plant: PlantParameters,
    /// Its summary.
    pub summary: Summary,
    /// Its trace, when traces were asked for.
    pub trace: Option<Trace>,
}

impl MonteCarlo {
    /// A campaign of `closed_loop` around `nominal` with Table 3's spreads about `nominal`'s
    /// vehicle (brake efficiency 0.85) and `noise`.
    pub fn new(
        closed_loop: ClosedLoop,
        nominal: PlantParameters,
        noise: SensorNoise,
        seed: u64,
    ) -> Result<Self> {
        nominal.validate()?;
        noise.validate()?;
        let table = Table3::around(&nominal.vehicle);
        table.validate()?;
        Ok(MonteCarlo {
            closed_loop,
            nominal,
            table,
            noise,
            seed,
        })
    }

    /// Trial `trial`'s plant parameters.
    pub fn plant(&self, trial: u64) -> Result<PlantParameters> {
        let mut rng = trial_rng(self.seed, trial, Stream::Parameters);
        self.table.sample(&self.nominal, &mut rng)
    }

    /// Runs trial `trial`, recording a trace when `trace` is true (decimated by the loop
    /// settings' `record_every`).
    pub fn trial(&self, trial: u64, trace: bool) -> Result<TrialResult> {
        let plant = self.plant(trial)?;
        let mut sensors = Sensors::new(self.noise, trial_rng(self.seed, trial, Stream::Sensors))?;
        let mut buffer = trace.then(|| self.closed_loop.trace_buffer());
        let summary = self
            .closed_loop
            .run(&plant, &mut sensors, buffer.as_mut())?;
        Ok(TrialResult {
            trial,
            plant,
            summary,
            trace: buffer,
        })
    }

    /// Runs `trials` (any indices, any order) in parallel on rayon's current pool; results come
    /// back in the order of `trials`.
    pub fn run(&self, trials: &[u64], traces: bool) -> Result<Vec<TrialResult>> {
        trials.par_iter().map(|&i| self.trial(i, traces)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::{Profile, StopOptions};
    use crate::sim::closed_loop::LoopSettings;
    use crate::sim::closed_loop::tests::lane_change;

    fn campaign(seed: u64) -> MonteCarlo {
        let options = StopOptions {
            profile: Profile::FrictionAware,
            ..StopOptions::default()
        };
        let closed_loop = ClosedLoop::new(
            &lane_change(),
            15.0,
            &options,
            LoopSettings {
                record_every: 50,
                ..LoopSettings::default()
            },
        )
        .unwrap();
        MonteCarlo::new(
            closed_loop,
            PlantParameters::default(),
            SensorNoise::PAPER,
            seed,
        )
        .unwrap()
    }

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    }

    #[test]
    fn results_do_not_depend_on_threads_order_or_chunks() {
        let mc = campaign(7);
        let trials: Vec<u64> = (0..12).collect();
        let one = pool(1).install(|| mc.run(&trials, true)).unwrap();
        let two = pool(2).install(|| mc.run(&trials, true)).unwrap();
        assert_eq!(one, two);
        // Chunks and reversed order give the same trials.
        let mut chunks = pool(2).install(|| mc.run(&trials[..5], true)).unwrap();
        chunks.extend(pool(1).install(|| mc.run(&trials[5..], true)).unwrap());
        assert_eq!(one, chunks);
        let reversed: Vec<u64> = trials.iter().rev().copied().collect();
        let mut back = mc.run(&reversed, true).unwrap();
        back.reverse();
        assert_eq!(one, back);
        // Each trial's plant is Table 3's draw for its index.
        for r in &one {
            assert_eq!(r.plant, mc.plant(r.trial).unwrap());
            assert_eq!(r.plant.vehicle.brake_efficiency, 0.85);
        }
        // Another seed gives other plants.
        let other = campaign(8).run(&trials[..1], false).unwrap();
        assert_ne!(other[0].plant, one[0].plant);
    }

    #[test]
    fn traces_are_decimated_and_summaries_match_them() {
        let mc = campaign(3);
        let r = mc.trial(4, true).unwrap();
        let trace = r.trace.unwrap();
        let s = r.summary;
        // Every 50th step plus the final state.
        assert_eq!(trace.samples.len(), s.steps.div_ceil(50) + 1);
        let traced_max = trace
            .samples
            .iter()
            .map(|x| x.lateral_error.abs())
            .fold(0.0, f64::max);
        assert!(traced_max <= s.max_lateral_error);
        let last = trace.samples.last().unwrap();
        assert!(last.state.stopped);
        assert_eq!(last.state.position, s.stop_position);
        // Without a trace, the same summary.
        assert_eq!(mc.trial(4, false).unwrap().summary, s);
    }
}
