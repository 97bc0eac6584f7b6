//! Step traces ("heavy mode"): a hash after every effect of one step, so that when peers
//! desync they can name the first effect whose output differs, not only the node.
//!
//! The state hash cannot do this: mid-step the force effects write only the force
//! accumulator, which is not state. The trace hash ([`World::step_hash`]) covers the state hash
//! plus the forces and the step's events, everything an effect can write.

use crate::columns::encoding;
use crate::hash::StateHasher;
use crate::{Scalar, Tick, World};
use bincode::error::DecodeError;
use serde::{Deserialize, Serialize};

/// The most effects a trace may list; [`StepTrace::from_bytes`] refuses more.
pub const MAX_TRACE_EFFECTS: usize = 256;

/// The longest effect name, in bytes, a trace may hold; [`StepTrace::from_bytes`] refuses more.
pub const MAX_TRACE_NAME_BYTES: usize = 64;

/// The largest encoded trace: tick, start hash, effect count, then per effect a name (length
/// prefix and bytes) and a hash, all at their caps.
pub const MAX_TRACE_BYTES: usize = 3 * 8 + MAX_TRACE_EFFECTS * (8 + MAX_TRACE_NAME_BYTES + 8);

/// One step, hashed after every effect: [`crate::Simulation::step_traced`] makes it.
///
/// Peers that stepped the same tick compare traces with [`StepTrace::first_difference`]. A
/// trace is sent between peers, so it is serde data, its own encoding is
/// [`StepTrace::to_bytes`], and it is checked when read: at most [`MAX_TRACE_EFFECTS`]
/// effects, names of at most [`MAX_TRACE_NAME_BYTES`] bytes. (A pipeline beyond those caps
/// makes traces that other peers refuse.)
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "RawTrace")]
pub struct StepTrace {
    tick: Tick,
    pub(crate) start: u64,
    effects: Vec<(String, u64)>,
}

/// A trace as decoded, before its sizes are checked.
#[derive(Deserialize)]
struct RawTrace {
    tick: Tick,
    start: u64,
    effects: Vec<(String, u64)>,
}

impl TryFrom<RawTrace> for StepTrace {
    type Error = TraceError;
    fn try_from(raw: RawTrace) -> Result<Self, TraceError> {
        if raw.effects.len() > MAX_TRACE_EFFECTS {
            return Err(TraceError::TooManyEffects {
                count: raw.effects.len(),
                max: MAX_TRACE_EFFECTS,
            });
        }
        if let Some((name, _)) = raw
            .effects
            .iter()
            .find(|(name, _)| name.len() > MAX_TRACE_NAME_BYTES)
        {
            return Err(TraceError::NameTooLong {
                len: name.len(),
                max: MAX_TRACE_NAME_BYTES,
            });
        }
        Ok(Self {
            tick: raw.tick,
            start: raw.start,
            effects: raw.effects,
        })
    }
}

impl StepTrace {
    pub(crate) fn new(tick: Tick) -> Self {
        Self {
            tick,
            start: 0,
            effects: Vec::new(),
        }
    }

    pub(crate) fn push(&mut self, name: &str, hash: u64) {
        self.effects.push((name.to_owned(), hash));
    }

    /// The tick stepped: the world's tick when the step began (the step applied frame `tick`).
    pub fn tick(&self) -> Tick {
        self.tick
    }

    /// The trace hash as the step began (forces and events cleared): if it differs, the
    /// worlds already differed, and the desync happened in an earlier step or edit.
    pub fn start(&self) -> u64 {
        self.start
    }

    /// `(effect name, trace hash after it)`, in pipeline order.
    pub fn effects(&self) -> &[(String, u64)] {
        &self.effects
    }

    /// What first differs between two traces of a step: the tick, the pipeline, the world as
    /// the step began, or the output of an effect; `None` if they are equal.
    ///
    /// Checked in that order, so an effect is named only when both peers ran the same
    /// pipeline on the same world and it is the first whose output differs.
    pub fn first_difference(&self, other: &StepTrace) -> Option<TraceDifference> {
        if self.tick != other.tick {
            return Some(TraceDifference::Tick {
                ours: self.tick,
                theirs: other.tick,
            });
        }
        fn name(t: &StepTrace, i: usize) -> Option<&str> {
            t.effects.get(i).map(|(n, _)| n.as_str())
        }
        let len = self.effects.len().max(other.effects.len());
        if let Some(index) = (0..len).find(|&i| name(self, i) != name(other, i)) {
            return Some(TraceDifference::Pipeline {
                index,
                ours: name(self, index).map(str::to_owned),
                theirs: name(other, index).map(str::to_owned),
            });
        }
        if self.start != other.start {
            return Some(TraceDifference::Start);
        }
        let index = (0..len).find(|&i| self.effects[i].1 != other.effects[i].1)?;
        Some(TraceDifference::Effect {
            index,
            name: self.effects[index].0.clone(),
        })
    }

    /// The trace in the engine's encoding (bincode, little-endian, fixed-width integers).
    pub fn to_bytes(&self) -> Vec<u8> {
        bincode::serde::encode_to_vec(self, encoding()).unwrap_or_default()
    }

    /// Reads [`StepTrace::to_bytes`] output. Input from a peer is untrusted: oversized,
    /// truncated, undecodable or trailing input and traces beyond the caps are errors, and
    /// nothing is allocated beyond [`MAX_TRACE_BYTES`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, TraceError> {
        if bytes.len() > MAX_TRACE_BYTES {
            return Err(TraceError::TooLarge {
                len: bytes.len(),
                max: MAX_TRACE_BYTES,
            });
        }
        let (raw, used): (RawTrace, usize) =
            crate::decode_bounded(bytes, encoding()).map_err(|e| match e {
                DecodeError::UnexpectedEnd { .. } => TraceError::Truncated,
                e => TraceError::Undecodable {
                    reason: e.to_string(),
                },
            })?;
        if used != bytes.len() {
            return Err(TraceError::TrailingBytes {
                count: bytes.len() - used,
            });
        }
        raw.try_into()
    }
}

/// What first differs between two step traces: see [`StepTrace::first_difference`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TraceDifference {
    /// The traces are of different ticks: not comparable.
    Tick {
        /// Our trace's tick.
        ours: Tick,
        /// Theirs.
        theirs: Tick,
    },
    /// The pipelines differ: the effect names at `index` differ, or one pipeline ends there
    /// (`None`). The peers are configured differently.
    Pipeline {
        /// The first position where the names differ.
        index: usize,
        /// Our effect there.
        ours: Option<String>,
        /// Theirs.
        theirs: Option<String>,
    },
    /// The worlds differed before the step began: the desync is older than this step.
    Start,
    /// The first effect whose output differs, from worlds that agreed before it.
    Effect {
        /// Its position in the pipeline.
        index: usize,
        /// Its name.
        name: String,
    },
}

impl std::fmt::Display for TraceDifference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Tick { ours, theirs } => write!(f, "traces of {ours} and {theirs}"),
            Self::Pipeline {
                index,
                ours,
                theirs,
            } => {
                let name = |n: &Option<String>| n.as_deref().unwrap_or("(end)").to_owned();
                write!(
                    f,
                    "pipelines differ at effect {index}: `{}` vs `{}`",
                    name(ours),
                    name(theirs)
                )
            }
            Self::Start => write!(f, "worlds differed before the step"),
            Self::Effect { index, name } => write!(f, "effect {index} `{name}` diverged"),
        }
    }
}

/// Why [`StepTrace::from_bytes`] refused its input.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TraceError {
    /// Longer than [`MAX_TRACE_BYTES`]; not decoded.
    #[error("{len} bytes exceed the {max}-byte trace limit")]
    TooLarge {
        /// Its length in bytes.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// The bytes end before the trace does.
    #[error("truncated: the bytes end before the trace does")]
    Truncated,
    /// The bytes are not a trace in the engine's encoding.
    #[error("undecodable trace: {reason}")]
    Undecodable {
        /// What the decoder found wrong.
        reason: String,
    },
    /// Bytes follow the end of the trace.
    #[error("{count} trailing bytes after the trace")]
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// More effects than [`MAX_TRACE_EFFECTS`].
    #[error("{count} effects exceed the {max}-effect trace limit")]
    TooManyEffects {
        /// How many.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// An effect name longer than [`MAX_TRACE_NAME_BYTES`].
    #[error("a {len}-byte effect name exceeds the {max}-byte limit")]
    NameTooLong {
        /// Its length in bytes.
        len: usize,
        /// The limit.
        max: usize,
    },
}

impl<S: Scalar> World<S> {
    /// The trace hash: the state hash plus what is not state but an effect writes mid-step,
    /// the force accumulator (by node id) and the step's events. Not a replacement for
    /// [`World::state_hash`], which stays what peers compare every tick.
    pub(crate) fn step_hash(&self) -> u64 {
        let mut h = StateHasher::new();
        h.bytes(b"springlock-step-v1");
        h.u64(self.state_hash());
        let n = &self.nodes;
        for row in n.ids.live_rows() {
            h.u32(n.id[row].0);
            h.vec3(n.force[row]);
        }
        let e = &self.events;
        h.u64(e.contacts.len() as u64);
        for c in &e.contacts {
            for id in [c.a.0, c.b.0, c.structures[0].0, c.structures[1].0] {
                h.u32(id);
            }
        }
        h.u64(e.breaks.len() as u64);
        for b in &e.breaks {
            for id in [b.spring.0, b.nodes[0].0, b.nodes[1].0] {
                h.u32(id);
            }
        }
        h.u64(e.splits.len() as u64);
        for s in &e.splits {
            h.u32(s.from.0);
            h.u64(s.pieces.len() as u64);
            for p in &s.pieces {
                h.u32(p.0);
            }
        }
        h.finish()
    }
}
