//! SocketCAN transport (production: `can0`/`can1` on the Pi's two-channel CAN HAT).
//!
//! One raw socket per bus, shared by a receive thread (blocking reads with a short timeout)
//! and the run loop (writes with a 1 ms timeout, so a full TX queue never stalls the frame
//! path). The kernel does not deliver a socket's own frames back to it (SocketCAN's default),
//! so forwarded frames never loop. Error frames are enabled, decoded and reported; a bus-off
//! controller is restarted through netlink after `restart_after` (needs CAP_NET_ADMIN; with
//! the kernel's `restart-ms` set, the kernel restarts it first).

use std::sync::Arc;
use std::sync::mpsc::Sender;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use socketcan::{
    CanError, CanInterface, CanSocket, EmbeddedFrame, ExtendedId, Id, Socket, SocketOptions,
    StandardId,
};

use super::{Input, Transport, TransportError};
use estop_supervisor::frame::{Bus, CanFrame, CanId, FrameKind};

/// Our frame → a socketcan frame.
pub fn to_socketcan(frame: &CanFrame) -> Option<socketcan::CanFrame> {
    let id: Id = match frame.id() {
        CanId::Standard(id) => Id::Standard(StandardId::new(id)?),
        CanId::Extended(id) => Id::Extended(ExtendedId::new(id)?),
    };
    match frame.kind() {
        FrameKind::Data => socketcan::CanFrame::new(id, frame.data()),
        FrameKind::Remote => socketcan::CanFrame::new_remote(id, usize::from(frame.dlc())),
    }
}

/// What a received socketcan frame is.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// A data or remote frame.
    Frame(CanFrame),
    /// An error frame, decoded.
    Error(CanError),
}

/// A socketcan frame → our frame or a decoded error.
pub fn from_socketcan(frame: socketcan::CanFrame) -> Option<Received> {
    let id = |id: Id| match id {
        Id::Standard(s) => CanId::Standard(s.as_raw()),
        Id::Extended(e) => CanId::Extended(e.as_raw()),
    };
    match frame {
        socketcan::CanFrame::Data(d) => CanFrame::new(id(d.id()), d.data())
            .ok()
            .map(Received::Frame),
        socketcan::CanFrame::Remote(r) => {
            // dlc() ≤ 8 for a classic remote frame.
            CanFrame::remote(id(r.id()), u8::try_from(r.dlc()).unwrap_or(8))
                .ok()
                .map(Received::Frame)
        }
        socketcan::CanFrame::Error(e) => Some(Received::Error(CanError::from(e))),
    }
}

/// What to do about a bus's health.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HealthAction {
    /// Nothing.
    None,
    /// Restart the controller now.
    Restart,
}

/// Bus-off tracking: when a controller went bus-off and when to restart it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusHealth {
    restart_after: Option<Duration>,
    bus_off_since: Option<Instant>,
    restarts: u32,
}

impl BusHealth {
    /// `restart_after` None: never restart from here (rely on the kernel's restart-ms).
    pub fn new(restart_after: Option<Duration>) -> Self {
        BusHealth {
            restart_after,
            bus_off_since: None,
            restarts: 0,
        }
    }

    /// An error frame arrived.
    pub fn on_error(&mut self, now: Instant, error: &CanError) {
        if error.is_bus_off() {
            self.bus_off_since.get_or_insert(now);
        }
        if error.is_restarted() {
            self.bus_off_since = None;
        }
    }

    /// A data frame arrived: the bus works.
    pub fn on_frame(&mut self) {
        self.bus_off_since = None;
    }

    /// True while the controller is bus-off.
    pub fn is_bus_off(&self) -> bool {
        self.bus_off_since.is_some()
    }

    /// Restarts attempted.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Whether to restart now (at most once per `restart_after`).
    pub fn poll(&mut self, now: Instant) -> HealthAction {
        match (self.bus_off_since, self.restart_after) {
            (Some(since), Some(after)) if now.saturating_duration_since(since) >= after => {
                self.bus_off_since = Some(now);
                self.restarts = self.restarts.saturating_add(1);
                HealthAction::Restart
            }
            _ => HealthAction::None,
        }
    }
}

/// The SocketCAN transport.
#[derive(Debug)]
pub struct SocketCan {
    sockets: [Arc<CanSocket>; 2],
    _threads: Vec<JoinHandle<()>>,
}

fn index(bus: Bus) -> usize {
    match bus {
        Bus::Autonomy => 0,
        Bus::Vehicle => 1,
    }
}

fn open(interface: &str) -> std::io::Result<CanSocket> {
    let socket = CanSocket::open(interface)?;
    socket.set_error_filter_accept_all()?;
    socket.set_read_timeout(Duration::from_millis(100))?;
    socket.set_write_timeout(Duration::from_millis(1))?;
    Ok(socket)
}

impl SocketCan {
    /// Opens both interfaces and starts their receive threads.
    pub fn open(
        autonomy: &str,
        vehicle: &str,
        restart_after: Option<Duration>,
        inputs: Sender<Input>,
    ) -> std::io::Result<SocketCan> {
        let a = Arc::new(open(autonomy).map_err(|e| named(autonomy, e))?);
        let v = Arc::new(open(vehicle).map_err(|e| named(vehicle, e))?);
        let mut threads = Vec::new();
        for (bus, socket, name) in [
            (Bus::Autonomy, Arc::clone(&a), autonomy.to_owned()),
            (Bus::Vehicle, Arc::clone(&v), vehicle.to_owned()),
        ] {
            let inputs = inputs.clone();
            threads.push(
                std::thread::Builder::new()
                    .name(format!("rx-{bus}"))
                    .spawn(move || receive(bus, &socket, &name, restart_after, &inputs))?,
            );
        }
        Ok(SocketCan {
            sockets: [a, v],
            _threads: threads,
        })
    }
}

fn named(interface: &str, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{interface}: {e}"))
}

fn receive(
    bus: Bus,
    socket: &CanSocket,
    interface: &str,
    restart_after: Option<Duration>,
    inputs: &Sender<Input>,
) {
    let mut health = BusHealth::new(restart_after);
    let report = |description: String| inputs.send(Input::BusProblem { bus, description });
    loop {
        let received = socket.read_frame();
        let now = Instant::now();
        let sent = match received {
            Ok(frame) => match from_socketcan(frame) {
                Some(Received::Frame(frame)) => {
                    health.on_frame();
                    inputs.send(Input::Frame { bus, frame })
                }
                Some(Received::Error(error)) => {
                    health.on_error(now, &error);
                    report(format!("error frame: {error}"))
                }
                None => Ok(()),
            },
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(())
            }
            Err(e) => {
                let r = report(format!("read failed: {e}"));
                std::thread::sleep(Duration::from_millis(10));
                r
            }
        };
        if sent.is_err() {
            // The run loop is gone.
            return;
        }
        if health.poll(now) == HealthAction::Restart {
            let result = CanInterface::open(interface).and_then(|i| i.restart());
            let _ = report(match result {
                Ok(()) => format!("bus-off: restarted {interface}"),
                Err(e) => format!("bus-off: restart of {interface} failed: {e}"),
            });
        }
    }
}

impl Transport for SocketCan {
    fn send(&mut self, bus: Bus, frame: &CanFrame) -> Result<(), TransportError> {
        let out = to_socketcan(frame).ok_or(TransportError::Unsupported { bus, frame: *frame })?;
        let socket = self
            .sockets
            .get(index(bus))
            .ok_or(TransportError::Unsupported { bus, frame: *frame })?;
        socket
            .write_frame(&out)
            .map_err(|source| TransportError::Io { bus, source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::CanErrorFrame;

    #[test]
    fn frames_convert_both_ways() {
        let cases = [
            CanFrame::standard(0x060, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
            CanFrame::standard(0x7FF, &[]).unwrap(),
            CanFrame::new(CanId::Extended(0x1ABC_DEF0), &[9]).unwrap(),
            CanFrame::remote(CanId::Standard(0x123), 4).unwrap(),
        ];
        for f in cases {
            let sc = to_socketcan(&f).unwrap();
            assert_eq!(from_socketcan(sc), Some(Received::Frame(f)));
        }
    }

    #[test]
    fn error_frames_are_decoded_and_drive_the_bus_off_restart() {
        // CAN_ERR_BUSOFF = 0x40, CAN_ERR_RESTARTED = 0x100 (linux/can/error.h).
        let bus_off = CanErrorFrame::new_error(0x40, &[]).unwrap();
        let Some(Received::Error(e)) = from_socketcan(socketcan::CanFrame::Error(bus_off)) else {
            panic!("not an error")
        };
        assert!(e.is_bus_off());
        let t0 = Instant::now();
        let mut h = BusHealth::new(Some(Duration::from_millis(100)));
        h.on_error(t0, &e);
        assert!(h.is_bus_off());
        assert_eq!(h.poll(t0 + Duration::from_millis(50)), HealthAction::None);
        assert_eq!(
            h.poll(t0 + Duration::from_millis(100)),
            HealthAction::Restart
        );
        // At most once per restart_after.
        assert_eq!(h.poll(t0 + Duration::from_millis(150)), HealthAction::None);
        assert_eq!(h.restarts(), 1);
        let restarted = CanErrorFrame::new_error(0x100, &[]).unwrap();
        h.on_error(t0, &CanError::from(restarted));
        assert!(!h.is_bus_off());
        // Without restart_after the gateway leaves it to the kernel.
        let mut k = BusHealth::new(None);
        k.on_error(t0, &e);
        assert_eq!(k.poll(t0 + Duration::from_secs(10)), HealthAction::None);
        k.on_frame();
        assert!(!k.is_bus_off());
    }

    #[test]
    fn opening_a_missing_interface_is_an_error() {
        let (tx, _rx) = std::sync::mpsc::channel();
        let e = SocketCan::open("estopnone0", "estopnone1", None, tx).unwrap_err();
        assert!(!e.to_string().is_empty());
    }
}
