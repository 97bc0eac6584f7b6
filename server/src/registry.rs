//! The directory of matches: finds a match's task by id, starting it on the first join, and
//! holds what every connection and match shares (configuration, counters, shutdown). The id
//! of a match that ended is kept for [`ServerConfig::ended_kept`]: a join for it is refused as
//! over, so a player rejoining late learns that the match ended instead of starting a new,
//! empty one under the old id (and overwriting its replay).

use crate::match_task::MatchTask;
use crate::queue;
use crate::replay::replay_file_name;
use crate::replay_thread::ReplayThread;
use crate::shards::Shards;
use crate::to_match::ToMatch;
use crate::{ServerConfig, Stats};
use springlock_net::CloseReason;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// How many messages from connections a match's task queues before senders wait.
const MATCH_QUEUE: usize = 1024;

/// A match id's entry.
enum Entry {
    /// The match's task, numbered so that its end removes no later match of the same id.
    Running(u64, queue::Sender<ToMatch>),
    /// The match ended then.
    Ended(Instant),
}

/// Matches by id, and the order in which they ended (to forget the oldest first).
#[derive(Default)]
struct Matches {
    by_id: BTreeMap<String, Entry>,
    ended: VecDeque<(Instant, String)>,
    created: u64,
}

impl Matches {
    /// Forgets the ids of matches that ended more than `kept` ago.
    fn forget_older(&mut self, kept: std::time::Duration) {
        while let Some((at, id)) = self.ended.front() {
            if at.elapsed() < kept {
                break;
            }
            if matches!(self.by_id.get(id), Some(Entry::Ended(t)) if t == at) {
                self.by_id.remove(id);
            }
            self.ended.pop_front();
        }
    }
}

/// The matches by id. The lock guards only lookup, creation and ends; each match's state
/// belongs to its own task.
pub(crate) struct Registry {
    matches: Arc<Mutex<Matches>>,
    /// The server's settings.
    pub(crate) config: Arc<ServerConfig>,
    /// The server's counters.
    pub(crate) stats: Arc<Stats>,
    /// Every task of the server, so shutdown can wait for them all.
    pub(crate) tracker: TaskTracker,
    /// Cancelled when the server shuts down.
    pub(crate) shutdown: CancellationToken,
    /// Set when the server starts to drain: no new match starts.
    draining: AtomicBool,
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
        let shards = match config.same_runtime {
            true => Shards::current(),
            false => Shards::start(threads)?,
        };
        Ok(Self {
            stats: Arc::new(Stats::new(shards.handles().len())),
            shards,
            matches: Arc::default(),
            config: Arc::new(config),
            tracker,
            shutdown: CancellationToken::new(),
            draining: AtomicBool::new(false),
            replays,
            next_file: AtomicU64::new(0),
        })
    }

    /// From now on no new match starts; those running go on.
    pub(crate) fn drain(&self) {
        self.draining.store(true, Ordering::Relaxed);
    }

    /// Whether the server is draining.
    pub(crate) fn draining(&self) -> bool {
        self.draining.load(Ordering::Relaxed)
    }

    /// Returns once every replay record sent so far is in its file.
    pub(crate) async fn sync_replays(&self) {
        if let Some(replays) = &self.replays {
            replays.sync().await;
        }
    }

    /// How many matches are running.
    pub(crate) fn running(&self) -> usize {
        let matches = self.matches.lock().unwrap_or_else(|e| e.into_inner());
        let running = matches.by_id.values();
        running.filter(|e| matches!(e, Entry::Running(..))).count()
    }

    /// The match's queue, starting the match if it does not exist and `create` says so;
    /// refused if it has ended (or is ending), if it does not exist and may not be created,
    /// or if it would be new while the server drains.
    pub(crate) fn find_or_create(
        &self,
        id: &str,
        settings: &[u8],
        create: bool,
    ) -> Result<queue::Sender<ToMatch>, CloseReason> {
        let mut matches = self.matches.lock().unwrap_or_else(|e| e.into_inner());
        matches.forget_older(self.config.ended_kept);
        match matches.by_id.get(id) {
            // A closed queue: the task is ending.
            Some(Entry::Running(_, tx)) if !tx.is_closed() => return Ok(tx.clone()),
            Some(_) => return Err(CloseReason::MatchOver),
            None if !create => return Err(CloseReason::NoSuchMatch),
            None if self.draining() => return Err(CloseReason::Draining),
            None => {}
        }
        let (tx, rx) = queue::channel(MATCH_QUEUE);
        let config = self.config.clone();
        let replay = |header| {
            let (replays, dir) = (self.replays.as_ref()?, self.config.replay_dir.as_ref()?);
            let file = self.next_file.fetch_add(1, Ordering::Relaxed);
            Some(replays.open(file, dir.join(replay_file_name(id)), header))
        };
        let stats = self.stats.clone();
        let shard = self.shards.index_of(id);
        let task = MatchTask::new(id.to_owned(), settings.to_vec(), config, stats, replay);
        let task = task.on_shard(shard);
        let shard = &self.shards.handles()[shard];
        matches.created += 1;
        let number = matches.created;
        let (directory, ended) = (self.matches.clone(), id.to_owned());
        let run = task.run(rx, self.shutdown.clone());
        self.tracker.spawn_on(
            async move {
                run.await;
                let mut matches = directory.lock().unwrap_or_else(|e| e.into_inner());
                if matches!(matches.by_id.get(&ended), Some(Entry::Running(n, _)) if *n == number) {
                    let now = Instant::now();
                    matches.by_id.insert(ended.clone(), Entry::Ended(now));
                    matches.ended.push_back((now, ended));
                }
            },
            shard,
        );
        matches
            .by_id
            .insert(id.to_owned(), Entry::Running(number, tx.clone()));
        Ok(tx)
    }
}
