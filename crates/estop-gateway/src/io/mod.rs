//! Transports: SocketCAN for the vehicle ([`socketcan`]) and a socketcand-protocol server for
//! software-in-the-loop use ([`socketcand`]). Both deliver received frames as [`Input`]s on
//! one channel to the shell's run loop and send frames with [`Transport::send`].

pub mod socketcan;
pub mod socketcand;

use estop_supervisor::frame::{Bus, CanFrame};
use estop_supervisor::planning::PlanOutcome;
use estop_supervisor::supervisor::LocalTrigger;

/// Everything the run loop waits for.
#[derive(Debug)]
pub enum Input {
    /// A frame received on a bus.
    Frame {
        /// The bus.
        bus: Bus,
        /// The frame.
        frame: CanFrame,
    },
    /// A bus reported a problem (error frame, bus-off, restart, I/O error).
    BusProblem {
        /// The bus.
        bus: Bus,
        /// What happened.
        description: String,
    },
    /// A planning job finished.
    Plan(Box<PlanOutcome>),
    /// A local trigger input fired.
    Local(LocalTrigger),
}

/// Why a frame could not be sent.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
    /// The operating system refused.
    #[error("{bus}: {source}")]
    Io {
        /// The bus.
        bus: Bus,
        /// The error.
        source: std::io::Error,
    },
    /// The frame cannot be represented on this transport.
    #[error("{bus}: cannot send {frame}")]
    Unsupported {
        /// The bus.
        bus: Bus,
        /// The frame.
        frame: CanFrame,
    },
}

/// Sends frames onto the buses.
pub trait Transport: Send {
    /// Sends `frame` on `bus` without blocking the caller for more than a moment.
    fn send(&mut self, bus: Bus, frame: &CanFrame) -> Result<(), TransportError>;
}
