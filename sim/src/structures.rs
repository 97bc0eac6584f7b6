//! Structure (body) storage. A structure is the set of nodes that springs connect into one
//! body; its members are the nodes whose `structure` names it.

use crate::StructureId;
use crate::ids::IdTable;
use crate::nodes::permute;

/// All structures of a world, by storage slot. Per-structure data lives in columns.
#[derive(Clone, Debug, Default)]
pub struct Structures {
    pub(crate) id: Vec<StructureId>,
    pub(crate) ids: IdTable,
}

impl Structures {
    /// Number of live structures.
    pub fn len(&self) -> usize {
        self.id.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// The storage slot of a structure, or `None` if it is gone.
    pub fn slot(&self, id: StructureId) -> Option<usize> {
        self.ids.slot(id)
    }
    /// Structure ids, by slot.
    pub fn ids(&self) -> &[StructureId] {
        &self.id
    }

    pub(crate) fn swap_remove(&mut self, slot: usize) {
        let gone = self.id.swap_remove(slot);
        self.ids.retire(gone);
        if let Some(&moved) = self.id.get(slot) {
            self.ids.moved(moved, slot);
        }
    }

    pub(crate) fn permute(&mut self, order: &[usize]) {
        permute(&mut self.id, order);
        for (slot, &id) in self.id.iter().enumerate() {
            self.ids.moved(id, slot);
        }
    }
}
