//! # estop-gateway
//!
//! The inline CAN gateway of estop (section 5.1 of the specification paper): a Raspberry Pi
//! Zero 2 between the autonomy computer (`autonomy` bus) and the drive-by-wire modules
//! (`vehicle` bus). PASSIVE, it forwards every frame both ways unchanged; when the autonomy
//! fails it blocks the autonomy's DBW commands and brings the car to a controlled stop.
//!
//! Functional core, imperative shell: the decisions are made by the pure, sans-IO
//! [`estop_supervisor`] crate (`handle_frame`, `handle_tick`, outputs drained by the caller);
//! this crate is the shell around it and the only code with sockets, clocks, threads, signals
//! and files: [`io`] (SocketCAN, socketcand), [`shell`] (the run loop), [`config`] (reading the
//! file), [`log`], [`candump`], [`journal`] (both through [`line_log`]) and [`resume`].

pub mod candump;
pub mod check;
pub mod config;
pub mod io;
pub mod journal;
pub mod line_log;
pub mod log;
pub mod resume;
pub mod shell;
