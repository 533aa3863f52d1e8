//! An optional log of every frame in and out, in candump's log format
//! (`(seconds.micros) interface frame`), readable by canplayer and cantools.
//!
//! The interface column is `<bus>-rx` for frames received on a bus and `<bus>-tx` for frames
//! sent to it (forwarded or the gateway's own). Lines go through a bounded queue to a writer
//! thread, so a slow disk never delays the frame path; lines that do not fit are counted and
//! dropped.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::SystemTime;

use estop_supervisor::frame::{Bus, CanFrame};

/// Direction of a logged frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Received from the bus.
    Rx,
    /// Sent to the bus.
    Tx,
}

/// One candump log line.
pub fn line(time: SystemTime, bus: Bus, direction: Direction, frame: &CanFrame) -> String {
    let t = time
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default();
    let dir = match direction {
        Direction::Rx => "rx",
        Direction::Tx => "tx",
    };
    format!(
        "({}.{:06}) {}-{} {}",
        t.as_secs(),
        t.subsec_micros(),
        bus.name(),
        dir,
        frame
    )
}

/// The writer.
#[derive(Debug)]
pub struct CandumpLog {
    tx: Option<SyncSender<String>>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl CandumpLog {
    /// Opens (appends to) `path`.
    pub fn open(path: &Path) -> std::io::Result<CandumpLog> {
        let file = File::options().create(true).append(true).open(path)?;
        let (tx, rx) = sync_channel::<String>(65_536);
        let thread = std::thread::Builder::new()
            .name("candump".into())
            .spawn(move || {
                let mut w = BufWriter::new(file);
                while let Ok(line) = rx.recv() {
                    if writeln!(w, "{line}").is_err() {
                        break;
                    }
                    // Flush when the queue is drained so the file stays current.
                    if let Ok(more) = rx.try_recv() {
                        let _ = writeln!(w, "{more}");
                    } else {
                        let _ = w.flush();
                    }
                }
                let _ = w.flush();
            })?;
        Ok(CandumpLog {
            tx: Some(tx),
            dropped: Arc::new(AtomicU64::new(0)),
            thread: Some(thread),
        })
    }

    /// Queues a frame.
    pub fn record(&self, bus: Bus, direction: Direction, frame: &CanFrame) {
        if let Some(tx) = &self.tx
            && let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
                tx.try_send(line(SystemTime::now(), bus, direction, frame))
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Lines dropped because the writer fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for CandumpLog {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn formats_like_candump() {
        let f = CanFrame::standard(0x060, &[1, 2, 0xAB]).unwrap();
        let t = SystemTime::UNIX_EPOCH + Duration::from_micros(1_436_509_052_249_713);
        assert_eq!(
            line(t, Bus::Vehicle, Direction::Tx, &f),
            "(1436509052.249713) vehicle-tx 060#0102AB"
        );
    }

    #[test]
    fn writes_a_file() {
        let dir = std::env::temp_dir().join(format!("estop-candump-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("frames.log");
        {
            let log = CandumpLog::open(&path).unwrap();
            let f = CanFrame::standard(0x123, &[0xDE, 0xAD]).unwrap();
            log.record(Bus::Autonomy, Direction::Rx, &f);
            log.record(Bus::Vehicle, Direction::Tx, &f);
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert!(lines[0].ends_with(" autonomy-rx 123#DEAD"));
        assert!(lines[1].ends_with(" vehicle-tx 123#DEAD"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
