//! FrameOrder: a QUIC client's frames in tick order, whichever way each came (a datagram,
//! or the stream: before datagrams started, or resent because no datagram delivered it in
//! time), each handed on once. Frames go on ahead of stream messages sent before them that a
//! lost packet holds back; the relay resends every unacknowledged frame on the stream ahead
//! of a message that must follow them (a [`Peek::Barrier`](crate::Peek::Barrier)).

use crate::datagram::{Ack, Received};
use crate::{ServerMsg, Tick};
use std::collections::BTreeMap;

/// Frames held ahead of a missing one, at most: about five seconds at 200 ticks a second.
/// More are dropped unacknowledged, so the relay resends them on the stream.
const MAX_AHEAD: usize = 1024;

#[derive(Debug, Default)]
pub(crate) struct FrameOrder {
    /// The tick of the next frame to hand on, once the stream's first frame set it.
    next: Option<Tick>,
    ahead: BTreeMap<Tick, ServerMsg>,
    received: Received,
    /// Cleared for good by a fallback, after which the relay sends every frame on the stream.
    closed_to_datagrams: bool,
}

impl FrameOrder {
    /// A message read from the stream: what to hand on now, if anything (not a repeat, not
    /// a frame ahead of a missing one).
    pub(crate) fn from_stream(&mut self, msg: ServerMsg) -> Option<ServerMsg> {
        match &msg {
            ServerMsg::Frame { tick, .. } => {
                let tick = *tick;
                let next = *self.next.get_or_insert(tick);
                if tick == next {
                    self.received.insert(tick);
                    self.next = Some(tick.plus(1));
                    return Some(msg);
                }
                if tick > next {
                    self.hold(tick, msg);
                }
                None
            }
            // The frames after an earlier checkpoint follow, on the stream.
            ServerMsg::Fallback { .. } => {
                *self = Self {
                    closed_to_datagrams: true,
                    ..Self::default()
                };
                Some(msg)
            }
            _ => Some(msg),
        }
    }

    /// A frame from a datagram; false if it was not taken (a repeat, too early, or too far
    /// ahead).
    pub(crate) fn from_datagram(&mut self, tick: Tick, frame: ServerMsg) -> bool {
        if self.closed_to_datagrams || self.next.is_none_or(|next| tick < next) {
            return false;
        }
        self.hold(tick, frame)
    }

    fn hold(&mut self, tick: Tick, frame: ServerMsg) -> bool {
        if self.ahead.contains_key(&tick) || self.ahead.len() >= MAX_AHEAD {
            return false;
        }
        // One too old for an acknowledgement is held all the same (the relay resends it).
        self.received.insert(tick);
        self.ahead.insert(tick, frame);
        true
    }

    /// The next frame in order, if it is here.
    pub(crate) fn ready(&mut self) -> Option<ServerMsg> {
        let next = self.next?;
        let frame = self.ahead.remove(&next)?;
        self.next = Some(next.plus(1));
        Some(frame)
    }

    /// Whether frames have started arriving (the stream's first set the order).
    pub(crate) fn started(&self) -> bool {
        self.next.is_some() && !self.closed_to_datagrams
    }

    /// What to acknowledge to the relay.
    pub(crate) fn ack(&self) -> Option<Ack> {
        self.received.ack()
    }
}
