//! A frame applied to the world, the same way by every peer: the players' commands through
//! the game's rule, then their pushes under the ownership rule, counted.

use crate::{CommandRule, Input, Owners, PlayerId};
use serde::Serialize;
use springlock_sim::{Fixed, World};

/// What became of the inputs in the frames a peer applied.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct InputStats {
    /// Pushes that reached the step.
    pub forces_applied: u64,
    /// Pushes dropped because their player does not own the node's structure.
    pub foreign_forces_dropped: u64,
    /// Pushes on nodes no longer in the world (removed since the player decided).
    pub void_forces: u64,
    /// Commands handed to the game's rule.
    pub commands: u64,
}

impl InputStats {
    /// Adds another frame's counts.
    pub(crate) fn add(&mut self, other: InputStats) {
        self.forces_applied += other.forces_applied;
        self.foreign_forces_dropped += other.foreign_forces_dropped;
        self.void_forces += other.void_forces;
        self.commands += other.commands;
    }
}

/// Applies one frame's inputs (in player-id order, as frames hold them) to the next step:
/// each command through `commands`, then every push whose player owns its node's structure
/// ([`Owners`]; all of them in a world without owners). [`crate::Lockstep`] does exactly this
/// to every frame it applies; whatever else re-simulates frames (a replay checker, a tool)
/// must call it too, with the game's rule, or its world is not the match's.
pub fn apply_frame(
    world: &mut World<Fixed>,
    inputs: &[(PlayerId, Input)],
    commands: CommandRule,
) -> InputStats {
    let mut stats = InputStats::default();
    for (player, input) in inputs {
        if !input.command.is_empty() {
            commands(world, *player, &input.command);
            stats.commands += 1;
        }
    }
    let owners = Owners::find(world);
    for (player, input) in inputs {
        for f in &input.forces {
            if !world.contains_node(f.node) {
                stats.void_forces += 1;
            } else if owners.is_some_and(|o| o.of_node(world, f.node) != Some(*player)) {
                stats.foreign_forces_dropped += 1;
            } else {
                stats.forces_applied += 1;
                let _ = world.apply_force(f.node, f.vector());
            }
        }
    }
    stats
}
