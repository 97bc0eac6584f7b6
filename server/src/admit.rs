//! Admission: each connection, from any transport and any thread, gets its number, its
//! place under the connection limit and its address's limit on handshakes, and its own task
//! (on the thread that accepted it; the task moves to its match's shard after the hello).

use crate::admission::Admission;
use crate::connection;
use crate::handshakes::Handshakes;
use crate::listener::Socket;
use crate::registry::Registry;
use crate::to_match::ConnectionId;
use springlock_net::{CloseReason, ServerCodec, ServerMsg};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::Semaphore;
use tracing::Instrument;

/// Hands each connection, TCP, TLS, WebSocket or QUIC, to its own task under the connection limit and
/// the limit on handshakes per address.
pub(crate) struct Admit {
    registry: Arc<Registry>,
    permits: Arc<Semaphore>,
    handshakes: Arc<Handshakes>,
    next_conn: AtomicU64,
}

impl Admit {
    pub(crate) fn new(registry: Arc<Registry>, handshakes: Arc<Handshakes>) -> Self {
        let most = registry.config.max_connections;
        Self {
            registry,
            permits: Arc::new(Semaphore::new(most)),
            handshakes,
            next_conn: AtomicU64::new(0),
        }
    }

    pub(crate) fn connection<S: Socket>(&self, stream: S, peer: Option<SocketAddr>) {
        let Some((conn, admission, span)) = self.admit(peer) else {
            self.registry
                .tracker
                .spawn(refuse(stream, CloseReason::Unavailable));
            return;
        };
        let serve = connection::serve(stream, conn, self.registry.clone(), admission);
        self.registry.tracker.spawn(serve.instrument(span));
    }

    /// A connection that must complete a TLS handshake first, within the handshake timeout
    /// (and then its hello, within another). One that fails is closed without a word: it
    /// cannot be told anything it could trust.
    pub(crate) fn encrypted<S: Socket>(
        &self,
        tls: crate::Tls,
        stream: S,
        peer: Option<SocketAddr>,
    ) {
        // Over the connection limit, the refusal cannot be read through TLS either.
        let Some((conn, admission, span)) = self.admit(peer) else {
            return;
        };
        let registry = self.registry.clone();
        let serve = async move {
            let timeout = registry.config.handshake_timeout;
            let handshake = tls.accept(stream, &registry.stats);
            let handshake = tokio::select! {
                done = tokio::time::timeout(timeout, handshake) => done,
                _ = registry.shutdown.cancelled() => return,
            };
            match handshake {
                Ok(Some(stream)) => connection::serve(stream, conn, registry, admission).await,
                Ok(None) => {}
                Err(_) => {
                    tracing::debug!("no TLS handshake in time");
                    registry.stats.count_closed("tls_timeout");
                }
            }
        };
        self.registry.tracker.spawn(serve.instrument(span));
    }

    /// The next connection's number, its place under the limits and its span; `None` (and
    /// counted as refused) over either.
    fn admit(&self, peer: Option<SocketAddr>) -> Option<(ConnectionId, Admission, tracing::Span)> {
        let registry = &self.registry;
        let conn = ConnectionId(self.next_conn.fetch_add(1, Ordering::Relaxed) + 1);
        let Some(handshake) = self.handshakes.begin(peer) else {
            registry.stats.count_closed("handshakes_per_address");
            return None;
        };
        let Ok(permit) = self.permits.clone().try_acquire_owned() else {
            registry.stats.count_closing(&CloseReason::Unavailable);
            return None;
        };
        let admission = Admission::new(permit, handshake, registry.stats.clone());
        // Its lines name the connection, and once known its match and player.
        let span = tracing::info_span!(
            parent: None,
            "connection",
            conn = conn.0,
            match_id = tracing::field::Empty,
            player = tracing::field::Empty,
        );
        span.in_scope(|| tracing::debug!(?peer, "connected"));
        Some((conn, admission, span))
    }
}

async fn refuse(stream: impl Socket, refusal: CloseReason) {
    use futures_util::SinkExt;
    let mut wire = tokio_util::codec::Framed::new(stream, ServerCodec::default());
    let msg = ServerMsg::Closing(refusal);
    let _ = tokio::time::timeout(Duration::from_secs(1), wire.send(msg)).await;
}
