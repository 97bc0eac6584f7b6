//! The sync-check mode in whole matches: every peer, predicting or not, steps each confirmed
//! tick again from the save 8 ticks before it; the collide-and-break world passes, and so does
//! an effect that keeps a counter through its save hook, while the same effect without the
//! hook is caught.

mod common;

use common::{pipeline, random_input, world};
use springlock::harness::{BuildFn, Harness, Options};
use springlock::net::{Event, Prediction};
use springlock::sim::{
    DEFAULT_SYNC_TEST_DEPTH, Effect, EffectState, Fixed, Pipeline, Simulation, Stage, Vec3, World,
};

/// Pushes the first node up every seventh step it counts: state outside the world.
struct Counter {
    steps: u64,
    hook: bool,
}

impl Effect<Fixed> for Counter {
    fn name(&self) -> &str {
        "counter"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<Fixed>) {
        self.steps += 1;
        if self.steps.is_multiple_of(7) {
            let node = world.nodes().ids()[0];
            let _ = world.apply_force(node, Vec3::from_int(0, 50, 0));
        }
    }
    fn save_state(&self) -> Option<EffectState> {
        self.hook.then(|| EffectState::new(self.steps))
    }
    fn load_state(&mut self, state: Option<&EffectState>) {
        if let Some(steps) = state.and_then(|s| s.get::<u64>()) {
            self.steps = *steps;
        }
    }
}

fn counted(hook: bool) -> Simulation<Fixed> {
    let mut p = pipeline(Pipeline::standard(Vec3::ZERO));
    let counter = Box::new(Counter { steps: 0, hook });
    p.insert_before("external-forces", counter).unwrap();
    Simulation::new(world(), p).unwrap()
}

/// Three peers (the first two predicting) in the sync-check mode, 300 ticks; the sync
/// check's findings on each.
fn failures(build: BuildFn) -> Vec<usize> {
    let options = Options {
        players: 3,
        sync_test: Some(DEFAULT_SYNC_TEST_DEPTH as u16),
        ..Options::default()
    };
    let mut h = Harness::new(options, vec![], build);
    h.add_predicting_peer(random_input(1), Prediction::default());
    h.add_predicting_peer(random_input(2), Prediction::default());
    h.add_peer(random_input(3));
    h.run_until_tick(300);
    assert!((0..3).all(|p| h.tick_of(p) >= 300));
    (0..3)
        .map(|p| {
            let events = h.events(p).iter();
            events
                .filter(|e| matches!(e, Event::SyncTestFailed(_)))
                .count()
        })
        .collect()
}

#[test]
fn the_collide_and_break_world_passes_the_sync_check_on_predicting_and_lockstep_peers() {
    assert_eq!(failures(common::build), vec![0, 0, 0]);
}

#[test]
fn an_effect_that_saves_its_counter_passes_and_one_that_does_not_is_caught() {
    assert_eq!(failures(|_| counted(true)), vec![0, 0, 0]);
    let caught = failures(|_| counted(false));
    assert!(caught.iter().all(|&n| n > 0), "{caught:?}");
}
