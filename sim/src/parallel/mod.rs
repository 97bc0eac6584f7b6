//! Deterministic parallelism. A step that a [`crate::Simulation`] runs in its thread pool
//! ([`crate::Simulation::with_threads`]) splits its longest loops over the pool: loops over
//! nodes into contiguous parts, each node's arithmetic the same as in one loop, and sums over
//! pairs (springs, contacts) into one force buffer per part, added together afterwards.
//!
//! With [`crate::Fixed`] addition wraps, so it is associative and commutative: every sum, and
//! so every bit of the step, is the same for any number of threads as for one. With floats a
//! sum depends on its order, so their bits are the same only for the same number of threads.

mod pool;

pub(crate) use pool::Pool;

use crate::{Scalar, Vec3};
use std::cell::RefCell;
use std::ops::Range;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

thread_local! {
    /// The pool of the simulation whose step this thread runs: none outside such a step, so
    /// a simulation without a pool never borrows one (its float bits would then follow that
    /// pool's size), and none inside a part, so a part's own loops stay on its thread.
    static STEP_POOL: RefCell<Option<Arc<Pool>>> = const { RefCell::new(None) };
}

/// Runs `step` with its loops split over `pool`, or on this thread alone without one (even
/// inside another simulation's step).
pub(crate) fn in_pool<R>(pool: Option<Arc<Pool>>, step: impl FnOnce() -> R) -> R {
    let _restore = Replaced(STEP_POOL.replace(pool));
    step()
}

/// Puts back the pool it replaced when dropped, even if the step unwinds.
struct Replaced(Option<Arc<Pool>>);

impl Drop for Replaced {
    fn drop(&mut self) {
        STEP_POOL.set(self.0.take());
    }
}

/// Runs `job(p)` for every part `p < parts` on the step's pool, or here, one after another,
/// outside a step's pool.
fn run(parts: usize, job: impl Fn(usize) + Sync) {
    // Taken for the loop, so the parts' own loops stay on their threads; put back after.
    let pool = Replaced(STEP_POOL.take());
    match &pool.0 {
        Some(pool) => pool.run(parts, &job),
        None => (0..parts).for_each(job),
    }
}

/// Runs `f` on each item, each on a part of its own: items that borrow disjoint slices, such
/// as the parts of [`part_len`] a loop over nodes is cut into.
pub(crate) fn each<T: Send>(items: Vec<T>, f: impl Fn(T) + Sync) {
    let rows: Vec<_> = items
        .into_iter()
        .map(|item| Mutex::new(Some(item)))
        .collect();
    run(rows.len(), |p| {
        lock(&rows[p]).take().into_iter().for_each(&f)
    });
}

/// Locks a mutex whether or not a panic poisoned it: a part's row holds its value or none.
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The fewest items a part is worth: below it, waking a thread costs more than it saves.
/// Small enough that the reference scenes of the tests are split too.
const MIN_PER_PART: usize = 64;

/// Into how many parts a loop over `len` items is split here.
pub(crate) fn parts(len: usize) -> usize {
    let threads = STEP_POOL.with_borrow(|pool| pool.as_ref().map_or(1, |p| p.threads()));
    threads.min(len / MIN_PER_PART).max(1)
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
    let first = Mutex::new(Some((&mut *force, found)));
    let others: Vec<_> = (1..parts).map(|_| Mutex::new(None)).collect();
    run(parts, |p| {
        if p == 0 {
            if let Some((force, found)) = lock(&first).take() {
                add(part(0), force, found);
            }
            return;
        }
        let mut out = vec![Vec3::<S>::ZERO; nodes];
        let mut found = R::default();
        add(part(p), &mut out, &mut found);
        *lock(&others[p - 1]) = Some((out, found));
    });
    let (outs, found): (Vec<_>, Vec<_>) = others
        .into_iter()
        .map(|row| row.into_inner().unwrap_or_else(PoisonError::into_inner))
        .map(|part| part.expect("every part ran"))
        .unzip();
    let chunk = part_len(nodes);
    each(
        force.chunks_mut(chunk).enumerate().collect(),
        |(c, sums)| {
            let start = c * chunk;
            for out in &outs {
                for (sum, f) in sums.iter_mut().zip(&out[start..]) {
                    *sum += *f;
                }
            }
        },
    );
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Fixed;

    fn pool(threads: usize) -> Arc<Pool> {
        Arc::new(Pool::new(threads).unwrap())
    }

    #[test]
    fn loops_are_split_inside_a_step_only() {
        assert_eq!(parts(100_000), 1);
        let pool = pool(3);
        in_pool(Some(pool.clone()), || {
            assert_eq!(parts(100_000), 3);
            assert_eq!(parts(130), 2);
            assert_eq!(parts(63), 1);
            // A part's own loops stay on its thread, the caller's as the workers'.
            let inner: Vec<_> = (0..3).map(|_| Mutex::new(0)).collect();
            run(3, |p| *lock(&inner[p]) = parts(100_000));
            assert!(inner.iter().all(|n| *lock(n) == 1));
            assert_eq!(parts(100_000), 3, "the step's pool is back after a loop");
            // A simulation without a pool, stepped inside this step, borrows none.
            assert_eq!(in_pool(None, || parts(100_000)), 1);
            assert_eq!(parts(100_000), 3);
        });
        assert_eq!(parts(100_000), 1, "the step is forgotten");
    }

    #[test]
    fn a_sum_of_few_items_into_many_nodes_is_not_split() {
        in_pool(Some(pool(4)), || {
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
            let others = in_pool(Some(pool(threads)), || {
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
