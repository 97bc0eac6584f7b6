//! Helpers shared by the integration tests.
#![allow(dead_code)]

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use springlock_sim::{Scalar, World};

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
