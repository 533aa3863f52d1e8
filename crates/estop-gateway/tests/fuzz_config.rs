//! Fuzz target: the configuration parser, on random bytes and on mutations of the shipped
//! example (every key given garbage: NaN, ±inf, huge and negative numbers, wrong types,
//! duplicated and unknown keys, dropped lines).
//!
//! Properties, for any text: nothing panics; an error names the file; a file that parses gives
//! settings that validate and a supervisor that starts (a configuration the gateway accepts
//! is one it can run). `ESTOP_FUZZ_CASES` sets the executions.

#[path = "../../estop-supervisor/tests/fuzz_common/mod.rs"]
mod fuzz_common;

use std::path::Path;

use estop_gateway::config;
use estop_supervisor::supervisor::Supervisor;
use proptest::prelude::*;

const EXAMPLE: &str = include_str!("../../../deploy/estop-gateway.toml");

/// A TOML value: valid ones of every type, and garbage.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_owned()),
        Just("inf".to_owned()),
        Just("-inf".to_owned()),
        Just("-0.0".to_owned()),
        Just("0".to_owned()),
        Just("1e308".to_owned()),
        Just("-1".to_owned()),
        Just("0xFFFFFFFF".to_owned()),
        Just("0x1FFFFFFFF".to_owned()),
        Just("9223372036854775807".to_owned()),
        Just("true".to_owned()),
        Just("\"\"".to_owned()),
        Just("\"friction_aware\"".to_owned()),
        Just("[]".to_owned()),
        Just("[0x060, 0x7FF, 4096]".to_owned()),
        Just("{}".to_owned()),
        any::<f64>().prop_map(|x| format!("{x:?}")),
        (-1e7f64..1e7).prop_map(|x| format!("{x:?}")),
        (0.0f64..2.0).prop_map(|x| format!("{x:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        "\"[a-z0-9/_.]{0,12}\"",
    ]
}

#[derive(Debug, Clone)]
enum Edit {
    /// Give the key on this line a new value.
    Value(usize, String),
    /// Drop the line.
    Drop(usize),
    /// Repeat the line (a duplicate key or table).
    Duplicate(usize),
    /// Add an unknown key after the line.
    Unknown(usize, String),
}

fn edit() -> impl Strategy<Value = Edit> {
    let n = EXAMPLE.lines().count();
    prop_oneof![
        8 => (0..n, value()).prop_map(|(i, v)| Edit::Value(i, v)),
        1 => (0..n).prop_map(Edit::Drop),
        1 => (0..n).prop_map(Edit::Duplicate),
        1 => (0..n, "[a-z_]{1,12}").prop_map(|(i, k)| Edit::Unknown(i, k)),
    ]
}

fn mutate(edits: &[Edit]) -> String {
    let mut lines: Vec<String> = EXAMPLE.lines().map(str::to_owned).collect();
    for e in edits {
        match e {
            Edit::Value(i, v) => {
                if let Some(line) = lines.get_mut(*i)
                    && let Some((key, _)) = line.split_once('=')
                {
                    *line = format!("{key}= {v}");
                }
            }
            Edit::Drop(i) => {
                if *i < lines.len() {
                    lines.remove(*i);
                }
            }
            Edit::Duplicate(i) => {
                if let Some(line) = lines.get(*i).cloned() {
                    lines.insert(*i, line);
                }
            }
            Edit::Unknown(i, key) => {
                if *i <= lines.len() {
                    lines.insert(*i, format!("{key} = 1"));
                }
            }
        }
    }
    lines.join("\n")
}

fn check(text: &str) -> Result<(), TestCaseError> {
    match config::parse(text, Path::new("fuzz.toml")) {
        Ok(config) => {
            let settings = config
                .settings()
                .map_err(|e| TestCaseError::fail(format!("parsed but settings fail: {e}")))?;
            prop_assert!(settings.validate().is_ok());
            prop_assert!(
                Supervisor::new(settings).is_ok(),
                "accepted a configuration the supervisor refuses"
            );
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(message.starts_with("fuzz.toml"), "{}", message);
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(fuzz_common::config(5_000))]

    /// Mutations of the shipped example.
    #[test]
    fn fuzz_config_mutations(edits in proptest::collection::vec(edit(), 1..6)) {
        check(&mutate(&edits))?;
    }

    /// Arbitrary bytes (as the loader would see them after UTF-8 decoding) and TOML-ish text.
    #[test]
    fn fuzz_config_bytes(
        text in prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..256)
                .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
            "(\\[[a-z]{1,8}\\]\n)?([a-z_]{1,24} = [-+0-9.einfa\"x]{1,12}\n){0,6}",
        ]
    ) {
        check(&text)?;
    }
}

/// The mutation target reaches the validation (not only the TOML syntax): some mutants parse,
/// and some are refused for a value rather than for their syntax.
#[test]
fn the_mutations_reach_the_validation() {
    use estop_gateway::config::ConfigError;
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = proptest::collection::vec(edit(), 1..3);
    let (mut parsed, mut invalid) = (0, 0);
    for _ in 0..2_000 {
        let edits = strategy.new_tree(&mut runner).unwrap().current();
        match config::parse(&mutate(&edits), Path::new("fuzz.toml")) {
            Ok(_) => parsed += 1,
            Err(ConfigError::Invalid { .. }) => invalid += 1,
            Err(_) => {}
        }
    }
    assert!(
        parsed >= 50 && invalid >= 50,
        "parsed {parsed}, invalid {invalid}"
    );
}
