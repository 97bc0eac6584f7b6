//! The thesis's "mask" test: permuting the storage order of nodes, springs and structures must
//! not change a fixed-point world's hash, now or after any number of steps.

mod common;

use common::{shuffle_storage, step_alike};
use springlock_sim::Tick;
use springlock_sim::scenarios::{cube_on_plate, satellite, spinning_bar};
use springlock_sim::{Fixed, Pipeline};

const MASKS: u64 = 32;

#[test]
fn permuted_cube_on_plate_hashes_alike_after_300_steps() {
    let mut reference = cube_on_plate::<Fixed>(Pipeline::standard).unwrap();
    reference.run_to(Tick(300));
    let want = reference.sim.state_hash();
    for mask in 0..MASKS {
        let mut scene = cube_on_plate::<Fixed>(Pipeline::standard).unwrap();
        let before = scene.sim.state_hash();
        shuffle_storage(scene.sim.world_mut(), mask);
        assert_eq!(
            scene.sim.state_hash(),
            before,
            "mask {mask}: reordering alone changed the hash"
        );
        scene.run_to(Tick(300));
        assert_eq!(scene.sim.state_hash(), want, "mask {mask}");
    }
}

#[test]
fn permuted_spinning_bar_with_inputs_hashes_alike_every_step() {
    let mut reference = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
    let mut scenes: Vec<_> = (0..MASKS)
        .map(|mask| {
            let mut scene = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
            shuffle_storage(scene.sim.world_mut(), 1000 + mask);
            scene
        })
        .collect();
    step_alike(&mut reference, &mut scenes, 300, |mask| {
        format!("mask {mask}")
    });
}

#[test]
fn reshuffling_mid_run_keeps_the_future() {
    let mut reference = cube_on_plate::<Fixed>(Pipeline::thesis).unwrap();
    let mut scene = cube_on_plate::<Fixed>(Pipeline::thesis).unwrap();
    for tick in 0..300u64 {
        if tick % 50 == 7 {
            shuffle_storage(scene.sim.world_mut(), tick);
        }
        reference.step();
        scene.step();
    }
    assert_eq!(scene.sim.state_hash(), reference.sim.state_hash());
}

#[test]
fn the_hash_sees_a_one_ulp_change() {
    let mut scene = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
    scene.run_to(Tick(30));
    let before = scene.sim.state_hash();
    let world = scene.sim.world_mut();
    world.nodes_mut().velocities_mut()[17].z += Fixed::ULP;
    assert_ne!(world.state_hash(), before);
}

#[test]
fn permuted_satellites_collide_break_and_split_alike() {
    let mut reference = satellite::<Fixed>(Pipeline::standard).unwrap();
    let mut scenes: Vec<_> = (0..30)
        .map(|mask| {
            let mut scene = satellite::<Fixed>(Pipeline::standard).unwrap();
            shuffle_storage(scene.sim.world_mut(), 5000 + mask);
            scene
        })
        .collect();
    let mut splits = 0;
    for tick in 1..=160 {
        reference.step();
        let (want, events) = (
            reference.sim.state_hash(),
            reference.sim.world().events().clone(),
        );
        splits += events.splits.len();
        for (mask, scene) in scenes.iter_mut().enumerate() {
            scene.step();
            assert_eq!(scene.sim.state_hash(), want, "mask {mask}, tick {tick}");
            assert_eq!(
                scene.sim.world().events(),
                &events,
                "mask {mask}, tick {tick}"
            );
        }
    }
    assert!(
        splits >= 2,
        "the run must split the satellite ({splits} splits)"
    );
}
