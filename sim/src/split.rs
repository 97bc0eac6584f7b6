//! Integrity: a structure that is no longer connected splits into its connected pieces.

use crate::events::Split;
use crate::{NodeId, Scalar, StructureId, World};
use std::collections::{BTreeMap, BTreeSet};

impl<S: Scalar> World<S> {
    /// Splits each of `structures` that its springs no longer hold together.
    ///
    /// The piece with the structure's smallest node id keeps the structure's id; the others
    /// get new ids in order of their smallest node id, and copies of the structure's column
    /// values. So the outcome depends on ids alone, never on storage order. (Should structure
    /// ids ever run out, the remaining pieces stay together, identically on every peer.)
    pub(crate) fn split_disconnected(&mut self, structures: &BTreeSet<StructureId>) {
        if structures.is_empty() {
            return;
        }
        let pieces = self.pieces(structures);
        for (from, groups) in pieces {
            if groups.len() < 2 {
                continue;
            }
            let Some(parent) = self.structures.row_of(from) else {
                continue;
            };
            let mut split = Split {
                from,
                pieces: vec![from],
            };
            for group in &groups[1..] {
                let structures = self.structures.make_mut();
                let row = structures.len();
                let Some(id) = structures.ids.issue(row) else {
                    break;
                };
                structures.id.push(id);
                self.structure_columns.push_copy_of(parent);
                let rows: Vec<usize> = group.iter().filter_map(|&n| self.nodes.row_of(n)).collect();
                let structure = self.nodes.structure.make_mut();
                for row in rows {
                    structure[row] = id;
                }
                split.pieces.push(id);
            }
            self.events.splits.push(split);
        }
    }

    /// For each structure, its connected pieces as node ids, each piece and the list of
    /// pieces in id order.
    fn pieces(
        &self,
        structures: &BTreeSet<StructureId>,
    ) -> BTreeMap<StructureId, Vec<Vec<NodeId>>> {
        let n = &self.nodes;
        let mut roots = UnionFind::new(n.len());
        for &[a, b] in &self.springs.ends {
            if structures.contains(&n.structure[a as usize]) {
                roots.union(a as usize, b as usize);
            }
        }
        let mut pieces: BTreeMap<StructureId, Vec<Vec<NodeId>>> = BTreeMap::new();
        let mut piece_of_root: BTreeMap<usize, usize> = BTreeMap::new();
        for row in n.ids.live_rows() {
            let structure = n.structure[row];
            if !structures.contains(&structure) {
                continue;
            }
            let groups = pieces.entry(structure).or_default();
            let index = *piece_of_root.entry(roots.find(row)).or_insert_with(|| {
                groups.push(Vec::new());
                groups.len() - 1
            });
            groups[index].push(n.id[row]);
        }
        pieces
    }
}

/// Disjoint sets over rows, with path halving.
struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
        }
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        self.parent[ra.max(rb)] = ra.min(rb);
    }
}
