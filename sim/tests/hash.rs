//! The state hash is canonical, and its cached part (the springs) follows every edit.

mod common;

use springlock_sim::Tick;
use springlock_sim::scenarios::cube_on_plate;
use springlock_sim::{Bracing, Fixed, Lattice, Pipeline, Scalar, SpringParams, Vec3, World};

/// The hash computed from scratch: a restored copy has no cache.
fn fresh_hash(world: &World<Fixed>) -> u64 {
    let mut copy = World::new(Fixed::ONE).unwrap();
    copy.restore(&world.snapshot()).unwrap();
    copy.state_hash()
}

#[test]
fn the_cached_spring_digest_follows_every_edit() {
    let mut w = World::<Fixed>::new(Fixed::from_ratio(1, 60)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
    let a = w
        .add_lattice(&Lattice::new([3, 3, 3], Fixed::ONE, Fixed::ONE, springs))
        .unwrap();
    let b = w
        .add_lattice(
            &Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs).at(Vec3::from_int(3, 0, 0)),
        )
        .unwrap();
    let mut seen = vec![w.state_hash()];
    let mut check = |w: &World<Fixed>, what: &str| {
        let h = w.state_hash();
        assert_eq!(h, fresh_hash(w), "stale hash after {what}");
        assert!(
            !seen.contains(&h) || what == "reordering",
            "{what} did not change the hash"
        );
        seen.push(h);
    };
    w.add_spring(a.at(0, 0, 0).unwrap(), a.at(2, 2, 2).unwrap(), springs)
        .unwrap();
    check(&w, "adding a spring");
    let first = w.springs().ids()[0];
    w.remove_springs(&[first]).unwrap();
    check(&w, "removing a spring");
    w.remove_nodes(&[a.at(1, 1, 1).unwrap()]).unwrap();
    check(&w, "removing a node");
    w.translate(&[a.at(2, 2, 2).unwrap()], Vec3::from_f64(0.1, 0.0, 0.0))
        .unwrap();
    check(&w, "moving a node");
    w.fix_shape(a.structure).unwrap();
    check(&w, "fixing the shape");
    w.join(a.structure, b.structure, Fixed::ONE, springs)
        .unwrap();
    check(&w, "joining");
    common::shuffle_storage(&mut w, 4);
    check(&w, "reordering");
}

#[test]
fn the_hash_does_not_depend_on_the_row_moves_behind_a_state() {
    // One state reached twice: remove a node from a lattice as built, or from a shuffled one
    // and shuffle again (every removal moves another node into the freed row).
    let route = |shuffle: bool| {
        let mut w = World::<Fixed>::new(Fixed::from_ratio(1, 60)).unwrap();
        let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
        let l = Lattice::new([3, 2, 2], Fixed::ONE, Fixed::ONE, springs).braced(Bracing::Both);
        let nodes = w.add_lattice(&l).unwrap();
        if shuffle {
            common::shuffle_storage(&mut w, 11);
        }
        w.remove_nodes(&[nodes.nodes()[4]]).unwrap();
        if shuffle {
            common::shuffle_storage(&mut w, 12);
        }
        w.state_hash()
    };
    assert_eq!(route(true), route(false));
}

#[test]
fn float_worlds_hash_their_exact_bits_too() {
    let mut a = cube_on_plate::<f64>(Pipeline::standard).unwrap();
    let mut b = cube_on_plate::<f64>(Pipeline::standard).unwrap();
    a.run_to(Tick(50));
    b.run_to(Tick(50));
    assert_eq!(
        a.sim.state_hash(),
        b.sim.state_hash(),
        "same order, same platform, same bits"
    );
    // A node of the cube (the plate's 36 come first, and are static).
    let v = &mut b.sim.world_mut().nodes_mut().velocities_mut()[40];
    v.x = f64::from_bits(v.x.to_bits() ^ 1);
    assert_ne!(a.sim.state_hash(), b.sim.state_hash());
}
