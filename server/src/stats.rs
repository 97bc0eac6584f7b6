//! The counters a server keeps, for its periodic log line and for tests.

use std::sync::atomic::{AtomicU64, Ordering};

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
    /// Connections refused, or closed for misbehaving or not keeping up.
    pub refused: AtomicU64,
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
