//! The listener: accepts connections under a limit, hands each to its own task, drains on the
//! first signal and shuts everything down cleanly.

use crate::admit::Admit;
use crate::handshakes::Handshakes;
use crate::listener::Listener;
use crate::registry::Registry;
use crate::{ServerConfig, Stats};
use futures_util::{Stream, StreamExt};
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tracing::{info, warn};

/// Serves on `listener` (a `TcpListener`, or in-memory streams) until `shutdown` completes
/// and the drain that it starts has ended (see [`run_signalled`]).
pub async fn run<L: Listener>(
    listener: L,
    config: ServerConfig,
    shutdown: impl Future<Output = ()>,
) -> std::io::Result<Arc<Stats>> {
    run_signalled(listener, config, futures_util::stream::once(shutdown)).await
}

/// Serves on `listener` (a `TcpListener`, or in-memory streams). The first item of `signals`
/// starts a drain: no new match starts, running ones go on until they end or
/// [`ServerConfig::drain_timeout`] passes; then, or at a second item, every match is ended
/// (its players told, its replay flushed) and `run` waits for all tasks and for every replay
/// to be written. Returns the metrics, for reports and tests; fails only if the replay thread
/// cannot be started, the admin or QUIC socket cannot be used, or `--agones` finds no
/// sidecar.
pub async fn run_signalled<L: Listener>(
    mut listener: L,
    config: ServerConfig,
    signals: impl Stream<Item = ()>,
) -> std::io::Result<Arc<Stats>> {
    let tracker = TaskTracker::new();
    let registry = Arc::new(Registry::new(config, tracker.clone())?);
    let stats = registry.stats.clone();
    // What can fail comes before any task starts.
    let admin = registry
        .config
        .admin
        .as_ref()
        .map(|a| a.try_clone())
        .transpose()?;
    let quic = match &registry.config.quic {
        Some(quic) => crate::quic::endpoints(quic, &registry.shards)?,
        None => Vec::new(),
    };
    let agones = agones(&registry).await?;
    if let Some(admin) = admin {
        tracker.spawn(crate::admin::serve(admin, registry.clone()));
    }
    if let Some(every) = registry.config.stats_every {
        let token = registry.shutdown.clone();
        tracker.spawn(log_stats(stats.clone(), every, token));
    }
    let handshakes = Handshakes::new(registry.config.handshakes_per_address);
    let admit = Arc::new(Admit::new(registry.clone(), handshakes.clone()));
    if let Some(ws) = registry.config.websocket.clone() {
        tracker.spawn(crate::websocket::serve(ws, registry.clone(), admit.clone()));
    }
    crate::quic::serve(quic, &registry, &handshakes, &admit);
    tokio::pin!(signals);
    let (mut signals_open, mut drain_until) = (true, None);
    let tls = registry.config.tls.as_ref();
    let tls_fingerprint = tls.map(|t| t.fingerprint().to_string());
    let quic = registry.config.quic.as_ref();
    let quic_addr = quic.and_then(|q| q.socket.local_addr().ok());
    let ws_addr = registry.config.websocket.as_ref();
    let ws_addr = ws_addr.and_then(|w| w.local_addr().ok());
    let quic_fingerprint = quic.map(|q| q.tls.fingerprint().to_string());
    info!(
        addr = ?listener.local_addr(),
        tls_fingerprint,
        ?quic_addr,
        ?ws_addr,
        quic_fingerprint,
        "serving"
    );
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(e) => {
                    warn!(cause = %e, "accept failed; backing off");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            signal = signals.next(), if signals_open => match signal {
                Some(()) if drain_until.is_none() && !registry.config.drain_timeout.is_zero() => {
                    drain_until = Some(Instant::now() + registry.config.drain_timeout);
                    registry.drain();
                    let (running, timeout) = (registry.running(), registry.config.drain_timeout);
                    info!(running, ?timeout, "draining: no new match starts; signal again to end them now");
                    continue;
                }
                Some(()) => break,
                None => {
                    signals_open = false;
                    continue;
                }
            },
            _ = drained(&registry, drain_until), if drain_until.is_some() => break,
        };
        match registry.config.tls.clone() {
            Some(tls) => admit.encrypted(tls, stream, peer),
            None => admit.connection(stream, peer),
        }
    }
    info!(running = registry.running(), "shutting down");
    registry.shutdown.cancel();
    tracker.close();
    tracker.wait().await;
    registry.sync_replays().await;
    if let Some(agones) = agones {
        #[cfg(feature = "agones")]
        agones.shutdown().await;
        #[cfg(not(feature = "agones"))]
        match agones {}
    }
    Ok(stats)
}

/// With [`ServerConfig::agones`] set, tells the Agones sidecar the server is ready and
/// follows it (see `agones.rs`).
#[cfg(feature = "agones")]
async fn agones(registry: &Arc<Registry>) -> std::io::Result<Option<crate::agones::Agones>> {
    let Some(port) = registry.config.agones else {
        return Ok(None);
    };
    let agones = crate::agones::Agones::ready(port).await?;
    registry.tracker.spawn(agones.follow(registry.clone()));
    Ok(Some(agones))
}

#[cfg(not(feature = "agones"))]
async fn agones(registry: &Registry) -> std::io::Result<Option<std::convert::Infallible>> {
    match registry.config.agones {
        None => Ok(None),
        Some(_) => Err(std::io::Error::other(
            "this build has no Agones support (build with --features agones)",
        )),
    }
}

/// Completes once no match is running, or at `until`.
async fn drained(registry: &Registry, until: Option<Instant>) {
    let until = until.unwrap_or_else(Instant::now);
    let mut poll = tokio::time::interval(Duration::from_millis(100));
    loop {
        tokio::select! {
            _ = poll.tick() => if registry.running() == 0 { return },
            _ = tokio::time::sleep_until(until) => return,
        }
    }
}

async fn log_stats(stats: Arc<Stats>, every: Duration, shutdown: CancellationToken) {
    let mut clock = tokio::time::interval(every);
    clock.tick().await;
    let mut frames = stats.frames.get();
    loop {
        tokio::select! {
            _ = clock.tick() => {}
            _ = shutdown.cancelled() => return,
        }
        let now = stats.frames.get();
        info!(
            matches = stats.matches.get(),
            players = stats.players.get(),
            connections = stats.connections.get(),
            ticks_per_s = (now - frames) as f64 / every.as_secs_f64(),
            bytes_in = stats.bytes_in.get(),
            bytes_out = stats.bytes_out.get(),
            desyncs = stats.desyncs.get(),
            refused = stats.closed.get(),
            "stats"
        );
        frames = now;
    }
}
