//! In-memory saves: a load gives back the world bit for bit and its future with it, a save
//! is untouched by what the live world does after it, unchanged parts are shared, an
//! effect's own state comes back through its hook, and the sync test (a rollback every tick)
//! passes on every reference scene and catches a save that misses state.

use springlock_sim::scenarios::{
    Scenario, apply_scripted, cube_on_plate, cube_on_plate_collision, satellite, spinning_bar,
};
use springlock_sim::{
    DEFAULT_SYNC_TEST_DEPTH, Effect, EffectState, Error, Fixed, NodeId, Pipeline, Save, Scalar,
    Simulation, Stage, SyncTestError, Tick, Vec3, World, sync_test,
};

fn scene() -> Scenario<Fixed> {
    satellite(Pipeline::standard).unwrap()
}

#[test]
fn a_load_gives_back_the_world_and_its_future_through_breaks_and_contacts() {
    let mut scene = scene();
    scene.run_to(Tick(40));
    let save = scene.sim.save();
    let at_save = (scene.sim.state_hash(), scene.sim.snapshot());
    let ahead = steps(&mut scene.sim, 120);
    assert_ne!(
        scene.sim.world().springs().len(),
        save.world().springs().len()
    );
    scene.sim.load(&save).unwrap();
    assert_eq!(scene.sim.world().tick(), Tick(40));
    assert_eq!(scene.sim.state_hash(), at_save.0);
    assert_eq!(scene.sim.snapshot(), at_save.1);
    assert_eq!(scene.sim.world().events(), save.world().events());
    assert_eq!(
        steps(&mut scene.sim, 120),
        ahead,
        "the same future after the load"
    );
}

#[test]
fn a_save_is_untouched_by_what_the_live_world_does_after_it() {
    let mut scene = scene();
    scene.run_to(Tick(20));
    let save = scene.sim.save();
    let (hash, snapshot) = (save.world().state_hash(), save.world().snapshot());
    scene.run_to(Tick(200));
    let world = scene.sim.world_mut();
    let node = world.nodes().ids()[3];
    let spring = world.springs().ids()[5];
    world.remove_springs(&[spring]).unwrap();
    world.remove_nodes(&[node]).unwrap();
    let structure = world.structures().ids()[0];
    world.fix_shape(structure).unwrap();
    world.add_structure().unwrap();
    assert_eq!(save.world().state_hash(), hash);
    assert_eq!(save.world().snapshot(), snapshot);
}

#[test]
fn saves_share_what_did_not_change_between_them() {
    let mut scene = scene();
    let first = scene.sim.save();
    scene.step();
    let second = scene.sim.save();
    assert_eq!(
        first.world().springs().len(),
        second.world().springs().len(),
        "no spring broke in the first tick"
    );
    let alone = first.bytes() + second.bytes();
    let together = Save::bytes_together([&first, &second]);
    let nodes = first.world().nodes().len();
    // What a step writes: positions, velocities and forces, three vectors per node.
    let per_step = 3 * nodes * std::mem::size_of::<Vec3<Fixed>>();
    assert!(
        together - first.bytes() <= per_step * 2,
        "the second save adds {} bytes, a step writes {per_step}",
        together - first.bytes()
    );
    assert!(together < alone, "{together} of {alone}");
    // Once a spring goes, the springs are no longer shared.
    let spring = scene.sim.world().springs().ids()[0];
    scene.sim.world_mut().remove_springs(&[spring]).unwrap();
    let third = scene.sim.save();
    let springs = Save::bytes_together([&second, &third]) - second.bytes();
    assert!(springs > together - first.bytes(), "{springs}");
}

/// Nothing at all: an effect a pipeline gains after a save.
struct Idle;

impl Effect<Fixed> for Idle {
    fn name(&self) -> &str {
        "idle"
    }
    fn stage(&self) -> Stage {
        Stage::PostStep
    }
    fn apply(&mut self, _: &mut World<Fixed>) {}
}

#[test]
fn a_save_loads_into_a_changed_pipeline_each_effect_taking_back_its_own_state_by_name() {
    let mut live = counted(true);
    live.run(10);
    let save = live.save();
    // Another simulation: its counter fresh, an effect more.
    let mut other = counted(true);
    other.push_effect(Box::new(Idle)).unwrap();
    other.load(&save).unwrap();
    assert_eq!(other.state_hash(), live.state_hash());
    assert_eq!(
        steps(&mut other, 30),
        steps(&mut live, 30),
        "the counters agree"
    );
}

#[test]
fn a_save_does_not_fit_a_world_with_other_columns() {
    let mut tagged = scene();
    tagged
        .sim
        .world_mut()
        .attach_node_column("tag", 0u8)
        .unwrap();
    let save = tagged.sim.save();
    let mut plain = scene();
    assert!(matches!(plain.sim.load(&save), Err(Error::SaveMismatch(_))));
    // The same name with another type: a key of one would read the other's values.
    let mut wider = scene();
    wider
        .sim
        .world_mut()
        .attach_node_column("tag", 0u16)
        .unwrap();
    let hash = wider.sim.state_hash();
    assert!(matches!(wider.sim.load(&save), Err(Error::SaveMismatch(_))));
    assert_eq!(wider.sim.state_hash(), hash);
    tagged.sim.load(&save).unwrap();
}

/// Pushes node 0 up on every 7th step it runs: its count is state outside the world.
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
            let node: NodeId = world.nodes().ids()[0];
            let up = Vec3::new(Fixed::ZERO, Fixed::from_int(50), Fixed::ZERO);
            world.apply_force(node, up).unwrap();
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

/// The hashes after each of the next `ticks` steps (the scene scripts no inputs).
fn steps(sim: &mut Simulation<Fixed>, ticks: u64) -> Vec<u64> {
    (0..ticks)
        .map(|_| {
            sim.step();
            sim.state_hash()
        })
        .collect()
}

/// The satellite with a [`Counter`] before the external forces.
fn counted(hook: bool) -> Simulation<Fixed> {
    let world = scene().sim.world().clone();
    let mut pipeline = Pipeline::standard(Vec3::ZERO);
    let counter = Box::new(Counter { steps: 0, hook });
    pipeline.insert_before("external-forces", counter).unwrap();
    Simulation::new(world, pipeline).unwrap()
}

/// Hashes of 30 steps from tick 10, and of the same 30 steps again after loading tick 10.
fn with_rollback(hook: bool) -> (Vec<u64>, Vec<u64>) {
    let mut sim = counted(hook);
    sim.run(10);
    let save = sim.save();
    let plain = steps(&mut sim, 30);
    sim.load(&save).unwrap();
    let again = steps(&mut sim, 30);
    (plain, again)
}

#[test]
fn an_effects_own_state_comes_back_through_its_hook_and_only_so() {
    let (plain, again) = with_rollback(true);
    assert_eq!(plain, again);
    // Without the hook the counter runs on from where it was: the future differs, which is
    // what a rollback test of a game's effects must catch.
    let (plain, again) = with_rollback(false);
    assert_ne!(plain, again);
}

/// The reference scenes, each built fresh.
fn scenes() -> Vec<(&'static str, Scenario<Fixed>)> {
    vec![
        ("cube on plate", cube_on_plate(Pipeline::standard).unwrap()),
        ("spinning bar", spinning_bar(Pipeline::standard).unwrap()),
        (
            "cube dropped",
            cube_on_plate_collision(Pipeline::standard).unwrap().0,
        ),
        ("satellite", satellite(Pipeline::standard).unwrap()),
    ]
}

#[test]
fn every_reference_scene_steps_alike_after_rolling_back_eight_ticks_every_tick() {
    for (name, mut scene) in scenes() {
        let Scenario { sim, inputs } = &mut scene;
        let script = |world: &mut World<Fixed>, tick| apply_scripted(inputs, world, tick);
        sync_test(sim, 120, DEFAULT_SYNC_TEST_DEPTH, script)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        // And the world is where plain stepping leaves it.
        let mut plain = scenes().into_iter().find(|(n, _)| *n == name).unwrap().1;
        plain.run_to(Tick(120));
        assert_eq!(scene.sim.state_hash(), plain.sim.state_hash(), "{name}");
    }
}

#[test]
fn a_sync_test_catches_an_effect_whose_state_a_save_misses() {
    let none = |_: &mut World<Fixed>, _| {};
    sync_test(&mut counted(true), 40, 8, none).unwrap();
    let found = sync_test(&mut counted(false), 40, 8, none).unwrap_err();
    assert!(matches!(found, SyncTestError::Diverged { .. }), "{found}");
}
