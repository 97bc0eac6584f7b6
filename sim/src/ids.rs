//! Stable ids for nodes, springs and structures, and the table that finds their storage row.
//!
//! Ids are handed out in increasing order and never reused, so a handle to a removed node
//! answers "gone" forever instead of silently pointing at a newcomer (the thesis's views).
//! Ids, not storage rows, define the canonical order the hash and snapshots use.

use serde::{Deserialize, Serialize};
use std::fmt;

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $prefix:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[repr(transparent)]
        #[serde(transparent)]
        pub struct $name(pub u32);

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, concat!($prefix, "{}"), self.0)
            }
        }

        impl From<$name> for u32 {
            fn from(id: $name) -> u32 {
                id.0
            }
        }

        impl StableId for $name {
            fn from_index(index: u32) -> Self {
                Self(index)
            }
            fn index(self) -> usize {
                self.0 as usize
            }
        }
    };
}

id_type!(
    /// A node's stable handle: valid across removals, reordering, splits and merges.
    NodeId,
    "n"
);
id_type!(
    /// A spring's stable handle.
    SpringId,
    "s"
);
id_type!(
    /// A structure's (body's) stable handle.
    StructureId,
    "b"
);

/// An id type that [`IdTable`] can map.
pub(crate) trait StableId: Copy + Ord {
    fn from_index(index: u32) -> Self;
    fn index(self) -> usize;
}

const GONE: u32 = u32::MAX;

/// The most ids of one kind a world issues over its life (2^28).
pub const MAX_IDS: u32 = 1 << 28;

/// Ids per page of an [`IdTable`].
const PAGE: usize = 256;

/// A directory entry for a run of ids none of which was live when the table was rebuilt.
const NO_PAGE: u32 = u32::MAX;

/// Maps ids to storage rows; lookup is two array reads.
///
/// Ids are split into pages of [`PAGE`]; a page holds the row of each of its ids. A world
/// that issues ids one by one has every page, but a table rebuilt from a snapshot has only
/// the pages of live ids. So restoring a snapshot allocates in proportion to what it holds
/// (1 KiB per live id at most) and to its issued count only by 4 bytes per page (4 MiB at
/// [`MAX_IDS`]), however few bytes an untrusted peer spent to claim that count.
#[derive(Clone, Debug, Default)]
pub(crate) struct IdTable {
    issued: u32,
    /// For each page of ids, its index in `pages`, or [`NO_PAGE`].
    dir: Vec<u32>,
    /// Pages in id order, so walking them walks live ids in the canonical order.
    pages: Vec<[u32; PAGE]>,
}

impl IdTable {
    /// The heap bytes the table holds.
    pub(crate) fn heap_bytes(&self) -> usize {
        self.dir.capacity() * 4 + self.pages.capacity() * PAGE * 4
    }

    /// Issues the next id, stored at `row`; `None` once [`MAX_IDS`] have been issued.
    pub(crate) fn issue<I: StableId>(&mut self, row: usize) -> Option<I> {
        let index = self.issued;
        if index >= MAX_IDS {
            return None;
        }
        let page = index as usize / PAGE;
        if page == self.dir.len() {
            self.dir.push(NO_PAGE);
        }
        if self.dir[page] == NO_PAGE {
            self.dir[page] = self.pages.len() as u32;
            self.pages.push([GONE; PAGE]);
        }
        self.issued += 1;
        let id = I::from_index(index);
        *self.entry(id) = row as u32;
        Some(id)
    }

    /// The row of `id`, or `None` if it was removed or never issued.
    #[inline]
    pub(crate) fn row_of<I: StableId>(&self, id: I) -> Option<usize> {
        let page = *self.dir.get(id.index() / PAGE)?;
        match self.pages.get(page as usize)?[id.index() % PAGE] {
            GONE => None,
            s => Some(s as usize),
        }
    }

    /// Records that `id` now lives at `row`.
    pub(crate) fn moved<I: StableId>(&mut self, id: I, row: usize) {
        *self.entry(id) = row as u32;
    }

    /// Marks `id` as gone for good.
    pub(crate) fn retire<I: StableId>(&mut self, id: I) {
        *self.entry(id) = GONE;
    }

    /// How many ids have been issued, live or gone: the next id's index.
    pub(crate) fn issued(&self) -> u32 {
        self.issued
    }

    /// The rows of live ids, in id order: the canonical order.
    pub(crate) fn live_rows(&self) -> impl Iterator<Item = usize> + '_ {
        self.pages
            .iter()
            .flatten()
            .filter(|&&s| s != GONE)
            .map(|&s| s as usize)
    }

    /// Rebuilds the table from the ids stored at each row, with `issued` ids handed out so far.
    /// `None` if an id repeats or is not below `issued`, or `issued` exceeds [`MAX_IDS`].
    pub(crate) fn rebuild<I: StableId>(ids: &[I], issued: u32) -> Option<Self> {
        if issued > MAX_IDS || ids.iter().any(|id| id.index() >= issued as usize) {
            return None;
        }
        let mut live: Vec<usize> = ids.iter().map(|id| id.index() / PAGE).collect();
        live.sort_unstable();
        live.dedup();
        let mut dir = vec![NO_PAGE; (issued as usize).div_ceil(PAGE)];
        for (index, &page) in live.iter().enumerate() {
            dir[page] = index as u32;
        }
        let mut table = Self {
            issued,
            dir,
            pages: vec![[GONE; PAGE]; live.len()],
        };
        for (row, &id) in ids.iter().enumerate() {
            let entry = table.entry(id);
            if *entry != GONE {
                return None;
            }
            *entry = row as u32;
        }
        Some(table)
    }

    /// The entry of an issued id whose page is held.
    fn entry<I: StableId>(&mut self, id: I) -> &mut u32 {
        let page = self.dir[id.index() / PAGE] as usize;
        &mut self.pages[page][id.index() % PAGE]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn issued_ids_map_to_their_rows_until_retired() {
        let mut table = IdTable::default();
        let ids: Vec<NodeId> = (0..600).map(|i| table.issue(599 - i).unwrap()).collect();
        assert_eq!(ids[0], NodeId(0));
        assert_eq!(ids[599], NodeId(599));
        assert_eq!(table.issued(), 600);
        assert_eq!(table.row_of(NodeId(300)), Some(299));
        table.retire(NodeId(300));
        table.moved(NodeId(301), 7);
        assert_eq!(table.row_of(NodeId(300)), None);
        assert_eq!(table.row_of(NodeId(301)), Some(7));
        assert_eq!(table.row_of(NodeId(600)), None);
        assert_eq!(table.live_rows().count(), 599);
        assert_eq!(table.live_rows().next(), Some(599));
    }

    #[test]
    fn rebuild_restores_lookups_and_canonical_order() {
        let ids = [NodeId(700), NodeId(3), NodeId(256)];
        let table = IdTable::rebuild(&ids, 701).unwrap();
        assert_eq!(table.row_of(NodeId(700)), Some(0));
        assert_eq!(table.row_of(NodeId(3)), Some(1));
        assert_eq!(table.row_of(NodeId(256)), Some(2));
        assert_eq!(table.row_of(NodeId(4)), None);
        assert_eq!(table.row_of(NodeId(500)), None);
        assert_eq!(table.live_rows().collect::<Vec<_>>(), [1, 2, 0]);
        let mut table = table;
        let next: NodeId = table.issue(3).unwrap();
        assert_eq!((next, table.row_of(next)), (NodeId(701), Some(3)));
    }

    #[test]
    fn rebuild_refuses_repeated_and_unissued_ids() {
        assert!(IdTable::rebuild(&[NodeId(1), NodeId(1)], 2).is_none());
        assert!(IdTable::rebuild(&[NodeId(2)], 2).is_none());
        assert!(IdTable::rebuild::<NodeId>(&[], MAX_IDS + 1).is_none());
    }

    /// A forged snapshot claiming every id issued, with two live ones far apart, once made a
    /// restore allocate 1 GiB per kind; now it holds two pages and the directory.
    #[test]
    fn rebuild_allocates_for_live_ids_not_for_issued_ones() {
        let ids = [NodeId(0), NodeId(MAX_IDS - 1)];
        let mut table = IdTable::rebuild(&ids, MAX_IDS).unwrap();
        assert_eq!(table.pages.len(), 2);
        assert_eq!(table.dir.len() * 4, 4 << 20);
        assert_eq!(table.row_of(NodeId(MAX_IDS - 1)), Some(1));
        assert_eq!(table.issue::<NodeId>(2), None);
    }

    #[test]
    fn issuing_after_a_rebuild_without_the_last_page_adds_it() {
        let mut table = IdTable::rebuild(&[NodeId(0)], 300).unwrap();
        assert_eq!(table.pages.len(), 1);
        let id: NodeId = table.issue(1).unwrap();
        assert_eq!((id, table.row_of(id)), (NodeId(300), Some(1)));
        assert_eq!(table.live_rows().collect::<Vec<_>>(), [0, 1]);
    }
}
