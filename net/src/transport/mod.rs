//! How a session reaches the relay: any message pipe behind [`Transport`], polled without
//! blocking so it fits a game's own loop.

#[cfg(all(feature = "quic", not(target_family = "wasm")))]
mod frame_order;
mod memory;
#[cfg(all(feature = "quic", not(target_family = "wasm")))]
mod quic;
#[cfg(all(feature = "quic", not(target_family = "wasm")))]
mod quic_client;
#[cfg(all(feature = "quic", not(target_family = "wasm")))]
mod quic_config;
#[cfg(not(target_family = "wasm"))]
mod tcp;
#[cfg(all(feature = "tls", not(target_family = "wasm")))]
mod tls;
#[cfg(all(target_family = "wasm", target_os = "unknown"))]
mod websocket;

pub use memory::{MemoryRelay, MemoryTransport};
#[cfg(all(feature = "quic", not(target_family = "wasm")))]
pub use quic::QuicTransport;
#[cfg(all(feature = "quic", not(target_family = "wasm")))]
pub use quic_client::{QuicClient, QuicOptions, QuicSend};
#[cfg(all(feature = "quic", not(target_family = "wasm")))]
pub use quic_config::{quic_client_config, quic_transport_config};
#[cfg(not(target_family = "wasm"))]
pub use tcp::{TcpTransport, tcp_keepalive};
#[cfg(all(feature = "tls", not(target_family = "wasm")))]
pub use tls::{TlsClient, TlsSetupError, certificate_host, provider as tls_provider};
#[cfg(all(target_family = "wasm", target_os = "unknown"))]
pub use websocket::WebSocketTransport;

use crate::{ClientMsg, Error, ServerMsg, Traffic};

/// Most bytes a transport buffers for a relay that does not read: room for the largest
/// snapshot (a checkpoint upload queues whole) and a few megabytes of messages behind it.
#[cfg(not(target_family = "wasm"))]
const MAX_UNSENT: usize = springlock_sim::MAX_SNAPSHOT_BYTES + (4 << 20);

/// The protocol's name in TLS's ALPN on QUIC, which QUIC requires both ends to agree on.
pub const QUIC_ALPN: &[u8] = b"springlock/1";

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
