//! Ownership: a player's forces move only what that player owns.
//!
//! The relay forwards whatever a player sends; it cannot know which ship is whose. The game's
//! rules can, so the rule lives in the world: a game that attaches [`Owners`] when it builds
//! the world from the settings names each structure's owner, and every peer then drops,
//! before the step, each force a player puts on a node whose structure that player does not
//! own. The owners are a structure column, so they are hashed, carried in snapshots and
//! checkpoints, and inherited by the pieces a structure breaks into. A world without the
//! column is a sandbox: every player may push every node.

use crate::PlayerId;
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
        let row = structures
            .row_of(structure)
            .ok_or(Error::StructureGone(structure))?;
        owners[row] = owner;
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
