//! One player's input for one tick: pushes on nodes, and a command the game defines.
//!
//! Forces are what the engine understands; anything else a game's players decide (fire,
//! brace, pick a ship) is a command: a few bytes the relay carries without reading, handed
//! with the player's id to the game's [`CommandRule`] on every peer before the step.

use crate::{Force, PlayerId};
use serde::{Deserialize, Serialize};
use springlock_sim::{Fixed, World};

/// What one player sends for one tick, and what a frame holds for each player.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Input {
    /// The pushes; usually none.
    pub forces: Vec<Force>,
    /// The game's command, opaque to the relay; empty for none. At most
    /// [`crate::InputLimits::max_command_bytes`], one per player per tick.
    pub command: Vec<u8>,
}

impl Input {
    /// Whether it asks nothing: no force and no command.
    pub fn is_empty(&self) -> bool {
        self.forces.is_empty() && self.command.is_empty()
    }
}

impl From<Vec<Force>> for Input {
    fn from(forces: Vec<Force>) -> Self {
        Self {
            forces,
            command: Vec::new(),
        }
    }
}

/// A game's deterministic reaction to one player's command, run by every peer on every frame
/// before that frame's forces and step, in player-id order. A plain function, so it keeps no
/// state of its own: whatever a command changes lives in the world (a column), where it is
/// hashed, saved and restored with everything else. It must treat any bytes as possible: a
/// modified client may send anything within the limit.
pub type CommandRule = fn(&mut World<Fixed>, PlayerId, &[u8]);

/// The rule of a game without commands: they change nothing.
pub fn ignore_commands(_: &mut World<Fixed>, _: PlayerId, _: &[u8]) {}
