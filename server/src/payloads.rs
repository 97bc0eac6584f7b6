//! Checkpoints and dumps, encoded once for every connection they are sent to: the parts of
//! one payload go to each joiner (a checkpoint) or fetcher (a dump) as the same run of
//! messages, so the match task keeps the run's encoding while any outbox or connection
//! still holds it, and every recipient shares those bytes instead of a copy of its own.

use bytes::Bytes;
use springlock_net::{PlayerId, ServerMsg, Tick};

/// Which payload a part belongs to. A payload never changes once whole: a checkpoint is
/// known by its tick and hash, a dump by its uploader and tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Payload {
    Checkpoint { tick: Tick, hash: u64 },
    Dump { player: PlayerId, tick: Tick },
}

impl Payload {
    /// The payload `msg` is a part of, if it is one.
    pub(crate) fn of(msg: &ServerMsg) -> Option<Self> {
        match *msg {
            ServerMsg::Checkpoint { tick, hash, .. } => Some(Payload::Checkpoint { tick, hash }),
            ServerMsg::Dump { player, tick, .. } => Some(Payload::Dump { player, tick }),
            _ => None,
        }
    }
}

/// The encoded payloads still held by some recipient.
#[derive(Debug, Default)]
pub(crate) struct SharedPayloads {
    held: Vec<(Payload, Bytes)>,
}

impl SharedPayloads {
    /// The encoding of `payload`'s parts, if some recipient still holds it.
    pub(crate) fn get(&self, payload: Payload) -> Option<Bytes> {
        let held = self.held.iter().find(|(p, _)| *p == payload);
        held.map(|(_, bytes)| bytes.clone())
    }

    /// Keeps `bytes`, the encoding of all of `payload`'s parts, for its next recipients.
    pub(crate) fn keep(&mut self, payload: Payload, bytes: Bytes) {
        self.held.retain(|(p, _)| *p != payload);
        self.held.push((payload, bytes));
    }

    /// Forgets the encodings no recipient holds any more (every copy written or dropped).
    pub(crate) fn forget_unheld(&mut self) {
        self.held.retain(|(_, bytes)| !bytes.is_unique());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use springlock_net::split;

    #[test]
    fn an_encoding_is_kept_while_a_recipient_holds_it() {
        let part = split(Bytes::from_static(b"snapshot")).remove(0);
        let msg = ServerMsg::Checkpoint {
            tick: Tick(9),
            hash: 7,
            part: part.clone(),
        };
        let payload = Payload::of(&msg).expect("a part");
        let other = ServerMsg::Dump {
            player: PlayerId(1),
            tick: Tick(9),
            part,
        };
        assert_ne!(Payload::of(&other), Some(payload));
        assert_eq!(Payload::of(&ServerMsg::PlayerLeft(PlayerId(0))), None);
        let mut shared = SharedPayloads::default();
        assert!(shared.get(payload).is_none());
        let sent = Bytes::from(vec![1u8; 1000]);
        shared.keep(payload, sent.clone());
        let again = shared.get(payload).expect("held");
        assert_eq!(again.as_ptr(), sent.as_ptr(), "the same bytes, not a copy");
        drop(again);
        shared.forget_unheld();
        assert!(shared.get(payload).is_some(), "a recipient still holds it");
        drop(sent);
        shared.forget_unheld();
        assert!(shared.get(payload).is_none(), "nobody does: forgotten");
    }
}
