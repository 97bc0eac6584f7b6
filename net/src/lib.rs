//! springlock-net: the wire protocol between peers and the relay.
//!
//! Only the players' force inputs and state hashes cross the wire; every peer runs
//! [`springlock_sim`] itself. [`message`] defines what is said, [`codec`] how it is framed.
//! The client session comes next.

pub mod codec;
mod error;
pub mod message;

pub use codec::{Codec, DEFAULT_MAX_FRAME, encoded_len};
pub use error::Error;
pub use message::{
    ClientMsg, Force, MAX_NAME_LEN, NodeId, PROTOCOL_VERSION, PlayerId, Refusal, ServerMsg, Tick,
    Token, Welcome,
};
pub use springlock_sim as sim;

/// The server side's codec: reads client messages, writes server messages.
pub type ServerCodec = Codec<ClientMsg, ServerMsg>;
/// The client side's codec.
pub type ClientCodec = Codec<ServerMsg, ClientMsg>;
