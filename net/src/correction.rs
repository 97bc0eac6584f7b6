//! What a rollback changed in the world the game drew: each node's move at the tick that was
//! on screen, measured exactly once re-simulation reaches that tick again.
//!
//! A rollback replaces the predicted world with one stepped from the confirmed frames. The
//! pieces on screen jump by the difference, which a renderer eases out ([`crate::Smoothing`]);
//! comparing the two worlds at the same tick tells that jump apart from the pieces' own motion,
//! which a comparison of two redraws (at different ticks) cannot.

use crate::{NodeId, Tick};
use springlock_sim::{Fixed, Vec3, World};

/// How far a rollback moved each node of the world drawn at `tick`: the new position less the
/// one drawn. Nodes that did not move, and nodes gone since, are left out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Correction {
    /// The tick compared: the world after it was drawn, then re-simulated.
    pub tick: Tick,
    /// Each moved node and its move, for drawing.
    pub moved: Vec<(NodeId, glam::Vec3)>,
}

/// The world as drawn when a rollback undid it: its tick and its nodes' positions.
pub(crate) struct Shown {
    tick: Tick,
    ids: Vec<NodeId>,
    positions: Vec<Vec3<Fixed>>,
}

impl Shown {
    /// Remembers `world`, about to be rolled back.
    pub(crate) fn of(world: &World<Fixed>) -> Self {
        let nodes = world.nodes();
        Self {
            tick: world.tick(),
            ids: nodes.ids().to_vec(),
            positions: nodes.positions().to_vec(),
        }
    }

    /// The world that was drawn, once `world` is at its tick again: what moved, or `None` while
    /// re-simulation has not reached it.
    pub(crate) fn compare(&self, world: &World<Fixed>) -> Option<Correction> {
        if world.tick() != self.tick {
            return None;
        }
        let nodes = world.nodes();
        let now = nodes.positions();
        let moved = self
            .ids
            .iter()
            .zip(&self.positions)
            .filter_map(|(&id, &was)| {
                let at = now[nodes.row_of(id)?];
                (at != was).then(|| (id, (at - was).to_glam()))
            })
            .collect();
        Some(Correction {
            tick: self.tick,
            moved,
        })
    }
}
