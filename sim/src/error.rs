//! The one error type of the engine's API. The step itself cannot fail.

use crate::{NodeId, SpringId, StructureId};

/// What went wrong when building, editing or restoring a world.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Error {
    /// The node was removed, or never existed.
    #[error("node {0} does not exist (removed, or never created)")]
    NodeGone(NodeId),
    /// The node is static: nothing can set it in motion (make it kinematic to script it).
    #[error("node {0} is static: it cannot be set in motion (make it kinematic to move it)")]
    StaticNode(NodeId),
    /// The spring was removed (or broke), or never existed.
    #[error("spring {0} does not exist (removed, or never created)")]
    SpringGone(SpringId),
    /// The structure was removed, merged away, or never existed.
    #[error("structure {0} does not exist (removed, merged, or never created)")]
    StructureGone(StructureId),
    /// The threads a simulation asked for could not be started.
    #[error("cannot start {threads} threads: {reason}")]
    Threads {
        /// How many were asked for.
        threads: usize,
        /// Why not, as the system said.
        reason: String,
    },
    /// A parameter is outside its valid range.
    #[error("invalid {name}: {value} ({rule})")]
    InvalidParameter {
        /// Which parameter.
        name: &'static str,
        /// The value given, as text.
        value: String,
        /// What it must satisfy.
        rule: &'static str,
    },
    /// A spring would join a node to itself.
    #[error("a spring cannot join node {0} to itself")]
    SelfSpring(NodeId),
    /// A structure would be joined to itself.
    #[error("structure {0} cannot be joined to itself")]
    SelfJoin(StructureId),
    /// No node of one structure is within the join distance of a node of the other, so
    /// joining them would not make one connected body.
    #[error("no node pairs of {into} and {from} are within {max_distance}; nothing to join")]
    NothingToJoin {
        /// The structure that would have kept its id.
        into: StructureId,
        /// The structure that would have merged into it.
        from: StructureId,
        /// The join distance given, as text.
        max_distance: String,
    },
    /// A spring would join nodes of two structures; join the structures instead.
    #[error("nodes {a} and {b} are in different structures; use join to connect structures")]
    CrossStructureSpring {
        /// One end.
        a: NodeId,
        /// The other end.
        b: NodeId,
    },
    /// A list that must name every live item exactly once does not.
    #[error("not a permutation of the live {what}: {detail}")]
    NotAPermutation {
        /// `"nodes"`, `"springs"` or `"structures"`.
        what: &'static str,
        /// What is wrong with it.
        detail: String,
    },
    /// Every id of a kind has been issued ([`crate::MAX_IDS`]); ids are never reused.
    #[error("all {max} {0} ids have been issued; ids are never reused", max = crate::MAX_IDS)]
    IdsExhausted(&'static str),
    /// An effect was placed before one of an earlier stage.
    #[error("effect `{effect}` ({stage:?}) cannot follow `{after}` ({after_stage:?})")]
    EffectOrder {
        /// The effect being placed.
        effect: String,
        /// Its stage.
        stage: crate::Stage,
        /// The effect before it.
        after: String,
        /// That effect's stage.
        after_stage: crate::Stage,
    },
    /// The pipeline already has an effect with this name; names are unique within a pipeline.
    #[error("the pipeline already has an effect named `{name}`")]
    EffectExists {
        /// The name.
        name: String,
    },
    /// No effect in the pipeline has this name.
    #[error("no effect named `{0}` in the pipeline")]
    NoSuchEffect(String),
    /// A column with this name is already attached.
    #[error("a {kind} column named `{name}` already exists")]
    ColumnExists {
        /// `"node"` or `"structure"`.
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// A column key from another world, or of another type.
    #[error("column `{0}` does not belong to this world")]
    ForeignColumn(String),
    /// A save was made by a simulation with other effects or columns than this one.
    #[error("the save does not fit this simulation: {0}")]
    SaveMismatch(&'static str),
    /// A snapshot could not be read, is not valid, or does not fit this world.
    #[error("snapshot: {0}")]
    Snapshot(SnapshotError),
}

impl From<SnapshotError> for Error {
    fn from(e: SnapshotError) -> Self {
        Error::Snapshot(e)
    }
}

/// Why a snapshot was refused, by [`crate::Snapshot::from_bytes`] or [`crate::World::restore`].
///
/// A snapshot may come from an untrusted peer, so every way it can be wrong is an error here,
/// never a panic. For an invalid item, `cause` is the error adding that item would give.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotError {
    /// The encoded snapshot is longer than [`crate::MAX_SNAPSHOT_BYTES`]; not decoded.
    #[error("{len} bytes exceed the {max}-byte limit")]
    TooLarge {
        /// Its length in bytes.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// The bytes end before the snapshot does.
    #[error("truncated: the bytes end before the snapshot does")]
    Truncated,
    /// The bytes are not a snapshot in the engine's encoding.
    #[error("undecodable: {reason}")]
    Undecodable {
        /// What the decoder found wrong.
        reason: String,
    },
    /// Bytes follow the end of the snapshot.
    #[error("{count} trailing bytes")]
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// The snapshot is of another layout version than [`crate::SNAPSHOT_FORMAT`].
    #[error("format {found} (this build reads {supported})")]
    UnsupportedFormat {
        /// The snapshot's format.
        found: u32,
        /// The format this build reads.
        supported: u32,
    },
    /// The snapshot was taken of a world on another scalar type.
    #[error("taken with scalar {found}, restoring into {expected}")]
    ScalarMismatch {
        /// The snapshot's scalar ([`crate::Scalar::NAME`]).
        found: String,
        /// The scalar of the world restoring it.
        expected: &'static str,
    },
    /// The time step is invalid.
    #[error("time step: {cause}")]
    InvalidTimeStep {
        /// What is wrong with it.
        cause: Box<Error>,
    },
    /// The ids of one kind repeat, or exceed the count of ids issued.
    #[error("{kind} ids repeat or exceed the issued count")]
    InconsistentIds {
        /// `"node"`, `"spring"` or `"structure"`.
        kind: &'static str,
    },
    /// A node is invalid: bad mass or radius, or its structure does not exist.
    #[error("node {id}: {cause}")]
    InvalidNode {
        /// The node.
        id: NodeId,
        /// What is wrong with it.
        cause: Box<Error>,
    },
    /// A spring is invalid: bad rest length or parameters, or its ends do not exist, are the
    /// same node or are in different structures.
    #[error("spring {id}: {cause}")]
    InvalidSpring {
        /// The spring.
        id: SpringId,
        /// What is wrong with it.
        cause: Box<Error>,
    },
    /// A pending external force is on a node that does not exist.
    #[error("pending force on node {node}: {cause}")]
    InvalidForce {
        /// The node pushed.
        node: NodeId,
        /// What is wrong with it.
        cause: Box<Error>,
    },
    /// The snapshot has another number of columns of a kind than the world has attached.
    #[error("{found} {kind} columns in the snapshot, {attached} attached")]
    ColumnCount {
        /// `"node"` or `"structure"`.
        kind: &'static str,
        /// How many the snapshot has.
        found: usize,
        /// How many the world has.
        attached: usize,
    },
    /// The snapshot names a column twice.
    #[error("{kind} column `{name}` appears twice")]
    DuplicateColumn {
        /// `"node"` or `"structure"`.
        kind: &'static str,
        /// The column.
        name: String,
    },
    /// The snapshot has a column the world has not attached.
    #[error("{kind} column `{name}` is not attached")]
    UnknownColumn {
        /// `"node"` or `"structure"`.
        kind: &'static str,
        /// The column.
        name: String,
    },
    /// A column's values cannot be decoded as the attached column's type.
    #[error("{kind} column `{name}`: undecodable: {reason}")]
    UndecodableColumn {
        /// `"node"` or `"structure"`.
        kind: &'static str,
        /// The column.
        name: String,
        /// What the decoder found wrong.
        reason: String,
    },
    /// A column has another number of values than there are rows.
    #[error("{kind} column `{name}`: {values} values for {rows} rows")]
    ColumnLength {
        /// `"node"` or `"structure"`.
        kind: &'static str,
        /// The column.
        name: String,
        /// How many values it has.
        values: usize,
        /// How many rows (nodes or structures) there are.
        rows: usize,
    },
    /// Bytes follow the end of a column's values.
    #[error("{kind} column `{name}`: {count} trailing bytes")]
    ColumnTrailingBytes {
        /// `"node"` or `"structure"`.
        kind: &'static str,
        /// The column.
        name: String,
        /// How many.
        count: usize,
    },
}

/// Checks a parameter, naming it in the error.
pub(crate) fn check(
    ok: bool,
    name: &'static str,
    value: impl std::fmt::Display,
    rule: &'static str,
) -> Result<(), Error> {
    if ok {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value: value.to_string(),
            rule,
        })
    }
}
