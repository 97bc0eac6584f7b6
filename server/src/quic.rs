//! QUIC players (`--quic-bind`): a QUIC connection (TLS 1.3, the relay's certificate) whose
//! one bidirectional stream carries the protocol exactly as a TCP socket does, served by the
//! same connection code: the same hello, tokens, limits, rate, outbox and refusals, in the
//! same matches. A lost packet delays only until QUIC's own loss detection resends it (about
//! a round trip), where TCP may wait out its retransmission timeout (200 ms at least on
//! Linux).
//!
//! The handshake and the opening of the stream run on the listener's runtime within the
//! handshake timeout; the stream then moves to its match's shard (quinn's streams belong to
//! no runtime: the endpoint's driver wakes whichever task polls them).

use crate::Tls;
use crate::listener::Socket;
use crate::registry::Registry;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::mpsc;
use tracing::debug;

/// How long a closed stream's last bytes (a refusal, the match's end) may take to be
/// acknowledged before the connection is closed under them.
const CLOSE_LINGER: Duration = Duration::from_secs(2);

/// The QUIC endpoint: its UDP socket (already bound) and the certificate it presents.
#[derive(Clone, Debug)]
pub struct Quic {
    /// The bound socket.
    pub socket: Arc<std::net::UdpSocket>,
    /// The relay's certificate: the same as TLS's when the relay has both.
    pub tls: Tls,
}

/// Accepts QUIC connections until shutdown; each whose client opens its stream in time goes
/// to `admitted`, with the client's address.
pub(crate) async fn serve(
    quic: Quic,
    registry: Arc<Registry>,
    admitted: mpsc::Sender<(QuicStream, SocketAddr)>,
) {
    let endpoint = match endpoint(&quic, &registry) {
        Ok(endpoint) => endpoint,
        Err(e) => {
            tracing::error!(cause = %e, "the QUIC endpoint cannot be used");
            return;
        }
    };
    loop {
        let incoming = tokio::select! {
            incoming = endpoint.accept() => incoming,
            () = registry.shutdown.cancelled() => break,
        };
        let Some(incoming) = incoming else { break };
        let (registry, admitted) = (registry.clone(), admitted.clone());
        registry.tracker.clone().spawn(async move {
            let peer = incoming.remote_address();
            let opened = async {
                let conn = incoming.await?;
                let (send, recv) = conn.accept_bi().await?;
                Ok::<_, quinn::ConnectionError>(QuicStream { conn, send, recv })
            };
            let opened = tokio::time::timeout(registry.config.handshake_timeout, opened);
            let stream = tokio::select! {
                opened = opened => match opened {
                    Ok(Ok(stream)) => stream,
                    Ok(Err(e)) => return debug!(?peer, cause = %e, "QUIC connection failed"),
                    Err(_) => {
                        registry.stats.refuse("quic_timeout");
                        return debug!(?peer, "no QUIC stream in time");
                    }
                },
                () = registry.shutdown.cancelled() => return,
            };
            let _ = admitted.send((stream, peer)).await;
        });
    }
    // Connections still open were told by their matches; this tells the rest.
    endpoint.close(0u32.into(), b"shutting down");
    let _ = tokio::time::timeout(CLOSE_LINGER, endpoint.wait_idle()).await;
}

/// The endpoint on the bound socket: one bidirectional stream per connection, none the other
/// way, no unreliable datagrams (yet); idle connections time out as TCP keep-alives would.
fn endpoint(quic: &Quic, registry: &Registry) -> std::io::Result<quinn::Endpoint> {
    let crypto = quinn::crypto::rustls::QuicServerConfig::try_from(quic.tls.quic())
        .map_err(std::io::Error::other)?;
    let mut config = quinn::ServerConfig::with_crypto(Arc::new(crypto));
    let mut transport = quinn::TransportConfig::default();
    transport
        .max_concurrent_bidi_streams(1u32.into())
        .max_concurrent_uni_streams(0u32.into())
        .datagram_receive_buffer_size(None)
        .max_idle_timeout(Some(
            quinn::IdleTimeout::try_from(Duration::from_secs(30)).expect("30 s is a QUIC timeout"),
        ));
    config.transport_config(Arc::new(transport));
    // At most as many handshakes under way as connections allowed.
    config.max_incoming(registry.config.max_connections);
    let socket = quic.socket.try_clone()?;
    let runtime = quinn::default_runtime().ok_or_else(|| std::io::Error::other("no runtime"))?;
    quinn::Endpoint::new(
        quinn::EndpointConfig::default(),
        Some(config),
        socket,
        runtime,
    )
}

/// One QUIC connection's stream, read and written as a socket.
pub struct QuicStream {
    conn: quinn::Connection,
    send: quinn::SendStream,
    recv: quinn::RecvStream,
}

impl AsyncRead for QuicStream {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        AsyncRead::poll_read(Pin::new(&mut self.get_mut().recv), cx, buf)
    }
}

impl AsyncWrite for QuicStream {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        AsyncWrite::poll_write(Pin::new(&mut self.get_mut().send), cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        AsyncWrite::poll_flush(Pin::new(&mut self.get_mut().send), cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        AsyncWrite::poll_shutdown(Pin::new(&mut self.get_mut().send), cx)
    }
}

/// A QUIC stream moves between runtimes as it is.
impl Socket for QuicStream {
    type Moving = Self;
    fn detach(self) -> std::io::Result<Self> {
        Ok(self)
    }
    fn attach(moving: Self) -> std::io::Result<Self> {
        Ok(moving)
    }
}

/// Closing a QUIC connection discards what its peer has not acknowledged, so the
/// connection is closed only once the stream's last bytes are (or after [`CLOSE_LINGER`]).
impl Drop for QuicStream {
    fn drop(&mut self) {
        let _ = self.send.finish();
        let (conn, acknowledged) = (self.conn.clone(), self.send.stopped());
        let close = async move {
            let _ = tokio::time::timeout(CLOSE_LINGER, acknowledged).await;
            conn.close(0u32.into(), b"");
        };
        match tokio::runtime::Handle::try_current() {
            Ok(runtime) => drop(runtime.spawn(close)),
            Err(_) => self.conn.close(0u32.into(), b""),
        }
    }
}
