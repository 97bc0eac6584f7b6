//! What rollback pays to keep and take back a world: an in-memory save and its load against
//! a step of the same world, and against the snapshot and restore that were the only way
//! before; and what a peer's history of keyframes holds, saves (sharing what did not change)
//! against snapshots.
//!
//! `cargo bench -p springlock-sim --bench save` (add `-- --quick` for a shorter run), on the
//! step bench's braced lattices, one thread. Figures are medians of timed batches.

mod common;
#[path = "common/lattice.rs"]
mod lattice;

use common::{median, quick};
use lattice::lattice_sim;
use springlock_sim::{Fixed, Save, Simulation};
use std::hint::black_box;

/// Keyframes a peer holds by default: 1024 ticks of history, one every 32.
const KEYFRAMES: usize = 33;

fn main() {
    let batches = if quick() { 3 } else { 7 };
    println!(
        "lattice  springs   step (ms)   save (ms)   load (ms)   snapshot (ms)   restore (ms)   save+load / step   {KEYFRAMES} keyframes: saves (MB)   snapshots (MB)"
    );
    for n in [10, 32] {
        let reps = if n == 10 { 50 } else { 3 };
        let mut sim: Simulation<Fixed> = lattice_sim(n, 1);
        sim.state_hash();
        let step = median(batches, reps, || sim.step());
        let save = median(batches, reps, || drop(black_box(sim.save())));
        let kept = sim.save();
        let load = median(batches, reps, || sim.load(&kept).unwrap());
        let snapshot = median(batches, reps, || drop(black_box(sim.snapshot())));
        let snap = sim.snapshot();
        let restore = median(batches, reps, || sim.restore(&snap).unwrap());
        // The history: a keyframe every 32 steps, no spring breaking.
        let mut saves = Vec::new();
        let mut snapshot_bytes = 0;
        for _ in 0..KEYFRAMES {
            saves.push(sim.save());
            snapshot_bytes += sim.snapshot().to_bytes().len();
            sim.run(32);
        }
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        println!(
            "{n:>4}^3 {:>9} {:>11.3} {:>11.3} {:>11.3} {:>15.3} {:>14.3} {:>18.2} {:>30.1} {:>16.1}",
            sim.world().springs().len(),
            ms(step),
            ms(save),
            ms(load),
            ms(snapshot),
            ms(restore),
            (save + load).as_secs_f64() / step.as_secs_f64(),
            Save::bytes_together(&saves) as f64 / 1e6,
            snapshot_bytes as f64 / 1e6,
        );
    }
}
