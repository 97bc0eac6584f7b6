//! A uniform grid of sorted cell keys: the default broad phase.

use super::{BroadPhase, cells, spheres_overlap};
use crate::{Scalar, Vec3};
use std::ops::Range;

/// Sorts nodes by grid cell, then pairs each cell with itself and its 13 "forward"
/// neighbours, so every neighbouring pair of cells is visited once. O(n log n) for the sort,
/// linear after it; no hashing, so the order of work is a function of the positions alone.
/// Only pairs whose spheres overlap are proposed: the grid tests them on copies of the
/// positions in cell order, which it reads almost in sequence.
#[derive(Clone, Debug)]
pub struct UniformGrid<S = crate::Fixed> {
    cells: Vec<[i64; 3]>,
    /// The cells packed into one `u64` each, when the occupied cells' span allows (it nearly
    /// always does: up to 2^21 - 2 cells a side); a single-word key sorts and compares several
    /// times faster than three.
    packed: Sorted<u64>,
    /// The cells as they are, for worlds too sparse for the packing.
    wide: Sorted<[i64; 3]>,
    /// Positions and radii in the order of the sorted keys.
    near: (Vec<Vec3<S>>, Vec<S>),
}

impl<S> Default for UniformGrid<S> {
    fn default() -> Self {
        Self {
            cells: Vec::new(),
            packed: Sorted::default(),
            wide: Sorted::default(),
            near: (Vec::new(), Vec::new()),
        }
    }
}

impl<S: Scalar> BroadPhase<S> for UniformGrid<S> {
    fn name(&self) -> &str {
        "grid"
    }
    fn exact(&self) -> bool {
        true
    }
    fn candidates(&mut self, pos: &[Vec3<S>], radius: &[S], out: &mut Vec<(u32, u32)>) {
        if cells(pos, radius, &mut self.cells).is_none() {
            return;
        }
        let (cells, near) = (&self.cells, &mut self.near);
        match Packing::of(cells) {
            Some(packing) => self
                .packed
                .sort(cells.len(), |row| packing.key(cells[row]))
                .overlapping(pos, radius, near, out),
            None => self
                .wide
                .sort(cells.len(), |row| cells[row])
                .overlapping(pos, radius, near, out),
        }
    }
}

/// A cell key: ordered as the cells are, lexicographically by x, y, z.
trait CellKey: Copy + Ord {
    /// The keys of the cells `(x + dx, y + dy, z + dz)` for `dz` in `dz_from..=1`, as the
    /// range `(first, last)`, with `(x, y, z)` this key's cell; None where no such cell
    /// exists (past the ends of the key space).
    fn row(self, dx: i64, dy: i64, dz_from: i64) -> Option<(Self, Self)>;
}

impl CellKey for [i64; 3] {
    fn row(self, dx: i64, dy: i64, dz_from: i64) -> Option<(Self, Self)> {
        let [x, y, z] = self;
        let (x, y) = (x.checked_add(dx)?, y.checked_add(dy)?);
        // Along z a row stops at i64's ends (cells saturate there, for floats); only a row
        // that starts beyond the cell, (0, 0, 1), can lie wholly past them.
        let first = match dz_from {
            1.. => z.checked_add(dz_from)?,
            _ => z.saturating_add(dz_from),
        };
        Some(([x, y, first], [x, y, z.saturating_add(1)]))
    }
}

impl CellKey for u64 {
    fn row(self, dx: i64, dy: i64, dz_from: i64) -> Option<(Self, Self)> {
        // Packing leaves a free cell at both ends of every axis, so no field over- or
        // underflows into its neighbour here.
        let here = self
            .wrapping_add_signed(dx << (2 * Packing::BITS))
            .wrapping_add_signed(dy << Packing::BITS);
        Some((here.wrapping_add_signed(dz_from), here + 1))
    }
}

/// The forward neighbours, as rows of cells along z: `(dx, dy, first dz)`, each row running
/// to `dz = 1`. Together with the cell itself they are the 13 offsets that come after
/// `(0, 0, 0)` in lexicographic order, half of the 26, so each neighbouring pair of cells is
/// visited once.
const ROWS: [(i64, i64, i64); 5] = [(0, 0, 1), (0, 1, -1), (1, -1, -1), (1, 0, -1), (1, 1, -1)];

/// Nodes sorted by cell key, and the occupied cells.
#[derive(Clone, Debug, Default)]
struct Sorted<K> {
    /// `(cell, row)`, sorted.
    keys: Vec<(K, u32)>,
    /// Each occupied cell, in order, and the range of `keys` it holds.
    runs: Vec<(K, u32, u32)>,
}

impl<K: CellKey> Sorted<K> {
    /// Sorts the rows `0..rows` by their cells, `cell(row)`, and finds the runs.
    ///
    /// The rows start in the last sort's order, where there is one for as many rows: nodes
    /// move little in a step, so the keys are nearly in order already. Each key holds its
    /// row, so no two are equal, and the order is the same whatever the keys' order before.
    fn sort(&mut self, rows: usize, cell: impl Fn(usize) -> K) -> &Self {
        if self.keys.len() == rows {
            for key in &mut self.keys {
                key.0 = cell(key.1 as usize);
            }
        } else {
            self.keys.clear();
            self.keys.extend((0..rows).map(&cell).zip(0..));
        }
        sort_nearly_sorted(&mut self.keys);
        self.runs.clear();
        let mut start = 0;
        for i in 1..=self.keys.len() {
            if i == self.keys.len() || self.keys[i].0 != self.keys[start].0 {
                self.runs.push((self.keys[start].0, start as u32, i as u32));
                start = i;
            }
        }
        self
    }

    /// Adds to `out` the pairs of rows in the same or neighbouring cells whose spheres
    /// overlap, testing them on `near`, the positions and radii copied into key order.
    fn overlapping<S: Scalar>(
        &self,
        pos: &[Vec3<S>],
        radius: &[S],
        near: &mut (Vec<Vec3<S>>, Vec<S>),
        out: &mut Vec<(u32, u32)>,
    ) {
        near.0.clear();
        near.0
            .extend(self.keys.iter().map(|&(_, row)| pos[row as usize]));
        near.1.clear();
        near.1
            .extend(self.keys.iter().map(|&(_, row)| radius[row as usize]));
        let (pos, radius) = (&near.0[..], &near.1[..]);
        let row = |i: u32| self.keys[i as usize].1;
        // The pairs of `i` with each of `js`, `i`'s sphere read once.
        let mut pairs_of = |i: u32, js: Range<u32>| {
            let (mine, a) = ((pos[i as usize], radius[i as usize]), row(i));
            for j in js {
                if spheres_overlap(mine, (pos[j as usize], radius[j as usize])) {
                    let b = row(j);
                    out.push((a.min(b), a.max(b)));
                }
            }
        };
        // Each row's first cell only grows from one run to the next (adding an offset keeps
        // the cells' order), so a cursor per row walks forward once through the runs: linear,
        // no searching. A row's cells are neighbours in that order, so its nodes are one
        // range of the keys.
        let mut cursors = [0; ROWS.len()];
        for &(cell, start, end) in &self.runs {
            for i in start..end {
                pairs_of(i, i + 1..end);
            }
            for (&(dx, dy, dz_from), cursor) in ROWS.iter().zip(&mut cursors) {
                let Some((first, last)) = cell.row(dx, dy, dz_from) else {
                    continue;
                };
                while self.runs.get(*cursor).is_some_and(|r| r.0 < first) {
                    *cursor += 1;
                }
                let row = &self.runs[*cursor..];
                let cells = row.iter().take_while(|r| r.0 <= last).count();
                if let (Some(head), Some(tail)) = (row.first(), cells.checked_sub(1)) {
                    let js = head.1..row[tail].2;
                    for i in start..end {
                        pairs_of(i, js.clone());
                    }
                }
            }
        }
    }
}

/// Sorts `v`, by insertion while that stays cheap: linear for keys that are nearly in order,
/// as a step leaves them. Past `4 n` moves in all, the rest is left to a general sort.
fn sort_nearly_sorted<T: Ord + Copy>(v: &mut [T]) {
    let mut moves = 4 * v.len();
    for i in 1..v.len() {
        let key = v[i];
        let mut j = i;
        while j > 0 && v[j - 1] > key && moves > 0 {
            v[j] = v[j - 1];
            j -= 1;
            moves -= 1;
        }
        v[j] = key;
        if moves == 0 {
            return v.sort_unstable();
        }
    }
}

/// How cells pack into a `u64`: each axis's offset from just below its smallest occupied
/// cell, in 21 bits.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Packing {
    /// One less than the smallest occupied cell on each axis.
    base: [i64; 3],
}

impl Packing {
    const BITS: u32 = 21;

    /// The packing for these cells, if every axis spans few enough cells that the cells one
    /// beyond either end still fit (and exist: not past `i64`'s ends).
    fn of(cells: &[[i64; 3]]) -> Option<Self> {
        let mut low = [i64::MAX; 3];
        let mut high = [i64::MIN; 3];
        for cell in cells {
            for axis in 0..3 {
                low[axis] = low[axis].min(cell[axis]);
                high[axis] = high[axis].max(cell[axis]);
            }
        }
        let fits = (0..3).all(|a| {
            high[a].abs_diff(low[a]) < (1 << Self::BITS) - 2
                && low[a] > i64::MIN
                && high[a] < i64::MAX
        });
        fits.then(|| Self {
            base: low.map(|l| l - 1),
        })
    }

    fn key(self, cell: [i64; 3]) -> u64 {
        let [x, y, z] = [0, 1, 2].map(|a| cell[a].abs_diff(self.base[a]));
        (x << (2 * Self::BITS)) | (y << Self::BITS) | z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMIT: i64 = (1 << Packing::BITS) - 3;

    #[test]
    fn packing_keeps_the_order_and_the_rows() {
        let cells = [
            [-5, 7, LIMIT - 9],
            [0, 0, -9],
            [3, -2, 0],
            [3, -2, 1],
            [-5, 8, -9],
        ];
        let packing = Packing::of(&cells).expect("a small span packs");
        let mut by_cell = cells;
        by_cell.sort();
        let mut by_key = cells;
        by_key.sort_by_key(|&c| packing.key(c));
        assert_eq!(by_key, by_cell);
        for &cell in &cells {
            for &(dx, dy, dz_from) in &ROWS {
                let (first, last) = cell.row(dx, dy, dz_from).unwrap();
                let packed = packing.key(cell).row(dx, dy, dz_from).unwrap();
                assert_eq!(packed, (packing.key(first), packing.key(last)));
            }
        }
    }

    #[test]
    fn rows_of_wide_keys_stop_at_the_ends_of_i64() {
        let (max, min) = (i64::MAX, i64::MIN);
        assert_eq!(
            [0, 0, max].row(0, 0, 1),
            None,
            "nothing lies beyond z = max"
        );
        assert_eq!(
            [0, 0, max].row(0, 1, -1),
            Some(([0, 1, max - 1], [0, 1, max]))
        );
        assert_eq!(
            [0, 0, min].row(1, 0, -1),
            Some(([1, 0, min], [1, 0, min + 1]))
        );
        assert_eq!(
            [max, 0, 0].row(1, 0, -1),
            None,
            "nothing lies beyond x = max"
        );
        assert_eq!(
            [0, min, 0].row(1, -1, -1),
            None,
            "nothing lies below y = min"
        );
    }

    #[test]
    fn nearly_sorted_keys_sort_as_any_keys_do() {
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for len in [0, 1, 2, 17, 300] {
            let sorted: Vec<u64> = (0..len).map(|i| i * 10).collect();
            // In order; a few keys moved a little; a few moved far; shuffled (past the
            // budget of moves, so the general sort finishes).
            for (swaps, reach) in [(0, 1), (len / 10, 3), (len / 20, len), (len * 4, len)] {
                let mut keys = sorted.clone();
                for _ in 0..swaps {
                    let i = (next() % len) as usize;
                    let j = (i + (next() % reach) as usize).min(len as usize - 1);
                    keys.swap(i, j);
                }
                sort_nearly_sorted(&mut keys);
                assert_eq!(keys, sorted, "{len} keys, {swaps} swaps of reach {reach}");
            }
        }
    }

    #[test]
    fn a_span_too_wide_is_not_packed() {
        assert!(Packing::of(&[[0, 0, 0], [LIMIT, 0, 0]]).is_some());
        assert!(Packing::of(&[[0, 0, 0], [LIMIT + 1, 0, 0]]).is_none());
        assert!(Packing::of(&[[0, i64::MIN, 0], [0, i64::MAX, 0]]).is_none());
        assert!(Packing::of(&[[i64::MAX; 3]]).is_none());
        assert!(Packing::of(&[[i64::MIN; 3]]).is_none());
        assert!(Packing::of(&[[i64::MIN + 1, 0, i64::MAX - 1]]).is_some());
    }
}
