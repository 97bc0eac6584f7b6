//! The one error type of the engine's API. The step itself cannot fail.

use crate::{NodeId, SpringId, StructureId};

/// What went wrong when building, editing or restoring a world.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Error {
    /// The node was removed, or never existed.
    #[error("node {0} does not exist (removed, or never created)")]
    NodeGone(NodeId),
    /// The spring was removed (or broke), or never existed.
    #[error("spring {0} does not exist (removed, or never created)")]
    SpringGone(SpringId),
    /// The structure was removed, merged away, or never existed.
    #[error("structure {0} does not exist (removed, merged, or never created)")]
    StructureGone(StructureId),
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
    /// A snapshot could not be read or does not fit this world.
    #[error("snapshot: {0}")]
    Snapshot(String),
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
