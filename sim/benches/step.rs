//! Step throughput: spring updates per second for each scalar, the price of determinism
//! (fixed / f64), what hashing every tick costs relative to a step, and what a traced step
//! (a hash after every effect, the client's heavy diagnosis mode) costs against a plain step.
//!
//! `cargo bench -p springlock-sim --bench step` (add `-- --quick` for a shorter run). Each
//! lattice is fully braced (13 springs per inner node), stepped by spring forces with damping
//! and symplectic Euler, on one thread and on two (`Simulation::with_threads`: the same bits
//! in fixed point). Beside them, in the same run, the simplest fast kernel for the same bits
//! ([`Reference`]) is what the fixed path is measured against, timed alternately with it;
//! `sim/benches/callgrind.sh` counts both in instructions. Figures are the
//! median of several timed batches; two threads against one are also timed in alternating
//! batches, and their ratio given from the median and from the fastest.

use springlock_sim::{Fixed, Scalar, Simulation, Vec3, exact};
mod common;
#[path = "common/lattice.rs"]
mod lattice;

use common::median;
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

/// The reference: the simplest fast code a competent engineer would write for the engine's
/// bits. Raw Q32.32 bits in `i64`, one loop over springs (the exact root of the squared
/// length and the exact reciprocal, the cheapest exact ones known: `springlock_sim::exact`,
/// an `f64` first guess corrected in integers), one stiffness and damping for all springs,
/// then one loop over nodes (symplectic Euler, every mass 1). No chunks, no effects, no
/// threads. `main` checks that it gives the engine's bits.
struct Reference {
    pos: Vec<[i64; 3]>,
    vel: Vec<[i64; 3]>,
    force: Vec<[i64; 3]>,
    ends: Vec<[u32; 2]>,
    rest: Vec<i64>,
    stiffness: i64,
    damping: i64,
    dt: i64,
}

/// Q32.32 multiplication, as the engine's (`I32F32::wrapping_mul`).
#[inline(always)]
fn mul(a: i64, b: i64) -> i64 {
    ((i128::from(a) * i128::from(b)) >> 32) as i64
}

impl Reference {
    /// The same lattice, springs and wobble as `sim` (all nodes of mass 1).
    fn of(sim: &Simulation<Fixed>) -> Self {
        let w = sim.world();
        let bits = |v: Vec3<Fixed>| [v.x, v.y, v.z].map(Fixed::to_bits);
        let (n, s) = (w.nodes(), w.springs());
        let p = s.params()[0];
        Self {
            pos: n.positions().iter().map(|&v| bits(v)).collect(),
            vel: n.velocities().iter().map(|&v| bits(v)).collect(),
            force: vec![[0; 3]; n.len()],
            ends: s.ends().to_vec(),
            rest: s.rest_lengths().iter().map(|r| r.to_bits()).collect(),
            stiffness: p.stiffness.to_bits(),
            damping: p.damping.to_bits(),
            dt: w.dt().to_bits(),
        }
    }

    fn step(&mut self) {
        self.force.fill([0; 3]);
        for (&[a, b], &rest) in self.ends.iter().zip(&self.rest) {
            let (a, b) = (a as usize, b as usize);
            let (pa, pb, va, vb) = (self.pos[a], self.pos[b], self.vel[a], self.vel[b]);
            let d = [0, 1, 2].map(|i| pb[i].wrapping_sub(pa[i]));
            let len = exact::hypot3_bits(d[0], d[1], d[2]);
            let inv = exact::recip_bits(len as u64);
            let dir = d.map(|c| mul(c, inv));
            let speed = (0..3).fold(0i64, |s, i| {
                s.wrapping_add(mul(vb[i].wrapping_sub(va[i]), dir[i]))
            });
            let magnitude =
                mul(self.stiffness, len.wrapping_sub(rest)).wrapping_add(mul(self.damping, speed));
            for (i, &c) in dir.iter().enumerate() {
                let f = mul(c, magnitude);
                self.force[a][i] = self.force[a][i].wrapping_add(f);
                self.force[b][i] = self.force[b][i].wrapping_sub(f);
            }
        }
        for ((x, v), f) in self.pos.iter_mut().zip(&mut self.vel).zip(&self.force) {
            for i in 0..3 {
                v[i] = v[i].wrapping_add(mul(f[i], self.dt));
                x[i] = x[i].wrapping_add(mul(v[i], self.dt));
            }
        }
    }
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

/// The engine's and the reference's time per step on the lattice of side `n`, one thread:
/// the median of five batches timed alternately.
fn engine_and_reference(n: u32) -> (Duration, Duration) {
    let mut sim = lattice_sim::<Fixed>(n, 1);
    let mut reference = Reference::of(&sim);
    let reps = (4_000_000 / sim.world().springs().len() as u32).clamp(1, 1000);
    let [engine, plain] = alternating(5, reps, [&mut || sim.step(), &mut || reference.step()]);
    black_box(&reference.pos);
    (engine[2], plain[2])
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

/// The reference and the engine, five steps from the same lattice: the same bits.
fn check_reference_is_the_engine() {
    let mut sim = lattice_sim::<Fixed>(6, 1);
    let mut reference = Reference::of(&sim);
    sim.run(5);
    (0..5).for_each(|_| reference.step());
    let engine: Vec<[i64; 3]> = sim
        .world()
        .nodes()
        .positions()
        .iter()
        .map(|v| [v.x, v.y, v.z].map(Fixed::to_bits))
        .collect();
    assert!(reference.pos == engine, "the reference is not the engine");
}

/// `--count KERNEL N STEPS`: only build the lattice of side `n` and step it, for counting
/// instructions under callgrind (`sim/benches/callgrind.sh`); `KERNEL` is `engine`,
/// `reference`, or `empty` (the standard pipeline on a world of no nodes: what a step costs
/// besides the physics), `STEPS` may be 0 (the build alone).
fn count(args: &[String]) {
    let [kernel, n, steps] = args else {
        panic!("--count KERNEL N STEPS");
    };
    let (n, steps): (u32, u32) = (n.parse().unwrap(), steps.parse().unwrap());
    if kernel == "empty" {
        let world = springlock_sim::World::new(Fixed::from_ratio(1, 60)).unwrap();
        let gravity = Vec3::new(Fixed::ZERO, -Fixed::ONE, Fixed::ZERO);
        let mut sim = Simulation::standard(world, gravity).unwrap();
        (0..steps).for_each(|_| counted_step(&mut sim));
        black_box(sim.world().tick());
        return;
    }
    let sim = lattice_sim::<Fixed>(n, 1);
    println!("springs {}", sim.world().springs().len());
    match kernel.as_str() {
        "engine" => {
            let mut sim = sim;
            (0..steps).for_each(|_| counted_step(&mut sim));
            black_box(sim.world().nodes().positions());
        }
        "reference" => {
            let mut reference = Reference::of(&sim);
            (0..steps).for_each(|_| reference.step());
            black_box(&reference.pos);
        }
        other => panic!("no kernel {other}: engine or reference"),
    }
}

/// One step, never inlined, so a profiler can count inside it alone (the stages of
/// `sim/benches/callgrind.sh`).
#[inline(never)]
fn counted_step(sim: &mut Simulation<Fixed>) {
    sim.step();
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--count") {
        return count(&args[i + 1..]);
    }
    let quick = common::quick();
    check_reference_is_the_engine();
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
        let (engine, reference) = engine_and_reference(n);
        println!(
            "fixed/reference speed at {n}^3, one thread, alternating batches (median of five): \
             {:.2} (engine {:.3} ms, reference {:.3} ms a step)",
            reference.as_secs_f64() / engine.as_secs_f64(),
            engine.as_secs_f64() * 1e3,
            reference.as_secs_f64() * 1e3,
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
