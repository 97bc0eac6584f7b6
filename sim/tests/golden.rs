//! Golden hashes: the reference scenes' state hashes at fixed ticks, pinned.
//!
//! These bits are the product's promise: every platform, debug or release, must produce them.
//! A change to the engine that alters them must say why in its commit message, and update
//! them here in the same commit.

use springlock_sim::scenarios::{PipelineFor, Scenario, cube_on_plate, spinning_bar};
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
            scene.run_to(t);
            format!("{t}:{:016x}", scene.sim.state_hash())
        })
        .collect()
}

#[test]
fn cube_settling_on_an_anchored_plate() {
    assert_eq!(
        hashes_at(cube_on_plate, Pipeline::standard, &[0, 60, 300, 600]),
        ["0:5ef5e3e0b00f7906", "60:4d2bd604835ece33", "300:26ca5329bf54f153", "600:28cee980e9cbbf5e"]
    );
}

#[test]
fn spinning_bar_pushed_by_external_forces() {
    assert_eq!(
        hashes_at(spinning_bar, Pipeline::standard, &[0, 60, 300, 600]),
        ["0:4b9abfc2897748a1", "60:fc3655041c3b15b6", "300:5e0842b7a13996ab", "600:8bcbc504409bbb0d"]
    );
}

#[test]
fn spinning_bar_under_the_seeds_explicit_euler() {
    assert_eq!(hashes_at(spinning_bar, Pipeline::seed, &[100]), ["100:d92a1c7fd288fdb3"]);
}
