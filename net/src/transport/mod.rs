//! How a session reaches the relay: any message pipe behind [`Transport`], polled without
//! blocking so it fits a game's own loop.

mod memory;
mod tcp;

pub use memory::{MemoryRelay, MemoryTransport};
pub use tcp::TcpTransport;

use crate::{ClientMsg, Error, ServerMsg, Traffic};

/// A message pipe to the relay. Neither call may block.
pub trait Transport: Send {
    /// Queues a message for sending.
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error>;
    /// The next message received, if one is complete; an error means the pipe is gone.
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error>;
    /// Bytes sent and received so far, as they crossed (or would cross) the wire.
    fn traffic(&self) -> Traffic;
}
