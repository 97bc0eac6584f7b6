//! The thesis's five experiments (its section 3.2), as functions returning their measurements,
//! so the `experiments` example can plot them and tests can assert their outcomes.

use crate::scenarios::{PipelineFor, satellite};
use crate::{
    Bracing, Collisions, Error, Lattice, Mobility, NodeId, Pipeline, Scalar, Simulation,
    SpringParams, Vec3, World,
};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};

/// Which integrator an experiment runs with: the thesis's, or ours.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// The thesis's explicit Euler.
    Explicit,
    /// Symplectic Euler, the default.
    Symplectic,
}

impl Integrator {
    /// The pipeline builder for this integrator.
    pub fn pipeline<S: Scalar>(self) -> PipelineFor<S> {
        match self {
            Integrator::Explicit => Pipeline::thesis,
            Integrator::Symplectic => Pipeline::standard,
        }
    }
}

fn fx<S: Scalar>(x: f64) -> S {
    S::from_f64(x)
}

/// Experiment 1: a 3×3×3 cube pushed on single nodes, harder each time; `(t, d)` samples.
pub fn basic<S: Scalar>(integrator: Integrator) -> Result<Vec<(f64, f64)>, Error> {
    let mut world = World::new(fx::<S>(0.01))?;
    let springs = SpringParams::new(fx(200.0), fx(2.0));
    let cube = world.add_lattice(&Lattice::new([3, 3, 3], S::ONE, S::ONE, springs))?;
    let mut sim = Simulation::new(world, (integrator.pipeline::<S>())(Vec3::ZERO))?;
    // (time in steps, node, force): growing pushes on corners and edges.
    let pushes = [
        (100, (2, 2, 2), 200.0),
        (400, (0, 2, 0), 400.0),
        (700, (2, 0, 1), 800.0),
        (1000, (0, 0, 0), 1600.0),
    ];
    let mut out = Vec::new();
    for step in 0..1400 {
        for &(at, (x, y, z), f) in &pushes {
            if (at..at + 5).contains(&step) {
                let node = cube.at(x, y, z).expect("inside the cube");
                sim.world_mut()
                    .apply_force(node, Vec3::from_f64(f, -f / 2.0, f / 3.0))?;
            }
        }
        sim.step();
        out.push((
            f64::from(step + 1) * 0.01,
            sim.world().deformation().to_f64(),
        ));
    }
    Ok(out)
}

/// One row of the conservation table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConservationRow {
    /// Time, seconds.
    pub t: f64,
    /// Momentum.
    pub p: [f64; 3],
    /// Kinetic energy.
    pub e: f64,
    /// Angular momentum about the origin.
    pub l: [f64; 3],
}

/// The times of the thesis's Table 3.1.
pub const TABLE_TIMES: [f64; 21] = [
    0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5,
    20.0, 40.0, 60.0,
];

/// Experiment 2: an 18-node body (a 3×3 face, two layers, face diagonals) whose two opposite
/// edges start with opposite velocities (E = 200, p = 0); steps of 0.05 s as in the thesis.
/// Returns a row every step up to 60 s.
pub fn conservation<S: Scalar>(
    integrator: Integrator,
    damping: f64,
) -> Result<Vec<ConservationRow>, Error> {
    let mut world = World::new(fx::<S>(0.05))?;
    let springs = SpringParams::new(fx(40.0), fx(damping));
    let body = world.add_lattice(
        &Lattice::new([3, 3, 2], S::ONE, S::ONE, springs).braced(Bracing::FaceDiagonals),
    )?;
    let v = (200.0f64 / 3.0).sqrt();
    for y in 0..3 {
        world.set_velocity(body.at(0, y, 0).expect("edge"), Vec3::from_f64(0.0, 0.0, v))?;
        world.set_velocity(
            body.at(2, y, 1).expect("edge"),
            Vec3::from_f64(0.0, 0.0, -v),
        )?;
    }
    let mut sim = Simulation::new(world, (integrator.pipeline::<S>())(Vec3::ZERO))?;
    let mut rows = Vec::new();
    for step in 1..=1200 {
        sim.step();
        let w = sim.world();
        rows.push(ConservationRow {
            t: f64::from(step) * 0.05,
            p: w.momentum().to_f64(),
            e: w.kinetic_energy().to_f64(),
            l: w.angular_momentum(Vec3::ZERO).to_f64(),
        });
    }
    Ok(rows)
}

/// A time and the centres of the bar's two end faces.
pub type EndCentres = (f64, [f64; 3], [f64; 3]);

/// Experiment 3: a 3×3×10 bar spun about its long axis, pushed perpendicularly at its ends
/// after 1 s (20 steps); the centres of its end faces over time.
pub fn rotation<S: Scalar>(integrator: Integrator) -> Result<Vec<EndCentres>, Error> {
    let mut world = World::new(fx::<S>(0.05))?;
    // Undamped: with internal damping, spin about the long (least-inertia) axis decays into a
    // tumble end over end, the Explorer 1 effect; the thesis's run shows the gyroscope instead.
    let springs = SpringParams::new(fx(100.0), S::ZERO);
    let bar = world
        .add_lattice(&Lattice::new([3, 3, 10], S::ONE, S::ONE, springs).braced(Bracing::Both))?;
    world.add_spin(
        bar.nodes(),
        Vec3::from_int(1, 1, 0),
        Vec3::from_f64(0.0, 0.0, 2.0),
    )?;
    let face = |z: u32| -> Vec<NodeId> {
        (0..3)
            .flat_map(|x| (0..3).map(move |y| (x, y)))
            .filter_map(|(x, y)| bar.at(x, y, z))
            .collect()
    };
    let (end0, end1) = (face(0), face(9));
    let mut sim = Simulation::new(world, (integrator.pipeline::<S>())(Vec3::ZERO))?;
    let mut out = Vec::new();
    for step in 0..400 {
        if (20..24).contains(&step) {
            for &n in &end0 {
                sim.world_mut()
                    .apply_force(n, Vec3::from_f64(1.5, 0.0, 0.0))?;
            }
            for &n in &end1 {
                sim.world_mut()
                    .apply_force(n, Vec3::from_f64(-1.5, 0.0, 0.0))?;
            }
        }
        sim.step();
        let w = sim.world();
        out.push((
            f64::from(step + 1) * 0.05,
            w.center_of_mass(&end0)?.to_f64(),
            w.center_of_mass(&end1)?.to_f64(),
        ));
    }
    Ok(out)
}

/// One mask's result in experiment 4.
#[derive(Clone, Debug, PartialEq)]
pub struct MaskResult {
    /// The mask (the seed of the permutation).
    pub mask: u64,
    /// The watched node's position after 180 steps.
    pub position: [f64; 3],
    /// Its velocity.
    pub velocity: [f64; 3],
    /// The state hash.
    pub hash: u64,
}

/// Experiment 4: a cube falling onto the edge of a massive anchored plate (the thesis's set-up,
/// kept so its figures compare; a game would make the plate static), its storage order
/// permuted by each mask (a specified shuffle of nodes and structures); after 180 steps of
/// 0.01 s (the thesis's 0.05 s lets a falling node pass a contact in one step), the same node's
/// position and velocity, and the hash.
pub fn determinism<S: Scalar>(
    integrator: Integrator,
    masks: &[u64],
) -> Result<Vec<MaskResult>, Error> {
    masks
        .iter()
        .map(|&mask| {
            let mut world = World::new(fx::<S>(0.01))?;
            let plate_springs = SpringParams::new(fx(50_000.0), fx(100.0));
            let half = fx::<S>(0.5);
            let quarter = fx::<S>(0.25);
            world.add_lattice(
                &Lattice::new([8, 1, 8], half, fx(1000.0), plate_springs)
                    .radius(quarter)
                    .mobility(Mobility::Anchored),
            )?;
            let springs = SpringParams::new(fx(60.0), fx(0.5));
            let cube = world.add_lattice(
                &Lattice::new([3, 3, 3], half, S::ONE, springs)
                    .radius(quarter)
                    .at(Vec3::from_f64(3.0, 1.5, 1.0)),
            )?;
            shuffle(&mut world, mask)?;
            let mut pipeline = (integrator.pipeline::<S>())(Vec3::from_f64(0.0, -9.81, 0.0));
            pipeline.insert_before(
                "external-forces",
                Box::new(Collisions::new(fx::<S>(2000.0), fx::<S>(10.0))),
            )?;
            let mut sim = Simulation::new(world, pipeline)?;
            sim.run(180);
            let watched = cube.at(2, 0, 2).expect("inside the cube");
            let w = sim.world();
            Ok(MaskResult {
                mask,
                position: w.position(watched)?.to_f64(),
                velocity: w.velocity(watched)?.to_f64(),
                hash: w.state_hash(),
            })
        })
        .collect()
}

/// The mask's permutation: a seeded Fisher-Yates (SplitMix64) over nodes and structures.
fn shuffle<S: Scalar>(world: &mut World<S>, mask: u64) -> Result<(), Error> {
    if mask == 0 {
        return Ok(());
    }
    let mut rng = SplitMix64::seed_from_u64(mask);
    let mut next = move |n: usize| (rng.next_u64() % n as u64) as usize;
    let mut nodes = world.nodes().ids().to_vec();
    for i in (1..nodes.len()).rev() {
        nodes.swap(i, next(i + 1));
    }
    world.reorder_nodes(&nodes)?;
    let mut structures = world.structures().ids().to_vec();
    for i in (1..structures.len()).rev() {
        structures.swap(i, next(i + 1));
    }
    world.reorder_structures(&structures)
}

/// Experiment 5: the satellite cut by a flying blade; every `every` steps, the sizes of all
/// structures (largest first), and the world handed to `draw`.
pub fn destruction<S: Scalar>(
    integrator: Integrator,
    steps: u64,
    every: u64,
    mut draw: impl FnMut(&World<S>),
) -> Result<Vec<(f64, Vec<usize>)>, Error> {
    let mut scene = satellite::<S>(integrator.pipeline())?;
    let mut out = Vec::new();
    for step in 0..=steps {
        if step % every == 0 {
            let w = scene.sim.world();
            let mut sizes: Vec<usize> = w
                .structures()
                .ids()
                .iter()
                .map(|&s| w.nodes_of(s).map_or(0, |n| n.len()))
                .collect();
            sizes.sort_unstable_by(|a, b| b.cmp(a));
            out.push((w.tick().0 as f64 / 240.0, sizes));
            draw(w);
        }
        scene.step();
    }
    Ok(out)
}
