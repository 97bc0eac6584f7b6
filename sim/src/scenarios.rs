//! Reference scenes, shared by the golden-hash tests, the examples and the benchmarks, so each
//! is defined once. Their hashes at fixed ticks are pinned in `tests/golden.rs`: changing a
//! scene changes its golden hashes, and the commit doing so must say why.

use crate::{
    Bracing, Collisions, Destruction, Error, Lattice, Mobility, NodeId, Pipeline, Scalar,
    Simulation, SpringParams, StructureId, Tick, Vec3, World,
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
        apply_scripted(&self.inputs, self.sim.world_mut(), tick);
        self.sim.step();
    }

    /// Steps until the world's tick reaches `tick`.
    pub fn run_to(&mut self, tick: Tick) {
        while self.sim.world().tick() < tick {
            self.step();
        }
    }
}

/// Applies the pushes `inputs` script for `tick` (a [`Scenario::inputs`]).
pub fn apply_scripted<S: Scalar>(
    inputs: &[(u64, u64, NodeId, Vec3<S>)],
    world: &mut World<S>,
    tick: Tick,
) {
    for &(from, to, node, force) in inputs {
        if (from..to).contains(&tick.0) {
            // Scripted nodes are never removed in these scenes.
            let _ = world.apply_force(node, force);
        }
    }
}

/// Builds a scene's pipeline from its gravity: [`Pipeline::standard`] or [`Pipeline::thesis`].
pub type PipelineFor<S> = fn(Vec3<S>) -> Pipeline<S>;

/// A 3×3×3 cube settling under gravity (9.81 down y) on a static 6×1×6 plate it is joined to.
pub fn cube_on_plate<S: Scalar>(pipeline: PipelineFor<S>) -> Result<Scenario<S>, Error> {
    let g = Vec3::new(S::ZERO, S::from_ratio(-981, 100), S::ZERO);
    let mut world = World::new(S::from_ratio(1, 60))?;
    let plate_springs = SpringParams::new(S::from_int(1_000_000), S::from_int(10_000));
    let plate = world.add_lattice(
        &Lattice::new([6, 1, 6], S::ONE, S::ONE, plate_springs).mobility(Mobility::Static),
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
/// ends, in zero gravity (the thesis's rotation experiment, scripted with external forces).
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

/// Standard gravity, 9.81 down the y axis.
fn earth<S: Scalar>() -> Vec3<S> {
    Vec3::new(S::ZERO, S::from_ratio(-981, 100), S::ZERO)
}

/// `pipeline(g)` with collisions (contact stiffness `k`, damping `s`) before the integrator,
/// and destruction after it.
fn colliding<S: Scalar>(
    pipeline: PipelineFor<S>,
    g: Vec3<S>,
    k: i32,
    s: i32,
) -> Result<Pipeline<S>, Error> {
    let mut p = pipeline(g);
    p.insert_before(
        "external-forces",
        Box::new(Collisions::new(S::from_int(k), S::from_int(s))),
    )?;
    p.push(Box::new(Destruction))?;
    Ok(p)
}

/// A lattice of spacing ½ and node radius ¼ (neighbours just touch), face-braced.
fn block<S: Scalar>(dims: [u32; 3], at: Vec3<S>, mass: S, springs: SpringParams<S>) -> Lattice<S> {
    let half = S::from_ratio(1, 2);
    Lattice::new(dims, half, mass, springs)
        .at(at)
        .radius(S::from_ratio(1, 4))
}

/// The structures of a [`cube_on_plate_collision`] scene.
pub struct Drop {
    /// The static plate.
    pub plate: StructureId,
    /// The falling cube.
    pub cube: StructureId,
}

/// A 3×3×3 cube dropped from 1 m onto a static 10×2×10 plate, resting on it by contact alone
/// (240 ticks per second).
pub fn cube_on_plate_collision<S: Scalar>(
    pipeline: PipelineFor<S>,
) -> Result<(Scenario<S>, Drop), Error> {
    let mut world = World::new(S::from_ratio(1, 240))?;
    let plate_springs = SpringParams::new(S::from_int(1_000_000), S::from_int(2000));
    let plate = world.add_lattice(
        &block([10, 2, 10], Vec3::ZERO, S::ONE, plate_springs).mobility(Mobility::Static),
    )?;
    let cube_springs = SpringParams::new(S::from_int(1000), S::from_int(5));
    let at = Vec3::new(S::from_ratio(3, 2), S::from_int(2), S::from_ratio(3, 2));
    let cube = world.add_lattice(&block([3, 3, 3], at, S::ONE, cube_springs))?;
    let sim = Simulation::new(world, colliding(pipeline, earth(), 10_000, 200)?)?;
    let drop = Drop {
        plate: plate.structure,
        cube: cube.structure,
    };
    Ok((
        Scenario {
            sim,
            inputs: Vec::new(),
        },
        drop,
    ))
}

/// The thesis's destruction experiment: a "satellite" of three boxes joined by the tools (a
/// 4×4×4 body between two 5×1×4 panels, breakable springs), and a much stiffer, heavier
/// blade flying down at its centre (240 ticks per second, no gravity).
pub fn satellite<S: Scalar>(pipeline: PipelineFor<S>) -> Result<Scenario<S>, Error> {
    let mut world = World::new(S::from_ratio(1, 240))?;
    let soft = SpringParams::new(S::from_int(400), S::from_int(2)).breaking_at(S::from_ratio(6, 5));
    let half = S::from_ratio(1, 2);
    let body = world.add_lattice(&block([4, 4, 4], Vec3::ZERO, S::ONE, soft))?;
    for x in [-5, 4] {
        let at = Vec3::new(half * S::from_int(x), S::ONE, S::ZERO);
        let panel = world.add_lattice(&block([5, 1, 4], at, S::ONE, soft))?;
        world.join(body.structure, panel.structure, half, soft)?;
    }
    let stiff = SpringParams::new(S::from_int(40_000), S::from_int(20));
    let blade_at = Vec3::new(S::from_ratio(1, 2), S::from_int(4), S::from_int(-2));
    let blade = world.add_lattice(&block([2, 2, 12], blade_at, S::from_int(20), stiff))?;
    world.add_velocity(blade.nodes(), Vec3::new(S::ZERO, S::from_int(-20), S::ZERO))?;
    let sim = Simulation::new(world, colliding(pipeline, Vec3::ZERO, 10_000, 20)?)?;
    Ok(Scenario {
        sim,
        inputs: Vec::new(),
    })
}

/// `count` small 2×2×2 cubes raining from a staggered grid onto a static plate: a
/// collision-heavy scene for benchmarks (240 ticks per second).
pub fn cube_rain<S: Scalar>(pipeline: PipelineFor<S>, count: u32) -> Result<Scenario<S>, Error> {
    let mut world = World::new(S::from_ratio(1, 240))?;
    let plate_springs = SpringParams::new(S::from_int(100_000), S::from_int(500));
    // Cubes stand in rows of ceil(sqrt(count)).
    let row = count.isqrt() + u32::from(count.isqrt().pow(2) < count);
    let side = 2 + 2 * row;
    world.add_lattice(
        &block([side * 2, 1, side * 2], Vec3::ZERO, S::ONE, plate_springs)
            .mobility(Mobility::Static),
    )?;
    let springs = SpringParams::new(S::from_int(1000), S::from_int(5));
    for i in 0..count {
        let (x, z, level) = (i % row, (i / row) % row, i / (row * row));
        let at = Vec3::new(
            S::from_int((2 * x + 1) as i32) + S::from_ratio(i64::from(z % 2), 4),
            S::from_int(2 + (i % 3) as i32) + S::from_int(3 * level as i32),
            S::from_int((2 * z + 1) as i32),
        );
        world.add_lattice(&block([2, 2, 2], at, S::ONE, springs))?;
    }
    let sim = Simulation::new(world, colliding(pipeline, earth(), 10_000, 50)?)?;
    Ok(Scenario {
        sim,
        inputs: Vec::new(),
    })
}
