//! Unacked: what one end sent by datagram and the other has not acknowledged yet, in tick
//! order; each new datagram repeats the newest of them.

use crate::Tick;
use crate::datagram::{Ack, DatagramHeader, encode_datagram};
use bytes::Bytes;
use std::collections::VecDeque;
use web_time::{Duration, Instant};

/// The entries (framed messages, one per tick) sent and not acknowledged, oldest first.
#[derive(Debug, Default)]
pub struct Unacked {
    entries: VecDeque<Sent>,
}

#[derive(Debug)]
struct Sent {
    tick: Tick,
    message: Bytes,
    first_sent: Instant,
}

impl Unacked {
    /// Adds the entry of `tick`, the newest (ticks only grow), first sent at `now`.
    pub fn push(&mut self, tick: Tick, message: Bytes, now: Instant) {
        self.entries.push_back(Sent {
            tick,
            message,
            first_sent: now,
        });
    }

    /// Forgets what `ack` acknowledges.
    pub fn acked(&mut self, ack: Ack) {
        self.entries.retain(|e| !ack.covers(e.tick));
    }

    /// A datagram of `header`, the newest entry and up to `repeats` before it (the most
    /// recent ones) that fit in `max_size` bytes with it; None if the newest alone does not.
    pub fn datagram(
        &self,
        header: &DatagramHeader,
        repeats: usize,
        max_size: usize,
    ) -> Option<Vec<u8>> {
        let header_len = encode_datagram(header, []).len();
        let mut room = max_size.checked_sub(header_len)?;
        let mut taken = 0;
        for entry in self.entries.iter().rev().take(repeats + 1) {
            let Some(left) = room.checked_sub(entry.message.len()) else {
                break;
            };
            room = left;
            taken += 1;
        }
        if taken == 0 {
            return None;
        }
        let start = self.entries.len() - taken;
        let messages = self.entries.range(start..).map(|e| &e.message[..]);
        Some(encode_datagram(header, messages))
    }

    /// Removes and returns (oldest first) the entries first sent at least `after` before
    /// `now`: the ones to send another way.
    pub fn overdue(&mut self, now: Instant, after: Duration) -> Vec<Bytes> {
        let due = self
            .entries
            .iter()
            .take_while(|e| now.saturating_duration_since(e.first_sent) >= after)
            .count();
        self.entries.drain(..due).map(|e| e.message).collect()
    }

    /// Removes and returns every entry, oldest first.
    pub fn take_all(&mut self) -> Vec<Bytes> {
        self.entries.drain(..).map(|e| e.message).collect()
    }

    /// Forgets the entries of ticks before `tick`.
    pub fn forget_before(&mut self, tick: Tick) {
        while self.entries.front().is_some_and(|e| e.tick < tick) {
            self.entries.pop_front();
        }
    }

    /// How many entries wait for an acknowledgement.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether none do.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}
