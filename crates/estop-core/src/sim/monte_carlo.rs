//! The Monte Carlo robustness study of section 4.3: N closed-loop runs of one e-stop, each on a
//! plant drawn from Table 3 (or the realistic plant of [`super::draws`]) while the controller
//! keeps the nominal values.
//!
//! Trial i draws its plant (and, for the realistic plant, its sensor noise levels, entry speed
//! and trigger point) from [`trial_rng`]`(seed, i, Parameters)` ([`draw_trial`]) and its
//! sensor noise from `trial_rng(seed, i, Sensors)`. A trial's result therefore depends only on
//! (seed, i) and the scenario: never on the number of threads, the order trials run in, or
//! which other trials are in the same call. Running trials 0..500 and 500..1000 in two calls
//! (or on two machines) and concatenating gives exactly the result of one call over 0..1000.
//!
//! # Bounded memory
//!
//! A campaign keeps every trial's scalar summary but only a few traces
//! ([`MonteCarlo::run_selected`] with a [`Selection`]): the `worst` trials by peak |e₁| (ties by
//! trial index) and a uniform `sample` of the trials, the ones with the smallest
//! [`MonteCarlo::sample_key`] (a draw of the trial's own [`Stream::Selection`] stream). Both
//! rules are total orders over the trials, so the kept set of a campaign is the same whatever
//! the threads or the chunks it ran in, and two chunks' kept sets merge into the whole
//! campaign's by the same rule. Each worker keeps at most `worst + sample` traces at a time and
//! records into one reused buffer, so memory does not grow with the number of trials beyond
//! their summaries.
//!
//! [`MonteCarlo::run`] spreads trials over rayon's current thread pool (the global one, or a
//! pool the caller installs) and returns them in the order asked for.

use std::cmp::Ordering;
use std::sync::Arc;

use rand::Rng;
use rayon::prelude::*;

use super::closed_loop::{ClosedLoop, StopLoop, Summary, Trace};
use super::draws::{Draws, TrialDraw, draw_trial};
use super::parameters::{PlantParameters, Stream, Table3, trial_rng};
use super::sensors::{SensorNoise, Sensors};
use crate::error::{Domain, Error, Result};

/// Most traces a [`Selection`] keeps of each kind.
pub const MAX_KEPT_TRACES: usize = 100_000;

/// Trials of a campaign unless asked otherwise (section 4.3's 1000).
pub const DEFAULT_TRIALS: u64 = 1000;

/// Most trials of one campaign (or one call).
pub const MAX_TRIALS: u64 = 10_000_000;

/// A campaign's traces record every n-th control step (25 Hz at 500 Hz).
pub const DEFAULT_RECORD_EVERY: usize = 20;

/// The worst trials whose traces a campaign keeps, unless asked otherwise.
pub const DEFAULT_WORST: usize = 10;

/// Trials in a campaign's uniform sample of traces, unless asked otherwise: enough to draw the
/// spread of the runs, few enough that the kept traces stay about 150 MB even when the failed
/// trials' traces run to the timeout (500 traces put a realistic campaign near 600 MB).
pub const DEFAULT_SAMPLE_TRACES: usize = 200;

/// The peak utilisation (eq. 20) at and above which a stop fails, strictly inside the friction
/// circle: a tyre at its circle fails (the linear tyre exceeds 1, the Fiala tyre saturates at
/// 1), and so does one within 1 % of it, where nothing is left for the road being slipperier
/// than planned. The CLI's and the report's verdicts use the same value.
pub const UTILIZATION_LIMIT: f64 = 0.99;

/// Whether a run failed: it left the path (peak |e₁| above `path_tolerance`), an axle reached
/// its friction circle (at or above [`UTILIZATION_LIMIT`]) or it was still moving at the timeout.
pub fn failed(summary: &Summary, path_tolerance: f64) -> bool {
    summary.max_lateral_error > path_tolerance
        || summary.max_utilization() >= UTILIZATION_LIMIT
        || summary.timed_out
}

/// The campaign: one e-stop, the nominal plant around which trials are drawn, the draws, the
/// sensor noise and the seed.
#[derive(Debug, Clone)]
pub struct MonteCarlo {
    /// What runs a trial: the core loop (a [`ClosedLoop`]: its plan at the campaign's speed
    /// from the path's start; trials that draw another speed or trigger point plan their own)
    /// or another [`StopLoop`] such as the gateway loop.
    pub stop_loop: Arc<dyn StopLoop>,
    /// The plant each trial perturbs (its tyre model, μ, actuators, integration are kept by
    /// the paper's draws).
    pub nominal: PlantParameters,
    /// The vehicle distributions (Table 3 by default).
    pub table: Table3,
    /// What else the trials draw.
    pub draws: Draws,
    /// Sensor noise of every trial (the realistic plant scales it per trial).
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
    /// Its sensors' noise.
    pub noise: SensorNoise,
    /// Its speed at the trigger, m/s.
    pub speed: f64,
    /// Its trigger point, m along the path.
    pub trigger: f64,
    /// Its [`MonteCarlo::sample_key`].
    pub sample_key: u64,
    /// Whether it [`failed`] (with the loop's path tolerance).
    pub failed: bool,
    /// Its summary.
    pub summary: Summary,
    /// Its trace, when traces were asked for (or it was selected).
    pub trace: Option<Trace>,
}

/// Which trials keep their trace (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Selection {
    /// The trials with the largest peak |e₁|.
    pub worst: usize,
    /// A uniform sample of this many trials (the smallest sample keys).
    pub sample: usize,
    /// Every trial (the two counts are then irrelevant).
    pub all: bool,
}

impl Selection {
    /// No traces.
    pub const NONE: Self = Selection {
        worst: 0,
        sample: 0,
        all: false,
    };

    /// Every trace.
    pub const ALL: Self = Selection {
        worst: 0,
        sample: 0,
        all: true,
    };

    /// Checks both counts (≤ [`MAX_KEPT_TRACES`]); errors name `worst` and `sample_traces`.
    pub fn validate(&self) -> Result<()> {
        for (name, n) in [("worst", self.worst), ("sample_traces", self.sample)] {
            if n > MAX_KEPT_TRACES {
                return Err(Error::invalid(
                    Domain::Simulation,
                    name,
                    format!("must be at most {MAX_KEPT_TRACES}, got {n}"),
                ));
            }
        }
        Ok(())
    }

    fn any(&self) -> bool {
        self.all || self.worst > 0 || self.sample > 0
    }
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
        Self::with_loop(Arc::new(closed_loop), nominal, noise, seed)
    }

    /// A campaign whose trials `stop_loop` runs (see [`MonteCarlo::new`]).
    pub fn with_loop(
        stop_loop: Arc<dyn StopLoop>,
        nominal: PlantParameters,
        noise: SensorNoise,
        seed: u64,
    ) -> Result<Self> {
        nominal.validate()?;
        noise.validate()?;
        let table = Table3::around(&nominal.vehicle);
        table.validate()?;
        Ok(MonteCarlo {
            stop_loop,
            nominal,
            table,
            draws: Draws::Table3,
            noise,
            seed,
        })
    }

    /// The nominal e-stop (its plan, controller and loop settings).
    pub fn closed_loop(&self) -> &ClosedLoop {
        self.stop_loop.nominal()
    }

    /// The same campaign with the trials drawing `draws`.
    pub fn with_draws(self, draws: Draws) -> Result<Self> {
        draws.validate()?;
        Ok(MonteCarlo { draws, ..self })
    }

    /// Trial `trial`'s draw: plant, sensor noise, entry speed and trigger point.
    pub fn draw(&self, trial: u64) -> Result<TrialDraw> {
        let mut rng = trial_rng(self.seed, trial, Stream::Parameters);
        draw_trial(
            &self.draws,
            &self.table,
            &self.nominal,
            &self.noise,
            self.closed_loop().plan().speed,
            &mut rng,
        )
    }

    /// Trial `trial`'s plant parameters.
    pub fn plant(&self, trial: u64) -> Result<PlantParameters> {
        Ok(self.draw(trial)?.plant)
    }

    /// The key that decides whether trial `trial` is in the uniform sample of traces (the
    /// trials with the smallest keys are): the first word of its [`Stream::Selection`].
    pub fn sample_key(&self, trial: u64) -> u64 {
        trial_rng(self.seed, trial, Stream::Selection).next_u64()
    }

    /// Runs trial `trial`, recording a trace when `trace` is true (decimated by the loop
    /// settings' `record_every`).
    pub fn trial(&self, trial: u64, trace: bool) -> Result<TrialResult> {
        let mut buffer = trace.then(|| self.closed_loop().trace_buffer());
        let mut result = self.trial_into(trial, buffer.as_mut())?;
        result.trace = buffer;
        Ok(result)
    }

    /// Runs trial `trial` recording into `trace` when given; the result has no trace.
    fn trial_into(&self, trial: u64, trace: Option<&mut Trace>) -> Result<TrialResult> {
        let draw = self.draw(trial)?;
        let mut sensors = Sensors::new(draw.noise, trial_rng(self.seed, trial, Stream::Sensors))?;
        let summary = self.stop_loop.run_trial(&draw, &mut sensors, trace)?;
        Ok(TrialResult {
            trial,
            plant: draw.plant,
            noise: draw.noise,
            speed: draw.speed,
            trigger: draw.trigger,
            sample_key: self.sample_key(trial),
            failed: failed(&summary, self.closed_loop().settings().path_tolerance),
            summary,
            trace: None,
        })
    }

    /// Runs one drawn trial with `sensors`: the campaign's e-stop, planned again when the draw
    /// has another speed or trigger point. Returns its summary and its timeout instant (the
    /// plan's end + the timeout, rounded up to a control step), s.
    pub(crate) fn run_draw(
        &self,
        draw: &TrialDraw,
        mut sensors: Sensors,
        trace: Option<&mut Trace>,
    ) -> Result<(Summary, f64)> {
        let summary = self.stop_loop.run_trial(draw, &mut sensors, trace)?;
        let nominal = self.closed_loop();
        let steps = if draw.speed == nominal.plan().speed && draw.trigger == 0.0 {
            nominal.max_steps()
        } else {
            nominal.replanned(draw.speed, draw.trigger)?.max_steps()
        };
        Ok((summary, steps as f64 * nominal.settings().period()))
    }

    /// Runs `trials` (any indices, any order) in parallel on rayon's current pool; results come
    /// back in the order of `trials`, each with its trace when `traces` is true.
    pub fn run(&self, trials: &[u64], traces: bool) -> Result<Vec<TrialResult>> {
        trials.par_iter().map(|&i| self.trial(i, traces)).collect()
    }

    /// Runs `trials` like [`MonteCarlo::run`], keeping the traces of the trials `selection`
    /// picks among them only (see the module documentation).
    pub fn run_selected(&self, trials: &[u64], selection: Selection) -> Result<Vec<TrialResult>> {
        selection.validate()?;
        if selection.all {
            return self.run(trials, true);
        }
        if !selection.any() {
            return self.run(trials, false);
        }
        let kept = trials
            .par_iter()
            .enumerate()
            .try_fold(
                || Kept::new(selection),
                |mut kept, (position, &trial)| -> Result<Kept> {
                    let mut scratch = kept.scratch.take().unwrap_or_default();
                    let result = self.trial_into(trial, Some(&mut scratch))?;
                    kept.offer(position, result, &scratch);
                    kept.scratch = Some(scratch);
                    Ok(kept)
                },
            )
            .try_reduce(|| Kept::new(selection), |a, b| Ok(a.merge(b)))?;
        Ok(kept.into_results())
    }
}

/// A trace kept by a [`Selection`], with what orders it.
#[derive(Debug)]
struct Candidate {
    /// Peak |e₁|, m (orders the worst list).
    lateral_error: f64,
    /// Sample key (orders the sample list).
    key: u64,
    trial: u64,
    position: usize,
    trace: Trace,
}

/// Worse first: larger peak |e₁|, then smaller trial index and position.
fn worse_first(a: &Candidate, b: &Candidate) -> Ordering {
    b.lateral_error
        .total_cmp(&a.lateral_error)
        .then(a.trial.cmp(&b.trial))
        .then(a.position.cmp(&b.position))
}

/// Sample order: smaller key, then smaller trial index and position.
fn sample_first(a: &Candidate, b: &Candidate) -> Ordering {
    a.key
        .cmp(&b.key)
        .then(a.trial.cmp(&b.trial))
        .then(a.position.cmp(&b.position))
}

/// A list of at most `limit` candidates, sorted by `order`.
fn insert(
    list: &mut Vec<Candidate>,
    limit: usize,
    order: fn(&Candidate, &Candidate) -> Ordering,
    candidate: Candidate,
) {
    let at = list.partition_point(|c| order(c, &candidate) == Ordering::Less);
    if at < limit {
        list.insert(at, candidate);
        list.truncate(limit);
    }
}

/// Whether `candidate` would enter a full list of `limit` sorted by `order`.
fn enters(
    list: &[Candidate],
    limit: usize,
    order: fn(&Candidate, &Candidate) -> Ordering,
    candidate: &Candidate,
) -> bool {
    limit > 0
        && (list.len() < limit
            || list
                .last()
                .is_some_and(|c| order(candidate, c) == Ordering::Less))
}

/// One worker's results and kept traces.
#[derive(Debug)]
struct Kept {
    selection: Selection,
    results: Vec<(usize, TrialResult)>,
    worst: Vec<Candidate>,
    sample: Vec<Candidate>,
    scratch: Option<Trace>,
}

impl Kept {
    fn new(selection: Selection) -> Self {
        Kept {
            selection,
            results: Vec::new(),
            worst: Vec::new(),
            sample: Vec::new(),
            scratch: None,
        }
    }

    fn offer(&mut self, position: usize, result: TrialResult, trace: &Trace) {
        let probe = Candidate {
            lateral_error: result.summary.max_lateral_error,
            key: result.sample_key,
            trial: result.trial,
            position,
            trace: Trace::default(),
        };
        let s = self.selection;
        if enters(&self.worst, s.worst, worse_first, &probe) {
            let c = Candidate {
                trace: trace.clone(),
                ..probe
            };
            insert(&mut self.worst, s.worst, worse_first, c);
        }
        let probe = Candidate {
            trace: Trace::default(),
            ..probe
        };
        if enters(&self.sample, s.sample, sample_first, &probe) {
            let c = Candidate {
                trace: trace.clone(),
                ..probe
            };
            insert(&mut self.sample, s.sample, sample_first, c);
        }
        self.results.push((position, result));
    }

    fn merge(mut self, other: Kept) -> Kept {
        self.results.extend(other.results);
        let s = self.selection;
        for c in other.worst {
            insert(&mut self.worst, s.worst, worse_first, c);
        }
        for c in other.sample {
            insert(&mut self.sample, s.sample, sample_first, c);
        }
        self
    }

    fn into_results(self) -> Vec<TrialResult> {
        let mut results = self.results;
        results.sort_unstable_by_key(|(position, _)| *position);
        let mut out: Vec<TrialResult> = results.into_iter().map(|(_, r)| r).collect();
        for c in self.worst.into_iter().chain(self.sample) {
            if let Some(r) = out.get_mut(c.position)
                && r.trace.is_none()
            {
                r.trace = Some(c.trace);
            }
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::planning::{Profile, StopOptions};
    use crate::sim::closed_loop::LoopSettings;
    use crate::sim::closed_loop::tests::lane_change;
    use crate::sim::draws::{Interval, Realistic};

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

    /// One trial's result (a short realistic stop), for tests of what reads results.
    pub(crate) fn result() -> TrialResult {
        campaign(1)
            .with_draws(Draws::Realistic(Realistic::default()))
            .unwrap()
            .trial(0, false)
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
    fn kept_traces_do_not_depend_on_threads_or_chunks() {
        let mc = campaign(11)
            .with_draws(Draws::Realistic(Realistic::default()))
            .unwrap();
        let trials: Vec<u64> = (0..16).collect();
        let selection = Selection {
            worst: 3,
            sample: 4,
            all: false,
        };
        let one = pool(1)
            .install(|| mc.run_selected(&trials, selection))
            .unwrap();
        let two = pool(2)
            .install(|| mc.run_selected(&trials, selection))
            .unwrap();
        assert_eq!(one, two);
        // The kept traces are the worst 3 by peak |e1| and the 4 smallest sample keys, each
        // its trial's own trace.
        let mut by_error: Vec<&TrialResult> = one.iter().collect();
        by_error.sort_by(|a, b| {
            b.summary
                .max_lateral_error
                .total_cmp(&a.summary.max_lateral_error)
        });
        let mut by_key: Vec<u64> = trials.clone();
        by_key.sort_by_key(|&i| mc.sample_key(i));
        let mut expected: Vec<u64> = by_error.iter().take(3).map(|r| r.trial).collect();
        expected.extend(by_key.iter().take(4));
        expected.sort_unstable();
        expected.dedup();
        let traced: Vec<u64> = one
            .iter()
            .filter(|r| r.trace.is_some())
            .map(|r| r.trial)
            .collect();
        assert_eq!(traced, expected);
        for r in one.iter().filter(|r| r.trace.is_some()) {
            assert_eq!(r, &mc.trial(r.trial, true).unwrap());
        }
        // Without traces, the same summaries.
        let plain = mc.run(&trials, false).unwrap();
        for (a, b) in plain.iter().zip(&one) {
            assert_eq!(
                (a.trial, &a.summary, &a.plant),
                (b.trial, &b.summary, &b.plant)
            );
        }
        // Chunks keep a superset of what the whole campaign keeps from them.
        let first = mc.run_selected(&trials[..7], selection).unwrap();
        let kept_first: Vec<u64> = first
            .iter()
            .filter(|r| r.trace.is_some())
            .map(|r| r.trial)
            .collect();
        for t in expected.iter().filter(|&&t| t < 7) {
            assert!(kept_first.contains(t), "{t} in {kept_first:?}");
        }
        assert!(
            Selection {
                worst: MAX_KEPT_TRACES + 1,
                ..selection
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn a_drawn_speed_and_trigger_point_plan_their_own_stop() {
        let moving = Realistic {
            speed: Some(Interval::new(10.0, 14.0)),
            trigger: Some(Interval::new(0.0, 8.0)),
            ..Realistic::default()
        };
        let mc = campaign(2).with_draws(Draws::Realistic(moving)).unwrap();
        let r = mc.trial(5, false).unwrap();
        assert!(r.speed != 15.0 && r.trigger > 0.0);
        // The same run as an e-stop planned at that speed from that point.
        let options = StopOptions {
            profile: Profile::FrictionAware,
            ..StopOptions::default()
        };
        let path = crate::sim::draws::path_from(&lane_change(), r.trigger).unwrap();
        let cl = ClosedLoop::new(
            &path,
            r.speed,
            &options,
            LoopSettings {
                record_every: 50,
                ..LoopSettings::default()
            },
        )
        .unwrap();
        let mut sensors = Sensors::new(r.noise, trial_rng(2, 5, Stream::Sensors)).unwrap();
        let s = cl.run(&r.plant, &mut sensors, None).unwrap();
        assert_eq!(s, r.summary);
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
