//! Structure (body) storage. A structure is the set of nodes that springs connect into one
//! body; its members are the nodes whose `structure` names it.

use crate::StructureId;
use crate::ids::IdTable;
use crate::nodes::permute;

/// All structures of a world, by storage row. Per-structure data lives in columns.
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
    /// The storage row of a structure, or `None` if it is gone.
    pub fn row_of(&self, id: StructureId) -> Option<usize> {
        self.ids.row_of(id)
    }
    /// Structure ids, by row.
    pub fn ids(&self) -> &[StructureId] {
        &self.id
    }

    pub(crate) fn swap_remove(&mut self, row: usize) {
        let gone = self.id.swap_remove(row);
        self.ids.retire(gone);
        if let Some(&moved) = self.id.get(row) {
            self.ids.moved(moved, row);
        }
    }

    pub(crate) fn permute(&mut self, order: &[usize]) {
        permute(&mut self.id, order);
        for (row, &id) in self.id.iter().enumerate() {
            self.ids.moved(id, row);
        }
    }
}
