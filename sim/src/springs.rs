//! Spring storage (struct of arrays) and the parameters a spring is made with.

use crate::error::{Error, check};
use crate::ids::IdTable;
use crate::nodes::permute;
use crate::{NodeId, Scalar, SpringId};
use serde::{Deserialize, Serialize};

/// How a spring behaves: the thesis's `k` and `s`, and when it breaks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "S: Scalar")]
pub struct SpringParams<S> {
    /// Stiffness `k` (force per unit of stretch), at least zero.
    pub stiffness: S,
    /// Damping `s` (force per unit of stretching speed), at least zero.
    pub damping: S,
    /// The spring breaks when stretched past `break_ratio` times its rest length (greater than
    /// one); `None` never breaks. Read by the destruction effect.
    pub break_ratio: Option<S>,
}

impl<S: Scalar> SpringParams<S> {
    /// An unbreakable spring.
    pub fn new(stiffness: S, damping: S) -> Self {
        Self {
            stiffness,
            damping,
            break_ratio: None,
        }
    }

    /// The same spring, breaking past `ratio` times its rest length.
    pub fn breaking_at(self, ratio: S) -> Self {
        Self {
            break_ratio: Some(ratio),
            ..self
        }
    }

    pub(crate) fn validate(&self) -> Result<(), Error> {
        check(
            self.stiffness >= S::ZERO,
            "stiffness",
            self.stiffness,
            "must be at least 0",
        )?;
        check(
            self.damping >= S::ZERO,
            "damping",
            self.damping,
            "must be at least 0",
        )?;
        if let Some(r) = self.break_ratio {
            check(r > S::ONE, "break ratio", r, "must be greater than 1")?;
        }
        Ok(())
    }
}

/// All springs of a world, one array per attribute, indexed by storage row.
#[derive(Clone, Debug, Default)]
pub struct Springs<S> {
    pub(crate) id: Vec<SpringId>,
    /// The storage rows of the two nodes; kept in step with node moves, for the hot loop.
    pub(crate) ends: Vec<[u32; 2]>,
    pub(crate) rest: Vec<S>,
    pub(crate) params: Vec<SpringParams<S>>,
    pub(crate) ids: IdTable,
    /// The springs' part of the state hash, kept between edits: springs change only when
    /// edited, and hashing them is most of the cost of hashing a world. Every edit of ids,
    /// ends (other than row moves), rest lengths or parameters must call `changed`.
    pub(crate) digest: std::sync::OnceLock<u64>,
    /// Every spring's end ids `(smaller, larger)`, sorted: which node pairs may not collide.
    pub(crate) joined: std::sync::OnceLock<Vec<(NodeId, NodeId)>>,
}

impl<S: Scalar> Springs<S> {
    /// Number of live springs.
    pub fn len(&self) -> usize {
        self.id.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// The storage row of a spring, or `None` if it is gone.
    pub fn row_of(&self, id: SpringId) -> Option<usize> {
        self.ids.row_of(id)
    }
    /// Spring ids, by row.
    pub fn ids(&self) -> &[SpringId] {
        &self.id
    }
    /// The node rows each spring joins, by row.
    pub fn ends(&self) -> &[[u32; 2]] {
        &self.ends
    }
    /// Rest lengths, by row.
    pub fn rest_lengths(&self) -> &[S] {
        &self.rest
    }
    /// Parameters, by row.
    pub fn params(&self) -> &[SpringParams<S>] {
        &self.params
    }

    pub(crate) fn push(&mut self, id: SpringId, ends: [u32; 2], rest: S, params: SpringParams<S>) {
        self.changed();
        self.id.push(id);
        self.ends.push(ends);
        self.rest.push(rest);
        self.params.push(params);
    }

    /// Removes the springs at the rows for which `keep` is false, keeping the rest in order.
    pub(crate) fn retain(&mut self, mut keep: impl FnMut(usize) -> bool) {
        self.changed();
        let mut order = Vec::with_capacity(self.len());
        for row in 0..self.len() {
            if keep(row) {
                order.push(row);
            } else {
                self.ids.retire(self.id[row]);
            }
        }
        if order.len() != self.len() {
            self.permute(&order);
        }
    }

    /// Drops what is cached about the springs, after an edit.
    pub(crate) fn changed(&mut self) {
        self.digest.take();
        self.joined.take();
    }

    /// Whether a spring joins the nodes `a` and `b`, given `id` mapping rows to ids.
    pub(crate) fn joins(&self, id: &[NodeId], a: NodeId, b: NodeId) -> bool {
        let joined = self.joined.get_or_init(|| {
            let mut pairs: Vec<(NodeId, NodeId)> = self
                .ends
                .iter()
                .map(|&[x, y]| {
                    let (x, y) = (id[x as usize], id[y as usize]);
                    (x.min(y), x.max(y))
                })
                .collect();
            pairs.sort_unstable();
            pairs
        });
        joined.binary_search(&(a.min(b), a.max(b))).is_ok()
    }

    /// Rest lengths, writable.
    pub(crate) fn rest_mut(&mut self) -> &mut [S] {
        self.changed();
        &mut self.rest
    }

    /// Reorders storage so that new row `i` holds the spring at old row `order[i]`; springs
    /// whose row is not in `order` must already be retired.
    pub(crate) fn permute(&mut self, order: &[usize]) {
        permute(&mut self.id, order);
        permute(&mut self.ends, order);
        permute(&mut self.rest, order);
        permute(&mut self.params, order);
        for (row, &id) in self.id.iter().enumerate() {
            self.ids.moved(id, row);
        }
    }
}
