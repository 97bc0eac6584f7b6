//! The protocol's small identifiers: ticks and player slots.

use serde::{Deserialize, Serialize};
pub use springlock_sim::NodeId;

/// A simulation tick number: frame `t` is applied by the step that takes a world from tick
/// `t` to tick `t + 1`. The default is tick 0, where every match begins.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Tick(pub u32);

impl Tick {
    /// The tick `n` later, saturating.
    pub fn plus(self, n: u32) -> Tick {
        Tick(self.0.saturating_add(n))
    }
}

impl std::fmt::Display for Tick {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "tick {}", self.0)
    }
}

/// A player's slot in a match, assigned by the server.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PlayerId(pub u8);

impl std::fmt::Display for PlayerId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "player {}", self.0)
    }
}
