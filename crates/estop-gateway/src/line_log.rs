//! A line-oriented log file written by a thread of its own (the candump log and the replay
//! journal): lines go through a bounded queue, so a slow disk never delays the frame path or
//! the control loop; lines that do not fit are counted and dropped.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

/// Lines the queue holds before it drops.
const QUEUE: usize = 65_536;

/// The writer thread's end of a log file.
#[derive(Debug)]
pub struct LineLog {
    tx: Option<SyncSender<String>>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl LineLog {
    /// Starts the thread `name` writing lines to `file`.
    pub fn spawn(file: File, name: &str) -> std::io::Result<LineLog> {
        let (tx, rx) = sync_channel::<String>(QUEUE);
        let thread = std::thread::Builder::new()
            .name(name.into())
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
        Ok(LineLog {
            tx: Some(tx),
            dropped: Arc::new(AtomicU64::new(0)),
            thread: Some(thread),
        })
    }

    /// Queues `line`, or counts it dropped when the queue is full.
    pub fn send(&self, line: String) {
        if let Some(tx) = &self.tx
            && let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(line)
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Lines dropped because the writer fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for LineLog {
    fn drop(&mut self) {
        // Closing the queue ends the thread once it has written what is queued.
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_every_queued_line_in_order_before_it_is_dropped() {
        let dir = std::env::temp_dir().join(format!("estop-line-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("lines.log");
        let log = LineLog::spawn(File::create(&path).unwrap(), "test-log").unwrap();
        for k in 0..1000 {
            log.send(format!("line {k}"));
        }
        assert_eq!(log.dropped(), 0);
        drop(log);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 1000);
        assert_eq!(lines.first(), Some(&"line 0"));
        assert_eq!(lines.last(), Some(&"line 999"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
