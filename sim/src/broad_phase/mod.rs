//! Broad phase: finding which nodes' spheres overlap without testing every pair.
//!
//! A [`BroadPhase`] proposes candidate pairs; [`overlapping_pairs`] keeps exactly those whose
//! spheres overlap (`|x_a - x_b| < r_a + r_b`, exact for [`crate::Fixed`]), so every
//! implementation yields the same set as [`BruteForce`], the reference. The grid and the octree
//! index nodes by the cell of side `2^e >= 2 r_max` that holds them, computed with an exact
//! shift: two overlapping nodes are always in the same or neighbouring cells. Exactness needs
//! coordinates within ±2^30 for fixed point, so that differences cannot overflow.

mod brute;
mod grid;
mod octree;

pub use brute::BruteForce;
pub use grid::UniformGrid;
pub use octree::Octree;

use crate::{Scalar, Vec3};

/// A strategy for proposing node pairs that may overlap.
pub trait BroadPhase<S: Scalar>: Send {
    /// A short name for reports.
    fn name(&self) -> &str;
    /// Adds to `out` pairs of rows `(i, j)` with `i < j`, at least every pair whose spheres
    /// overlap; extra or repeated pairs are allowed. Must be deterministic.
    fn candidates(&mut self, pos: &[Vec3<S>], radius: &[S], out: &mut Vec<(u32, u32)>);
    /// Whether [`candidates`](Self::candidates) proposes only pairs that overlap (by the same
    /// exact test), so that [`overlapping_pairs`] need not test them again.
    fn exact(&self) -> bool {
        false
    }
}

/// The pairs of rows `(i, j)`, `i < j`, whose spheres overlap, sorted.
pub fn overlapping_pairs<S: Scalar>(
    broad_phase: &mut dyn BroadPhase<S>,
    pos: &[Vec3<S>],
    radius: &[S],
    out: &mut Vec<(u32, u32)>,
) {
    out.clear();
    broad_phase.candidates(pos, radius, out);
    if !broad_phase.exact() {
        out.retain(|&(i, j)| overlaps(pos, radius, i as usize, j as usize));
    }
    // The order of (i, j) pairs, as one word: a single comparison sorts faster.
    out.sort_unstable_by_key(|&(i, j)| (u64::from(i) << 32) | u64::from(j));
    out.dedup();
}

/// Whether the spheres of rows `i` and `j` overlap.
#[inline]
pub(crate) fn overlaps<S: Scalar>(pos: &[Vec3<S>], radius: &[S], i: usize, j: usize) -> bool {
    spheres_overlap((pos[i], radius[i]), (pos[j], radius[j]))
}

/// Whether sphere `b` overlaps sphere `a` (centre, radius): the one test of every broad phase.
#[inline(always)]
pub(crate) fn spheres_overlap<S: Scalar>((p, r): (Vec3<S>, S), (q, s): (Vec3<S>, S)) -> bool {
    let d = q - p;
    S::cmp_hypot3(d.x, d.y, d.z, r + s).is_lt()
}

/// Every node's grid cell, for cells just large enough that overlapping nodes are neighbours;
/// `None` when no radius is positive (nothing can overlap).
pub(crate) fn cells<S: Scalar>(
    pos: &[Vec3<S>],
    radius: &[S],
    out: &mut Vec<[i64; 3]>,
) -> Option<()> {
    let r_max = radius.iter().copied().fold(S::ZERO, S::at_least);
    if r_max <= S::ZERO {
        return None;
    }
    let e = (r_max + r_max).ceil_log2();
    out.clear();
    out.extend(
        pos.iter()
            .map(|p| [p.x, p.y, p.z].map(|c| c.floor_div_pow2(e))),
    );
    Some(())
}

/// Whether two cells are equal or adjacent (including diagonally).
#[inline]
pub(crate) fn neighbours(a: [i64; 3], b: [i64; 3]) -> bool {
    a.iter().zip(&b).all(|(&p, &q)| p.abs_diff(q) <= 1)
}
