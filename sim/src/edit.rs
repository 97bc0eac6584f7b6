//! Removing and reordering: the edits that move storage rows while ids stay put.

use crate::{Error, NodeId, Scalar, SpringId, StructureId, World};
use std::collections::BTreeSet;

impl<S: Scalar> World<S> {
    /// Removes nodes and every spring attached to them. A structure left with no nodes is
    /// removed; one left in several pieces splits (see [`World::events`]). Nothing changes
    /// unless every id is live.
    pub fn remove_nodes(&mut self, ids: &[NodeId]) -> Result<(), Error> {
        for &id in ids {
            self.node_row(id)?;
        }
        let doomed: BTreeSet<NodeId> = ids.iter().copied().collect();
        let keep: Vec<bool> = self
            .spring_end_ids()
            .iter()
            .map(|ends| ends.iter().all(|id| !doomed.contains(id)))
            .collect();
        self.springs.make_mut().retain(|s| keep[s]);
        let ends = self.spring_end_ids();
        let mut touched = BTreeSet::new();
        for &id in &doomed {
            let row = self.node_row(id)?;
            touched.insert(self.nodes.structure[row]);
            self.nodes.swap_remove(row);
            self.node_columns.swap_remove(row);
        }
        self.set_spring_ends(&ends);
        self.external.retain(|(id, _)| !doomed.contains(id));
        for &structure in &touched {
            if !self.nodes.structure.contains(&structure) {
                let row = self.structure_row(structure)?;
                self.structures.make_mut().swap_remove(row);
                self.structure_columns.swap_remove(row);
            }
        }
        touched.retain(|&s| self.structures.row_of(s).is_some());
        self.split_disconnected(&touched);
        Ok(())
    }

    /// Removes springs; a structure they held together splits into its pieces (see
    /// [`World::events`]). Nothing changes unless every id is live.
    pub fn remove_springs(&mut self, ids: &[SpringId]) -> Result<(), Error> {
        let mut doomed = vec![false; self.springs.len()];
        for &id in ids {
            doomed[self.springs.row_of(id).ok_or(Error::SpringGone(id))?] = true;
        }
        self.remove_spring_rows(&doomed);
        Ok(())
    }

    /// Removes the springs whose row is marked, then splits what they held together.
    pub(crate) fn remove_spring_rows(&mut self, doomed: &[bool]) {
        let touched: BTreeSet<StructureId> = (0..doomed.len())
            .filter(|&s| doomed[s])
            .map(|s| self.nodes.structure[self.springs.ends[s][0] as usize])
            .collect();
        self.springs.make_mut().retain(|s| !doomed[s]);
        self.split_disconnected(&touched);
    }

    /// Rearranges node storage into the order given, which must list every live node once.
    /// Ids, the hash and (for fixed point) every future state are unchanged: this is how the
    /// thesis's "mask" test permutes a world.
    pub fn reorder_nodes(&mut self, order: &[NodeId]) -> Result<(), Error> {
        let rows = permutation("nodes", order, self.nodes.len(), |id| self.nodes.row_of(id))?;
        let ends = self.spring_end_ids();
        self.nodes.permute(&rows);
        self.node_columns.permute(&rows);
        self.set_spring_ends(&ends);
        Ok(())
    }

    /// Rearranges spring storage into the order given, which must list every live spring once.
    pub fn reorder_springs(&mut self, order: &[SpringId]) -> Result<(), Error> {
        let rows = permutation("springs", order, self.springs.len(), |id| {
            self.springs.row_of(id)
        })?;
        self.springs.make_mut().permute(&rows);
        Ok(())
    }

    /// Rearranges structure storage into the order given, which must list every live
    /// structure once.
    pub fn reorder_structures(&mut self, order: &[StructureId]) -> Result<(), Error> {
        let rows = permutation("structures", order, self.structures.len(), |id| {
            self.structures.row_of(id)
        })?;
        self.structures.make_mut().permute(&rows);
        self.structure_columns.permute(&rows);
        Ok(())
    }

    /// Moves every node of `from` into `into` and removes `from`; `into` keeps its own
    /// structure-column values.
    pub(crate) fn merge_structures(&mut self, into: StructureId, from: StructureId) {
        for s in self
            .nodes
            .structure
            .make_mut()
            .iter_mut()
            .filter(|s| **s == from)
        {
            *s = into;
        }
        if let Some(row) = self.structures.row_of(from) {
            self.structures.make_mut().swap_remove(row);
            self.structure_columns.swap_remove(row);
        }
    }

    /// Each spring's end nodes by id, to survive node rows moving.
    fn spring_end_ids(&self) -> Vec<[NodeId; 2]> {
        let id = &self.nodes.id;
        self.springs
            .ends
            .iter()
            .map(|&[a, b]| [id[a as usize], id[b as usize]])
            .collect()
    }

    /// Points every spring at the current rows of its end nodes, which must all be live.
    fn set_spring_ends(&mut self, ends: &[[NodeId; 2]]) {
        let nodes = &self.nodes;
        let row = |id: NodeId| nodes.row_of(id).map_or(u32::MAX, |s| s as u32);
        for (end, &[a, b]) in self.springs.make_mut().ends.iter_mut().zip(ends) {
            *end = [row(a), row(b)];
        }
    }
}

/// The old rows in the new order, if `order` names each of `len` live items exactly once.
fn permutation<I: Copy + std::fmt::Display>(
    what: &'static str,
    order: &[I],
    len: usize,
    row: impl Fn(I) -> Option<usize>,
) -> Result<Vec<usize>, Error> {
    let fail = |detail: String| Error::NotAPermutation { what, detail };
    if order.len() != len {
        return Err(fail(format!("{} given, {len} live", order.len())));
    }
    let mut seen = vec![false; len];
    order
        .iter()
        .map(|&id| {
            let s = row(id).ok_or_else(|| fail(format!("{id} is not live")))?;
            if std::mem::replace(&mut seen[s], true) {
                return Err(fail(format!("{id} appears twice")));
            }
            Ok(s)
        })
        .collect()
}
