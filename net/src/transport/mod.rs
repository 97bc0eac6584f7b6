//! How a session reaches the relay: any message pipe behind [`Transport`], polled without
//! blocking so it fits a game's own loop.

mod memory;
#[cfg(not(target_family = "wasm"))]
mod tcp;
#[cfg(all(feature = "tls", not(target_family = "wasm")))]
mod tls;
#[cfg(all(target_family = "wasm", target_os = "unknown"))]
mod websocket;

pub use memory::{MemoryRelay, MemoryTransport};
#[cfg(not(target_family = "wasm"))]
pub use tcp::TcpTransport;
#[cfg(all(feature = "tls", not(target_family = "wasm")))]
pub use tls::{TlsClient, TlsSetupError, provider as tls_provider};
#[cfg(all(target_family = "wasm", target_os = "unknown"))]
pub use websocket::WebSocketTransport;

use crate::{ClientMsg, Error, ServerMsg, Traffic};

/// A message pipe to the relay. Neither call may block.
pub trait Transport: MaybeSend {
    /// Queues a message for sending.
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error>;
    /// The next message received, if one is complete; an error means the pipe is gone.
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error>;
    /// Bytes sent and received so far, as they crossed (or would cross) the wire: the
    /// protocol's bytes, before any encryption the transport adds.
    fn traffic(&self) -> Traffic;
}

/// `Send` where threads are: a browser's WebSocket lives on its page's one thread.
#[cfg(not(target_family = "wasm"))]
pub trait MaybeSend: Send {}
#[cfg(not(target_family = "wasm"))]
impl<T: Send> MaybeSend for T {}
/// `Send` where threads are: a browser's WebSocket lives on its page's one thread.
#[cfg(target_family = "wasm")]
pub trait MaybeSend {}
#[cfg(target_family = "wasm")]
impl<T> MaybeSend for T {}
