//! A uniform grid of sorted cell keys: the default broad phase.

use super::{BroadPhase, cells};
use crate::{Scalar, Vec3};

/// Sorts nodes by grid cell, then pairs each cell with itself and its 13 "forward"
/// neighbours, so every neighbouring pair of cells is visited once. O(n log n) for the sort,
/// linear after it; no hashing, so the order of work is a function of the positions alone.
#[derive(Clone, Debug, Default)]
pub struct UniformGrid {
    cells: Vec<[i64; 3]>,
    /// `(cell, slot)` sorted.
    keys: Vec<([i64; 3], u32)>,
    /// Each occupied cell and the range of `keys` it holds.
    runs: Vec<([i64; 3], usize, usize)>,
}

/// The neighbour offsets that come after `(0, 0, 0)` in lexicographic order: half of the 26.
const FORWARD: [[i64; 3]; 13] = {
    let mut out = [[0; 3]; 13];
    let mut n = 0;
    let mut i = 0;
    while i < 27 {
        let d = [i / 9 - 1, (i / 3) % 3 - 1, i % 3 - 1];
        if d[0] > 0 || (d[0] == 0 && (d[1] > 0 || (d[1] == 0 && d[2] > 0))) {
            out[n] = d;
            n += 1;
        }
        i += 1;
    }
    out
};

impl<S: Scalar> BroadPhase<S> for UniformGrid {
    fn name(&self) -> &str {
        "grid"
    }
    fn candidates(&mut self, pos: &[Vec3<S>], radius: &[S], out: &mut Vec<(u32, u32)>) {
        if cells(pos, radius, &mut self.cells).is_none() {
            return;
        }
        self.keys.clear();
        self.keys
            .extend(self.cells.iter().zip(0..).map(|(&c, slot)| (c, slot)));
        self.keys.sort_unstable();
        self.runs.clear();
        let mut start = 0;
        for i in 1..=self.keys.len() {
            if i == self.keys.len() || self.keys[i].0 != self.keys[start].0 {
                self.runs.push((self.keys[start].0, start, i));
                start = i;
            }
        }
        let pair = |a: u32, b: u32| (a.min(b), a.max(b));
        for &(_, start, end) in &self.runs {
            let here = &self.keys[start..end];
            for (k, &(_, a)) in here.iter().enumerate() {
                out.extend(here[k + 1..].iter().map(|&(_, b)| pair(a, b)));
            }
        }
        // Adding one offset to every cell keeps the cells in lexicographic order, so for each
        // offset one forward walk through the runs finds every neighbour: linear, no searching.
        for offset in FORWARD {
            let mut j = 0;
            for &(cell, start, end) in &self.runs {
                let Some(target) = add(cell, offset) else {
                    continue;
                };
                while j < self.runs.len() && self.runs[j].0 < target {
                    j += 1;
                }
                if j == self.runs.len() {
                    break;
                }
                if self.runs[j].0 == target {
                    let there = &self.keys[self.runs[j].1..self.runs[j].2];
                    for &(_, a) in &self.keys[start..end] {
                        out.extend(there.iter().map(|&(_, b)| pair(a, b)));
                    }
                }
            }
        }
    }
}

fn add(a: [i64; 3], d: [i64; 3]) -> Option<[i64; 3]> {
    Some([
        a[0].checked_add(d[0])?,
        a[1].checked_add(d[1])?,
        a[2].checked_add(d[2])?,
    ])
}
