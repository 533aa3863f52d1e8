//! How every property test of the workspace draws its cases (a dev-dependency only).
//!
//! `make test` runs every property with a fixed seed (`PROPTEST_RNG_SEED`) and the counts the
//! tests state, and sets `PROPTEST_DISABLE_FAILURE_PERSISTENCE`: the committed cases of
//! `proptest-regressions/` are still replayed first, but nothing is written (a fresh clone gives
//! the same verdict every time). `make test-thorough` sets `ESTOP_PROPTEST_SCALE` (and no seed)
//! to draw that many times more, from a random seed, saving what fails.

use std::any::Any;

use proptest::test_runner::{Config, FailurePersistence, FileFailurePersistence, PersistedSeed};

/// `n` cases, times `ESTOP_PROPTEST_SCALE` when it is set to a positive integer.
pub fn cases(n: u32) -> u32 {
    let scale = std::env::var("ESTOP_PROPTEST_SCALE")
        .ok()
        .and_then(|s| s.trim().parse::<u32>().ok())
        .filter(|&s| s > 0)
        .unwrap_or(1);
    n.saturating_mul(scale)
}

/// The configuration of a unit property drawing `n` cases (see the module documentation): its
/// saved cases in `proptest-regressions/` beside the crate's sources.
pub fn config(n: u32) -> Config {
    Config {
        cases: cases(n),
        failure_persistence: Some(persistence(FileFailurePersistence::SourceParallel(
            "proptest-regressions",
        ))),
        ..Config::default()
    }
}

/// Saved cases in `file`, written only when `PROPTEST_DISABLE_FAILURE_PERSISTENCE` is unset.
pub fn persistence(file: FileFailurePersistence) -> Box<dyn FailurePersistence> {
    if std::env::var_os("PROPTEST_DISABLE_FAILURE_PERSISTENCE").is_some() {
        Box::new(ReadOnly(file))
    } else {
        Box::new(file)
    }
}

/// Replays the saved cases of a file, saves none.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOnly(pub FileFailurePersistence);

impl FailurePersistence for ReadOnly {
    fn load_persisted_failures2(&self, source_file: Option<&'static str>) -> Vec<PersistedSeed> {
        self.0.load_persisted_failures2(source_file)
    }

    fn save_persisted_failure2(
        &mut self,
        _source_file: Option<&'static str>,
        _seed: PersistedSeed,
        _shrunken_value: &dyn std::fmt::Debug,
    ) {
    }

    fn box_clone(&self) -> Box<dyn FailurePersistence> {
        Box::new(self.clone())
    }

    fn eq(&self, other: &dyn FailurePersistence) -> bool {
        other.as_any().downcast_ref::<Self>() == Some(self)
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}
