//! An optional log of every frame in and out, in candump's log format
//! (`(seconds.micros) interface frame`), readable by canplayer and cantools.
//!
//! The interface column is `<bus>-rx` for frames received on a bus and `<bus>-tx` for frames
//! sent to it (forwarded or the gateway's own). The timestamp is the run's wall-clock origin
//! plus the supervisor time the frame was handled (or produced) at, to the microsecond, so a
//! replay recovers the supervisor's times exactly (see [`crate::journal`]). Written through a
//! [`LineLog`](crate::line_log::LineLog).

use std::fs::File;
use std::path::Path;
use std::time::{Duration, SystemTime};

use crate::line_log::LineLog;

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
    origin: SystemTime,
    log: LineLog,
}

impl CandumpLog {
    /// Opens (appends to) `path`; supervisor time zero is `origin`.
    pub fn open(path: &Path, origin: SystemTime) -> std::io::Result<CandumpLog> {
        let file = File::options().create(true).append(true).open(path)?;
        Ok(CandumpLog {
            origin,
            log: LineLog::spawn(file, "candump")?,
        })
    }

    /// Queues a frame handled or produced at supervisor time `t`.
    pub fn record(&self, t: Duration, bus: Bus, direction: Direction, frame: &CanFrame) {
        self.log.send(line(self.origin + t, bus, direction, frame));
    }

    /// Lines dropped because the writer fell behind.
    pub fn dropped(&self) -> u64 {
        self.log.dropped()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let origin = SystemTime::UNIX_EPOCH + Duration::from_secs(1_000);
            let log = CandumpLog::open(&path, origin).unwrap();
            let f = CanFrame::standard(0x123, &[0xDE, 0xAD]).unwrap();
            log.record(Duration::from_micros(5), Bus::Autonomy, Direction::Rx, &f);
            log.record(Duration::from_millis(20), Bus::Vehicle, Direction::Tx, &f);
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0], "(1000.000005) autonomy-rx 123#DEAD");
        assert_eq!(lines[1], "(1000.020000) vehicle-tx 123#DEAD");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
