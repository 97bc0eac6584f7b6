//! Step throughput: spring updates per second for each scalar, the price of determinism
//! (fixed / f64), what hashing every tick costs relative to a step, and what a traced step
//! (a hash after every effect, the client's heavy diagnosis mode) costs against a plain one.
//!
//! `cargo bench -p springlock-sim --bench step` (add `-- --quick` for a shorter run). Each
//! lattice is fully braced (13 springs per inner node), stepped by spring forces with damping
//! and symplectic Euler, on one thread and on two (`Simulation::with_threads`: the same bits
//! in fixed point). Figures are the median of several timed batches.

use springlock_sim::{
    Bracing, Fixed, Lattice, Pipeline, Scalar, Simulation, SpringForces, SpringParams,
    SymplecticEuler, Vec3, World,
};
mod common;

use common::median;
use std::hint::black_box;
use std::time::Duration;

struct Figures {
    springs: usize,
    step: Duration,
    hash: Duration,
    /// A step with a hash after every effect (`step_traced`, the client's heavy mode).
    traced: Duration,
}

fn lattice_sim<S: Scalar>(n: u32, threads: usize) -> Simulation<S> {
    let mut world = World::new(S::from_ratio(1, 60)).unwrap();
    let springs = SpringParams::new(S::from_int(500), S::from_int(2));
    let lattice = Lattice::new([n; 3], S::ONE, S::ONE, springs).braced(Bracing::Both);
    let nodes = world.add_lattice(&lattice).unwrap();
    // Set it wobbling so the loop sees real, changing forces.
    for (i, &id) in nodes.nodes().iter().enumerate() {
        let wobble = S::from_ratio((i % 7) as i64 - 3, 100);
        world
            .set_velocity(id, Vec3::new(wobble, -wobble, wobble))
            .unwrap();
    }
    let pipeline =
        Pipeline::from_effects(vec![Box::new(SpringForces), Box::new(SymplecticEuler)]).unwrap();
    Simulation::new(world, pipeline)
        .unwrap()
        .with_threads(threads)
        .unwrap()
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

fn main() {
    let quick = common::quick();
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
        println!("fixed/f64 throughput at {n}^3: {:.2}", rates[0] / rates[1]);
        println!(
            "2 threads / 1 at {n}^3: fixed {:.2}, f64 {:.2}",
            rates[3] / rates[0],
            rates[4] / rates[1]
        );
    }
}
