//! Fuzz target: the frame decoders of every message of the DBC and the encoders (the
//! socketcand text protocol is fuzzed beside it, in the gateway's `tests/fuzz_socketcand.rs`).
//!
//! Properties, for any input: nothing panics; a decoded message has every signal inside its
//! DBC range (or NaN for the declared invalid value); what decodes re-encodes, and decodes again
//! to the same values; an encoded frame decodes. `ESTOP_FUZZ_CASES` sets the executions.

mod fuzz_common;

use estop_supervisor::codec::{CodecError, MAX_SIGNALS, REGISTRY, Values};
use estop_supervisor::frame::{CanFrame, CanId};
use proptest::prelude::*;

/// A frame aimed at registry entry `i`: its ID and length mostly, random bytes.
fn frame_for(i: usize) -> impl Strategy<Value = CanFrame> {
    let (id, dlc) = REGISTRY.get(i).map_or((0, 0), |c| (c.id, c.dlc));
    prop_oneof![
        8 => proptest::collection::vec(any::<u8>(), usize::from(dlc)),
        2 => proptest::collection::vec(any::<u8>(), 0..=8),
    ]
    .prop_flat_map(move |data| {
        prop_oneof![
            9 => Just(CanId::standard(id)),
            1 => fuzz_common::can_id().prop_map(Some),
        ]
        .prop_map(move |cid| cid.and_then(|cid| CanFrame::new(cid, &data).ok()))
    })
    .prop_filter_map("a frame", |f| f)
}

/// A registry index and a frame for it: random bytes, or a valid message with random bits
/// flipped (so that most signals decode and the range checks are exercised).
fn indexed_frame() -> impl Strategy<Value = (usize, CanFrame)> {
    let mutated =
        (fuzz_common::message_frame(), any::<u64>(), 0u32..4).prop_map(|(f, bits, flips)| {
            // A registry message's index (a raw fallback frame goes to entry 0, which refuses it).
            let i = REGISTRY
                .iter()
                .position(|c| Some(c.id) == f.standard_data_id())
                .unwrap_or(0);
            let mut word = u64::from_le_bytes(f.payload());
            for k in 0..flips {
                word ^= 1 << (bits.rotate_left(16 * k) % (8 * u64::from(f.dlc()).max(1)));
            }
            let bytes = word.to_le_bytes();
            let flipped = bytes
                .get(..usize::from(f.dlc()))
                .and_then(|data| CanFrame::new(f.id(), data).ok());
            (i, flipped.unwrap_or(f))
        });
    prop_oneof![
        1 => (0..REGISTRY.len()).prop_flat_map(|i| (Just(i), frame_for(i))),
        1 => mutated,
    ]
}

fn same(a: &Values, b: &Values) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x.is_nan() && y.is_nan()) || x == y)
}

fn check_decode(i: usize, frame: &CanFrame) -> Result<(), TestCaseError> {
    let Some(codec) = REGISTRY.get(i) else {
        return Ok(());
    };
    let Ok(values) = (codec.decode)(frame) else {
        return Ok(());
    };
    prop_assert_eq!(frame.standard_data_id(), Some(codec.id));
    for (s, v) in codec.signals.iter().zip(&values) {
        let tol = s.scale.abs();
        prop_assert!(
            v.is_nan() && s.invalid.is_some() || (s.min - tol..=s.max + tol).contains(v),
            "{}.{} decoded to {} outside [{}, {}]",
            codec.name,
            s.name,
            v,
            s.min,
            s.max
        );
    }
    let again = (codec.encode)(&values).map_err(|e| {
        TestCaseError::fail(format!(
            "{}: decoded but does not re-encode: {e}",
            codec.name
        ))
    })?;
    let values2 = (codec.decode)(&again).map_err(|e| {
        TestCaseError::fail(format!(
            "{}: re-encoded frame does not decode: {e}",
            codec.name
        ))
    })?;
    prop_assert!(
        same(&values, &values2),
        "{}: {:?} != {:?}",
        codec.name,
        values,
        values2
    );
    Ok(())
}

proptest! {
    #![proptest_config(fuzz_common::config(20_000))]

    /// Random frames at every message's decoder.
    #[test]
    fn fuzz_decode_every_message((i, frame) in indexed_frame()) {
        check_decode(i, &frame)?;
        // Every other decoder rejects a frame that is not its message, with a typed error.
        for (j, c) in REGISTRY.iter().enumerate() {
            if j != i && frame.standard_data_id() != Some(c.id) {
                let wrong_id = matches!((c.decode)(&frame), Err(CodecError::WrongId { .. }));
                prop_assert!(wrong_id, "{} accepted a frame of ID {:?}", c.name, frame.id());
            }
        }
    }

    /// Random signal values (NaN, ±inf, out of range included) at every encoder: an error, or
    /// a frame that decodes.
    #[test]
    fn fuzz_encode_every_message(
        i in 0..REGISTRY.len(),
        raw in proptest::collection::vec(
            prop_oneof![
                4 => -1e6f64..1e6,
                4 => 0.0f64..300.0,
                1 => Just(f64::NAN),
                1 => Just(f64::INFINITY),
                1 => Just(f64::NEG_INFINITY),
                1 => any::<f64>(),
            ],
            MAX_SIGNALS,
        ),
    ) {
        let Some(codec) = REGISTRY.get(i) else { return Ok(()); };
        let mut values: Values = [0.0; MAX_SIGNALS];
        for (slot, x) in values.iter_mut().zip(raw) {
            *slot = x;
        }
        if let Ok(frame) = (codec.encode)(&values) {
            prop_assert_eq!(frame.dlc(), codec.dlc);
            let decoded = (codec.decode)(&frame);
            prop_assert!(decoded.is_ok(), "{}: encoded frame does not decode: {:?}", codec.name, decoded);
            check_decode(i, &frame)?;
        }
    }
}

/// The decoder target is not vacuous: its inputs decode for every message (and fail for
/// many), so the range checks and the re-encoding are exercised.
#[test]
fn the_decoder_inputs_reach_every_message() {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = indexed_frame();
    let mut decoded = vec![0u32; REGISTRY.len()];
    let mut rejected = 0u32;
    for _ in 0..20_000 {
        let (i, frame) = strategy.new_tree(&mut runner).unwrap().current();
        match (REGISTRY[i].decode)(&frame) {
            Ok(_) => decoded[i] += 1,
            Err(_) => rejected += 1,
        }
    }
    for (c, n) in REGISTRY.iter().zip(&decoded) {
        assert!(
            *n >= 20,
            "{}: only {n} of the generated frames decode",
            c.name
        );
    }
    assert!(rejected >= 2_000, "only {rejected} rejected frames");
}
