//! The threads a step's loops run on: `threads − 1` workers started once, and the calling
//! thread, which runs part 0 of every call itself.
//!
//! Why not rayon: a step is entered from outside any pool, and entering a rayon pool from
//! outside (`install`) hands the work to a worker and puts the caller to sleep until it is
//! done: two wake-ups across threads a step, 14.7 µs on the 2-core virtual machine this was
//! measured on, a seventh of a 1 000-node lattice's step. Here a call costs about half a
//! microsecond when the workers are awake: they wait for the next call by spinning a while
//! (a step's loops, and steps run back to back, follow each other closely), then sleep.
//!
//! The one unsafe step: a call's job borrows the caller's data, and workers see it through a
//! pointer whose lifetime is erased. That is sound because [`Pool::run`] does not return, or
//! unwind, before every worker has finished with the job.
#![allow(unsafe_code)]

use super::lock;
use crossbeam_utils::sync::{Parker, Unparker};
use std::any::Any;
use std::io;
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

/// How long a waiting thread spins before it sleeps: longer than the gaps between a step's
/// loops, short enough that a game stepping 60 times a second spends under 0.3 % of a core
/// a worker on spinning.
const SPIN: Duration = Duration::from_micros(50);

/// The work of one call: `job(p)` runs part `p`.
type Job<'a> = dyn Fn(usize) + Sync + 'a;

/// The call workers are to run: its number, and its job while it runs.
#[derive(Clone, Copy)]
struct Call {
    epoch: u64,
    job: Option<(*const Job<'static>, usize)>,
}

// SAFETY: the job is `Sync`, so it may be called from any thread; it is alive while it is in
// `Shared::call` (see `Pool::run`).
unsafe impl Send for Call {}

/// What the caller and the workers share.
struct Shared {
    /// The number of the latest call: a worker whose last call is older looks at `call`.
    epoch: AtomicU64,
    call: Mutex<Call>,
    /// Workers not yet done with the current call.
    pending: AtomicUsize,
    /// The panics of the workers in the current call: the caller raises the first again and
    /// drops the others, or, when its own part panicked, drops them all at its next call; on
    /// its own thread either way, so a payload whose drop panics stops no worker.
    panics: Mutex<Vec<Box<dyn Any + Send>>>,
    /// Wakes the caller when the last worker is done.
    caller: Unparker,
    stop: AtomicBool,
}

/// A fork-join pool of a fixed number of threads, the caller's included.
pub(crate) struct Pool {
    shared: Arc<Shared>,
    workers: Vec<(Unparker, JoinHandle<()>)>,
    /// Held through a call, so calls from two threads take turns; the caller sleeps on it.
    caller: Mutex<Parker>,
}

impl Pool {
    /// Starts `threads − 1` workers; fails where threads cannot be started (wasm32).
    pub(crate) fn new(threads: usize) -> io::Result<Self> {
        let parker = Parker::new();
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            call: Mutex::new(Call {
                epoch: 0,
                job: None,
            }),
            pending: AtomicUsize::new(0),
            panics: Mutex::new(Vec::new()),
            caller: parker.unparker().clone(),
            stop: AtomicBool::new(false),
        });
        let mut pool = Self {
            shared,
            workers: Vec::new(),
            caller: Mutex::new(parker),
        };
        for index in 1..threads {
            let parker = Parker::new();
            let unparker = parker.unparker().clone();
            let shared = pool.shared.clone();
            // On failure `pool` is dropped here, which stops the workers already started.
            let handle = thread::Builder::new()
                .name(format!("springlock-sim-{index}"))
                .spawn(move || work(&shared, index, &parker))?;
            pool.workers.push((unparker, handle));
        }
        Ok(pool)
    }

    /// The threads of this pool, the caller's included.
    pub(crate) fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Runs `job(p)` for every part `p < parts`, at most [`Pool::threads`]: part 0 on this
    /// thread, part `p` on worker `p`. Returns when all are done; a panic in any part is
    /// raised here once all are done.
    pub(crate) fn run(&self, parts: usize, job: &Job<'_>) {
        assert!(
            parts <= self.threads(),
            "{parts} parts on {} threads",
            self.threads()
        );
        if parts <= 1 {
            return (0..parts).for_each(job);
        }
        let parker = lock(&self.caller);
        lock(&self.shared.panics).clear();
        self.shared.pending.store(parts - 1, Ordering::Relaxed);
        // SAFETY: only the lifetime changes. The pointer is published in `call` until `Wait`
        // has seen every worker finish, which it does before this function returns or
        // unwinds; a worker calls the job only between reading `call` and finishing.
        let erased = unsafe { std::mem::transmute::<*const Job<'_>, *const Job<'static>>(job) };
        // From here on, returning or unwinding waits for the workers.
        let wait = Wait {
            shared: &self.shared,
            parker: &parker,
        };
        self.shared.publish(Some((erased, parts)));
        for (worker, _) in &self.workers[..parts - 1] {
            worker.unpark();
        }
        job(0);
        drop(wait);
        let mut panics = std::mem::take(&mut *lock(&self.shared.panics)).into_iter();
        if let Some(first) = panics.next() {
            drop(panics);
            panic::resume_unwind(first);
        }
    }
}

impl Shared {
    /// Makes `job` the next call, under a new number: in the lock, so a worker that reads
    /// the call has seen its number, and never takes it for a later one.
    fn publish(&self, job: Option<(*const Job<'static>, usize)>) {
        let mut call = lock(&self.call);
        call.epoch += 1;
        call.job = job;
        self.epoch.store(call.epoch, Ordering::Release);
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        self.shared.publish(None);
        for (worker, handle) in self.workers.drain(..) {
            worker.unpark();
            // A worker catches its jobs' panics, so it ends only by stopping.
            let _ = handle.join();
        }
    }
}

/// Waits, when dropped, until every worker is done with the current call, then takes the
/// job out of reach: so even a caller whose own part panics outlives the job's borrows.
struct Wait<'a> {
    shared: &'a Shared,
    parker: &'a Parker,
}

impl Drop for Wait<'_> {
    fn drop(&mut self) {
        let pending = &self.shared.pending;
        wait_until(self.parker, Instant::now(), || {
            pending.load(Ordering::Acquire) == 0
        });
        lock(&self.shared.call).job = None;
    }
}

/// A worker: runs its part of every call that has one for it, until the pool stops.
fn work(shared: &Shared, index: usize, parker: &Parker) {
    let mut last = 0;
    // Since when this worker has had nothing to do: calls without a part for it do not
    // restart its spinning, so a worker left out sleeps instead of taking a core.
    let mut idle = Instant::now();
    loop {
        wait_until(parker, idle, || shared.epoch.load(Ordering::Acquire) > last);
        if shared.stop.load(Ordering::Acquire) {
            return;
        }
        let call = *lock(&shared.call);
        last = call.epoch;
        let Some((job, _)) = call.job.filter(|&(_, parts)| index < parts) else {
            continue;
        };
        // SAFETY: the call is not over (this worker has not finished it), so `Pool::run` is
        // still waiting and the job is alive.
        let job = unsafe { &*job };
        if let Err(payload) = panic::catch_unwind(AssertUnwindSafe(|| job(index))) {
            lock(&shared.panics).push(payload);
        }
        // The caller may return once this reaches zero: no use of the job after it.
        let pending = shared.pending.fetch_sub(1, Ordering::AcqRel);
        debug_assert!(pending > 0, "a part finished twice");
        if pending == 1 {
            shared.caller.unpark();
        }
        idle = Instant::now();
    }
}

/// Spins until `done`, yielding now and then, and sleeps on `parker` once it has spun for
/// [`SPIN`] since `start`; whoever makes `done` true unparks it after.
fn wait_until(parker: &Parker, start: Instant, done: impl Fn() -> bool) {
    loop {
        for _ in 0..64 {
            if done() {
                return;
            }
            std::hint::spin_loop();
        }
        if start.elapsed() < SPIN {
            // Lets a thread with work run when there are more threads than cores.
            thread::yield_now();
        } else {
            parker.park();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;
    use std::sync::atomic::AtomicU32;

    #[test]
    fn every_part_runs_once_on_its_own_thread_the_first_on_the_caller() {
        let pool = Pool::new(4).unwrap();
        for parts in [4, 3, 2, 1, 0] {
            let ran = Mutex::new(Vec::new());
            pool.run(parts, &|p| lock(&ran).push((p, thread::current().id())));
            let mut ran = ran.into_inner().unwrap();
            ran.sort_by_key(|&(p, _)| p);
            assert_eq!(
                ran.iter().map(|&(p, _)| p).collect::<Vec<_>>(),
                (0..parts).collect::<Vec<_>>()
            );
            let threads: HashSet<_> = ran.iter().map(|&(_, t)| t).collect();
            assert_eq!(threads.len(), parts, "{parts} parts");
            if parts > 0 {
                assert_eq!(ran[0].1, thread::current().id());
            }
        }
    }

    #[test]
    #[should_panic(expected = "5 parts on 4 threads")]
    fn more_parts_than_threads_are_refused() {
        Pool::new(4).unwrap().run(5, &|_| {});
    }

    #[test]
    fn calls_back_to_back_on_more_threads_than_cores_lose_nothing() {
        let pool = Pool::new(7).unwrap();
        let counts: Vec<_> = (0..7).map(|_| AtomicU32::new(0)).collect();
        let parts = |call: usize| 1 + call * 5 % 7;
        for call in 0..20_000 {
            pool.run(parts(call), &|p| {
                counts[p].fetch_add(1, Ordering::Relaxed);
            });
        }
        for (p, count) in counts.iter().enumerate() {
            let calls = (0..20_000).filter(|&call| parts(call) > p).count();
            assert_eq!(count.load(Ordering::Relaxed) as usize, calls, "part {p}");
        }
    }

    #[test]
    fn a_panic_in_any_part_is_raised_after_every_part_is_done() {
        let pool = Pool::new(3).unwrap();
        for panicking in [0, 1, 2] {
            let finished = AtomicU32::new(0);
            let caught = panic::catch_unwind(AssertUnwindSafe(|| {
                pool.run(3, &|p| {
                    if p == panicking {
                        panic!("part {p}");
                    }
                    thread::sleep(Duration::from_millis(20));
                    finished.fetch_add(1, Ordering::Relaxed);
                })
            }));
            let payload = caught.expect_err("the panic reaches the caller");
            assert_eq!(
                payload.downcast_ref::<String>().map(String::as_str),
                Some(format!("part {panicking}").as_str())
            );
            assert_eq!(
                finished.load(Ordering::Relaxed),
                2,
                "the other parts finished first"
            );
        }
        // And the pool still works.
        let sum = AtomicU32::new(0);
        pool.run(3, &|p| {
            sum.fetch_add(p as u32 + 1, Ordering::Relaxed);
        });
        assert_eq!(sum.into_inner(), 6);
    }

    #[test]
    fn sleeping_workers_wake_for_the_next_call() {
        let pool = Pool::new(2).unwrap();
        let ran = AtomicU32::new(0);
        for _ in 0..3 {
            // Long past the spinning: both sides go to sleep.
            thread::sleep(SPIN * 20);
            pool.run(2, &|_| {
                ran.fetch_add(1, Ordering::Relaxed);
            });
        }
        assert_eq!(ran.into_inner(), 6);
    }
}
