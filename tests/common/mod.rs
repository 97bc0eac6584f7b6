//! What several of these tests build on: small springy bodies every peer builds alike.
// Each test binary that includes this module uses only part of it.
#![allow(dead_code)]

use springlock::sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};

/// A 3×3×3 cube of springs stepping `1 / tick_rate` seconds, no gravity.
pub fn cube(tick_rate: u16) -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, i64::from(tick_rate))).unwrap();
    let springs = SpringParams::new(Fixed::from_int(150), Fixed::ONE);
    let cube = Lattice::new([3, 3, 3], Fixed::from_ratio(1, 2), Fixed::ONE, springs);
    world.add_lattice(&cube).unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}

/// Eight nodes joined by springs at 30 Hz, whatever the settings: cheap enough to simulate
/// for hours of virtual time (a harness's `BuildFn`).
pub fn small_body(_: &[u8]) -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 30)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(60), Fixed::ONE);
    let body = Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs);
    world.add_lattice(&body).unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}
