//! Removing and reordering: the edits that move storage slots while ids stay put.

use crate::{Error, NodeId, Scalar, SpringId, StructureId, World};
use std::collections::BTreeSet;

impl<S: Scalar> World<S> {
    /// Removes nodes and every spring attached to them. A structure left with no nodes is
    /// removed; one left in several pieces splits (see [`World::events`]). Nothing changes
    /// unless every id is live.
    pub fn remove_nodes(&mut self, ids: &[NodeId]) -> Result<(), Error> {
        for &id in ids {
            self.node_slot(id)?;
        }
        let doomed: BTreeSet<NodeId> = ids.iter().copied().collect();
        let keep: Vec<bool> = self
            .spring_end_ids()
            .iter()
            .map(|ends| ends.iter().all(|id| !doomed.contains(id)))
            .collect();
        self.springs.retain(|s| keep[s]);
        let ends = self.spring_end_ids();
        let mut touched = BTreeSet::new();
        for &id in &doomed {
            let slot = self.node_slot(id)?;
            touched.insert(self.nodes.structure[slot]);
            self.nodes.swap_remove(slot);
            self.node_columns.swap_remove(slot);
        }
        self.set_spring_ends(&ends);
        self.external.retain(|(id, _)| !doomed.contains(id));
        for &structure in &touched {
            if !self.nodes.structure.contains(&structure) {
                let slot = self.structure_slot(structure)?;
                self.structures.swap_remove(slot);
                self.structure_columns.swap_remove(slot);
            }
        }
        touched.retain(|&s| self.structures.slot(s).is_some());
        self.split_disconnected(&touched);
        Ok(())
    }

    /// Removes springs; a structure they held together splits into its pieces (see
    /// [`World::events`]). Nothing changes unless every id is live.
    pub fn remove_springs(&mut self, ids: &[SpringId]) -> Result<(), Error> {
        let mut doomed = vec![false; self.springs.len()];
        for &id in ids {
            doomed[self.springs.slot(id).ok_or(Error::SpringGone(id))?] = true;
        }
        self.remove_spring_slots(&doomed);
        Ok(())
    }

    /// Removes the springs whose slot is marked, then splits what they held together.
    pub(crate) fn remove_spring_slots(&mut self, doomed: &[bool]) {
        let touched: BTreeSet<StructureId> = (0..doomed.len())
            .filter(|&s| doomed[s])
            .map(|s| self.nodes.structure[self.springs.ends[s][0] as usize])
            .collect();
        self.springs.retain(|s| !doomed[s]);
        self.split_disconnected(&touched);
    }

    /// Rearranges node storage into the order given, which must list every live node once.
    /// Ids, the hash and (for fixed point) every future state are unchanged: this is how the
    /// thesis's "mask" test permutes a world.
    pub fn reorder_nodes(&mut self, order: &[NodeId]) -> Result<(), Error> {
        let slots = permutation("nodes", order, self.nodes.len(), |id| self.nodes.slot(id))?;
        let ends = self.spring_end_ids();
        self.nodes.permute(&slots);
        self.node_columns.permute(&slots);
        self.set_spring_ends(&ends);
        Ok(())
    }

    /// Rearranges spring storage into the order given, which must list every live spring once.
    pub fn reorder_springs(&mut self, order: &[SpringId]) -> Result<(), Error> {
        let slots = permutation("springs", order, self.springs.len(), |id| {
            self.springs.slot(id)
        })?;
        self.springs.permute(&slots);
        Ok(())
    }

    /// Rearranges structure storage into the order given, which must list every live
    /// structure once.
    pub fn reorder_structures(&mut self, order: &[StructureId]) -> Result<(), Error> {
        let slots = permutation("structures", order, self.structures.len(), |id| {
            self.structures.slot(id)
        })?;
        self.structures.permute(&slots);
        self.structure_columns.permute(&slots);
        Ok(())
    }

    /// Moves every node of `from` into `into` and removes `from`; `into` keeps its own
    /// structure-column values.
    pub(crate) fn merge_structures(&mut self, into: StructureId, from: StructureId) {
        for s in self.nodes.structure.iter_mut().filter(|s| **s == from) {
            *s = into;
        }
        if let Some(slot) = self.structures.slot(from) {
            self.structures.swap_remove(slot);
            self.structure_columns.swap_remove(slot);
        }
    }

    /// Each spring's end nodes by id, to survive node slots moving.
    fn spring_end_ids(&self) -> Vec<[NodeId; 2]> {
        let id = &self.nodes.id;
        self.springs
            .ends
            .iter()
            .map(|&[a, b]| [id[a as usize], id[b as usize]])
            .collect()
    }

    /// Points every spring at the current slots of its end nodes, which must all be live.
    fn set_spring_ends(&mut self, ends: &[[NodeId; 2]]) {
        let nodes = &self.nodes;
        let slot = |id: NodeId| nodes.slot(id).map_or(u32::MAX, |s| s as u32);
        for (end, &[a, b]) in self.springs.ends.iter_mut().zip(ends) {
            *end = [slot(a), slot(b)];
        }
    }
}

/// The old slots in the new order, if `order` names each of `len` live items exactly once.
fn permutation<I: Copy + std::fmt::Display>(
    what: &'static str,
    order: &[I],
    len: usize,
    slot: impl Fn(I) -> Option<usize>,
) -> Result<Vec<usize>, Error> {
    let fail = |detail: String| Error::NotAPermutation { what, detail };
    if order.len() != len {
        return Err(fail(format!("{} given, {len} live", order.len())));
    }
    let mut seen = vec![false; len];
    order
        .iter()
        .map(|&id| {
            let s = slot(id).ok_or_else(|| fail(format!("{id} is not live")))?;
            if std::mem::replace(&mut seen[s], true) {
                return Err(fail(format!("{id} appears twice")));
            }
            Ok(s)
        })
        .collect()
}
