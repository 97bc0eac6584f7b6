//! The same bits on any number of threads: the reference scenes, permuted storage orders and
//! the satellite's breaks and splits, stepped on 1, 2, 3, 4 and 7 threads, hash alike at every
//! tick (fixed point).

mod common;

use common::{shuffle_storage, step_alike};
use springlock_sim::scenarios::{
    PipelineFor, Scenario, cube_on_plate, cube_on_plate_collision, satellite, spinning_bar,
};
use springlock_sim::{
    Bracing, Collisions, Error, Fixed, Lattice, Node, Pipeline, Scalar, Simulation, SpringParams,
    Vec3, World,
};

const THREADS: [usize; 5] = [1, 2, 3, 4, 7];

type Build = fn(PipelineFor<Fixed>) -> Result<Scenario<Fixed>, Error>;

fn on_threads(build: Build, threads: usize) -> Scenario<Fixed> {
    let mut scene = build(Pipeline::standard).unwrap();
    scene.sim.set_threads(threads).unwrap();
    assert_eq!(scene.sim.threads(), threads);
    scene
}

/// Steps one scene per thread count beside a one-thread reference; every tick, every hash
/// and every step's events equal the reference's.
fn alike_every_tick(build: Build, ticks: u64) {
    let mut reference = build(Pipeline::standard).unwrap();
    let mut scenes: Vec<_> = THREADS.iter().map(|&n| on_threads(build, n)).collect();
    step_alike(&mut reference, &mut scenes, ticks, |i| {
        format!("{} threads", THREADS[i])
    });
}

#[test]
fn reference_scenes_hash_alike_on_any_number_of_threads() {
    alike_every_tick(cube_on_plate, 300);
    alike_every_tick(spinning_bar, 300);
    alike_every_tick(|p| cube_on_plate_collision(p).map(|(scene, _)| scene), 400);
}

#[test]
fn the_satellite_breaks_and_splits_alike_on_any_number_of_threads() {
    alike_every_tick(satellite, 200);
}

#[test]
fn permuted_storage_on_any_number_of_threads_hashes_alike() {
    let mut reference = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
    let mut scenes: Vec<_> = (0..32u64)
        .map(|mask| {
            let mut scene = on_threads(spinning_bar, THREADS[mask as usize % THREADS.len()]);
            shuffle_storage(scene.sim.world_mut(), 7000 + mask);
            scene
        })
        .collect();
    step_alike(&mut reference, &mut scenes, 200, |mask| {
        format!("mask {mask}")
    });
}

/// A world big enough that the springs' and the integrator's loops are split (3 591 nodes,
/// braced, a small body pressed against a big one), in fixed point and in floats.
fn big<S: Scalar>(threads: usize) -> Simulation<S> {
    let mut world = World::new(S::from_ratio(1, 120)).unwrap();
    let springs = SpringParams::new(S::from_int(200), S::from_int(2));
    let half = S::from_ratio(1, 2);
    // The small body starts just inside the big one's reach, offset so no nodes coincide.
    let quarter = S::from_ratio(1, 4);
    let near = Vec3::new(S::from_ratio(29, 4), quarter, quarter);
    for (at, size) in [(Vec3::ZERO, 15), (near, 6)] {
        world
            .add_lattice(
                &Lattice::new([size, size, size], half, S::ONE, springs)
                    .at(at)
                    .radius(S::from_ratio(1, 4))
                    .braced(Bracing::Both),
            )
            .unwrap();
    }
    falling(world, Collisions::stiffer_than(springs), threads)
}

/// `world` under gravity with `collisions`, stepping on `threads` threads.
fn falling<S: Scalar>(world: World<S>, collisions: Collisions<S>, threads: usize) -> Simulation<S> {
    let mut pipeline = Pipeline::standard(Vec3::new(S::ZERO, S::from_int(-10), S::ZERO));
    pipeline
        .insert_before("external-forces", Box::new(collisions))
        .unwrap();
    Simulation::new(world, pipeline)
        .unwrap()
        .with_threads(threads)
        .unwrap()
}

/// Steps `make(n)` for every thread count beside `make(1)` for `ticks` ticks, every hash and
/// events alike; returns the most contacts of a step.
fn alike_on_threads(make: fn(usize) -> Simulation<Fixed>, ticks: u64) -> usize {
    let mut reference = make(1);
    let mut sims: Vec<_> = THREADS[1..].iter().map(|&n| make(n)).collect();
    let mut most = 0;
    for tick in 1..=ticks {
        reference.step();
        most = most.max(reference.world().events().contacts.len());
        for (sim, threads) in sims.iter_mut().zip(&THREADS[1..]) {
            sim.step();
            assert_eq!(
                sim.state_hash(),
                reference.state_hash(),
                "{threads} threads, tick {tick}"
            );
            assert_eq!(sim.world().events(), reference.world().events());
        }
    }
    most
}

#[test]
fn a_big_world_hashes_alike_on_any_number_of_threads() {
    assert!(
        alike_on_threads(big::<Fixed>, 60) > 0,
        "the bodies must touch"
    );
}

/// 800 loose grains (one structure, no springs) packed so that each overlaps its neighbours,
/// falling in a heap: more contacts than nodes, so the contact force sum is split too.
fn grains(threads: usize) -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 120)).unwrap();
    let body = world.add_structure().unwrap();
    let spacing = Fixed::from_ratio(2, 5);
    for i in 0..800 {
        let (x, y, z) = (i % 20, i / 20 % 20, i / 400);
        // A little off the grid, so no two grains line up exactly.
        let jitter = Fixed::from_ratio(i64::from(i % 7), 100);
        let pos = Vec3::new(
            spacing * Fixed::from_int(x) + jitter,
            spacing * Fixed::from_int(z),
            spacing * Fixed::from_int(y) - jitter,
        );
        let grain = Node {
            radius: Fixed::from_ratio(1, 4),
            ..Node::new(pos, Fixed::ONE)
        };
        world.add_node(body, grain).unwrap();
    }
    let contacts = Collisions::new(Fixed::from_int(800), Fixed::from_int(8));
    falling(world, contacts, threads)
}

#[test]
fn split_contact_sums_hash_alike_on_any_number_of_threads() {
    let most = alike_on_threads(grains, 60);
    assert!(
        most >= 800,
        "{most} contacts: too few for the sum to be split"
    );
}

#[test]
fn floats_give_the_same_bits_on_the_same_number_of_threads() {
    let (mut a, mut b) = (big::<f64>(3), big::<f64>(3));
    for _ in 0..30 {
        a.step();
        b.step();
    }
    assert_eq!(a.state_hash(), b.state_hash());
}

#[test]
fn zero_threads_is_refused() {
    let sim = big::<Fixed>(1);
    let err = sim.with_threads(0).unwrap_err();
    assert!(
        matches!(
            err,
            Error::InvalidParameter {
                name: "threads",
                ..
            }
        ),
        "{err}"
    );
}
