//! The protocol's small identifiers: ticks (the engine's own) and player slots.

use serde::{Deserialize, Serialize};
pub use springlock_sim::{NodeId, Tick};

/// A player's slot in a match, assigned by the server.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PlayerId(pub u8);

impl std::fmt::Display for PlayerId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "player {}", self.0)
    }
}
