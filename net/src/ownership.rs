//! Ownership: a player's forces move only what that player owns.
//!
//! The relay forwards whatever a player sends; it cannot know which ship is whose. The game's
//! rules can, so the rule lives in the world: a game that attaches [`Owners`] when it builds
//! the world from the settings names each structure's owner, and every peer then drops,
//! before the step, each force a player puts on a node whose structure that player does not
//! own. The owners are a structure column, so they are hashed, carried in snapshots and
//! checkpoints, and inherited by the pieces a structure breaks into. A world without the
//! column is a sandbox: every player may push every node.

use crate::{Force, PlayerId};
use serde::Serialize;
use springlock_sim::{Column, Error, Fixed, NodeId, StructureId, World};

/// The structure column that holds owners.
pub const OWNER_COLUMN: &str = "springlock.owner";

/// The key of a world's owner column: who may push each structure (nobody by default).
#[derive(Clone, Copy, Debug)]
pub struct Owners(Column<Option<PlayerId>>);

impl Owners {
    /// Attaches the owner column to a world being built, every structure owned by nobody
    /// (structures added later too, until [`Owners::set`] names their owner).
    pub fn attach(world: &mut World<Fixed>) -> Result<Self, Error> {
        world.attach_structure_column(OWNER_COLUMN, None).map(Self)
    }

    /// The world's owner column, if its game attached one.
    pub fn find(world: &World<Fixed>) -> Option<Self> {
        world.find_structure_column(OWNER_COLUMN).map(Self)
    }

    /// Gives `structure` (and so every piece it later breaks into) to `owner`, or to nobody.
    pub fn set(
        self,
        world: &mut World<Fixed>,
        structure: StructureId,
        owner: Option<PlayerId>,
    ) -> Result<(), Error> {
        let (owners, structures, _) = world.structure_column_mut(self.0)?;
        let slot = structures
            .slot(structure)
            .ok_or(Error::StructureGone(structure))?;
        owners[slot] = owner;
        Ok(())
    }

    /// Who owns `structure`.
    pub fn of(self, world: &World<Fixed>, structure: StructureId) -> Option<PlayerId> {
        world.structure_value(self.0, structure).ok().copied()?
    }

    /// Who owns the structure `node` is in.
    pub fn of_node(self, world: &World<Fixed>, node: NodeId) -> Option<PlayerId> {
        self.of(world, world.structure_of(node).ok()?)
    }
}

/// What became of the forces in the frames a peer applied.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct InputStats {
    /// Pushes that reached the step.
    pub forces_applied: u64,
    /// Pushes dropped because their player does not own the node's structure.
    pub foreign_forces_dropped: u64,
    /// Pushes on nodes no longer in the world (removed since the player decided).
    pub void_forces: u64,
}

/// Adds one frame's pushes to the next step, under the world's ownership rule, and counts
/// what became of them. [`crate::Lockstep`] does exactly this to every frame it applies, so
/// every peer drops the same pushes; whatever else re-simulates frames (a replay checker, a
/// tool) must call it too, or its world is not the match's.
pub fn apply_frame(world: &mut World<Fixed>, inputs: &[(PlayerId, Vec<Force>)]) -> InputStats {
    let owners = Owners::find(world);
    let mut stats = InputStats::default();
    for (player, forces) in inputs {
        for f in forces {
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

impl InputStats {
    /// Adds another frame's counts.
    pub(crate) fn add(&mut self, other: InputStats) {
        self.forces_applied += other.forces_applied;
        self.foreign_forces_dropped += other.foreign_forces_dropped;
        self.void_forces += other.void_forces;
    }
}
