//! Fuzz target: the socketcand text protocol (the SIL bus's framing and command parser).
//!
//! Property, for any bytes a local client sends: nothing panics; every element the framer
//! yields is one `< … >` element of bounded length; a parsed send carries a classic frame.
//! `ESTOP_FUZZ_CASES` sets the executions.

#[path = "../../estop-supervisor/tests/fuzz_common/mod.rs"]
mod fuzz_common;

use estop_gateway::io::socketcand::{Command, Framer, parse_command};
use estop_supervisor::frame::CanFrame;
use proptest::prelude::*;

proptest! {
    #![proptest_config(fuzz_common::config(20_000))]

    /// Random bytes at the socketcand framer and command parser (what any local client sends).
    #[test]
    fn fuzz_socketcand_protocol(
        chunks in proptest::collection::vec(
            prop_oneof![
                3 => proptest::collection::vec(any::<u8>(), 0..64),
                3 => "(< (send|sendrtr|open|rawmode|echo) ?[0-9A-Fa-f ]{0,40} ?>)+"
                    .prop_map(String::into_bytes),
                1 => proptest::collection::vec(Just(b'x'), 200..400),
            ],
            1..8,
        ),
    ) {
        let mut framer = Framer::default();
        for chunk in &chunks {
            framer.push(chunk);
            while let Some(element) = framer.next_element() {
                prop_assert!(element.starts_with('<') && element.ends_with('>'));
                prop_assert!(element.len() <= 4 * 256, "element of {} bytes", element.len());
                if let Command::Send(frame) = parse_command(&element) {
                    prop_assert!(frame.dlc() <= 8);
                }
            }
        }
    }
}

/// A well-formed send command parses to exactly its frame.
#[test]
fn socketcand_send_parses_to_its_frame() {
    let frame = CanFrame::standard(0x060, &[1, 2, 3]).unwrap();
    assert_eq!(
        parse_command("< send 060 3 01 02 03 >"),
        Command::Send(frame)
    );
    assert!(matches!(
        parse_command("< send 060 9 00 00 00 00 00 00 00 00 00 >"),
        Command::Malformed(_)
    ));
}
