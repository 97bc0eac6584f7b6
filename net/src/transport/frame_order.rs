//! FrameOrder: a QUIC client's frames in tick order, whichever way each came (a datagram,
//! or the stream: before datagrams started, or resent because no datagram delivered it in
//! time), each handed on once. Frames go on ahead of stream messages sent before them that a
//! lost packet holds back; the relay resends every unacknowledged frame on the stream ahead
//! of a message that must follow them (a [`Peek::Barrier`](crate::Peek::Barrier)).

use crate::datagram::{Ack, Received};
use crate::{ServerMsg, Tick};
use std::collections::BTreeMap;

/// Frames from datagrams held ahead of a missing one, at most: about five seconds at 200
/// ticks a second. More are dropped unacknowledged, so the relay resends them on the stream.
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
    pub(crate) fn take_streamed(&mut self, msg: ServerMsg) -> Option<ServerMsg> {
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
    pub(crate) fn take_datagram(&mut self, tick: Tick, frame: ServerMsg) -> bool {
        if self.closed_to_datagrams || self.next.is_none_or(|next| tick < next) {
            return false;
        }
        // One refused stays unacknowledged, and comes again on the stream.
        if self.ahead.len() >= MAX_AHEAD {
            return false;
        }
        self.hold(tick, frame)
    }

    /// Holds a frame ahead of a missing one; false if it is a repeat. A stream's frame is
    /// always held: the relay counts it delivered.
    fn hold(&mut self, tick: Tick, frame: ServerMsg) -> bool {
        if self.ahead.contains_key(&tick) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(tick: u64) -> ServerMsg {
        ServerMsg::Frame {
            tick: Tick(tick),
            inputs: Vec::new(),
        }
    }

    fn ticks(order: &mut FrameOrder) -> Vec<u64> {
        std::iter::from_fn(|| order.ready())
            .map(|f| match f {
                ServerMsg::Frame { tick, .. } => tick.0,
                other => panic!("{other:?}"),
            })
            .collect()
    }

    #[test]
    fn frames_come_out_in_order_once_whichever_way_they_came() {
        let mut order = FrameOrder::default();
        assert!(
            !order.take_datagram(Tick(5), frame(5)),
            "before the stream's first"
        );
        assert_eq!(order.take_streamed(frame(3)), Some(frame(3)));
        assert!(order.started());
        assert!(order.take_datagram(Tick(5), frame(5)));
        assert!(!order.take_datagram(Tick(5), frame(5)), "a repeat");
        assert!(ticks(&mut order).is_empty(), "4 is missing");
        // The missing one, resent on the stream, lets the held one out behind it.
        assert_eq!(order.take_streamed(frame(4)), Some(frame(4)));
        assert_eq!(ticks(&mut order), [5]);
        assert_eq!(order.take_streamed(frame(5)), None, "already handed on");
        assert!(!order.take_datagram(Tick(4), frame(4)), "already handed on");
        let ack = order.ack().unwrap();
        assert_eq!(ack.highest, Tick(5));
        assert!((3..=5).all(|t| ack.covers(Tick(t))));
        // Other messages pass as they come.
        let ping = ServerMsg::Ping {
            nonce: 1,
            rtt_us: None,
        };
        assert_eq!(order.take_streamed(ping.clone()), Some(ping));
    }

    #[test]
    fn a_fallback_starts_the_order_again_on_the_stream_alone() {
        let mut order = FrameOrder::default();
        order.take_streamed(frame(10));
        assert!(order.take_datagram(Tick(12), frame(12)));
        let fallback = ServerMsg::Fallback { checkpoint: None };
        assert_eq!(order.take_streamed(fallback.clone()), Some(fallback));
        assert!(!order.started());
        assert_eq!(order.ack(), None);
        // The earlier checkpoint's frames follow on the stream, from its tick on.
        assert_eq!(order.take_streamed(frame(0)), Some(frame(0)));
        assert!(
            !order.take_datagram(Tick(1), frame(1)),
            "no datagrams after a fallback"
        );
        assert_eq!(order.take_streamed(frame(1)), Some(frame(1)));
        assert!(ticks(&mut order).is_empty());
    }
}
