//! Stable ids for nodes, springs and structures, and the table that finds their storage slot.
//!
//! Ids are handed out in increasing order and never reused, so a handle to a removed node
//! answers "gone" forever instead of silently pointing at a newcomer (the thesis's views).
//! Ids, not storage slots, define the canonical order the hash and snapshots use.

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

/// The most ids of one kind a world issues over its life (2^28), which also bounds the
/// memory a snapshot from an untrusted peer can make a restore allocate.
pub const MAX_IDS: u32 = 1 << 28;

/// Maps ids to storage slots; ids are the table's indices, so lookup is one array read.
#[derive(Clone, Debug, Default)]
pub(crate) struct IdTable {
    slots: Vec<u32>,
}

impl IdTable {
    /// Issues the next id, stored at `slot`; `None` once [`MAX_IDS`] have been issued.
    pub(crate) fn issue<I: StableId>(&mut self, slot: usize) -> Option<I> {
        let index = u32::try_from(self.slots.len())
            .ok()
            .filter(|&i| i < MAX_IDS)?;
        self.slots.push(slot as u32);
        Some(I::from_index(index))
    }

    /// The slot of `id`, or `None` if it was removed or never issued.
    #[inline]
    pub(crate) fn slot<I: StableId>(&self, id: I) -> Option<usize> {
        match self.slots.get(id.index()) {
            Some(&s) if s != GONE => Some(s as usize),
            _ => None,
        }
    }

    /// Records that `id` now lives at `slot`.
    pub(crate) fn moved<I: StableId>(&mut self, id: I, slot: usize) {
        self.slots[id.index()] = slot as u32;
    }

    /// Marks `id` as gone for good.
    pub(crate) fn retire<I: StableId>(&mut self, id: I) {
        self.slots[id.index()] = GONE;
    }

    /// How many ids have been issued, live or gone: the next id's index.
    pub(crate) fn issued(&self) -> u32 {
        self.slots.len() as u32
    }

    /// The slots of live ids, in id order: the canonical order.
    pub(crate) fn live_slots(&self) -> impl Iterator<Item = usize> + '_ {
        self.slots
            .iter()
            .filter(|&&s| s != GONE)
            .map(|&s| s as usize)
    }

    /// Rebuilds the table from the ids stored at each slot, with `issued` ids handed out so far.
    /// `None` if an id repeats or is not below `issued`, or `issued` exceeds [`MAX_IDS`].
    pub(crate) fn rebuild<I: StableId>(ids: &[I], issued: u32) -> Option<Self> {
        if issued > MAX_IDS {
            return None;
        }
        let mut slots = vec![GONE; issued as usize];
        for (slot, id) in ids.iter().enumerate() {
            let entry = slots.get_mut(id.index())?;
            if *entry != GONE {
                return None;
            }
            *entry = slot as u32;
        }
        Some(Self { slots })
    }
}
