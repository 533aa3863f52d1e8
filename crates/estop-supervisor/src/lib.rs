//! # estop-supervisor
//!
//! The decision logic of estop's inline CAN gateway (section 5.1 of the specification paper),
//! pure like estop-core: the DBW and estop frames ([`codec`], [`frame`]), the deny-by-default
//! forwarding rules ([`rules`]), the measurement and SafePath intake ([`measurement`],
//! [`safe_path`]), the planning jobs ([`planning`]), the stop controllers ([`stop`]), what a
//! stop learns about the road ([`road`]), their
//! [`settings`] and the configuration schema they are read from ([`config`]), and the sans-IO
//! state machine that ties them together ([`supervisor`]).
//!
//! Nothing here reads a clock, touches a socket or a file, spawns a thread or prints: time is
//! an argument, frames come in and go out as values. The binary (`estop-gateway`) is the
//! imperative shell around it; the same code runs under the simulated clock of the tests and
//! can replay a log. `tests/purity.rs` and this crate's `clippy.toml` keep it so.

pub mod codec;
pub mod config;
pub mod frame;
pub mod measurement;
pub mod planning;
pub mod road;
pub mod rules;
pub mod safe_path;
pub mod settings;
pub mod stop;
pub mod supervisor;

pub use frame::{Bus, CanFrame, CanId, FrameKind};
pub use settings::{Settings, SettingsError};
