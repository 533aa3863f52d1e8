//! A socketcand-protocol server (raw mode) exposing the two buses as channels `autonomy` and
//! `vehicle`, for software-in-the-loop use with python-can:
//! `can.Bus(interface="socketcand", host="127.0.0.1", port=P, channel="autonomy")`.
//!
//! Protocol (linux-can/socketcand `doc/protocol.md`): the server greets with `< hi >`; the
//! client opens a channel (`< open autonomy >` → `< ok >`, or `< error … >` and the
//! connection closes) and switches to raw mode (`< rawmode >` → `< ok >`). In raw mode the
//! client sends `< send ID DLC B0 B1 … >` (an 8-digit ID is extended) or
//! `< sendrtr ID DLC >`, may send `< echo >`, and receives `< frame ID SECS.USECS HEX >`.
//!
//! Behaves like a bus: every frame a client sends reaches the gateway and every other client
//! of the channel, never the sender itself (SocketCAN's default); every frame the gateway sends
//! reaches every client of the channel. Each client has its own bounded queue drained by its
//! own writer thread, so a slow or stalled client never delays anyone else: a client whose
//! queue overflows is disconnected.
//!
//! The server binds loopback addresses only and closes connections from anywhere else.
//!
//! Interop: python-can reads each handshake reply with one `recv` and compares it exactly, so
//! the first frame goes to a client only `handshake_delay` after its `rawmode` was answered.

use std::io::{BufRead, BufReader, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use super::{Input, Transport, TransportError};
use estop_supervisor::frame::{Bus, CanFrame, CanId, FrameKind};

/// A parsed client command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Command {
    /// `< open CHANNEL >`.
    Open(String),
    /// `< rawmode >`.
    RawMode,
    /// `< echo >`.
    Echo,
    /// `< send … >` or `< sendrtr … >`.
    Send(CanFrame),
    /// A command this server does not implement (BCM, ISO-TP, control mode).
    Unsupported(String),
    /// A syntax error.
    Malformed(String),
}

fn parse_id(token: &str) -> Option<CanId> {
    let value = u32::from_str_radix(token, 16).ok()?;
    if token.len() == 8 {
        CanId::extended(value)
    } else {
        u16::try_from(value).ok().and_then(CanId::standard)
    }
}

/// Parses one `< … >` element.
pub fn parse_command(element: &str) -> Command {
    let tokens: Vec<&str> = element.split_whitespace().collect();
    let malformed = || Command::Malformed(element.to_owned());
    let [first, body @ .., last] = tokens.as_slice() else {
        return malformed();
    };
    if *first != "<" || *last != ">" {
        return malformed();
    }
    match body {
        ["open", channel] => Command::Open((*channel).to_owned()),
        ["rawmode"] => Command::RawMode,
        ["echo"] => Command::Echo,
        ["send", id, dlc, data @ ..] => {
            let (Some(id), Ok(dlc)) = (parse_id(id), dlc.parse::<usize>()) else {
                return malformed();
            };
            if dlc != data.len() {
                return malformed();
            }
            let bytes: Option<Vec<u8>> = data
                .iter()
                .map(|b| {
                    if b.len() <= 2 {
                        u8::from_str_radix(b, 16).ok()
                    } else {
                        None
                    }
                })
                .collect();
            match bytes.map(|b| CanFrame::new(id, &b)) {
                Some(Ok(frame)) => Command::Send(frame),
                _ => malformed(),
            }
        }
        ["sendrtr", id, dlc] => match (parse_id(id), dlc.parse::<u8>()) {
            (Some(id), Ok(dlc)) => {
                CanFrame::remote(id, dlc).map_or_else(|_| malformed(), Command::Send)
            }
            _ => malformed(),
        },
        [word, ..] => Command::Unsupported((*word).to_owned()),
        [] => malformed(),
    }
}

/// Formats a frame as the server sends it.
pub fn format_frame(frame: &CanFrame, time: SystemTime) -> String {
    let t = time
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default();
    let id = match frame.id() {
        CanId::Standard(id) => format!("{id:03X}"),
        CanId::Extended(id) => format!("{id:08X}"),
    };
    match frame.kind() {
        FrameKind::Data => {
            let hex: String = frame.data().iter().map(|b| format!("{b:02X}")).collect();
            format!(
                "< frame {id} {}.{:06} {hex} >",
                t.as_secs(),
                t.subsec_micros()
            )
        }
        FrameKind::Remote => format!(
            "< rtr {id} {}.{:06} {} >",
            t.as_secs(),
            t.subsec_micros(),
            frame.dlc()
        ),
    }
}

/// Splits a byte stream into `< … >` elements.
#[derive(Debug, Default)]
pub struct Framer {
    buffer: Vec<u8>,
}

/// Longest element accepted; anything longer is discarded as garbage.
const MAX_ELEMENT: usize = 256;

impl Framer {
    /// Adds bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
    }

    /// The next complete element, if any.
    pub fn next_element(&mut self) -> Option<String> {
        let Some(start) = self.buffer.iter().position(|&b| b == b'<') else {
            self.buffer.clear();
            return None;
        };
        self.buffer.drain(..start);
        match self.buffer.iter().position(|&b| b == b'>') {
            Some(end) => {
                let element: Vec<u8> = self.buffer.drain(..=end).collect();
                Some(String::from_utf8_lossy(&element).into_owned())
            }
            None => {
                if self.buffer.len() > MAX_ELEMENT {
                    self.buffer.clear();
                }
                None
            }
        }
    }
}

/// One connected client in raw mode.
struct Client {
    id: u64,
    bus: Bus,
    queue: SyncSender<Arc<str>>,
    stream: TcpStream,
}

/// The clients of both channels.
#[derive(Default)]
struct Hub {
    clients: Mutex<Vec<Client>>,
    next_id: AtomicU64,
    disconnected_slow: AtomicU64,
}

impl Hub {
    /// Queues `frame` for every client of `bus` except `except`; disconnects clients whose
    /// queue is full. Never blocks on a client.
    fn broadcast(&self, bus: Bus, frame: &CanFrame, except: Option<u64>) {
        let line: Arc<str> = Arc::from(format_frame(frame, SystemTime::now()));
        let mut clients = self.clients.lock().unwrap_or_else(PoisonError::into_inner);
        clients.retain(|c| {
            if c.bus != bus || Some(c.id) == except {
                return true;
            }
            match c.queue.try_send(Arc::clone(&line)) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) => {
                    self.disconnected_slow.fetch_add(1, Ordering::Relaxed);
                    let _ = c.stream.shutdown(Shutdown::Both);
                    false
                }
                Err(TrySendError::Disconnected(_)) => false,
            }
        });
    }

    fn remove(&self, id: u64) {
        let mut clients = self.clients.lock().unwrap_or_else(PoisonError::into_inner);
        clients.retain(|c| c.id != id);
    }
}

/// Server settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServerSettings {
    /// Delay between `< ok >` to `rawmode` and the first frame.
    pub handshake_delay: Duration,
    /// Lines queued per client before it is disconnected.
    pub client_queue: usize,
}

/// The socketcand server (also the SIL [`Transport`]).
pub struct Socketcand {
    hub: Arc<Hub>,
    local: SocketAddr,
    _accept: JoinHandle<()>,
}

impl std::fmt::Debug for Socketcand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Socketcand")
            .field("local", &self.local)
            .finish_non_exhaustive()
    }
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    /// The address is not a loopback address.
    #[error("refusing to serve on {0}: the socketcand server binds loopback addresses only")]
    NotLoopback(SocketAddr),
    /// Binding failed.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The error.
        source: std::io::Error,
    },
}

impl Socketcand {
    /// Listens on `addr` (loopback only); frames from clients go to `inputs`.
    pub fn start(
        addr: SocketAddr,
        settings: ServerSettings,
        inputs: Sender<Input>,
    ) -> Result<Socketcand, ServerError> {
        if !addr.ip().is_loopback() {
            return Err(ServerError::NotLoopback(addr));
        }
        let listener =
            TcpListener::bind(addr).map_err(|source| ServerError::Bind { addr, source })?;
        let local = listener
            .local_addr()
            .map_err(|source| ServerError::Bind { addr, source })?;
        let hub = Arc::new(Hub::default());
        let accept_hub = Arc::clone(&hub);
        let accept = std::thread::Builder::new()
            .name("socketcand-accept".into())
            .spawn(move || accept_loop(&listener, &accept_hub, settings, &inputs))
            .map_err(|source| ServerError::Bind { addr, source })?;
        Ok(Socketcand {
            hub,
            local,
            _accept: accept,
        })
    }

    /// The address actually bound.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Clients disconnected because they fell behind.
    pub fn disconnected_slow(&self) -> u64 {
        self.hub.disconnected_slow.load(Ordering::Relaxed)
    }
}

impl Transport for Socketcand {
    fn send(&mut self, bus: Bus, frame: &CanFrame) -> Result<(), TransportError> {
        self.hub.broadcast(bus, frame, None);
        Ok(())
    }
}

fn accept_loop(
    listener: &TcpListener,
    hub: &Arc<Hub>,
    settings: ServerSettings,
    inputs: &Sender<Input>,
) {
    for stream in listener.incoming() {
        let Ok(stream) = stream else { continue };
        match stream.peer_addr() {
            Ok(peer) if peer.ip().is_loopback() => {}
            _ => {
                let _ = stream.shutdown(Shutdown::Both);
                continue;
            }
        }
        let hub = Arc::clone(hub);
        let inputs = inputs.clone();
        let spawned = std::thread::Builder::new()
            .name("socketcand-client".into())
            .spawn(move || {
                let _ = serve(stream, &hub, settings, &inputs);
            });
        if spawned.is_err() {
            continue;
        }
    }
}

fn write_line(stream: &mut TcpStream, line: &str) -> std::io::Result<()> {
    stream.write_all(line.as_bytes())
}

/// One client's session: handshake, then raw mode until it disconnects.
fn serve(
    stream: TcpStream,
    hub: &Arc<Hub>,
    settings: ServerSettings,
    inputs: &Sender<Input>,
) -> std::io::Result<()> {
    stream.set_nodelay(true)?;
    let mut writer = stream.try_clone()?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut framer = Framer::default();
    write_line(&mut writer, "< hi >")?;
    let mut bus: Option<Bus> = None;
    let mut raw: Option<(u64, SyncSender<Arc<str>>)> = None;
    let result = loop {
        let element = match framer.next_element() {
            Some(e) => e,
            None => {
                let chunk = reader.fill_buf()?;
                if chunk.is_empty() {
                    break Ok(());
                }
                framer.push(chunk);
                let n = chunk.len();
                reader.consume(n);
                continue;
            }
        };
        match (parse_command(&element), bus, &raw) {
            (Command::Open(channel), None, _) => match Bus::from_name(&channel) {
                Some(b) => {
                    bus = Some(b);
                    write_line(&mut writer, "< ok >")?;
                }
                None => {
                    write_line(&mut writer, "< error could not open bus >")?;
                    break Ok(());
                }
            },
            (Command::RawMode, Some(b), None) => {
                let (queue, lines) = sync_channel::<Arc<str>>(settings.client_queue);
                let id = hub.next_id.fetch_add(1, Ordering::Relaxed);
                // Registered before the reply: frames from now on are queued, and the writer
                // thread starts sending them `handshake_delay` after the `< ok >`.
                hub.clients
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .push(Client {
                        id,
                        bus: b,
                        queue: queue.clone(),
                        stream: stream.try_clone()?,
                    });
                write_line(&mut writer, "< ok >")?;
                let out = writer.try_clone()?;
                let delay = settings.handshake_delay;
                std::thread::Builder::new()
                    .name("socketcand-writer".into())
                    .spawn(move || write_loop(out, &lines, delay))?;
                raw = Some((id, queue));
            }
            (Command::Echo, _, Some((_, queue))) => {
                let _ = queue.try_send(Arc::from("< echo >"));
            }
            (Command::Echo, _, None) => write_line(&mut writer, "< echo >")?,
            (Command::Send(frame), Some(b), Some((id, _))) => {
                hub.broadcast(b, &frame, Some(*id));
                if inputs.send(Input::Frame { bus: b, frame }).is_err() {
                    break Ok(());
                }
            }
            (Command::Malformed(_), _, Some((_, queue))) => {
                let _ = queue.try_send(Arc::from("< error syntax error >"));
            }
            (_, _, Some((_, queue))) => {
                let _ = queue.try_send(Arc::from("< error unknown command >"));
            }
            (_, _, None) => write_line(&mut writer, "< error unknown command >")?,
        }
    };
    if let Some((id, _)) = raw {
        hub.remove(id);
    }
    let _ = stream.shutdown(Shutdown::Both);
    result
}

fn write_loop(mut out: TcpStream, lines: &Receiver<Arc<str>>, delay: Duration) {
    std::thread::sleep(delay);
    while let Ok(line) = lines.recv() {
        let mut batch = String::from(&*line);
        // Coalesce what is already queued into one write.
        while batch.len() < 16 * 1024 {
            match lines.try_recv() {
                Ok(more) => batch.push_str(&more),
                Err(_) => break,
            }
        }
        if out.write_all(batch.as_bytes()).is_err() {
            let _ = out.shutdown(Shutdown::Both);
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn parses_commands() {
        assert_eq!(
            parse_command("< open autonomy >"),
            Command::Open("autonomy".into())
        );
        assert_eq!(parse_command("< rawmode >"), Command::RawMode);
        assert_eq!(
            parse_command("< send 123 3 1 f1 0 >"),
            Command::Send(CanFrame::standard(0x123, &[1, 0xF1, 0]).unwrap())
        );
        assert_eq!(
            parse_command("< send 1AAAAAAA 2 1 F1 >"),
            Command::Send(CanFrame::new(CanId::Extended(0x1AAA_AAAA), &[1, 0xF1]).unwrap())
        );
        assert_eq!(
            parse_command("< send 00000012 0 >"),
            Command::Send(CanFrame::new(CanId::Extended(0x12), &[]).unwrap())
        );
        assert_eq!(
            parse_command("< sendrtr 123 4 >"),
            Command::Send(CanFrame::remote(CanId::Standard(0x123), 4).unwrap())
        );
        for bad in [
            "< send 123 3 1 2 >",
            "< send 800 0 >",
            "< send 123 9 1 2 3 4 5 6 7 8 9 >",
            "< send 123 1 100 >",
            "< send zz 0 >",
            "send 123 0",
            "<>",
        ] {
            assert!(matches!(parse_command(bad), Command::Malformed(_)), "{bad}");
        }
        assert_eq!(
            parse_command("< bcmmode >"),
            Command::Unsupported("bcmmode".into())
        );
    }

    #[test]
    fn formats_frames_like_socketcand() {
        let t = SystemTime::UNIX_EPOCH + Duration::from_micros(23_424_242);
        let f = CanFrame::standard(0x123, &[0x11, 0x22, 0x33, 0x44]).unwrap();
        assert_eq!(format_frame(&f, t), "< frame 123 23.424242 11223344 >");
        let e = CanFrame::new(CanId::Extended(0x1AAA_AAAA), &[]).unwrap();
        assert_eq!(format_frame(&e, t), "< frame 1AAAAAAA 23.424242  >");
        let r = CanFrame::remote(CanId::Standard(0x7), 2).unwrap();
        assert_eq!(format_frame(&r, t), "< rtr 007 23.424242 2 >");
    }

    #[test]
    fn framer_splits_and_skips_garbage() {
        let mut f = Framer::default();
        f.push(b"junk< open ve");
        assert_eq!(f.next_element(), None);
        f.push(b"hicle >< rawmode >< se");
        assert_eq!(f.next_element().as_deref(), Some("< open vehicle >"));
        assert_eq!(f.next_element().as_deref(), Some("< rawmode >"));
        assert_eq!(f.next_element(), None);
        f.push(&[b'x'; 300]);
        assert_eq!(f.next_element(), None);
        f.push(b"< echo >");
        assert_eq!(f.next_element().as_deref(), Some("< echo >"));
    }

    #[test]
    fn refuses_non_loopback() {
        let (tx, _rx) = std::sync::mpsc::channel();
        let settings = ServerSettings {
            handshake_delay: Duration::ZERO,
            client_queue: 4,
        };
        let e = Socketcand::start("0.0.0.0:0".parse().unwrap(), settings, tx).unwrap_err();
        assert!(matches!(e, ServerError::NotLoopback(_)));
    }

    fn expect(stream: &mut TcpStream, text: &str) {
        let mut buf = vec![0u8; text.len()];
        stream.read_exact(&mut buf).unwrap();
        assert_eq!(String::from_utf8(buf).unwrap(), text);
    }

    fn client(addr: SocketAddr, channel: &str) -> TcpStream {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        expect(&mut s, "< hi >");
        s.write_all(format!("< open {channel} >").as_bytes())
            .unwrap();
        expect(&mut s, "< ok >");
        s.write_all(b"< rawmode >").unwrap();
        expect(&mut s, "< ok >");
        s
    }

    #[test]
    fn behaves_like_a_bus() {
        let (tx, rx) = std::sync::mpsc::channel();
        let settings = ServerSettings {
            handshake_delay: Duration::from_millis(5),
            client_queue: 8,
        };
        let mut server = Socketcand::start("127.0.0.1:0".parse().unwrap(), settings, tx).unwrap();
        let addr = server.local_addr();
        let mut a = client(addr, "autonomy");
        let mut b = client(addr, "autonomy");
        let mut v = client(addr, "vehicle");
        // A stalled client: it never reads.
        let _stalled = client(addr, "autonomy");
        // Wait until all four are registered.
        while server.hub.clients.lock().unwrap().len() < 4 {
            std::thread::sleep(Duration::from_millis(1));
        }
        a.write_all(b"< send 123 2 AB CD >").unwrap();
        // The gateway sees it, on the right bus.
        let Input::Frame { bus, frame } = rx.recv_timeout(Duration::from_secs(10)).unwrap() else {
            panic!("not a frame")
        };
        assert_eq!(bus, Bus::Autonomy);
        assert_eq!(frame, CanFrame::standard(0x123, &[0xAB, 0xCD]).unwrap());
        // The other client of the channel sees it; the sender does not.
        let mut line = [0u8; 64];
        let n = b.read(&mut line).unwrap();
        let text = std::str::from_utf8(&line[..n]).unwrap();
        assert!(
            text.starts_with("< frame 123 ") && text.ends_with(" ABCD >"),
            "{text}"
        );
        // Gateway → vehicle channel.
        server
            .send(Bus::Vehicle, &CanFrame::standard(0x65, &[1]).unwrap())
            .unwrap();
        let n = v.read(&mut line).unwrap();
        assert!(std::str::from_utf8(&line[..n]).unwrap().ends_with(" 01 >"));
        // Flood the autonomy channel: the stalled client overflows and is dropped; the others
        // keep receiving.
        for i in 0..2000u16 {
            server
                .send(Bus::Autonomy, &CanFrame::standard(i % 0x7FF, &[]).unwrap())
                .unwrap();
            // Keep b's queue drained.
            if i % 4 == 0 {
                b.set_nonblocking(true).unwrap();
                let mut sink = [0u8; 4096];
                while let Ok(n) = b.read(&mut sink) {
                    if n == 0 {
                        break;
                    }
                }
                b.set_nonblocking(false).unwrap();
            }
        }
        assert!(server.disconnected_slow() >= 1);
        // a never got its own frame back, and still receives others' frames.
        a.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut sink = vec![0u8; 1 << 16];
        let mut seen = String::new();
        while let Ok(n) = a.read(&mut sink) {
            if n == 0 {
                break;
            }
            seen.push_str(std::str::from_utf8(&sink[..n]).unwrap());
            if seen.len() > 10_000 {
                break;
            }
        }
        assert!(!seen.contains("ABCD"), "own frame echoed");
        // Unknown channel: error, connection closed.
        let mut bad = TcpStream::connect(addr).unwrap();
        bad.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        expect(&mut bad, "< hi >");
        bad.write_all(b"< open can0 >").unwrap();
        expect(&mut bad, "< error could not open bus >");
        assert_eq!(bad.read(&mut line).unwrap(), 0);
    }
}
