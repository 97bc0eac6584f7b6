//! Server settings and the counters it reports.

use crate::room::RoomConfig;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Everything the server is started with.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// The secret join tokens are minted from.
    pub secret: Vec<u8>,
    /// How every match runs.
    pub room: RoomConfig,
    /// Where replays are written, one file per match; none if unset.
    pub replay_dir: Option<PathBuf>,
    /// Connections held at once; more are refused.
    pub max_connections: usize,
    /// Time a connection has to complete its hello.
    pub handshake_timeout: Duration,
    /// Time a write to a client may take before the client is dropped as not reading.
    pub write_timeout: Duration,
    /// Largest frame accepted from a client.
    pub max_frame: usize,
    /// Messages per second a client may send (averaged over a second); more closes it.
    pub max_messages_per_second: u32,
    /// Messages queued for a client before it is dropped as too slow.
    pub outbox: usize,
    /// How often the one-line statistics are logged; never if unset.
    pub stats_every: Option<Duration>,
}

impl ServerConfig {
    /// Defaults around `secret`.
    pub fn new(secret: impl Into<Vec<u8>>) -> Self {
        Self {
            secret: secret.into(),
            room: RoomConfig::default(),
            replay_dir: None,
            max_connections: 10_000,
            handshake_timeout: Duration::from_secs(5),
            write_timeout: Duration::from_secs(5),
            max_frame: springlock_net::DEFAULT_MAX_FRAME,
            max_messages_per_second: 240,
            outbox: 1024,
            stats_every: Some(Duration::from_secs(10)),
        }
    }
}

/// Counters shared by all tasks, for the periodic log and for tests.
#[derive(Debug, Default)]
pub struct Stats {
    /// Matches running.
    pub matches: AtomicU64,
    /// Players connected.
    pub players: AtomicU64,
    /// Frames emitted, over all matches.
    pub frames: AtomicU64,
    /// Bytes read from clients.
    pub bytes_in: AtomicU64,
    /// Bytes written to clients.
    pub bytes_out: AtomicU64,
    /// Desyncs detected.
    pub desyncs: AtomicU64,
    /// Connections refused or closed for misbehaving.
    pub rejected: AtomicU64,
}

impl Stats {
    pub(crate) fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }
    pub(crate) fn sub(counter: &AtomicU64, n: u64) {
        counter.fetch_sub(n, Ordering::Relaxed);
    }
    /// A counter's current value.
    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}
