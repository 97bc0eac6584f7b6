//! What several of these tests build on: a small springy cube every peer builds alike.

use springlock::sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};

/// A 3×3×3 cube of springs stepping `1 / tick_rate` seconds, no gravity.
pub fn cube(tick_rate: u16) -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, i64::from(tick_rate))).unwrap();
    let springs = SpringParams::new(Fixed::from_int(150), Fixed::ONE);
    let cube = Lattice::new([3, 3, 3], Fixed::from_ratio(1, 2), Fixed::ONE, springs);
    world.add_lattice(&cube).unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}
