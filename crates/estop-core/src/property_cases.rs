//! How many cases each property test draws (tests only).
//!
//! `make test` runs every property with a fixed seed (`PROPTEST_RNG_SEED`) and the counts the
//! tests state; `make test-thorough` sets `ESTOP_PROPTEST_SCALE` (and no seed) to draw that
//! many times more, from a random seed.

/// `n` cases, times `ESTOP_PROPTEST_SCALE` when it is set to a positive integer.
pub(crate) fn cases(n: u32) -> u32 {
    let scale = std::env::var("ESTOP_PROPTEST_SCALE")
        .ok()
        .and_then(|s| s.trim().parse::<u32>().ok())
        .filter(|&s| s > 0)
        .unwrap_or(1);
    n.saturating_mul(scale)
}
