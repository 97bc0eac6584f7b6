//! QUIC players (`--quic-bind`): a QUIC connection (TLS 1.3, the relay's certificate) whose
//! one bidirectional stream carries the protocol exactly as a TCP socket does, served by the
//! same connection code: the same hello, tokens, limits, rate, outbox and closing reasons, in the
//! same matches. A lost packet delays only until QUIC's own loss detection resends it (about
//! a round trip), where TCP may wait out its retransmission timeout (200 ms at least on
//! Linux).
//!
//! The handshake and the opening of the stream run on the listener's runtime within the
//! handshake timeout; the stream then moves to its match's shard. quinn's streams belong to
//! no runtime, but its endpoint and connection drivers (the packets' cryptography included)
//! run on the listener's, one thread for every QUIC connection, and wake the shards' tasks
//! across threads: a relay with many QUIC players wants that thread to itself.

use crate::Tls;
use crate::handshakes::Handshakes;
use crate::quic_stream::{CLOSE_LINGER, QuicStream};
use crate::registry::Registry;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Semaphore, mpsc};
use tracing::debug;

/// The QUIC endpoint: its UDP socket (already bound) and the certificate it presents.
#[derive(Clone, Debug)]
pub struct Quic {
    /// The bound socket.
    pub socket: Arc<std::net::UdpSocket>,
    /// The relay's certificate: the same as TLS's when the relay has both.
    pub tls: Tls,
    /// Inputs and frames by datagram, each repeating this many earlier unacknowledged
    /// frames (clients choose their own for inputs); None: everything on the stream.
    pub datagrams: Option<u8>,
}

/// Unvalidated QUIC handshakes are retried once more than a `1 / RETRY_WHEN` share of the
/// handshake limit is under way.
const RETRY_WHEN: usize = 4;

/// What a connection buffers of datagrams each way: a few hundred small ones, so that a
/// flood costs little; what does not fit is dropped, as the network might.
const DATAGRAM_BUFFER: usize = 64 << 10;

/// Accepts QUIC connections on `endpoint` until shutdown; each whose client opens its stream
/// in time goes to `admitted`, with the client's address. At shutdown it waits (a few
/// seconds at most) for the matches' goodbyes to be acknowledged before it closes what is
/// left.
pub(crate) async fn serve(
    endpoint: quinn::Endpoint,
    registry: Arc<Registry>,
    handshakes: Arc<Handshakes>,
    admitted: mpsc::Sender<(QuicStream, SocketAddr)>,
) {
    // Handshakes under way have a limit as large as the connection limit, as WebSocket
    // upgrades do: a crowd of half-open connections cannot hold unbounded memory.
    let most = registry.config.max_connections;
    let opening = Arc::new(Semaphore::new(most));
    let datagrams = registry.config.quic.as_ref().and_then(|q| q.datagrams);
    loop {
        let incoming = tokio::select! {
            incoming = endpoint.accept() => incoming,
            () = registry.shutdown.cancelled() => break,
        };
        let Some(incoming) = incoming else { break };
        // A UDP source address can be forged: it is counted against its address's limit
        // only once validated, and while many handshakes are under way an unvalidated one
        // is asked to prove it (a Retry, one round trip) before it costs any cryptography.
        let crowded = opening.available_permits() < most - most / RETRY_WHEN;
        if crowded && !incoming.remote_address_validated() && incoming.may_retry() {
            registry.stats.quic_retries.inc();
            let _ = incoming.retry();
            continue;
        }
        let peer = incoming.remote_address();
        let validated = incoming.remote_address_validated().then_some(peer);
        let Some(handshake) = handshakes.begin(validated) else {
            registry.stats.count_closed("handshakes_per_address");
            incoming.refuse();
            continue;
        };
        let Ok(permit) = opening.clone().try_acquire_owned() else {
            registry
                .stats
                .count_closing(&springlock_net::CloseReason::Unavailable);
            incoming.refuse();
            continue;
        };
        let (registry, admitted) = (registry.clone(), admitted.clone());
        registry.tracker.clone().spawn(async move {
            let opened = async {
                let conn = incoming.await?;
                let stream = conn.accept_bi().await?;
                let stats = registry.stats.clone();
                Ok::<_, quinn::ConnectionError>(QuicStream::new(conn, stream, stats, datagrams))
            };
            let opened = tokio::time::timeout(registry.config.handshake_timeout, opened);
            let stream = tokio::select! {
                opened = opened => match opened {
                    Ok(Ok(stream)) => stream,
                    Ok(Err(e)) => {
                        registry.stats.count_closed("quic_handshake");
                        return debug!(?peer, cause = %e, "QUIC connection failed");
                    }
                    Err(_) => {
                        registry.stats.count_closed("quic_timeout");
                        return debug!(?peer, "no QUIC stream in time");
                    }
                },
                () = registry.shutdown.cancelled() => return,
            };
            drop((permit, handshake));
            let _ = admitted.send((stream, peer)).await;
        });
    }
    // Every match is ending now, its goodbye on its way: let those be read.
    let goodbyes = registry.config.write_timeout + CLOSE_LINGER + Duration::from_secs(1);
    let _ = tokio::time::timeout(goodbyes, async {
        while endpoint.open_connections() > 0 {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    endpoint.close(0u32.into(), b"shutting down");
    let _ = tokio::time::timeout(CLOSE_LINGER, endpoint.wait_idle()).await;
}

/// The endpoint on the bound socket (made before the server starts, so that a socket it
/// cannot use fails the start): one bidirectional stream per connection, none the other
/// way, datagrams within small buffers, the windows and loss detection both ends share
/// (`springlock_net::quic_transport_config`); idle connections time out.
pub(crate) fn endpoint(quic: &Quic) -> std::io::Result<quinn::Endpoint> {
    let crypto = quinn::crypto::rustls::QuicServerConfig::try_from(quic.tls.quic())
        .map_err(std::io::Error::other)?;
    let mut config = quinn::ServerConfig::with_crypto(Arc::new(crypto));
    config.transport_config(Arc::new(transport(quic.datagrams.is_some())));
    let socket = quic.socket.try_clone()?;
    let runtime = quinn::default_runtime().ok_or_else(|| std::io::Error::other("no runtime"))?;
    quinn::Endpoint::new(
        quinn::EndpointConfig::default(),
        Some(config),
        socket,
        runtime,
    )
}

fn transport(datagrams: bool) -> quinn::TransportConfig {
    let mut transport = springlock_net::quic_transport_config();
    let idle = quinn::IdleTimeout::try_from(Duration::from_secs(30)).expect("a QUIC timeout");
    transport
        .max_concurrent_bidi_streams(1u32.into())
        .max_concurrent_uni_streams(0u32.into())
        // Without datagrams, clients learn that the relay takes none, and send none.
        .datagram_receive_buffer_size(datagrams.then_some(DATAGRAM_BUFFER))
        .datagram_send_buffer_size(DATAGRAM_BUFFER)
        .max_idle_timeout(Some(idle));
    transport
}
