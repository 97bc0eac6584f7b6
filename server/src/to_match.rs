//! What a connection tells its match's task, and how the task tells one connection from
//! another: the messages between the two, below both.

use bytes::Bytes;
use springlock_net::{ClientMsg, PlayerId, Refusal, Role};
use tokio::sync::{mpsc, oneshot};

/// A connection's number, unique within a server's run: tells a player's current connection
/// from one it has replaced by rejoining.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct ConnectionId(pub(crate) u64);

/// A player admitted: its slot, and the queue of what is sent to it, encoded.
pub(crate) type Admission = (PlayerId, mpsc::Receiver<Bytes>);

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
        /// The connection asking.
        conn: ConnectionId,
        /// Where the match answers: the slot and the outbox, or why not.
        reply: oneshot::Sender<Result<Admission, Refusal>>,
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
    /// The connection is gone (closed, unreadable, or too slow).
    Gone {
        /// Whose.
        player: PlayerId,
        /// Which connection.
        conn: ConnectionId,
    },
}
