//! The one tick number shared by the engine, the protocol and the relay.

use serde::{Deserialize, Serialize};

/// A simulation tick: a world at tick `t` has taken `t` steps, and frame `t` (the inputs of
/// tick `t`) is applied by the step that takes it from tick `t` to tick `t + 1`. The default
/// is tick 0, where every world and every match begins.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[repr(transparent)]
#[serde(transparent)]
pub struct Tick(pub u64);

impl Tick {
    /// The tick `n` later, saturating.
    pub fn plus(self, n: u64) -> Tick {
        Tick(self.0.saturating_add(n))
    }
    /// The tick `n` earlier, stopping at tick 0.
    pub fn minus(self, n: u64) -> Tick {
        Tick(self.0.saturating_sub(n))
    }
    /// How many ticks `self` is after `earlier` (0 if it is not after it).
    pub fn since(self, earlier: Tick) -> u64 {
        self.0.saturating_sub(earlier.0)
    }
}

impl std::fmt::Display for Tick {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "tick {}", self.0)
    }
}
