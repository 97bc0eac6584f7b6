//! The directory of matches: finds a match's task by id, starting it on the first join, and
//! holds what every connection and match shares (configuration, counters, shutdown).

use crate::match_task::{MatchTask, ToMatch};
use crate::replay::replay_file_name;
use crate::replay_thread::ReplayThread;
use crate::shards::Shards;
use crate::{ServerConfig, Stats};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// How many messages from connections a match's task queues before senders wait.
const MATCH_QUEUE: usize = 1024;

/// The matches by id. The lock guards only lookup and creation; each match's state belongs
/// to its own task.
pub(crate) struct Registry {
    matches: Mutex<BTreeMap<String, mpsc::Sender<ToMatch>>>,
    /// The server's settings.
    pub(crate) config: Arc<ServerConfig>,
    /// The server's counters.
    pub(crate) stats: Arc<Stats>,
    /// Every task of the server, so shutdown can wait for them all.
    pub(crate) tracker: TaskTracker,
    /// Cancelled when the server shuts down.
    pub(crate) shutdown: CancellationToken,
    /// Writes every match's replay, if replays are kept.
    replays: Option<ReplayThread>,
    /// Numbers the replay files.
    next_file: AtomicU64,
    /// The worker threads that matches (and their connections) run on.
    pub(crate) shards: Shards,
}

impl Registry {
    /// An empty directory.
    pub(crate) fn new(config: ServerConfig, tracker: TaskTracker) -> std::io::Result<Self> {
        let replays = match config.replay_dir {
            Some(_) => Some(ReplayThread::start()?),
            None => None,
        };
        let threads = match config.threads {
            0 => std::thread::available_parallelism().map_or(1, usize::from),
            n => n,
        };
        Ok(Self {
            shards: Shards::start(threads)?,
            matches: Mutex::new(BTreeMap::new()),
            config: Arc::new(config),
            stats: Arc::new(Stats::default()),
            tracker,
            shutdown: CancellationToken::new(),
            replays,
            next_file: AtomicU64::new(0),
        })
    }

    /// The match's queue, starting the match if it does not exist.
    pub(crate) fn find_or_create(&self, id: &str, settings: &[u8]) -> mpsc::Sender<ToMatch> {
        let mut matches = self.matches.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(tx) = matches.get(id).filter(|tx| !tx.is_closed()) {
            return tx.clone();
        }
        let (tx, rx) = mpsc::channel(MATCH_QUEUE);
        let config = self.config.clone();
        let replay = |header| {
            let (replays, dir) = (self.replays.as_ref()?, self.config.replay_dir.as_ref()?);
            let file = self.next_file.fetch_add(1, Ordering::Relaxed);
            Some(replays.open(file, dir.join(replay_file_name(id)), header))
        };
        let stats = self.stats.clone();
        let task = MatchTask::new(id.to_owned(), settings.to_vec(), config, stats, replay);
        let shard = self.shards.of(id);
        self.tracker
            .spawn_on(task.run(rx, self.shutdown.clone()), shard);
        matches.insert(id.to_owned(), tx.clone());
        tx
    }

    /// Drops a match whose task has ended.
    pub(crate) fn forget(&self, id: &str, queue: &mpsc::Sender<ToMatch>) {
        let mut matches = self.matches.lock().unwrap_or_else(|e| e.into_inner());
        if matches.get(id).is_some_and(|tx| tx.same_channel(queue)) {
            matches.remove(id);
        }
    }
}
