//! Step throughput: spring updates per second for each scalar, the price of determinism
//! (fixed / f64), what hashing every tick costs relative to a step, and what a traced step
//! (a hash after every effect, the client's heavy diagnosis mode) costs against a plain one.
//!
//! `cargo bench -p springlock-sim --bench step` (add `-- --quick` for a shorter run). Each
//! lattice is fully braced (13 springs per inner node), stepped by spring forces with damping
//! and symplectic Euler, on one thread and on two (`Simulation::with_threads`: the same bits
//! in fixed point). Beside them, in the same run, a plain deterministic kernel on the same
//! lattice ([`Plain`]) is the reference the fixed path is measured against. Figures are the
//! median of several timed batches; two threads against one are also timed in alternating
//! batches, and their ratio given from the median and from the fastest.

use springlock_sim::{Fixed, Scalar, Simulation, Vec3, exact};
mod common;
#[path = "common/lattice.rs"]
mod lattice;

use common::median;
use fixed::types::I32F32;
use lattice::lattice_sim;
use std::hint::black_box;
use std::time::{Duration, Instant};

struct Figures {
    springs: usize,
    step: Duration,
    hash: Duration,
    /// A step with a hash after every effect (`step_traced`, the client's heavy mode).
    traced: Duration,
}

/// A plain deterministic kernel, written as one would at first: Q32.32 from the `fixed` crate,
/// one loop over springs, the exact integer square root of the squared length (an `f64`
/// first guess of the whole `u128`, corrected), `fixed`'s own division for `1 / len`, one
/// stiffness and damping for all springs, symplectic Euler. With `tuned`, the same loop calls
/// the engine's own root and reciprocal (`springlock_sim::exact`) instead, so the two ratios
/// tell the primitives' share from the loop's. It computes what the engine computes: `main`
/// checks that it gives the same bits.
struct Plain {
    tuned: bool,
    pos: Vec<[I32F32; 3]>,
    vel: Vec<[I32F32; 3]>,
    force: Vec<[I32F32; 3]>,
    ends: Vec<[u32; 2]>,
    rest: Vec<I32F32>,
    stiffness: I32F32,
    damping: I32F32,
    dt: I32F32,
}

impl Plain {
    /// The same lattice, springs and wobble as `sim` (all nodes of mass 1).
    fn of(sim: &Simulation<Fixed>, tuned: bool) -> Self {
        let w = sim.world();
        let bits = |v: Vec3<Fixed>| [v.x, v.y, v.z].map(Fixed::to_fixed);
        let (n, s) = (w.nodes(), w.springs());
        let p = s.params()[0];
        Self {
            tuned,
            pos: n.positions().iter().map(|&v| bits(v)).collect(),
            vel: n.velocities().iter().map(|&v| bits(v)).collect(),
            force: vec![[I32F32::ZERO; 3]; n.len()],
            ends: s.ends().to_vec(),
            rest: s.rest_lengths().iter().map(|r| r.to_fixed()).collect(),
            stiffness: p.stiffness.to_fixed(),
            damping: p.damping.to_fixed(),
            dt: w.dt().to_fixed(),
        }
    }

    fn step(&mut self) {
        let sub = |a: [I32F32; 3], b: [I32F32; 3]| [0, 1, 2].map(|i| a[i].wrapping_sub(b[i]));
        self.force.fill([I32F32::ZERO; 3]);
        for (&[a, b], &rest) in self.ends.iter().zip(&self.rest) {
            let (a, b) = (a as usize, b as usize);
            let d = sub(self.pos[b], self.pos[a]);
            let square: u128 = d.iter().map(|c| (c.to_bits() as i128).pow(2) as u128).sum();
            let (len, inv) = if self.tuned {
                let len = exact::isqrt_u128(square) as i64;
                (len, exact::recip_bits(len as u64) as i64)
            } else {
                let mut root = (square as f64).sqrt() as u128;
                while root * root > square {
                    root -= 1;
                }
                while (root + 1) * (root + 1) <= square {
                    root += 1;
                }
                let len = I32F32::from_bits(root as i64);
                (root as i64, I32F32::ONE.wrapping_div(len).to_bits())
            };
            let (len, inv) = (I32F32::from_bits(len), I32F32::from_bits(inv));
            let dir = d.map(|c| c.wrapping_mul(inv));
            let rel = sub(self.vel[b], self.vel[a]);
            let speed = (0..3).fold(I32F32::ZERO, |s, i| {
                s.wrapping_add(rel[i].wrapping_mul(dir[i]))
            });
            let magnitude = self
                .stiffness
                .wrapping_mul(len.wrapping_sub(rest))
                .wrapping_add(self.damping.wrapping_mul(speed));
            for (i, c) in dir.iter().enumerate() {
                let f = c.wrapping_mul(magnitude);
                self.force[a][i] = self.force[a][i].wrapping_add(f);
                self.force[b][i] = self.force[b][i].wrapping_sub(f);
            }
        }
        for ((x, v), f) in self.pos.iter_mut().zip(&mut self.vel).zip(&self.force) {
            for i in 0..3 {
                v[i] = v[i].wrapping_add(f[i].wrapping_mul(self.dt));
                x[i] = x[i].wrapping_add(v[i].wrapping_mul(self.dt));
            }
        }
    }
}

/// The plain kernel's time per step on the lattice of side `n`.
fn measure_plain(n: u32, tuned: bool, quick: bool) -> (usize, Duration) {
    let mut plain = Plain::of(&lattice_sim::<Fixed>(n, 1), tuned);
    let springs = plain.ends.len();
    let reps = (4_000_000 / springs as u32).clamp(1, 1000);
    plain.step();
    let step = median(if quick { 3 } else { 9 }, reps, || plain.step());
    black_box(&plain.pos);
    (springs, step)
}

fn measure<S: Scalar>(n: u32, threads: usize, quick: bool) -> Figures {
    let mut sim = lattice_sim::<S>(n, threads);
    let springs = sim.world().springs().len();
    let reps = (4_000_000 / springs as u32).clamp(1, 1000);
    let batches = if quick { 3 } else { 9 };
    sim.run(3);
    let step = median(batches, reps, || sim.step());
    let hash = median(batches, reps, || {
        black_box(sim.state_hash());
    });
    let traced = median(batches, reps, || {
        black_box(sim.step_traced());
    });
    Figures {
        springs,
        step,
        hash,
        traced,
    }
}

/// The sorted times of one call of each of `fs`, over `batches` rounds that time a batch of
/// `reps` calls of each in turn: alternating, so that a noisy machine's slow spells fall on
/// all of them alike.
fn alternating<const N: usize>(
    batches: usize,
    reps: u32,
    mut fs: [&mut dyn FnMut(); N],
) -> [Vec<Duration>; N] {
    let mut times = [(); N].map(|_| Vec::with_capacity(batches));
    for _ in 0..batches {
        for (f, times) in fs.iter_mut().zip(&mut times) {
            let start = Instant::now();
            for _ in 0..reps {
                f();
            }
            times.push(start.elapsed() / reps);
        }
    }
    times.map(|mut t| {
        t.sort();
        t
    })
}

/// How many times faster two threads step the lattice of side `n` than one, timed in
/// alternating batches: from the median batches, and from the fastest. A slow spell of the
/// machine's second core slows only the two-thread batches, so the fastest tell what the
/// code does when both cores are there.
fn two_threads_over_one<S: Scalar>(n: u32, quick: bool) -> (f64, f64) {
    let [mut one, mut two] = [1, 2].map(|threads| lattice_sim::<S>(n, threads));
    let reps = (4_000_000 / one.world().springs().len() as u32).clamp(1, 1000);
    let [t1, t2] = alternating(
        if quick { 5 } else { 15 },
        reps,
        [&mut || one.step(), &mut || two.step()],
    );
    let ratio = |i: usize| t1[i].as_secs_f64() / t2[i].as_secs_f64();
    (ratio(t1.len() / 2), ratio(0))
}

/// The plain kernel and the engine, five steps from the same lattice: the same bits.
fn check_plain_is_the_engine() {
    let mut sim = lattice_sim::<Fixed>(6, 1);
    let mut plain = [false, true].map(|tuned| Plain::of(&sim, tuned));
    sim.run(5);
    let engine: Vec<_> = sim
        .world()
        .nodes()
        .positions()
        .iter()
        .map(|v| [v.x, v.y, v.z].map(Fixed::to_fixed))
        .collect();
    for p in &mut plain {
        (0..5).for_each(|_| p.step());
        assert!(
            p.pos == engine,
            "the plain kernel (tuned: {}) is not the engine",
            p.tuned
        );
    }
}

fn main() {
    let quick = common::quick();
    check_plain_is_the_engine();
    println!(
        "scalar  threads lattice   springs   step (ms)   M spring updates/s   hash (ms)   hash/step   traced/step"
    );
    for n in [10, 32] {
        let mut rates = Vec::new();
        for (name, threads, f) in [
            ("fixed", 1, measure::<Fixed>(n, 1, quick)),
            ("f64", 1, measure::<f64>(n, 1, quick)),
            ("f32", 1, measure::<f32>(n, 1, quick)),
            ("fixed", 2, measure::<Fixed>(n, 2, quick)),
            ("f64", 2, measure::<f64>(n, 2, quick)),
        ] {
            let rate = f.springs as f64 / f.step.as_secs_f64() / 1e6;
            rates.push(rate);
            println!(
                "{name:<7} {threads:>7} {n:>2}^3 {:>12} {:>11.3} {:>20.1} {:>11.3} {:>10.1}% {:>12.2}",
                f.springs,
                f.step.as_secs_f64() * 1e3,
                rate,
                f.hash.as_secs_f64() * 1e3,
                100.0 * f.hash.as_secs_f64() / f.step.as_secs_f64(),
                f.traced.as_secs_f64() / f.step.as_secs_f64(),
            );
        }
        let mut plain = [0.0; 2];
        for (rate, (name, tuned)) in plain.iter_mut().zip([("plain", false), ("plain+", true)]) {
            let (springs, step) = measure_plain(n, tuned, quick);
            *rate = springs as f64 / step.as_secs_f64() / 1e6;
            println!(
                "{name:<7} {:>7} {n:>2}^3 {springs:>12} {:>11.3} {rate:>20.1}",
                1,
                step.as_secs_f64() * 1e3,
            );
        }
        println!(
            "fixed/plain throughput at {n}^3: {:.2} (plain+, the engine's root and reciprocal: {:.2})",
            rates[0] / plain[0],
            rates[0] / plain[1]
        );
        println!("fixed/f64 throughput at {n}^3: {:.2}", rates[0] / rates[1]);
        let (fixed, f64) = (
            two_threads_over_one::<Fixed>(n, quick),
            two_threads_over_one::<f64>(n, quick),
        );
        println!(
            "2 threads / 1 at {n}^3, alternating batches: fixed {:.2} (fastest batches {:.2}), \
             f64 {:.2} (fastest {:.2})",
            fixed.0, fixed.1, f64.0, f64.1
        );
    }
}
