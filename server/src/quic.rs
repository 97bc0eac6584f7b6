//! QUIC players (`--quic-bind`): a QUIC connection (TLS 1.3, the relay's certificate) whose
//! one bidirectional stream carries the protocol exactly as a TCP socket does, served by the
//! same connection code: the same hello, tokens, limits, rate, outbox and closing reasons, in the
//! same matches. A lost packet delays only until QUIC's own loss detection resends it (about
//! a round trip), where TCP may wait out its retransmission timeout (200 ms at least on
//! Linux).
//!
//! Each shard has an endpoint of its own on the QUIC port (see `quic_route.rs`), which takes
//! the connections whose packets the kernel routes to it: their handshakes, streams,
//! datagrams, cryptography and drivers all run on that shard, and a client that routes by its
//! match's key is on its match's shard from its first packet, so no message between its
//! connection and its match crosses threads. The listener's thread does no QUIC work.

use crate::Tls;
use crate::admit::Admit;
use crate::handshakes::Handshakes;
use crate::quic_route::ShardIds;
use crate::quic_stream::{CLOSE_LINGER, QuicStream};
use crate::registry::Registry;
use crate::shards::Shards;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::runtime::Handle;
use tokio::sync::Semaphore;
use tracing::debug;

/// The QUIC endpoint: its UDP socket (already bound) and the certificate it presents.
#[derive(Clone, Debug)]
pub struct Quic {
    /// The bound socket: bound by [`Quic::bind`], every shard serves QUIC; a socket bound
    /// otherwise is served by one.
    pub socket: Arc<std::net::UdpSocket>,
    /// The relay's certificate: the same as TLS's when the relay has both.
    pub tls: Tls,
    /// Inputs and frames by datagram, each repeating this many earlier unacknowledged
    /// frames (clients choose their own for inputs); None: everything on the stream.
    pub datagrams: Option<u8>,
}

impl Quic {
    /// Binds `addr` so that each shard can bind a socket beside it (`SO_REUSEPORT`; on Linux).
    pub fn bind(addr: SocketAddr) -> std::io::Result<Arc<std::net::UdpSocket>> {
        crate::quic_route::bind(addr).map(Arc::new)
    }
}

/// Unvalidated QUIC handshakes are retried once more than a `1 / RETRY_WHEN` share of the
/// handshake limit is under way.
const RETRY_WHEN: usize = 4;

/// What a connection buffers of datagrams each way: a few hundred small ones, so that a
/// flood costs little; what does not fit is dropped, as the network might.
const DATAGRAM_BUFFER: usize = 64 << 10;

/// Serves each endpoint on its shard, its handshakes and its connections' tasks there.
pub(crate) fn serve(
    endpoints: Vec<(Handle, quinn::Endpoint)>,
    registry: &Arc<Registry>,
    handshakes: &Arc<Handshakes>,
    admit: &Arc<Admit>,
) {
    // Handshakes under way have a limit as large as the connection limit, as WebSocket
    // upgrades do: a crowd of half-open connections cannot hold unbounded memory.
    let opening = Arc::new(Semaphore::new(registry.config.max_connections));
    for (shard, endpoint) in endpoints {
        let (registry, handshakes) = (registry.clone(), handshakes.clone());
        let accept = accept(
            endpoint,
            registry.clone(),
            handshakes,
            admit.clone(),
            opening.clone(),
        );
        registry.tracker.spawn_on(accept, &shard);
    }
}

/// Accepts QUIC connections on `endpoint` until shutdown; each whose client opens its stream
/// in time is admitted, with the client's address. At shutdown it waits (a few seconds at
/// most) for the matches' goodbyes to be acknowledged before it closes what is left.
async fn accept(
    endpoint: quinn::Endpoint,
    registry: Arc<Registry>,
    handshakes: Arc<Handshakes>,
    admit: Arc<Admit>,
    opening: Arc<Semaphore>,
) {
    let most = registry.config.max_connections;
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
        let (registry, admit) = (registry.clone(), admit.clone());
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
            admit.connection(stream, Some(peer));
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

/// An endpoint per shard, each on its own socket and made on its shard's runtime (made before
/// the server starts, so that a socket it cannot use fails the start): one bidirectional
/// stream per connection, none the other way, datagrams within small buffers, the windows and
/// loss detection both ends share (`springlock_net::quic_transport_config`); idle
/// connections time out.
pub(crate) fn endpoints(
    quic: &Quic,
    shards: &Shards,
) -> std::io::Result<Vec<(Handle, quinn::Endpoint)>> {
    let crypto = quinn::crypto::rustls::QuicServerConfig::try_from(quic.tls.quic())
        .map_err(std::io::Error::other)?;
    let mut config = quinn::ServerConfig::with_crypto(Arc::new(crypto));
    config.transport_config(Arc::new(transport(quic.datagrams.is_some())));
    let sockets = crate::quic_route::sockets(&quic.socket, shards.handles().len())?;
    let count = sockets.len() as u32;
    let mut endpoints = Vec::with_capacity(sockets.len());
    for ((shard, socket), handle) in (0..).zip(sockets).zip(shards.handles()) {
        let mut endpoint_config = quinn::EndpointConfig::default();
        endpoint_config.cid_generator(move || {
            Box::new(ShardIds {
                shard,
                shards: count,
            })
        });
        // The endpoint's socket and driver belong to the runtime it is made on.
        let _on_shard = handle.enter();
        let runtime =
            quinn::default_runtime().ok_or_else(|| std::io::Error::other("no runtime"))?;
        let endpoint =
            quinn::Endpoint::new(endpoint_config, Some(config.clone()), socket, runtime)?;
        endpoints.push((handle.clone(), endpoint));
    }
    Ok(endpoints)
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
