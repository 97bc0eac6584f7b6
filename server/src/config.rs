//! Everything a server is started with.

use crate::MatchConfig;
use std::path::PathBuf;
use std::time::Duration;

/// Everything the server is started with.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// The secret join tokens are minted from.
    pub secret: Vec<u8>,
    /// How every match runs.
    pub matches: MatchConfig,
    /// Where replays are written, one file per match; none if unset.
    pub replay_dir: Option<PathBuf>,
    /// Connections held at once; more are refused.
    pub max_connections: usize,
    /// Time a connection has to complete its hello.
    pub handshake_timeout: Duration,
    /// Time a write to a client may take before the client is dropped as not reading.
    pub write_timeout: Duration,
    /// Largest message accepted from a client, in bytes.
    pub max_message: usize,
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
            matches: MatchConfig::default(),
            replay_dir: None,
            max_connections: 10_000,
            handshake_timeout: Duration::from_secs(5),
            write_timeout: Duration::from_secs(5),
            max_message: springlock_net::DEFAULT_MAX_MESSAGE,
            max_messages_per_second: 240,
            outbox: 1024,
            stats_every: Some(Duration::from_secs(10)),
        }
    }
}
