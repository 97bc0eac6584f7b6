//! Timing shared by the benchmarks.

use std::time::{Duration, Instant};

/// The median time of one call of `f`, over `batches` batches of `reps` calls.
pub fn median(batches: usize, reps: u32, mut f: impl FnMut()) -> Duration {
    let mut times: Vec<Duration> = (0..batches)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..reps {
                f();
            }
            start.elapsed() / reps
        })
        .collect();
    times.sort();
    times[times.len() / 2]
}

/// Whether `--quick` was passed: fewer batches.
pub fn quick() -> bool {
    std::env::args().any(|a| a == "--quick")
}
