//! # estop-gateway
//!
//! The inline CAN gateway of estop (section 5.1 of the specification paper): a Raspberry Pi
//! Zero 2 between the autonomy computer (`autonomy` bus) and the drive-by-wire modules
//! (`vehicle` bus). PASSIVE, it forwards every frame both ways unchanged; when the autonomy
//! fails it blocks the autonomy's DBW commands and brings the car to a controlled stop.
//!
//! Functional core, imperative shell: [`supervisor`] is a deterministic, sans-IO state machine
//! (`handle_frame`, `handle_tick`, outputs drained by the caller); [`io`] and [`shell`] are the
//! only code with sockets, clocks, threads and signals.

pub mod candump;
pub mod codec;
pub mod config;
pub mod frame;
pub mod io;
pub mod log;
pub mod measurement;
pub mod planning;
pub mod resume;
pub mod rules;
pub mod safe_path;
pub mod shell;
pub mod stop;
pub mod supervisor;

pub use frame::{Bus, CanFrame, CanId, FrameKind};
