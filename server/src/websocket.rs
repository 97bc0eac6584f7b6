//! WebSocket players (`--ws-bind`): browsers cannot open TCP sockets, so the relay also
//! speaks the protocol in binary WebSocket messages; with `--tls`, over TLS (`wss://`).
//!
//! Each connection is upgraded here, on the listener's runtime, within the handshake timeout
//! and under the connection limit, then served as a socket (`WsSocket`) exactly as a TCP
//! socket is: the same hello, tokens, limits, rate limits, outboxes and closing reasons, in
//! the same matches, and after its hello on its match's shard. The bytes are those of TCP (a
//! LEB128 length and a bincode body per message). Each binary message from the relay holds
//! whole messages; a client's binary messages may cut the stream anywhere. A text message is
//! no part of the protocol and closes the connection (1003), as does a message beyond the
//! message limit (1009).

use crate::admit::Admit;
use crate::listener::Socket;
use crate::registry::Registry;
use crate::ws_socket::WsSocket;
use crate::{Movable, Tls};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Semaphore;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tracing::debug;

/// The longest length prefix of a message (LEB128, four bytes).
const MAX_PREFIX: usize = 4;

/// How much a WebSocket reads at once. tungstenite zero-fills its read buffer's free room
/// before every read (snapview/tungstenite-rs#547); at its default of 128 KiB that was three
/// quarters of the relay's instructions over WebSocket (callgrind, 20 x 4 at 30 Hz). A
/// large message is still read whole, 4 KiB at a time.
pub const WS_READ_BUFFER: usize = 4 << 10;

/// Accepts WebSocket connections on `listener` until shutdown; each upgraded one is
/// admitted, with the client's address.
pub(crate) async fn serve(
    listener: Arc<std::net::TcpListener>,
    registry: Arc<Registry>,
    admit: Arc<Admit>,
) {
    let listener = match listener
        .try_clone()
        .and_then(|l| {
            l.set_nonblocking(true)?;
            Ok(l)
        })
        .and_then(tokio::net::TcpListener::from_std)
    {
        Ok(listener) => listener,
        Err(e) => {
            tracing::error!(cause = %e, "the WebSocket listener cannot be used");
            return;
        }
    };
    // Upgrades under way have a limit as large as the connection limit, so that a crowd of
    // half-open handshakes cannot hold unbounded memory.
    let upgrading = Arc::new(Semaphore::new(registry.config.max_connections));
    loop {
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            () = registry.shutdown.cancelled() => return,
        };
        let (stream, peer) = match accepted {
            Ok(accepted) => accepted,
            Err(e) => {
                tracing::warn!(cause = %e, "WebSocket accept failed; backing off");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(permit) = upgrading.clone().try_acquire_owned() else {
            continue;
        };
        crate::listener::tune(&stream);
        let (registry, admit) = (registry.clone(), admit.clone());
        registry.tracker.clone().spawn(async move {
            let config = &registry.config;
            // TLS first, if the relay has it, both within the handshake timeout.
            let upgrade = async {
                match &config.tls {
                    Some(tls) => upgrade_tls(tls, stream, &registry, &admit, peer).await,
                    None => upgrade(stream, &registry, &admit, peer).await,
                }
            };
            let upgrade = tokio::time::timeout(config.handshake_timeout, upgrade);
            tokio::select! {
                upgraded = upgrade => if upgraded.is_err() {
                    debug!(?peer, "WebSocket upgrade timed out");
                },
                () = registry.shutdown.cancelled() => {}
            }
            drop(permit);
        });
    }
}

/// TLS, then the upgrade.
async fn upgrade_tls(
    tls: &Tls,
    stream: tokio::net::TcpStream,
    registry: &Registry,
    admit: &Admit,
    peer: std::net::SocketAddr,
) {
    if let Some(stream) = tls.accept(stream, &registry.stats).await {
        upgrade(stream, registry, admit, peer).await;
    }
}

/// The upgrade, then the connection's admission.
async fn upgrade<S: Socket>(
    stream: S,
    registry: &Registry,
    admit: &Admit,
    peer: std::net::SocketAddr,
) {
    // The limit is on a message's body; its length prefix comes on top.
    let largest = registry.config.max_message + MAX_PREFIX;
    let limits = WebSocketConfig::default()
        .read_buffer_size(WS_READ_BUFFER)
        .max_message_size(Some(largest))
        .max_frame_size(Some(largest));
    let upgrade = tokio_tungstenite::accept_async_with_config(Movable::new(stream), Some(limits));
    match upgrade.await {
        Ok(ws) => admit.connection(WsSocket::new(ws), Some(peer)),
        Err(e) => debug!(?peer, cause = %e, "not a WebSocket"),
    }
}
