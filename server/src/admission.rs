//! A connection's place under the server's limits: the connection limit for as long as it
//! lives, and its address's limit on handshakes until its hello is read.

use crate::Stats;
use crate::handshakes::Handshake;
use std::sync::Arc;
use tokio::sync::OwnedSemaphorePermit;

/// A connection's place under the connection limit, counted as open while it lives, and
/// under its address's limit on handshakes until its hello is read.
pub(crate) struct Admission {
    _permit: OwnedSemaphorePermit,
    handshake: Option<Handshake>,
    stats: Arc<Stats>,
}

impl Admission {
    pub(crate) fn new(
        permit: OwnedSemaphorePermit,
        handshake: Handshake,
        stats: Arc<Stats>,
    ) -> Self {
        stats.connections.inc();
        Self {
            _permit: permit,
            handshake: Some(handshake),
            stats,
        }
    }

    /// The hello is in: the connection no longer counts as a handshake of its address.
    pub(crate) fn handshake_over(&mut self) {
        self.handshake = None;
    }
}

impl Drop for Admission {
    fn drop(&mut self) {
        self.stats.connections.dec();
    }
}
