//! The frames in flight on the two buses: each arrives at its receiver one bus latency after
//! it was sent, in the order sent (a frame the gateway forwards is sent again on the other bus,
//! so it crosses both). Times are integer microseconds.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use estop_supervisor::{Bus, CanFrame};

/// Who receives a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Receiver {
    /// The gateway, on this bus.
    Gateway(Bus),
    /// The drive-by-wire modules (the vehicle bus).
    Dbw,
    /// The autonomy computer (the autonomy bus).
    Autonomy,
}

impl Receiver {
    /// The receiver of what the gateway sends on `bus`.
    pub fn from_gateway(bus: Bus) -> Receiver {
        match bus {
            Bus::Vehicle => Receiver::Dbw,
            Bus::Autonomy => Receiver::Autonomy,
        }
    }
}

#[derive(Debug, Clone)]
struct Item {
    at: u64,
    seq: u64,
    to: Receiver,
    frame: CanFrame,
}

impl PartialEq for Item {
    fn eq(&self, other: &Self) -> bool {
        (self.at, self.seq) == (other.at, other.seq)
    }
}

impl Eq for Item {}

impl PartialOrd for Item {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Item {
    /// Reversed: the heap's top is the earliest arrival, first sent first.
    fn cmp(&self, other: &Self) -> Ordering {
        (other.at, other.seq).cmp(&(self.at, self.seq))
    }
}

/// The frames in flight (see the module documentation).
#[derive(Debug, Clone)]
pub struct InFlight {
    heap: BinaryHeap<Item>,
    seq: u64,
    latency: u64,
}

impl InFlight {
    /// No frames in flight; each will take `latency` µs.
    pub fn new(latency: u64) -> Self {
        InFlight {
            heap: BinaryHeap::with_capacity(512),
            seq: 0,
            latency,
        }
    }

    /// Sends `frame` at `now` to `to`.
    pub fn send(&mut self, now: u64, to: Receiver, frame: CanFrame) {
        self.heap.push(Item {
            at: now.saturating_add(self.latency),
            seq: self.seq,
            to,
            frame,
        });
        self.seq += 1;
    }

    /// When the next frame arrives.
    pub fn next_arrival(&self) -> Option<u64> {
        self.heap.peek().map(|i| i.at)
    }

    /// The next frame that has arrived by `now`, in arrival (then sending) order.
    pub fn arrived(&mut self, now: u64) -> Option<(Receiver, CanFrame)> {
        if self.heap.peek().is_some_and(|i| i.at <= now) {
            self.heap.pop().map(|i| (i.to, i.frame))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_arrive_after_the_latency_in_the_order_sent() {
        let mut bus = InFlight::new(270);
        let f = |id| CanFrame::standard(id, &[]).unwrap();
        bus.send(1000, Receiver::Dbw, f(2));
        bus.send(1000, Receiver::Autonomy, f(1));
        bus.send(900, Receiver::Gateway(Bus::Vehicle), f(3));
        assert_eq!(bus.next_arrival(), Some(1170));
        assert!(bus.arrived(1169).is_none());
        let ids: Vec<u16> = std::iter::from_fn(|| bus.arrived(1270))
            .filter_map(|(_, fr)| fr.standard_data_id())
            .collect();
        assert_eq!(ids, [3, 2, 1]);
        assert_eq!(bus.next_arrival(), None);
    }
}
