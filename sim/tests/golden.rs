//! Golden hashes: the reference scenes' state hashes at fixed ticks, pinned.
//!
//! These bits are the product's promise: every platform, debug or release, must produce them.
//! A change to the engine that alters them must say why in its commit message, and update
//! them here in the same commit.

use springlock_sim::Tick;
use springlock_sim::scenarios::{
    PipelineFor, Scenario, cube_on_plate, cube_on_plate_collision, satellite, spinning_bar,
};
use springlock_sim::{Error, Fixed, Pipeline};

fn hashes_at(
    build: fn(PipelineFor<Fixed>) -> Result<Scenario<Fixed>, Error>,
    pipeline: PipelineFor<Fixed>,
    ticks: &[u64],
) -> Vec<String> {
    let mut scene = build(pipeline).unwrap();
    ticks
        .iter()
        .map(|&t| {
            scene.run_to(Tick(t));
            format!("{t}:{:016x}", scene.sim.state_hash())
        })
        .collect()
}

#[test]
fn cube_settling_on_a_static_plate() {
    assert_eq!(
        hashes_at(cube_on_plate, Pipeline::standard, &[0, 60, 300, 600]),
        [
            "0:5bb329113a64ebf8",
            "60:927762024c657884",
            "300:e051d15cb5b5d21f",
            "600:82ce679cf58cc8b5"
        ]
    );
}

#[test]
fn spinning_bar_pushed_by_external_forces() {
    assert_eq!(
        hashes_at(spinning_bar, Pipeline::standard, &[0, 60, 300, 600]),
        [
            "0:aa69cb885b0f08c0",
            "60:e17f07d006affea4",
            "300:1724df00937fb0db",
            "600:821d5b6f28048b3e"
        ]
    );
}

#[test]
fn spinning_bar_under_the_thesis_explicit_euler() {
    assert_eq!(
        hashes_at(spinning_bar, Pipeline::thesis, &[100]),
        ["100:44b58c92ba7f5bba"]
    );
}

#[test]
fn cube_dropped_onto_a_plate() {
    let drop = |p| cube_on_plate_collision(p).map(|(scene, _)| scene);
    assert_eq!(
        hashes_at(drop, Pipeline::standard, &[240, 720]),
        ["240:356efb8f65079c36", "720:944c6126dfe28df1"]
    );
}

#[test]
fn satellite_cut_by_a_flying_blade() {
    assert_eq!(
        hashes_at(satellite, Pipeline::standard, &[60, 240]),
        ["60:248eaca7662aef8c", "240:7a4b943531fa7c21"]
    );
}
