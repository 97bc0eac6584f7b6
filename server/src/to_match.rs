//! What a connection tells its match's task, and how the task tells one connection from
//! another: the messages between the two, below both.

use crate::piece::Piece;
use springlock_net::{ClientMsg, CloseReason, PlayerId, Role};
use std::sync::Arc;
use tokio::sync::oneshot;

/// A connection's number, unique within a server's run: tells a player's current connection
/// from one it has replaced by rejoining.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct ConnectionId(pub(crate) u64);

/// A player admitted: its slot, the queue of what is sent to it (encoded), and what its
/// connection may still send (which its match tops up).
pub(crate) type Admission = (
    PlayerId,
    crate::queue::Receiver<Piece>,
    Arc<crate::upkeep::Allowance>,
);

/// What a connection tells its match. `conn` says which connection speaks, so that what a
/// replaced or closed connection still had in flight is ignored.
#[derive(Debug)]
pub(crate) enum ToMatch {
    /// A hello that passed the connection's checks (version, name, token).
    Join {
        /// The player's name.
        name: String,
        /// The slot to take back, if any.
        rejoin: Option<PlayerId>,
        /// Playing or watching, as its token says.
        role: Role,
        /// The digest of the settings its token binds, if it binds any.
        settings: Option<[u8; 32]>,
        /// When its token expired, if it has: then it may only take back its own slot, and
        /// only if the token expired during this match.
        expired: Option<std::time::SystemTime>,
        /// The connection asking.
        conn: ConnectionId,
        /// Where the match answers: the slot and the outbox, or why not.
        reply: oneshot::Sender<Result<Admission, CloseReason>>,
    },
    /// A joined player's message, for [`crate::Match::handle`].
    Message {
        /// Whose.
        player: PlayerId,
        /// Through which connection.
        conn: ConnectionId,
        /// What it said.
        msg: ClientMsg,
    },
    /// The connection, now on its match's shard, shares its socket: the match may write
    /// to it directly.
    Writer {
        /// Whose.
        player: PlayerId,
        /// Which connection.
        conn: ConnectionId,
        /// The match's side of the socket.
        writer: crate::shared_socket::Writer,
    },
    /// The connection is gone (closed, unreadable, or too slow).
    Gone {
        /// Whose.
        player: PlayerId,
        /// Which connection.
        conn: ConnectionId,
    },
}

impl ToMatch {
    /// An input or a hash report: what every player sends every tick, which the match
    /// handles without reading the clock.
    pub(crate) fn is_routine(&self) -> bool {
        matches!(
            self,
            ToMatch::Message {
                msg: ClientMsg::Input { .. } | ClientMsg::Hashes { .. },
                ..
            }
        )
    }
}
