//! The listener: accepts connections under a limit, hands each to its own task, keeps the
//! registry of matches, and shuts everything down cleanly.

use crate::config::{ServerConfig, Stats};
use crate::connection;
use crate::room_task::{Event, RoomTask};
use springlock_net::{Refusal, ServerCodec, ServerMsg};
use std::collections::BTreeMap;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, mpsc};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tracing::{info, warn};

/// The matches by id. The lock guards only lookup and creation; each match's state belongs
/// to its own task.
pub(crate) struct Registry {
    matches: Mutex<BTreeMap<String, mpsc::Sender<Event>>>,
    config: Arc<ServerConfig>,
    stats: Arc<Stats>,
    tracker: TaskTracker,
    shutdown: CancellationToken,
}

impl Registry {
    /// The match's event channel, starting the match if it does not exist.
    pub(crate) fn find_or_create(&self, id: &str, settings: &[u8]) -> mpsc::Sender<Event> {
        let mut matches = self.matches.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(tx) = matches.get(id).filter(|tx| !tx.is_closed()) {
            return tx.clone();
        }
        let (tx, rx) = mpsc::channel(1024);
        let task = RoomTask::new(
            id.to_owned(),
            settings.to_vec(),
            self.config.clone(),
            self.stats.clone(),
        );
        self.tracker.spawn(task.run(rx, self.shutdown.clone()));
        matches.insert(id.to_owned(), tx.clone());
        tx
    }

    /// Drops a match whose task has ended.
    pub(crate) fn forget(&self, id: &str, events: &mpsc::Sender<Event>) {
        let mut matches = self.matches.lock().unwrap_or_else(|e| e.into_inner());
        if matches.get(id).is_some_and(|tx| tx.same_channel(events)) {
            matches.remove(id);
        }
    }
}

/// Serves on `listener` until `shutdown` completes, then ends every match (flushing its
/// replay) and waits for all tasks. Returns the counters, for reports and tests.
pub async fn run(
    listener: TcpListener,
    config: ServerConfig,
    shutdown: impl Future<Output = ()>,
) -> Arc<Stats> {
    let config = Arc::new(config);
    let stats = Arc::new(Stats::default());
    let token = CancellationToken::new();
    let tracker = TaskTracker::new();
    let registry = Arc::new(Registry {
        matches: Mutex::new(BTreeMap::new()),
        config: config.clone(),
        stats: stats.clone(),
        tracker: tracker.clone(),
        shutdown: token.clone(),
    });
    if let Some(every) = config.stats_every {
        tracker.spawn(log_stats(stats.clone(), every, token.clone()));
    }
    let permits = Arc::new(Semaphore::new(config.max_connections));
    let mut next_conn = 0u64;
    tokio::pin!(shutdown);
    info!(addr = ?listener.local_addr().ok(), "serving");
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
            _ = &mut shutdown => break,
        };
        let _ = stream.set_nodelay(true);
        next_conn += 1;
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            Stats::add(&stats.rejected, 1);
            tracker.spawn(refuse(stream, Refusal::Unavailable));
            continue;
        };
        let (registry, config, stats, token) = (
            registry.clone(),
            config.clone(),
            stats.clone(),
            token.clone(),
        );
        let conn = next_conn;
        tracker.spawn(async move {
            tracing::debug!(conn, %peer, "connected");
            connection::serve(stream, conn, registry, config, stats, token).await;
            drop(permit);
        });
    }
    info!("shutting down");
    token.cancel();
    tracker.close();
    tracker.wait().await;
    stats
}

async fn refuse(stream: tokio::net::TcpStream, refusal: Refusal) {
    use futures_util::SinkExt;
    let mut wire = tokio_util::codec::Framed::new(stream, ServerCodec::default());
    let _ = tokio::time::timeout(
        Duration::from_secs(1),
        wire.send(ServerMsg::Refused(refusal)),
    )
    .await;
}

async fn log_stats(stats: Arc<Stats>, every: Duration, shutdown: CancellationToken) {
    let mut clock = tokio::time::interval(every);
    clock.tick().await;
    let mut frames = Stats::get(&stats.frames);
    loop {
        tokio::select! {
            _ = clock.tick() => {}
            _ = shutdown.cancelled() => return,
        }
        let now = Stats::get(&stats.frames);
        info!(
            matches = Stats::get(&stats.matches),
            players = Stats::get(&stats.players),
            ticks_per_s = (now - frames) as f64 / every.as_secs_f64(),
            bytes_in = Stats::get(&stats.bytes_in),
            bytes_out = Stats::get(&stats.bytes_out),
            desyncs = Stats::get(&stats.desyncs),
            rejected = Stats::get(&stats.rejected),
            "stats"
        );
        frames = now;
    }
}
