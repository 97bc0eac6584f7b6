//! The server's metrics: what the admin endpoint's `/metrics` exports (Prometheus and
//! OpenMetrics text), what the periodic log line shows, and what tests read.
//!
//! Counters and gauges are atomics, shared by every worker thread; the connections add their
//! bytes in batches so that they rarely touch them, and the matches' histograms have a part
//! per shard.

use crate::DurationHistogram;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::registry::{Registry, Unit};
use springlock_net::CloseReason;

/// Why the relay closed a connection: a [`CloseReason::kind`], or one of the relay's own
/// (`too_slow`: its outbox filled; `write_timeout`: it left a write blocked too long).
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct Reason {
    /// The kind.
    pub reason: &'static str,
}

/// The server's metrics.
#[derive(Debug)]
pub struct Stats {
    /// Matches running (waiting for players, or playing).
    pub matches: Gauge,
    /// Players and spectators in matches.
    pub players: Gauge,
    /// Connections open, in the handshake or in a match.
    pub connections: Gauge,
    /// Frames sent, one per tick of every running match.
    pub frames: Counter,
    /// Bytes read from clients.
    pub bytes_in: Counter,
    /// Bytes written to clients.
    pub bytes_out: Counter,
    /// Desyncs detected.
    pub desyncs: Counter,
    /// Matches whose replay stopped because it fell behind (a slow disk).
    pub replays_stopped: Counter,
    /// Players no longer waited for because they reported no hashes for too long.
    pub silent_players: Counter,
    /// Bytes held in checkpoints and dumps by all matches, as their budget counts them.
    pub payload_bytes: Gauge,
    /// Checkpoint and dump uploads rejected because that budget was full.
    pub uploads_rejected: Counter,
    /// Connections the relay closed (joins it did not take, connections it dropped), by
    /// reason.
    pub connections_closed: Family<Reason, Counter>,
    /// All of them, for the log line.
    pub closed: Counter,
    /// QUIC datagrams dropped, by reason: `early` (before the welcome), `malformed`,
    /// `other_player` (naming another slot than its connection's), `repeat` (bringing no
    /// input not already received: replayed, or overtaken by a later one), `overflow`.
    pub datagram_drops: Family<Reason, Counter>,
    /// QUIC handshakes asked to validate their address first (a Retry), as many were under
    /// way.
    pub quic_retries: Counter,
    /// Connections handed from the thread that read their hello to their match's shard:
    /// every TCP and WebSocket one; a QUIC one only when its client did not route it to
    /// its match's shard (see [`springlock_net::route_key`]), or the relay has one socket.
    pub connections_moved: Counter,
    /// Frames sent by datagram to QUIC clients (each counted once, not its repeats).
    pub datagram_frames: Counter,
    /// Frames sent by datagram that went on the stream after all, unacknowledged in time.
    pub frames_resent: Counter,
    /// 1 while Agones reports the server allocated (with `--agones`), else 0.
    pub allocated: Gauge,
    /// How late a match's tick ran after its scheduled time, by shard.
    pub frame_lateness: DurationHistogram,
    /// Time a match spends on one tick (building and queueing its frame), by shard.
    pub tick_time: DurationHistogram,
    registry: Registry,
}

impl Default for Stats {
    /// The metrics of a relay on one shard.
    fn default() -> Self {
        Self::new(1)
    }
}

impl Stats {
    /// The metrics of a relay on `shards` shards.
    pub fn new(shards: usize) -> Self {
        let stats = Stats {
            matches: Gauge::default(),
            players: Gauge::default(),
            connections: Gauge::default(),
            frames: Counter::default(),
            bytes_in: Counter::default(),
            bytes_out: Counter::default(),
            desyncs: Counter::default(),
            replays_stopped: Counter::default(),
            silent_players: Counter::default(),
            payload_bytes: Gauge::default(),
            uploads_rejected: Counter::default(),
            connections_closed: Family::default(),
            closed: Counter::default(),
            datagram_drops: Family::default(),
            datagram_frames: Counter::default(),
            quic_retries: Counter::default(),
            connections_moved: Counter::default(),
            frames_resent: Counter::default(),
            allocated: Gauge::default(),
            frame_lateness: DurationHistogram::new(shards),
            tick_time: DurationHistogram::new(shards),
            registry: Registry::with_prefix("springlock"),
        };
        stats.registered()
    }

    /// The same metrics, registered for export (the registry holds shared handles).
    fn registered(mut self) -> Self {
        let r = &mut self.registry;
        r.register("matches", "Matches running", self.matches.clone());
        r.register(
            "players",
            "Players and spectators in matches",
            self.players.clone(),
        );
        r.register("connections", "Connections open", self.connections.clone());
        r.register("frames", "Frames sent", self.frames.clone());
        let bytes_in = self.bytes_in.clone();
        r.register_with_unit("received", "Bytes read from clients", Unit::Bytes, bytes_in);
        let bytes_out = self.bytes_out.clone();
        r.register_with_unit("sent", "Bytes written to clients", Unit::Bytes, bytes_out);
        r.register("desyncs", "Desyncs detected", self.desyncs.clone());
        let stopped = self.replays_stopped.clone();
        r.register(
            "replays_stopped",
            "Replays stopped for falling behind",
            stopped,
        );
        let silent = self.silent_players.clone();
        r.register(
            "silent_players",
            "Players not waited for: no hash reports",
            silent,
        );
        let payloads = self.payload_bytes.clone();
        r.register_with_unit(
            "payloads",
            "Bytes held in checkpoints and dumps",
            Unit::Bytes,
            payloads,
        );
        let no_room = self.uploads_rejected.clone();
        r.register(
            "uploads_rejected",
            "Checkpoint and dump uploads rejected: no room in the budget",
            no_room,
        );
        let closed = self.connections_closed.clone();
        r.register(
            "connections_closed",
            "Connections the relay closed, by reason",
            closed,
        );
        let retries = self.quic_retries.clone();
        r.register(
            "quic_retries",
            "QUIC handshakes asked to validate first",
            retries,
        );
        r.register(
            "connections_moved",
            "Connections handed to their match's shard after the hello",
            self.connections_moved.clone(),
        );
        let drops = self.datagram_drops.clone();
        r.register("datagram_drops", "QUIC datagrams dropped, by reason", drops);
        let by_datagram = self.datagram_frames.clone();
        r.register(
            "datagram_frames",
            "Frames sent by QUIC datagram",
            by_datagram,
        );
        let resent = self.frames_resent.clone();
        r.register(
            "frames_resent",
            "Frames resent on the stream, no datagram acknowledged in time",
            resent,
        );
        let allocated = self.allocated.clone();
        r.register(
            "agones_allocated",
            "1 while Agones has the server allocated",
            allocated,
        );
        r.register_with_unit(
            "frame_lateness",
            "How late a tick ran after its scheduled time",
            Unit::Seconds,
            self.frame_lateness.clone(),
        );
        r.register_with_unit(
            "tick",
            "Time a match spends on one tick",
            Unit::Seconds,
            self.tick_time.clone(),
        );
        self
    }

    /// Counts a connection closed for `reason`.
    pub(crate) fn count_closed(&self, reason: &'static str) {
        self.connections_closed
            .get_or_create(&Reason { reason })
            .inc();
        self.closed.inc();
    }

    /// Counts a connection closed with `reason`.
    pub(crate) fn count_closing(&self, reason: &CloseReason) {
        self.count_closed(reason.kind());
    }

    /// Counts a QUIC datagram dropped for `reason`.
    pub(crate) fn datagram_dropped(&self, reason: &'static str) {
        self.datagram_drops.get_or_create(&Reason { reason }).inc();
    }

    /// How many QUIC datagrams were dropped for `reason` so far.
    pub fn datagrams_dropped_for(&self, reason: &'static str) -> u64 {
        self.datagram_drops.get_or_create(&Reason { reason }).get()
    }

    /// How many connections were closed for `reason` so far.
    pub fn closed_for(&self, reason: &'static str) -> u64 {
        self.connections_closed
            .get_or_create(&Reason { reason })
            .get()
    }

    /// The metrics in the OpenMetrics text format.
    pub fn encode(&self) -> String {
        let mut text = String::new();
        prometheus_client::encoding::text::encode(&mut text, &self.registry)
            .expect("writing to a string");
        text
    }
}
