//! Helpers shared by the integration tests.
#![allow(dead_code)]

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use springlock_sim::scenarios::Scenario;
use springlock_sim::{Fixed, Scalar, World};

/// Shuffles the storage order of nodes, springs and structures: the thesis's "mask".
pub fn shuffle_storage<S: Scalar>(world: &mut World<S>, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut nodes = world.nodes().ids().to_vec();
    nodes.shuffle(&mut rng);
    world.reorder_nodes(&nodes).unwrap();
    let mut springs = world.springs().ids().to_vec();
    springs.shuffle(&mut rng);
    world.reorder_springs(&springs).unwrap();
    let mut structures = world.structures().ids().to_vec();
    structures.shuffle(&mut rng);
    world.reorder_structures(&structures).unwrap();
}

/// Steps `scenes` beside `reference` for `ticks` ticks: every tick, each scene's hash and
/// events equal the reference's. `name(i)` names scene `i` in a failure.
pub fn step_alike(
    reference: &mut Scenario<Fixed>,
    scenes: &mut [Scenario<Fixed>],
    ticks: u64,
    name: impl Fn(usize) -> String,
) {
    for tick in 1..=ticks {
        reference.step();
        let want = reference.sim.state_hash();
        for (i, scene) in scenes.iter_mut().enumerate() {
            scene.step();
            assert_eq!(scene.sim.state_hash(), want, "{}, tick {tick}", name(i));
            assert_eq!(
                scene.sim.world().events(),
                reference.sim.world().events(),
                "{}, tick {tick}",
                name(i)
            );
        }
    }
}
