//! What several of these tests build on: small springy bodies every peer builds alike, two
//! lattices that collide and break, and a jittery human's random pushes.
// Each test binary that includes this module uses only part of it.
#![allow(dead_code)]

use springlock::harness::InputFn;
use springlock::net::Force;
use springlock::sim::{
    Collisions, Destruction, Fixed, Lattice, NodeId, Pipeline, Scalar, Simulation, SpringParams,
    Vec3, World,
};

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

/// Two 3x3x3 lattices three units apart, springs that break past 1.5x their rest length.
pub fn world() -> World<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 50)).unwrap();
    let springs =
        SpringParams::new(Fixed::from_int(150), Fixed::ONE).breaking_at(Fixed::from_ratio(3, 2));
    let radius = Fixed::from_ratio(1, 4);
    let half = Fixed::from_ratio(1, 2);
    world
        .add_lattice(&Lattice::new([3, 3, 3], half, Fixed::ONE, springs).radius(radius))
        .unwrap();
    let at = Vec3::new(Fixed::from_int(3), Fixed::ZERO, Fixed::ZERO);
    world
        .add_lattice(
            &Lattice::new([3, 3, 3], half, Fixed::ONE, springs)
                .radius(radius)
                .at(at),
        )
        .unwrap();
    world
}

/// The standard pipeline with collisions and destruction.
pub fn pipeline(mut p: Pipeline<Fixed>) -> Pipeline<Fixed> {
    let contact = Collisions::new(Fixed::from_int(600), Fixed::from_int(4));
    p.insert_before("external-forces", Box::new(contact))
        .unwrap();
    p.push(Box::new(Destruction)).unwrap();
    p
}

/// The match's world: every peer builds it so.
pub fn build(_: &[u8]) -> Simulation<Fixed> {
    Simulation::new(world(), pipeline(Pipeline::standard(Vec3::ZERO))).unwrap()
}

/// Random pushes on random nodes, seeded per peer: what a jittery human might send.
pub fn random_input(seed: u64) -> InputFn {
    let mut state = seed;
    Box::new(move |_world, _player, _tick| {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        if state >> 61 == 0 {
            return Vec::new();
        }
        let node = NodeId(((state >> 33) % 54) as u32);
        let push = Vec3::from_int(
            ((state >> 20) % 7) as i32 - 3,
            ((state >> 10) % 7) as i32 - 3,
            0,
        );
        vec![Force::new(node, push)]
    })
}
