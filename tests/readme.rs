//! The README tells the truth: its quoted hashes are what the engine computes, and its test
//! command is the one CI runs.

use springlock::sim::scenarios::{PipelineFor, Scenario, cube_on_plate, spinning_bar};
use springlock::sim::{Error, Fixed, Pipeline};

const README: &str = include_str!("../README.md");

/// `(scene, tick, hash)` from the README's quoted `fixed` lines of the demo's output.
fn quoted_hashes() -> Vec<(String, u64, String)> {
    README
        .lines()
        .filter(|l| l.split_whitespace().skip(1).take(2).eq(["fixed", "tick"]))
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w[0].to_owned(), w[3].parse().unwrap(), w[5].to_owned())
        })
        .collect()
}

#[test]
fn the_quoted_demo_hashes_are_what_the_engine_computes() {
    let quoted = quoted_hashes();
    assert!(
        quoted.len() >= 2,
        "the README quotes the demo's fixed-point lines"
    );
    for (scene, tick, hash) in quoted {
        let build: fn(PipelineFor<Fixed>) -> Result<Scenario<Fixed>, Error> = match scene.as_str() {
            "cube-on-plate" => cube_on_plate,
            "spinning-bar" => spinning_bar,
            other => panic!("the README quotes an unknown scene {other}"),
        };
        let mut s = build(Pipeline::standard).unwrap();
        s.run_to(springlock_sim::Tick(tick));
        assert_eq!(
            format!("{:016x}", s.sim.state_hash()),
            hash,
            "{scene} at tick {tick}"
        );
    }
}

#[test]
fn ci_runs_the_readmes_test_command() {
    let command = README
        .lines()
        .find(|l| l.starts_with("cargo test --workspace"));
    let ci = include_str!("../.ci/run");
    assert!(command.is_some(), "the README gives a test command");
    assert!(
        ci.contains("grep -m1 -E '^cargo test --workspace' README.md"),
        "CI reads it"
    );
}
