//! Snapshots: the whole state of a world as serde data, restored bit for bit.
//!
//! A snapshot keeps storage order, so a restored world is identical to the original down to
//! row order (which matters for the float scalars) and has the same hash and the same
//! future. Restoring validates everything, as a snapshot may come from an untrusted peer.

use crate::columns::encoding;
use crate::ids::IdTable;
use crate::nodes::NodeRow;
use crate::shared::Shared;
use crate::{
    Error, NodeId, Scalar, SnapshotError, SpringId, SpringParams, StructureId, Tick, Vec3, World,
};
use bincode::error::DecodeError;
use serde::{Deserialize, Serialize};

/// The version of the snapshot layout; bumped on every change to it.
pub const SNAPSHOT_FORMAT: u32 = 1;

/// The largest encoded snapshot [`Snapshot::from_bytes`] accepts.
pub const MAX_SNAPSHOT_BYTES: usize = 1 << 28;

/// A world's complete state. Serialise it with any serde format, or use
/// [`Snapshot::to_bytes`] for the engine's own fixed little-endian encoding.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "S: Scalar")]
pub struct Snapshot<S> {
    format: u32,
    scalar: String,
    dt: S,
    pub(crate) tick: Tick,
    ids_issued: [u32; 3],
    pub(crate) nodes: Vec<(NodeId, NodeRow<S>)>,
    pub(crate) springs: Vec<SpringRow<S>>,
    pub(crate) structures: Vec<StructureId>,
    node_columns: Vec<(String, Vec<u8>)>,
    structure_columns: Vec<(String, Vec<u8>)>,
    external: Vec<(NodeId, Vec3<S>)>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "S: Scalar")]
pub(crate) struct SpringRow<S> {
    pub(crate) id: SpringId,
    ends: [NodeId; 2],
    rest: S,
    params: SpringParams<S>,
}

impl<S: Scalar> Snapshot<S> {
    /// The tick whose frame the snapshot comes after, `None` for a world that never stepped
    /// (labelled as a [`crate::Save`] is).
    pub fn after(&self) -> Option<Tick> {
        self.tick.0.checked_sub(1).map(Tick)
    }

    /// The snapshot in the engine's encoding (bincode, little-endian, fixed-width integers).
    pub fn to_bytes(&self) -> Vec<u8> {
        bincode::serde::encode_to_vec(self, encoding()).unwrap_or_default()
    }

    /// Reads [`Snapshot::to_bytes`] output; refuses oversized, truncated or trailing input.
    /// The content is checked when it is restored.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, Error> {
        if bytes.len() > MAX_SNAPSHOT_BYTES {
            return Err(SnapshotError::TooLarge {
                len: bytes.len(),
                max: MAX_SNAPSHOT_BYTES,
            }
            .into());
        }
        let (snap, used): (Self, usize) =
            crate::decode_bounded(bytes, encoding()).map_err(|e| match e {
                DecodeError::UnexpectedEnd { .. } => SnapshotError::Truncated,
                e => SnapshotError::Undecodable {
                    reason: e.to_string(),
                },
            })?;
        if used != bytes.len() {
            return Err(SnapshotError::TrailingBytes {
                count: bytes.len() - used,
            }
            .into());
        }
        Ok(snap)
    }
}

impl<S: Scalar> World<S> {
    /// The world's complete state.
    pub fn snapshot(&self) -> Snapshot<S> {
        let n = &self.nodes;
        let s = &self.springs;
        Snapshot {
            format: SNAPSHOT_FORMAT,
            scalar: S::NAME.to_owned(),
            dt: self.dt,
            tick: self.tick,
            ids_issued: [n.ids.issued(), s.ids.issued(), self.structures.ids.issued()],
            nodes: (0..n.len()).map(|i| (n.id[i], n.row(i))).collect(),
            springs: (0..s.len())
                .map(|i| SpringRow {
                    id: s.id[i],
                    ends: s.ends[i].map(|e| n.id[e as usize]),
                    rest: s.rest[i],
                    params: s.params[i],
                })
                .collect(),
            structures: self.structures.id.clone(),
            node_columns: self.node_columns.encode(),
            structure_columns: self.structure_columns.encode(),
            external: self.external.clone(),
        }
    }

    /// Replaces this world's state with the snapshot's. The snapshot must have been taken of a
    /// world with the same columns attached. Every node and spring passes the checks adding
    /// it would; a failure is an [`Error::Snapshot`] naming the item. On error, nothing
    /// changes.
    pub fn restore(&mut self, snap: &Snapshot<S>) -> Result<(), Error> {
        if snap.format != SNAPSHOT_FORMAT {
            return Err(SnapshotError::UnsupportedFormat {
                found: snap.format,
                supported: SNAPSHOT_FORMAT,
            }
            .into());
        }
        if snap.scalar != S::NAME {
            return Err(SnapshotError::ScalarMismatch {
                found: snap.scalar.clone(),
                expected: S::NAME,
            }
            .into());
        }
        // Built aside and swapped in at the end, so that on error nothing changes. Every item
        // passes the same checks as when it was added (`check_node`, `check_spring`).
        let mut w = World::new(snap.dt)
            .map_err(|e| SnapshotError::InvalidTimeStep { cause: Box::new(e) })?;
        w.tick = snap.tick;
        let [node_ids, spring_ids, structure_ids] = snap.ids_issued;
        let inconsistent = |kind| SnapshotError::InconsistentIds { kind };

        let structures = w.structures.make_mut();
        structures.id = snap.structures.clone();
        structures.ids = IdTable::rebuild(&structures.id, structure_ids)
            .ok_or_else(|| inconsistent("structure"))?;

        for &(id, row) in &snap.nodes {
            w.check_node(&row).map_err(|e| SnapshotError::InvalidNode {
                id,
                cause: Box::new(e),
            })?;
            w.nodes.push(id, row);
        }
        let ids = IdTable::rebuild(&w.nodes.id, node_ids).ok_or_else(|| inconsistent("node"))?;
        w.nodes.ids = Shared::new(ids);

        for row in &snap.springs {
            let [sa, sb] = w
                .check_spring(row.ends, row.rest, &row.params)
                .map_err(|e| SnapshotError::InvalidSpring {
                    id: row.id,
                    cause: Box::new(e),
                })?;
            w.springs
                .make_mut()
                .push(row.id, [sa as u32, sb as u32], row.rest, row.params);
        }
        let springs = w.springs.make_mut();
        springs.ids =
            IdTable::rebuild(&springs.id, spring_ids).ok_or_else(|| inconsistent("spring"))?;

        for &(node, _) in &snap.external {
            w.node_row(node).map_err(|e| SnapshotError::InvalidForce {
                node,
                cause: Box::new(e),
            })?;
        }
        w.external = snap.external.clone();

        w.node_columns = self.node_columns.clone();
        w.node_columns
            .decode("node", &snap.node_columns, w.nodes.len())?;
        w.structure_columns = self.structure_columns.clone();
        w.structure_columns
            .decode("structure", &snap.structure_columns, w.structures.len())?;
        *self = w;
        Ok(())
    }
}
