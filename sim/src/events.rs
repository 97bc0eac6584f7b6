//! What happened during a step, readable after it (the thesis's listeners), in canonical order.

use crate::{NodeId, SpringId, StructureId};

/// Two nodes that touched: their spheres overlapped and pushed each other apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Contact {
    /// The node with the smaller id.
    pub a: NodeId,
    /// The other node.
    pub b: NodeId,
    /// Their structures, in the same order.
    pub structures: [StructureId; 2],
}

/// A spring stretched past its break ratio, and removed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Break {
    /// The spring, now gone.
    pub spring: SpringId,
    /// The nodes it joined.
    pub nodes: [NodeId; 2],
}

/// A structure that fell apart into connected pieces.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Split {
    /// The structure that split; it lives on as the piece holding its smallest node id.
    pub from: StructureId,
    /// Every piece, `from` first, then the new structures in order of their smallest node id.
    pub pieces: Vec<StructureId>,
}

/// The events of the last step, plus those of edits made since it; cleared when a step begins.
/// Each list is in a canonical order (by id), the same on every peer.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StepEvents {
    /// Node pairs in contact, by `(a, b)`.
    pub contacts: Vec<Contact>,
    /// Springs broken, by spring id.
    pub breaks: Vec<Break>,
    /// Structures split, in the order the splits happened.
    pub splits: Vec<Split>,
}

impl StepEvents {
    pub(crate) fn clear(&mut self) {
        self.contacts.clear();
        self.breaks.clear();
        self.splits.clear();
    }
}
