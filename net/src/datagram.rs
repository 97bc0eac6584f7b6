//! Datagrams beside the QUIC stream: a player's inputs go to the relay, and frames come back,
//! as unreliable QUIC datagrams, each repeating the entries sent before it that the receiver
//! has not acknowledged, so that one lost datagram costs nothing when the next arrives.
//!
//! A datagram is a [`DatagramHeader`] (bincode) followed by whole protocol messages, each
//! framed as on the stream (LEB128 length, bincode body): [`ClientMsg::Input`]s from a
//! client, [`ServerMsg::Frame`]s from the relay. The header's [`Ack`] tells the other end
//! which of its ticks arrived (the newest, and a bit for each of the 64 before it), by either
//! path. Everything else stays on the reliable stream, and so does whatever a datagram
//! cannot carry or did not deliver in time.
//!
//! [`ClientMsg::Input`]: crate::ClientMsg::Input
//! [`ServerMsg::Frame`]: crate::ServerMsg::Frame

pub use crate::unacked::Unacked;

use crate::codec::{config, read_length};
use crate::{Error, PlayerId, Tick};
use serde::{Deserialize, Serialize};

/// How many earlier unacknowledged entries each datagram repeats by default: with 5 % of
/// datagrams lost independently, one entry in 3 million is lost in all four copies.
pub const DEFAULT_REDUNDANCY: u8 = 3;

/// The most entries a datagram repeats, whatever is asked: more would rarely fit.
pub const MAX_REDUNDANCY: u8 = 16;

/// What starts every datagram.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DatagramHeader {
    /// The sending player's slot, from a client: the relay drops a datagram naming any slot
    /// but its connection's. None from the relay.
    pub player: Option<PlayerId>,
    /// What the sender has received of the other direction's entries so far.
    pub ack: Option<Ack>,
}

/// Which ticks arrived: `highest`, and `highest - 1 - i` for every bit `i` set in `below`.
/// Ticks further back are not covered (their senders fall back on the stream for them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ack {
    /// The newest tick received.
    pub highest: Tick,
    /// One bit for each of the 64 ticks before it.
    pub below: u64,
}

impl Ack {
    /// Whether `tick` is acknowledged.
    pub fn covers(&self, tick: Tick) -> bool {
        match self.highest.0.checked_sub(tick.0) {
            Some(0) => true,
            Some(back @ 1..=64) => self.below >> (back - 1) & 1 == 1,
            _ => false,
        }
    }
}

/// The ticks received so far, as far as an [`Ack`] reaches back: what a receiver
/// acknowledges, and how it tells a repeat from a new entry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Received {
    ack: Option<Ack>,
}

/// What [`Received::insert`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arrival {
    /// Not seen before.
    New,
    /// Seen before: a repeat.
    Seen,
    /// Older than the 64 ticks before the newest: nothing is known of it any more.
    TooOld,
}

impl Received {
    /// Notes `tick` as received.
    pub fn insert(&mut self, tick: Tick) -> Arrival {
        let Some(ack) = &mut self.ack else {
            self.ack = Some(Ack {
                highest: tick,
                below: 0,
            });
            return Arrival::New;
        };
        if tick > ack.highest {
            let ahead = u32::try_from(tick.0 - ack.highest.0).unwrap_or(u32::MAX);
            let moved = ack.below.checked_shl(ahead).unwrap_or(0);
            let old_highest = 1u64.checked_shl(ahead - 1).unwrap_or(0);
            *ack = Ack {
                highest: tick,
                below: moved | old_highest,
            };
            return Arrival::New;
        }
        if ack.covers(tick) {
            return Arrival::Seen;
        }
        match ack.highest.0 - tick.0 {
            back @ 1..=64 => {
                ack.below |= 1 << (back - 1);
                Arrival::New
            }
            _ => Arrival::TooOld,
        }
    }

    /// What to acknowledge: None before anything arrived.
    pub fn ack(&self) -> Option<Ack> {
        self.ack
    }
}

/// A datagram: `header`, then `messages` (each already framed, as the codec writes them).
pub fn encode_datagram<'a>(
    header: &DatagramHeader,
    messages: impl IntoIterator<Item = &'a [u8]>,
) -> Vec<u8> {
    let mut datagram = bincode::serde::encode_to_vec(header, config()).expect("a small header");
    for message in messages {
        datagram.extend_from_slice(message);
    }
    datagram
}

/// The most a header takes: every field present, at its largest.
pub const MAX_HEADER: usize = 1 + 1 + 1 + 9 + 9;

/// Splits a datagram into its header and its framed messages (each with its length prefix,
/// not decoded yet). Anything truncated, trailing or unreadable is [`Error::Malformed`].
pub fn decode_datagram(datagram: &[u8]) -> Result<(DatagramHeader, Vec<&[u8]>), Error> {
    let malformed = |why: &str| Error::Malformed(format!("datagram: {why}"));
    let head = &datagram[..datagram.len().min(MAX_HEADER)];
    let (header, mut at): (DatagramHeader, usize) =
        springlock_sim::decode_bounded(head, config()).map_err(|e| malformed(&e.to_string()))?;
    let mut messages = Vec::new();
    while at < datagram.len() {
        let (len, prefix) = read_length(&datagram[at..])
            .map_err(|_| malformed("a bad length"))?
            .ok_or_else(|| malformed("a truncated length"))?;
        let end = (at + prefix)
            .checked_add(len)
            .filter(|&end| end <= datagram.len())
            .ok_or_else(|| malformed("a truncated message"))?;
        messages.push(&datagram[at..end]);
        at = end;
    }
    Ok((header, messages))
}

/// What a framed server message is, read from its first bytes without decoding the rest:
/// how the relay's QUIC connection picks the frames out of what it writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Peek {
    /// A [`ServerMsg::Welcome`](crate::ServerMsg::Welcome).
    Welcome,
    /// A [`ServerMsg::Frame`](crate::ServerMsg::Frame) of this tick.
    Frame(Tick),
    /// A message that must come after every frame sent before it, which a datagram might
    /// overtake: a closing, the match's end, a fallback to an earlier checkpoint or a
    /// resync (the frames after them follow on the stream).
    Barrier,
    /// Anything else.
    Other,
}

/// The variant indices bincode writes first (a test checks them against the enum).
const WELCOME: u32 = 0;
const CLOSING: u32 = 1;
const FRAME: u32 = 2;
const FALLBACK: u32 = 12;
const MATCH_ENDED: u32 = 17;
const RESYNC: u32 = 18;

/// Peeks at a whole framed server message (length prefix included); None if it is not one.
pub fn peek(message: &[u8]) -> Option<Peek> {
    let (len, prefix) = read_length(message).ok()??;
    let body = message.get(prefix..prefix + len)?;
    let (tag, used): (u32, usize) = bincode::serde::decode_from_slice(body, config()).ok()?;
    Some(match tag {
        WELCOME => Peek::Welcome,
        FRAME => {
            let (tick, _): (Tick, usize) =
                bincode::serde::decode_from_slice(&body[used..], config()).ok()?;
            Peek::Frame(tick)
        }
        CLOSING | FALLBACK | MATCH_ENDED | RESYNC => Peek::Barrier,
        _ => Peek::Other,
    })
}
