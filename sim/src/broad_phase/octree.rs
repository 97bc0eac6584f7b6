//! The thesis's octree, over grid cells: space is split in eight until a box holds few nodes.

use super::{BroadPhase, cells, neighbours};
use crate::{Scalar, Vec3};

/// An octree built fresh each step over the nodes' cells; each node queries the box of cells
/// around its own. Boxes split at their midpoint (in 128-bit arithmetic, so huge coordinates
/// cannot overflow) until they hold at most `leaf_size` nodes or a single cell.
#[derive(Clone, Debug)]
pub struct Octree {
    leaf_size: usize,
    cells: Vec<[i64; 3]>,
    /// Rows, grouped so that every tree node's rows are contiguous.
    order: Vec<u32>,
    nodes: Vec<TreeNode>,
}

#[derive(Clone, Copy, Debug)]
struct TreeNode {
    lo: [i64; 3],
    hi: [i64; 3],
    start: usize,
    end: usize,
    /// Index of the first of its eight children, or 0 for a leaf.
    children: usize,
}

impl Default for Octree {
    fn default() -> Self {
        Self::new(8)
    }
}

impl Octree {
    /// An octree whose leaves hold up to `leaf_size` nodes (at least 1).
    pub fn new(leaf_size: usize) -> Self {
        Self {
            leaf_size: leaf_size.max(1),
            cells: Vec::new(),
            order: Vec::new(),
            nodes: Vec::new(),
        }
    }

    fn build(&mut self) {
        self.order.clear();
        self.order.extend(0..self.cells.len() as u32);
        self.nodes.clear();
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for c in &self.cells {
            for k in 0..3 {
                lo[k] = lo[k].min(c[k]);
                hi[k] = hi[k].max(c[k]);
            }
        }
        self.nodes.push(TreeNode {
            lo,
            hi,
            start: 0,
            end: self.order.len(),
            children: 0,
        });
        let mut next = 0;
        while next < self.nodes.len() {
            self.split(next);
            next += 1;
        }
    }

    /// Splits tree node `i` into eight if it holds too many nodes in more than one cell.
    fn split(&mut self, i: usize) {
        let TreeNode {
            lo, hi, start, end, ..
        } = self.nodes[i];
        if end - start <= self.leaf_size || lo == hi {
            return;
        }
        let mid: [i64; 3] =
            std::array::from_fn(|k| ((i128::from(lo[k]) + i128::from(hi[k])).div_euclid(2)) as i64);
        let cells = &self.cells;
        let octant = |row: &u32| {
            let c = cells[*row as usize];
            (0..3).fold(0, |o, k| o | (usize::from(c[k] > mid[k]) << k))
        };
        self.order[start..end].sort_by_key(octant);
        let first = self.nodes.len();
        let mut at = start;
        for o in 0..8 {
            let len = self.order[at..end]
                .iter()
                .take_while(|s| octant(s) == o)
                .count();
            let pick = |k: usize, low: i64, high: i64| if o >> k & 1 == 0 { low } else { high };
            let child_lo = std::array::from_fn(|k| pick(k, lo[k], mid[k].saturating_add(1)));
            let child_hi = std::array::from_fn(|k| pick(k, mid[k], hi[k]));
            self.nodes.push(TreeNode {
                lo: child_lo,
                hi: child_hi,
                start: at,
                end: at + len,
                children: 0,
            });
            at += len;
        }
        self.nodes[i].children = first;
    }

    /// Adds `(row, j)` for every `j > row` in a cell neighbouring `cell`.
    fn query(&self, row: u32, cell: [i64; 3], stack: &mut Vec<usize>, out: &mut Vec<(u32, u32)>) {
        stack.push(0);
        while let Some(i) = stack.pop() {
            let n = &self.nodes[i];
            let touches = (0..3).all(|k| {
                i128::from(n.lo[k]) <= i128::from(cell[k]) + 1
                    && i128::from(cell[k]) - 1 <= i128::from(n.hi[k])
            });
            if n.start == n.end || !touches {
                continue;
            }
            if n.children == 0 {
                for &j in &self.order[n.start..n.end] {
                    if j > row && neighbours(cell, self.cells[j as usize]) {
                        out.push((row, j));
                    }
                }
            } else {
                stack.extend(n.children..n.children + 8);
            }
        }
    }
}

impl<S: Scalar> BroadPhase<S> for Octree {
    fn name(&self) -> &str {
        "octree"
    }
    fn candidates(&mut self, pos: &[Vec3<S>], radius: &[S], out: &mut Vec<(u32, u32)>) {
        if cells(pos, radius, &mut self.cells).is_none() {
            return;
        }
        self.build();
        let mut stack = Vec::new();
        for (row, &cell) in self.cells.iter().enumerate() {
            self.query(row as u32, cell, &mut stack, out);
        }
    }
}
