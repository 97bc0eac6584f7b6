//! Everything a server is started with.

use crate::MatchConfig;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// A value that is never shown: its `Debug` is `(redacted)`, so a secret cannot reach a log
/// line through a struct that holds it.
#[derive(Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct Redacted<T>(pub T);

impl<T> std::fmt::Debug for Redacted<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("(redacted)")
    }
}

impl std::str::FromStr for Redacted<String> {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(Self(s.to_owned()))
    }
}

/// Everything the server is started with.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// The secret join tokens are minted from.
    pub secret: Redacted<Vec<u8>>,
    /// How every match runs.
    pub matches: MatchConfig,
    /// Where replays are written, one file per match; none if unset.
    pub replay_dir: Option<PathBuf>,
    /// Connections held at once; more are refused.
    pub max_connections: usize,
    /// Connections one address may have in their handshake (TLS, QUIC, the hello) at once;
    /// more are refused (0: no limit). Behind a proxy, every client has the proxy's address.
    pub handshakes_per_address: usize,
    /// Time a connection has to complete its hello.
    pub handshake_timeout: Duration,
    /// Time a joined connection may send nothing before it is dropped ([`CloseReason::Idle`]).
    ///
    /// [`CloseReason::Idle`]: springlock_net::CloseReason::Idle
    pub idle_timeout: Duration,
    /// Time a write to a client may take before the client is dropped as not reading.
    pub write_timeout: Duration,
    /// Largest message accepted from a client, in bytes.
    pub max_message: usize,
    /// Bytes the relay may hold in checkpoints and dumps across all its matches, dumps in at
    /// most half of it; an upload that does not fit is refused
    /// [`springlock_net::Rejection::NoRoom`].
    pub payload_budget: usize,
    /// Messages a client may send per tick of the match's clock, on average; with
    /// [`ServerConfig::messages_per_second`] on top, this is the rate its allowance is topped
    /// up at (every second, by its match), so the limit follows the tick rate. More closes
    /// the connection.
    pub messages_per_tick: u32,
    /// Messages per second allowed beyond the per-tick share (joins, pings, dumps).
    pub messages_per_second: u32,
    /// Seconds of that rate a client may send at once (the most its allowance holds).
    pub message_burst_seconds: u32,
    /// Messages queued for a client before it is dropped as too slow.
    pub outbox: usize,
    /// How often the one-line statistics are logged; never if unset.
    pub stats_every: Option<Duration>,
    /// Worker threads, each running whole matches with their connections (0: one per core).
    pub threads: usize,
    /// Runs matches on the runtime that calls [`crate::run`] instead of worker threads: for
    /// tests on a paused clock, where every task must share the one clock.
    pub same_runtime: bool,
    /// How long the id of a match that ended is kept: until then a join for it is refused
    /// as over (a backend mints a fresh id for every match).
    pub ended_kept: Duration,
    /// Once [`crate::run`]'s first signal comes, how long running matches may go on to their
    /// end while no new match starts; then (or at a second signal) every match is ended.
    pub drain_timeout: Duration,
    /// The admin HTTP endpoint's socket (`/metrics`, `/healthz`, `/readyz`), already bound (so
    /// that a test can bind port 0 and read the address); none if unset.
    pub admin: Option<Arc<std::net::TcpListener>>,
    /// The WebSocket endpoint's socket (players and spectators in browsers), already bound;
    /// none if unset.
    pub websocket: Option<Arc<std::net::TcpListener>>,
    /// TLS on the TCP listener and the WebSocket endpoint; plain if unset.
    pub tls: Option<crate::Tls>,
    /// The QUIC endpoint (players over QUIC, in the same matches); none if unset.
    pub quic: Option<crate::Quic>,
    /// Run as an Agones game server, talking to the SDK sidecar on this localhost port
    /// (needs the `agones` feature); off if unset.
    pub agones: Option<u16>,
}

impl ServerConfig {
    /// The sustained message rate a client may send, per second.
    pub fn message_rate(&self) -> u32 {
        let per_tick = u32::from(self.matches.tick_rate).saturating_mul(self.messages_per_tick);
        per_tick.saturating_add(self.messages_per_second)
    }

    /// Defaults around `secret`.
    pub fn new(secret: impl Into<Vec<u8>>) -> Self {
        Self {
            secret: Redacted(secret.into()),
            matches: MatchConfig::default(),
            replay_dir: None,
            max_connections: 10_000,
            handshakes_per_address: 64,
            handshake_timeout: Duration::from_secs(5),
            idle_timeout: Duration::from_secs(10),
            write_timeout: Duration::from_secs(5),
            max_message: springlock_net::DEFAULT_MAX_MESSAGE,
            payload_budget: 1 << 30,
            messages_per_tick: 4,
            messages_per_second: 32,
            message_burst_seconds: 2,
            outbox: 1024,
            stats_every: Some(Duration::from_secs(10)),
            threads: 0,
            same_runtime: false,
            ended_kept: Duration::from_secs(600),
            drain_timeout: Duration::ZERO,
            admin: None,
            websocket: None,
            tls: None,
            quic: None,
            agones: None,
        }
    }
}
