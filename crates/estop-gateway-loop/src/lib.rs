//! The gateway loop: the shipped gateway's own supervisor ([`estop_supervisor::Supervisor`],
//! configured by a gateway TOML exactly as the binary is) driving estop's simulated vehicle
//! through the frames of both CAN buses, in-process and deterministically.
//!
//! The core loop of `estop_core::sim::closed_loop` runs the controller at 500 Hz on exact
//! timing, measuring the plant directly and actuating it directly. The car runs something
//! else: the supervisor, which sees the plant only through the INS and DBW frames at their
//! own rates, plans before the trigger from a SafePath the autonomy streamed, detects the
//! fault by the silence of the autonomy's commands, replans during the stop and commands the
//! DBW modules at 50 Hz. This crate runs that, so that a campaign validates what ships:
//!
//! ```text
//!  autonomy model ──commands, SafePath──▶┐                      ┌──▶ DBW modules ──▶ plant
//!  (until the fault)                      │   Supervisor         │   (100 ms timeout,    │
//!  INS (pose, motion) ──────────────────▶ ├──▶ (the gateway's ───┤    commands → torque, │
//!                                         │    state machine)    │    steering)          │
//!  DBW reports (steering, wheel speed, ──▶┘                      └──◀ reports ◀──────────┘
//!  gyro, brake, throttle, gear)
//! ```
//!
//! * [`world`]: the safe path in the world frame with the run-up before the trigger point,
//!   the reference curve the distance to the path is measured from, and the autonomy's
//!   driving before the fault.
//! * [`bus`]: the frames in flight on the two buses (a transmission latency each).
//! * [`dbw`]: the drive-by-wire modules: the commands they act on (and the rules they check),
//!   the plant's input, their reports.
//! * [`ins`]: the INS's Pose and PoseMotion frames.
//! * [`autonomy`]: the autonomy computer: enabled commands with rolling counters and the
//!   SafePath stream, until the [`Fault`].
//! * [`settings`]: rates, latencies and the fault of a run.
//! * [`run`]: [`GatewayLoop`], the event loop around the supervisor, and its results; it is
//!   an [`estop_core::sim::StopLoop`], so `estop_core::sim::MonteCarlo` runs campaigns of it.
//!
//! Trial i of a campaign depends only on (seed, i), as in the core loop: the supervisor is
//! deterministic for given input times, and every time here is an integer number of
//! microseconds (the gateway's clock resolution).

pub mod autonomy;
pub mod bus;
pub mod dbw;
pub mod ins;
pub mod run;
pub mod settings;
pub mod world;

pub use run::{GatewayLoop, GatewayRun, Journal, JournalEntry};
pub use settings::{Fault, GatewayLoopSettings};
