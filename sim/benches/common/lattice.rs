//! The benchmarks' lattice: fully braced, wobbling, stepped by spring forces and
//! symplectic Euler.

use springlock_sim::{
    Bracing, Lattice, Pipeline, Scalar, Simulation, SpringForces, SpringParams, SymplecticEuler,
    Vec3, World,
};

/// An `n`×`n`×`n` lattice (13 springs per inner node), set wobbling so a step sees real,
/// changing forces, stepping on `threads` threads.
pub fn lattice_sim<S: Scalar>(n: u32, threads: usize) -> Simulation<S> {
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
