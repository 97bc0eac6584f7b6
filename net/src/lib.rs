//! springlock-net: the wire protocol between peers and the relay.
//!
//! Only the players' force inputs and state hashes cross the wire; every peer runs
//! [`springlock_sim`] itself. [`message`] defines what is said, [`codec`] how it is framed,
//! [`transport`] how it travels; [`Session`] is what a game embeds, and [`Lockstep`] runs the
//! simulation in step with it.

pub mod codec;
mod error;
pub mod lockstep;
pub mod message;
pub mod session;
pub mod transport;

pub use lockstep::{Lockstep, diff_dumps, force};
pub use session::{Event, JoinRequest, Session, SessionError};
pub use transport::{MemoryRelay, MemoryTransport, TcpTransport, Transport};

pub use codec::{Codec, DEFAULT_MAX_FRAME, encoded_len};
pub use error::Error;
pub use message::{
    ClientMsg, Force, MAX_NAME_LEN, NodeId, PROTOCOL_VERSION, PlayerId, Refusal, ServerMsg, Tick,
    Token, Vec3Bits, Welcome,
};
pub use springlock_sim as sim;

/// The server side's codec: reads client messages, writes server messages.
pub type ServerCodec = Codec<ClientMsg, ServerMsg>;
/// The client side's codec.
pub type ClientCodec = Codec<ServerMsg, ClientMsg>;
