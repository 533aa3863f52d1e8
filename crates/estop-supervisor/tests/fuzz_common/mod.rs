//! Shared pieces of the fuzz targets (`tests/fuzz_*.rs`): the case count and frame generators.
//!
//! The targets are proptest properties. `ESTOP_FUZZ_CASES` sets the number of generated inputs
//! (executions) of each target; unset, each runs a short smoke for `cargo test` / `make test`.
//! `make fuzz` runs each for 10^6.

#![allow(dead_code)]

use estop_supervisor::codec::{REGISTRY, Values};
use estop_supervisor::frame::{CanFrame, CanId};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};

/// Executions of a target: `ESTOP_FUZZ_CASES`, else `smoke`.
pub fn cases(smoke: u32) -> u32 {
    std::env::var("ESTOP_FUZZ_CASES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(smoke)
}

/// The proptest configuration of a target: `cases` executions, failures saved next to the test
/// (to be copied into a named regression test; see [`persistence`]), bounded shrinking.
pub fn config(smoke: u32) -> Config {
    Config {
        cases: cases(smoke),
        failure_persistence: persistence(),
        max_shrink_iters: 4096,
        // The generators filter little; at 10^6 executions the default 65 536 would still trip.
        max_local_rejects: u32::MAX,
        max_global_rejects: u32::MAX,
        ..Config::default()
    }
}

/// Where failures are saved: `tests/<target>.regressions`, replayed first; written only when
/// `PROPTEST_DISABLE_FAILURE_PERSISTENCE` is unset (`make test` sets it).
pub fn persistence() -> Option<Box<dyn proptest::test_runner::FailurePersistence>> {
    Some(estop_test_support::persistence(
        FileFailurePersistence::WithSource("regressions"),
    ))
}

/// A CAN identifier: mostly one the gateway knows (so that payloads reach the decoders), else
/// any standard or extended one.
pub fn can_id() -> impl Strategy<Value = CanId> {
    let known: Vec<u16> = REGISTRY.iter().map(|c| c.id).collect();
    prop_oneof![
        6 => proptest::sample::select(known).prop_filter_map("standard", CanId::standard),
        2 => (0u16..=0x7FF).prop_filter_map("standard", CanId::standard),
        1 => (0u32..=0x1FFF_FFFF).prop_filter_map("extended", CanId::extended),
    ]
}

/// Any classic CAN frame: a data frame of 0-8 random bytes or a remote frame.
pub fn raw_frame() -> impl Strategy<Value = CanFrame> {
    prop_oneof![
        9 => (can_id(), proptest::collection::vec(any::<u8>(), 0..=8))
            .prop_filter_map("data", |(id, data)| CanFrame::new(id, &data).ok()),
        1 => (can_id(), 0u8..=8).prop_filter_map("remote", |(id, dlc)| CanFrame::remote(id, dlc).ok()),
    ]
}

/// A signal value: a bound, zero, a value inside the range, or garbage (NaN, ±inf, outside).
fn signal_value(min: f64, max: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => Just(min),
        2 => Just(max),
        3 => Just(0.0_f64.clamp(min, max)),
        8 => (0.0f64..=1.0).prop_map(move |u| min + u * (max - min)),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => -1e9f64..1e9,
    ]
}

/// A well-formed message of the registry (random signal values, most of them inside their
/// DBC ranges) encoded to a frame, when the codec accepts the values; else a raw frame.
pub fn message_frame() -> impl Strategy<Value = CanFrame> {
    (0..REGISTRY.len())
        .prop_flat_map(|i| {
            let codec = REGISTRY.get(i).copied();
            let signals = codec.map_or(&[][..], |c| c.signals);
            let values: Vec<_> = signals.iter().map(|s| signal_value(s.min, s.max)).collect();
            (Just(i), values, raw_frame())
        })
        .prop_map(|(i, values, fallback)| {
            let Some(codec) = REGISTRY.get(i) else {
                return fallback;
            };
            let mut v: Values = [f64::NAN; estop_supervisor::codec::MAX_SIGNALS];
            for (slot, x) in v.iter_mut().zip(values) {
                *slot = x;
            }
            (codec.encode)(&v).unwrap_or(fallback)
        })
}

/// A frame for the supervisor: mostly well-formed messages, some garbage.
pub fn any_frame() -> impl Strategy<Value = CanFrame> {
    prop_oneof![3 => message_frame(), 1 => raw_frame()]
}
