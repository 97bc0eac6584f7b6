//! WebSocket players (`--ws-bind`): browsers cannot open TCP sockets, so the relay also
//! speaks the protocol in binary WebSocket messages; with `--tls`, over TLS (`wss://`).
//!
//! Each connection is upgraded here, on the listener's runtime, within the handshake timeout
//! and under the connection limit, then bridged to an in-memory stream that the relay serves
//! exactly as it serves a TCP socket: the same hello, tokens, limits, rate limits, outboxes
//! and closing reasons, in the same matches. The bytes are those of TCP (a LEB128 length and a
//! bincode body per message). Each binary message from the relay holds whole messages; a
//! client's binary messages may cut the stream anywhere. A text message is no part of the
//! protocol and closes the connection (1003), as does a message beyond the message limit
//! (1009).

use crate::Movable;
use crate::registry::Registry;
use bytes::BytesMut;
use futures_util::{SinkExt, StreamExt};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream};
use tokio::net::TcpStream;
use tokio::sync::{Semaphore, mpsc};
use tokio_rustls::server::TlsStream;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::protocol::{CloseFrame, WebSocketConfig};
use tokio_tungstenite::tungstenite::{Error as WsError, Message};
use tokio_util::either::Either;
use tracing::debug;

/// Bytes the bridge's in-memory stream holds each way: what the relay sees as the socket's
/// buffer (a stalled browser fills it, and then the relay's slow-reader rules apply).
const BRIDGE_BUFFER: usize = 64 * 1024;

/// The longest length prefix of a message (LEB128, four bytes).
const MAX_PREFIX: usize = 4;

/// How a client's side of the bridge ended.
enum Up {
    /// The client closed, or broke the protocol: close with this code now.
    Client(CloseCode),
    /// The relay stopped reading: what it wrote before (a refusal, its goodbye) still goes.
    RelayGone,
}

/// Accepts WebSocket connections on `listener` until shutdown; each upgraded one goes to
/// `admitted` as the relay's end of its bridge, with the client's address.
pub(crate) async fn serve(
    listener: Arc<std::net::TcpListener>,
    registry: Arc<Registry>,
    admitted: mpsc::Sender<(DuplexStream, SocketAddr)>,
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
        let (registry, admitted) = (registry.clone(), admitted.clone());
        registry.tracker.clone().spawn(async move {
            let config = &registry.config;
            // The limit is on a message's body; its length prefix comes on top.
            let largest = config.max_message + MAX_PREFIX;
            let limits = WebSocketConfig::default()
                .max_message_size(Some(largest))
                .max_frame_size(Some(largest));
            // TLS first, if the relay has it, both within the handshake timeout.
            let upgrade = async {
                let stream = match &config.tls {
                    Some(tls) => Either::Left(tls.accept(stream, &registry.stats).await?),
                    None => Either::Right(stream),
                };
                let upgrade = tokio_tungstenite::accept_async_with_config(stream, Some(limits));
                Some(upgrade.await)
            };
            let upgrade = tokio::time::timeout(config.handshake_timeout, upgrade);
            let ws = tokio::select! {
                upgraded = upgrade => match upgraded {
                    Ok(Some(Ok(ws))) => ws,
                    Ok(Some(Err(e))) => return debug!(?peer, cause = %e, "not a WebSocket"),
                    Ok(None) => return,
                    Err(_) => return debug!(?peer, "WebSocket upgrade timed out"),
                },
                () = registry.shutdown.cancelled() => return,
            };
            drop(permit);
            let (relay_end, bridge_end) = tokio::io::duplex(BRIDGE_BUFFER);
            if admitted.send((relay_end, peer)).await.is_err() {
                return;
            }
            bridge(ws, bridge_end, &registry).await;
        });
    }
}

/// A WebSocket's stream: over TLS, or plain TCP.
type WsStream = Either<TlsStream<Movable<TcpStream>>, TcpStream>;

/// Carries bytes between the client's WebSocket and the relay's end of `stream` until either
/// side ends, then closes the WebSocket saying why.
async fn bridge(ws: WebSocketStream<WsStream>, stream: DuplexStream, registry: &Registry) {
    let (mut to_client, mut from_client) = ws.split();
    let (mut from_relay, mut to_relay) = tokio::io::split(stream);
    let write_timeout = registry.config.write_timeout;
    let up = async {
        while let Some(msg) = from_client.next().await {
            match msg {
                Ok(Message::Binary(bytes)) => {
                    if to_relay.write_all(&bytes).await.is_err() {
                        return Up::RelayGone;
                    }
                }
                Ok(Message::Text(_)) => return Up::Client(CloseCode::Unsupported),
                Ok(Message::Close(_)) => break,
                Ok(_) => {}
                Err(WsError::Capacity(_)) => return Up::Client(CloseCode::Size),
                Err(_) => return Up::Client(CloseCode::Protocol),
            }
        }
        Up::Client(CloseCode::Normal)
    };
    let down = async {
        let mut buf = BytesMut::with_capacity(16 * 1024);
        loop {
            buf.reserve(16 * 1024);
            match from_relay.read_buf(&mut buf).await {
                Ok(0) | Err(_) => return CloseCode::Normal,
                Ok(_) => {}
            }
            let whole = springlock_net::whole_messages(&buf);
            if whole == 0 {
                continue;
            }
            let msg = Message::Binary(buf.split_to(whole).freeze());
            // A browser that does not read is cut off as the relay cuts off a TCP client.
            match tokio::time::timeout(write_timeout, to_client.send(msg)).await {
                Ok(Ok(())) => {}
                _ => return CloseCode::Away,
            }
        }
    };
    // At shutdown the relay ends the connection after its goodbye, which `down` forwards;
    // a client still sending when the relay closes still gets what the relay wrote.
    let code = {
        tokio::pin!(down);
        tokio::select! {
            up = up => match up {
                Up::Client(code) => code,
                Up::RelayGone => (&mut down).await,
            },
            code = &mut down => code,
        }
    };
    let _ = to_relay.shutdown().await;
    let close = Message::Close(Some(CloseFrame {
        code,
        reason: "".into(),
    }));
    let _ = tokio::time::timeout(Duration::from_secs(1), to_client.send(close)).await;
}
