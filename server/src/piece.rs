//! What a match queues for a connection, or writes to its socket: messages encoded once,
//! shared by every recipient.

use bytes::Bytes;
use std::sync::Arc;

/// What a match queues for a connection: messages encoded as on the wire, shared with every
/// other recipient. A run holding a payload's parts (a catch-up's checkpoint, dumps) is
/// several chunks, written one after the other: the messages around the parts, and each
/// part as its head and a view of the payload, so that no recipient's parts copy it.
#[derive(Clone, Debug)]
pub(crate) enum Piece {
    /// Messages in one run of bytes (a frame, most of the time).
    One(Bytes),
    /// A run in chunks.
    Chunks(Arc<[Bytes]>),
}

impl Piece {
    /// Its bytes, chunk after chunk.
    pub(crate) fn chunks(&self) -> &[Bytes] {
        match self {
            Piece::One(bytes) => std::slice::from_ref(bytes),
            Piece::Chunks(chunks) => chunks,
        }
    }
}
