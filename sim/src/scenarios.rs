//! Reference scenes, shared by the golden-hash tests, the examples and the benchmarks, so each
//! is defined once. Their hashes at fixed ticks are pinned in `tests/golden.rs`: changing a
//! scene changes its golden hashes, and the commit doing so must say why.

use crate::{
    Bracing, Error, Lattice, NodeId, Pipeline, Scalar, Simulation, SpringParams, Vec3, World,
};

/// A simulation together with a script of external forces (player inputs) to apply.
pub struct Scenario<S: Scalar> {
    /// The simulation.
    pub sim: Simulation<S>,
    /// `(first tick, last tick exclusive, node, force)`: pushes applied on each tick in range.
    pub inputs: Vec<(u64, u64, NodeId, Vec3<S>)>,
}

impl<S: Scalar> Scenario<S> {
    /// Applies this tick's scripted inputs, then steps.
    pub fn step(&mut self) {
        let tick = self.sim.world().tick();
        for &(from, to, node, force) in &self.inputs {
            if (from..to).contains(&tick) {
                // Scripted nodes are never removed in these scenes.
                let _ = self.sim.world_mut().apply_force(node, force);
            }
        }
        self.sim.step();
    }

    /// Steps until the world's tick reaches `tick`.
    pub fn run_to(&mut self, tick: u64) {
        while self.sim.world().tick() < tick {
            self.step();
        }
    }
}

/// Builds a scene's pipeline from its gravity: [`Pipeline::standard`] or [`Pipeline::seed`].
pub type PipelineFor<S> = fn(Vec3<S>) -> Pipeline<S>;

/// A 3×3×3 cube settling under gravity (9.81 down y) on a heavy anchored 6×1×6 plate it is
/// joined to.
pub fn cube_on_plate<S: Scalar>(pipeline: PipelineFor<S>) -> Result<Scenario<S>, Error> {
    let g = Vec3::new(S::ZERO, S::from_ratio(-981, 100), S::ZERO);
    let mut world = World::new(S::from_ratio(1, 60))?;
    let plate_springs = SpringParams::new(S::from_int(1_000_000), S::from_int(10_000));
    let plate = world.add_lattice(
        &Lattice::new([6, 1, 6], S::ONE, S::from_int(100_000), plate_springs).anchored(),
    )?;
    let cube_springs = SpringParams::new(S::from_int(500), S::from_int(5));
    let cube = world.add_lattice(
        &Lattice::new([3, 3, 3], S::ONE, S::ONE, cube_springs).at(Vec3::from_int(1, 1, 1)),
    )?;
    world.join(plate.structure, cube.structure, S::ONE, cube_springs)?;
    // Knock the cube off square so it has something to settle from.
    world.rotate(
        cube.nodes(),
        Vec3::from_int(2, 1, 2),
        Vec3::from_int(0, 1, 0),
        S::from_ratio(1, 10),
    )?;
    Ok(Scenario {
        sim: Simulation::new(world, pipeline(g))?,
        inputs: Vec::new(),
    })
}

/// A 3×3×10 bar spun about its long axis by tangential pushes, then pushed sideways at both
/// ends, in zero gravity (the seed's rotation experiment, scripted with external forces).
pub fn spinning_bar<S: Scalar>(pipeline: PipelineFor<S>) -> Result<Scenario<S>, Error> {
    let mut world = World::new(S::from_ratio(1, 100))?;
    let springs = SpringParams::new(S::from_int(1000), S::from_int(2));
    let bar = world
        .add_lattice(&Lattice::new([3, 3, 10], S::ONE, S::ONE, springs).braced(Bracing::Both))?;
    let mut inputs = Vec::new();
    for z in 0..10 {
        for (x, y) in [(0, 0), (2, 0), (2, 2), (0, 2)] {
            // Tangent of a spin about +z through the bar's axis (x = y = 1).
            let tangent = Vec3::from_int(1 - y as i32, x as i32 - 1, 0) * S::from_int(8);
            inputs.push((0, 20, bar.at(x, y, z).expect("inside the bar"), tangent));
        }
    }
    for x in 0..3 {
        for y in 0..3 {
            let push = Vec3::from_int(2, 0, 0);
            inputs.push((60, 70, bar.at(x, y, 0).expect("inside the bar"), push));
            inputs.push((60, 70, bar.at(x, y, 9).expect("inside the bar"), -push));
        }
    }
    Ok(Scenario {
        sim: Simulation::new(world, pipeline(Vec3::ZERO))?,
        inputs,
    })
}
