//! Deterministic parallelism. A step that a [`crate::Simulation`] runs in its thread pool
//! ([`crate::Simulation::with_threads`]) splits its longest loops over the pool: loops over
//! nodes into contiguous parts, each node's arithmetic the same as in one loop, and sums over
//! pairs (springs, contacts) into one force buffer per part, added together afterwards.
//!
//! With [`crate::Fixed`] addition wraps, so it is associative and commutative: every sum, and
//! so every bit of the step, is the same for any number of threads as for one. With floats a
//! sum depends on its order, so their bits are the same only for the same number of threads.

use crate::{Scalar, Vec3};
use rayon::prelude::*;
use std::cell::Cell;
use std::ops::Range;

thread_local! {
    /// The threads of the simulation whose step this thread runs: 1 outside such a step, so a
    /// simulation without a pool never borrows one it is called from (its float bits would
    /// then follow that pool's size).
    static STEP_THREADS: Cell<usize> = const { Cell::new(1) };
}

/// Runs `step` on `pool`, whose threads its loops are then split over.
pub(crate) fn in_pool<R: Send>(pool: &rayon::ThreadPool, step: impl FnOnce() -> R + Send) -> R {
    pool.install(|| {
        let outer = STEP_THREADS.replace(pool.current_num_threads());
        // Put back even if the step unwinds, so this pool thread forgets the step.
        struct Restore(usize);
        impl Drop for Restore {
            fn drop(&mut self) {
                STEP_THREADS.set(self.0);
            }
        }
        let _restore = Restore(outer);
        step()
    })
}

/// The fewest items a part is worth: below it, waking a thread costs more than it saves.
/// Small enough that the reference scenes of the tests are split too.
const MIN_PER_PART: usize = 64;

/// Into how many parts a loop over `len` items is split here.
pub(crate) fn parts(len: usize) -> usize {
    STEP_THREADS.get().min(len / MIN_PER_PART).max(1)
}

/// The length of each part when `len` items are split into `parts(len)` parts.
pub(crate) fn part_len(len: usize) -> usize {
    len.div_ceil(parts(len)).max(1)
}

/// Into how many parts a sum of `len` items into `nodes` forces is split: at most one per
/// eighth of `nodes` items. Each part costs a buffer as long as the nodes and a pass adding
/// it in, about what an eighth as many items cost; so a few contacts in a big world stay in
/// one part.
fn sum_parts(len: usize, nodes: usize) -> usize {
    parts(len).min((len.saturating_mul(8) / nodes.max(1)).max(1))
}

/// Adds the forces of `len` items (springs, contacts) to `force`: `add(range, out, found)`
/// adds those of the items in `range` to `out`, a slice as long as `force`, and puts what
/// else it finds in `found`. The first part (the only one on one thread) adds straight into
/// `force` and `found`; the others' findings are returned, in item order.
pub(crate) fn sum_forces<S: Scalar, R: Default + Send>(
    force: &mut [Vec3<S>],
    len: usize,
    found: &mut R,
    add: impl Fn(Range<usize>, &mut [Vec3<S>], &mut R) + Sync,
) -> Vec<R> {
    let nodes = force.len();
    let parts = sum_parts(len, nodes);
    if parts == 1 {
        add(0..len, force, found);
        return Vec::new();
    }
    // Balanced bounds: every part holds `len / parts` items or one more, so none is empty
    // (rounding every part up would leave the last ones past the end for many threads).
    let part = |p: usize| p * len / parts..(p + 1) * len / parts;
    // The first part adds straight into `force`; the others into buffers of their own.
    let ((), others) = rayon::join(
        || add(part(0), force, found),
        || {
            (1..parts)
                .into_par_iter()
                .map(|p| {
                    let mut out = vec![Vec3::<S>::ZERO; nodes];
                    let mut found = R::default();
                    add(part(p), &mut out, &mut found);
                    (out, found)
                })
                .collect::<Vec<_>>()
        },
    );
    let (outs, found): (Vec<_>, Vec<_>) = others.into_iter().unzip();
    let chunk = part_len(nodes);
    force
        .par_chunks_mut(chunk)
        .enumerate()
        .for_each(|(c, sums)| {
            let start = c * chunk;
            for out in &outs {
                for (sum, f) in sums.iter_mut().zip(&out[start..]) {
                    *sum += *f;
                }
            }
        });
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Fixed;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    }

    #[test]
    fn loops_are_split_inside_a_simulation_pool_only() {
        assert_eq!(parts(100_000), 1);
        let pool = pool(3);
        // Another pool's thread, not a step of ours: not split.
        assert_eq!(pool.install(|| parts(100_000)), 1);
        in_pool(&pool, || {
            assert_eq!(parts(100_000), 3);
            assert_eq!(parts(130), 2);
            assert_eq!(parts(63), 1);
        });
        assert_eq!(pool.install(|| parts(100_000)), 1, "the step is forgotten");
    }

    #[test]
    fn a_sum_of_few_items_into_many_nodes_is_not_split() {
        in_pool(&pool(4), || {
            assert_eq!(sum_parts(100_000, 10_000), 4);
            assert_eq!(sum_parts(2_500, 10_000), 2);
            assert_eq!(sum_parts(1_000, 10_000), 1);
            assert_eq!(sum_parts(1_000, 0), 4);
        });
    }

    #[test]
    fn split_sums_equal_one_loop_and_report_in_order() {
        // Pushes between pseudo-random node pairs, with values that overflow when summed.
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let nodes = 500;
        let items: Vec<(usize, usize, Vec3<Fixed>)> = (0..4_289)
            .map(|_| {
                let [x, y, z] = [next(), next(), next()].map(|b| Fixed::from_bits(b as i64));
                (
                    next() as usize % nodes,
                    next() as usize % nodes,
                    Vec3::new(x, y, z),
                )
            })
            .collect();
        let add = |range: Range<usize>, out: &mut [Vec3<Fixed>], found: &mut Vec<Range<usize>>| {
            for &(a, b, f) in &items[range.clone()] {
                out[a] += f;
                out[b] -= f;
            }
            found.push(range);
        };
        let mut want = vec![Vec3::ZERO; nodes];
        add(0..items.len(), &mut want, &mut Vec::new());
        // 67 threads: 4 289 items in parts of 64 or 65 (rounding every part up to 65 would
        // have started the last one past the end).
        for threads in [2, 3, 4, 7, 67] {
            let mut force = vec![Vec3::ZERO; nodes];
            let mut ranges = Vec::new();
            let others = in_pool(&pool(threads), || {
                sum_forces(&mut force, items.len(), &mut ranges, add)
            });
            ranges.extend(others.into_iter().flatten());
            assert_eq!(ranges.len(), threads);
            assert!(ranges.windows(2).all(|w| w[0].end == w[1].start));
            assert_eq!((ranges[0].start, ranges[threads - 1].end), (0, items.len()));
            assert!(force == want, "{threads} threads");
        }
    }
}
