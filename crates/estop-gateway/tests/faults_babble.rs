//! A babbling autonomy on a simulated clock (see `common`): every DBW command ID every
//! millisecond with random content and counters, EN set — the worst case of the SIL babbling
//! test (tests/sil/test_faults.py), without its scheduling noise.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::time::Duration;

use common::{Dice, World};
use estop_gateway::codec::estop::Cause;
use estop_gateway::supervisor::{Settings, State};

#[test]
fn a_dead_autonomy_that_babbles_commands_is_not_silent_and_cannot_disturb_a_stop() {
    let mut w = World::new(Settings::default());
    assert!(w.run_until(Duration::from_secs(5), |w| w.sup.is_armed()));
    // The autonomy dies; its bus keeps babbling valid-looking commands with wrong counters.
    // The supervisor counts every decodable command as a sign of life (COUNT is not
    // checked), so silence never triggers: a limitation — the DBW's own counter watchdog and
    // the explicit triggers (EstopTrigger, SIGUSR1, GPIO) remain.
    w.babble = Some(Dice::new(0xBAB));
    w.autonomy_alive = false;
    w.run(Duration::from_secs(2));
    assert_eq!(w.state(), State::Passive);
    // A remote e-stop amid the babble.
    w.trigger_frame();
    assert_eq!(w.state(), State::Active);
    assert_eq!(w.sup.cause(), Cause::TriggerFrame);
    let commands_before = w.stats.gateway_commands;
    // The babble goes on through the whole stop; none of it reaches the DBW, the gateway's
    // commands keep their cadence and counters.
    assert!(w.run_until(Duration::from_secs(20), |w| w.state() == State::Stopped));
    w.run(Duration::from_secs(1));
    assert!(w.stats.gateway_commands > commands_before);
    w.assert_invariants();
    assert!(w.car.speed < 1e-9);
}
