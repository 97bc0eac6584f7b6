//! Heavy mode: a traced step is the same step, and comparing traces names the first effect
//! whose output differs, including differences only in forces, which the state hash misses.

mod common;

use springlock_sim::scenarios::{
    PipelineFor, Scenario, cube_on_plate_collision, satellite, spinning_bar,
};
use springlock_sim::{
    Collisions, Effect, Error, ExternalForces, Fixed, MAX_TRACE_BYTES, MAX_TRACE_EFFECTS,
    MAX_TRACE_NAME_BYTES, NodeId, Perturb, Pipeline, Scalar, SpringForces, Stage, StepTrace, Tick,
    TraceDifference, TraceError, World,
};
use std::sync::{Arc, Mutex};

/// Applies this tick's scripted inputs, as [`Scenario::step`] does, then steps traced.
fn step_traced(scene: &mut Scenario<Fixed>) -> StepTrace {
    let tick = scene.sim.world().tick();
    for &(from, to, node, force) in &scene.inputs {
        if (from..to).contains(&tick.0) {
            scene.sim.world_mut().apply_force(node, force).unwrap();
        }
    }
    scene.sim.step_traced()
}

/// Builds a reference scene on a pipeline.
type Build = fn(PipelineFor<Fixed>) -> Result<Scenario<Fixed>, Error>;

fn drop_scene() -> Scenario<Fixed> {
    cube_on_plate_collision(Pipeline::standard).unwrap().0
}

/// A node of the falling cube of [`drop_scene`].
fn cube_node(scene: &Scenario<Fixed>) -> NodeId {
    let cube = scene.sim.world().structures().ids()[1];
    scene.sim.world().nodes_of(cube).unwrap()[13]
}

fn effect(index: usize, name: &str) -> Option<TraceDifference> {
    Some(TraceDifference::Effect {
        index,
        name: name.to_owned(),
    })
}

#[test]
fn a_traced_step_is_the_same_step() {
    let scenes: [(&str, Build, u64); 3] = [
        ("spinning bar", spinning_bar, 300),
        (
            "cube drop",
            |p| cube_on_plate_collision(p).map(|(s, _)| s),
            300,
        ),
        ("satellite", satellite, 240),
    ];
    for (what, build, ticks) in scenes {
        let mut plain = build(Pipeline::standard).unwrap();
        let mut traced = build(Pipeline::standard).unwrap();
        let names: Vec<String> = plain.sim.pipeline().names().map(str::to_owned).collect();
        let (mut contacts, mut breaks) = (0, 0);
        // How many ticks each effect changed the trace hash in.
        let mut changed = vec![0; names.len()];
        for t in 0..ticks {
            plain.step();
            let trace = step_traced(&mut traced);
            let (p, q) = (plain.sim.world(), traced.sim.world());
            assert_eq!(q.state_hash(), p.state_hash(), "{what}, tick {t}");
            assert_eq!(q.events(), p.events(), "{what}, tick {t}");
            assert_eq!(
                q.snapshot().to_bytes(),
                p.snapshot().to_bytes(),
                "{what}, tick {t}"
            );
            assert_eq!(trace.tick(), Tick(t));
            let traced_names: Vec<&str> = trace.effects().iter().map(|(n, _)| &**n).collect();
            assert_eq!(traced_names, names);
            let hashes: Vec<u64> = std::iter::once(trace.start())
                .chain(trace.effects().iter().map(|&(_, h)| h))
                .collect();
            for (i, changes) in changed.iter_mut().enumerate() {
                *changes += u64::from(hashes[i] != hashes[i + 1]);
            }
            contacts += p.events().contacts.len();
            breaks += p.events().breaks.len();
        }
        let changes = |name: &str| changed[names.iter().position(|n| n == name).unwrap()];
        // The scenes always move, springs stretch, and the forces of a moment are seen.
        assert_eq!(changes("symplectic-euler"), ticks, "{what}");
        assert!(changes("springs") > 0, "{what}");
        if what == "spinning bar" {
            // Inputs on ticks 0..20 and 60..70 only.
            assert_eq!(changes("external-forces"), 30, "{what}");
        } else {
            assert!(
                contacts > 0 && changes("collisions") > 0,
                "{what} never collided"
            );
        }
        if what == "satellite" {
            assert!(
                breaks > 0 && changes("destruction") > 0,
                "the satellite never broke"
            );
        }
    }
}

#[test]
fn traces_do_not_depend_on_storage_order() {
    // Peers may hold the same world in another storage order; heavy mode must not see that.
    let mut ours = satellite(Pipeline::standard).unwrap();
    let mut theirs = satellite(Pipeline::standard).unwrap();
    common::shuffle_storage(theirs.sim.world_mut(), 3);
    let mut splits = 0;
    for t in 0..240 {
        let (a, b) = (step_traced(&mut ours), step_traced(&mut theirs));
        assert_eq!(a.first_difference(&b), None, "tick {t}");
        splits += ours.sim.world().events().splits.len();
    }
    assert!(splits > 0, "the satellite never split");
}

#[test]
fn a_perturbation_is_named_at_its_tick_and_is_older_than_the_next_step() {
    const AT: u64 = 150;
    let mut honest = drop_scene();
    let mut broken = drop_scene();
    let node = cube_node(&honest);
    // Both run a `perturb` effect, so the pipelines agree; only one peer's ever fires.
    honest
        .sim
        .push_effect(Box::new(Perturb {
            tick: Tick(u64::MAX),
            node,
        }))
        .unwrap();
    broken
        .sim
        .push_effect(Box::new(Perturb {
            tick: Tick(AT),
            node,
        }))
        .unwrap();
    let perturb = honest.sim.pipeline().names().count() - 1;
    for t in 0..=AT + 1 {
        let (ours, theirs) = (step_traced(&mut honest), step_traced(&mut broken));
        assert_eq!(ours.tick(), Tick(t));
        let first = ours.first_difference(&theirs);
        match t {
            _ if t < AT => assert_eq!(first, None, "tick {t}"),
            AT => {
                assert_eq!(first, effect(perturb, "perturb"));
                // Every effect before `perturb` agreed.
                assert_eq!(ours.effects()[..perturb], theirs.effects()[..perturb]);
                assert_ne!(honest.sim.state_hash(), broken.sim.state_hash());
            }
            _ => {
                assert_eq!(first, Some(TraceDifference::Start));
                // The world entering the step differed, so the first effect's output does too.
                assert_ne!(ours.effects()[0], theirs.effects()[0]);
                assert_eq!(ours.effects()[0].0, "springs");
            }
        }
    }
}

/// Records the state hash of the world it sees, then applies external forces: replacing
/// `external-forces` with it probes the state hash mid-step, after springs, gravity and
/// collisions, where only forces have changed.
struct Probe(Arc<Mutex<Vec<u64>>>);

impl Effect<Fixed> for Probe {
    fn name(&self) -> &str {
        "external-forces"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<Fixed>) {
        self.0.lock().unwrap().push(world.state_hash());
        Effect::<Fixed>::apply(&mut ExternalForces, world);
    }
}

fn probed(scene: &mut Scenario<Fixed>) -> Arc<Mutex<Vec<u64>>> {
    let seen = Arc::new(Mutex::new(Vec::new()));
    scene
        .sim
        .replace_effect("external-forces", Box::new(Probe(seen.clone())))
        .unwrap();
    seen
}

#[test]
fn a_contact_force_difference_is_named_at_collisions_though_state_hash_agrees_mid_step() {
    let mut ours = drop_scene();
    let mut theirs = drop_scene();
    // A peer configured with a slightly stiffer contact than the scene's 10 000.
    theirs
        .sim
        .replace_effect(
            "collisions",
            Box::new(Collisions::new(
                Fixed::from_int(10_001),
                Fixed::from_int(200),
            )),
        )
        .unwrap();
    let (seen_ours, seen_theirs) = (probed(&mut ours), probed(&mut theirs));
    let collisions = ours
        .sim
        .pipeline()
        .names()
        .position(|n| n == "collisions")
        .unwrap();
    for t in 0..400 {
        let (a, b) = (step_traced(&mut ours), step_traced(&mut theirs));
        let first = a.first_difference(&b);
        if ours.sim.world().events().contacts.is_empty() {
            assert_eq!(first, None, "tick {t}: no contact, no difference");
            continue;
        }
        // The first contact: only forces differ after collisions, and the state hash there
        // cannot see them.
        assert_eq!(first, effect(collisions, "collisions"), "tick {t}");
        let (sa, sb) = (seen_ours.lock().unwrap(), seen_theirs.lock().unwrap());
        assert_eq!(sa.len(), t + 1);
        assert_eq!(sa[t], sb[t], "the mid-step state hashes agree");
        return;
    }
    panic!("the cube never touched the plate");
}

/// Spring forces, plus one ulp on one node's x force at one tick: a subtly broken build.
struct NudgedSprings {
    tick: Tick,
    node: NodeId,
}

impl Effect<Fixed> for NudgedSprings {
    fn name(&self) -> &str {
        "springs"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<Fixed>) {
        Effect::<Fixed>::apply(&mut SpringForces, world);
        if world.tick() == self.tick {
            let row = world.nodes().row_of(self.node).unwrap();
            world.nodes_mut().forces_mut()[row].x += Fixed::ULP;
        }
    }
}

#[test]
fn a_one_ulp_force_nudge_is_named_at_springs_though_state_hash_agrees_mid_step() {
    const AT: u64 = 40;
    let mut ours = drop_scene();
    let mut theirs = drop_scene();
    let node = cube_node(&ours);
    theirs
        .sim
        .replace_effect(
            "springs",
            Box::new(NudgedSprings {
                tick: Tick(AT),
                node,
            }),
        )
        .unwrap();
    let (seen_ours, seen_theirs) = (probed(&mut ours), probed(&mut theirs));
    for t in 0..=AT {
        let (a, b) = (step_traced(&mut ours), step_traced(&mut theirs));
        if t < AT {
            assert_eq!(a.first_difference(&b), None, "tick {t}");
        } else {
            assert_eq!(a.first_difference(&b), effect(0, "springs"));
            assert_eq!(a.effects()[0].0, "springs");
        }
    }
    assert_eq!(
        seen_ours.lock().unwrap()[AT as usize],
        seen_theirs.lock().unwrap()[AT as usize],
        "the state hash cannot see a force difference"
    );
}

#[test]
fn first_difference_names_ticks_and_pipelines_before_hashes() {
    let mut a = drop_scene();
    let mut b = drop_scene();
    let (a0, b0) = (step_traced(&mut a), step_traced(&mut b));
    assert_eq!(a0.first_difference(&b0), None);
    let a1 = step_traced(&mut a);
    assert_eq!(
        a1.first_difference(&b0),
        Some(TraceDifference::Tick {
            ours: Tick(1),
            theirs: Tick(0),
        })
    );
    // A peer with one more effect: our pipeline ends where theirs goes on.
    let mut c = drop_scene();
    let mut d = drop_scene();
    let node = cube_node(&d);
    let never = Perturb {
        tick: Tick(u64::MAX),
        node,
    };
    d.sim.push_effect(Box::new(never)).unwrap();
    let (c0, d0) = (step_traced(&mut c), step_traced(&mut d));
    let end = c0.effects().len();
    assert_eq!(c0.effects(), &d0.effects()[..end], "the rest agrees");
    assert_eq!(
        c0.first_difference(&d0),
        Some(TraceDifference::Pipeline {
            index: end,
            ours: None,
            theirs: Some("perturb".to_owned()),
        })
    );
    assert_eq!(
        d0.first_difference(&c0).unwrap().to_string(),
        format!("pipelines differ at effect {end}: `perturb` vs `(end)`")
    );
}

/// The bincode config of the engine's encoding, to forge traces.
fn forge(tick: u64, start: u64, effects: &[(String, u64)]) -> Vec<u8> {
    let config = bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding();
    bincode::serde::encode_to_vec((tick, start, effects), config).unwrap()
}

#[test]
fn traces_round_trip_through_bytes_and_serde() {
    let mut scene = drop_scene();
    scene.run_to(Tick(30));
    let trace = step_traced(&mut scene);
    let bytes = trace.to_bytes();
    assert_eq!(
        bytes,
        forge(30, trace.start(), trace.effects()),
        "the layout is tick, start, effects"
    );
    assert_eq!(StepTrace::from_bytes(&bytes).unwrap(), trace);
    let json = serde_json::to_string(&trace).unwrap();
    assert_eq!(serde_json::from_str::<StepTrace>(&json).unwrap(), trace);

    // A trace at every cap is exactly the largest accepted.
    let full: Vec<(String, u64)> = (0..MAX_TRACE_EFFECTS)
        .map(|i| {
            (
                format!("{i:0>width$}", width = MAX_TRACE_NAME_BYTES),
                i as u64,
            )
        })
        .collect();
    let bytes = forge(7, 8, &full);
    assert_eq!(bytes.len(), MAX_TRACE_BYTES);
    let read = StepTrace::from_bytes(&bytes).unwrap();
    assert_eq!((read.tick(), read.start()), (Tick(7), 8));
    assert_eq!(read.effects(), &full[..]);
}

#[test]
fn hostile_bytes_are_refused_without_panicking() {
    let mut scene = drop_scene();
    let bytes = step_traced(&mut scene).to_bytes();

    for len in 0..bytes.len() {
        assert_eq!(
            StepTrace::from_bytes(&bytes[..len]),
            Err(TraceError::Truncated),
            "cut at {len}"
        );
    }
    let mut trailing = bytes.clone();
    trailing.push(0);
    assert_eq!(
        StepTrace::from_bytes(&trailing),
        Err(TraceError::TrailingBytes { count: 1 })
    );
    assert_eq!(
        StepTrace::from_bytes(&vec![0; MAX_TRACE_BYTES + 1]),
        Err(TraceError::TooLarge {
            len: MAX_TRACE_BYTES + 1,
            max: MAX_TRACE_BYTES,
        })
    );

    // Garbage: all ones claims 2^64 - 1 effects; the limit refuses it before allocating.
    assert!(matches!(
        StepTrace::from_bytes(&[0xff; 64]),
        Err(TraceError::Undecodable { .. })
    ));
    // One effect whose name claims 2^64 - 1 bytes.
    let mut huge_name = forge(0, 0, &[]);
    huge_name[16..24].copy_from_slice(&1u64.to_le_bytes());
    huge_name.extend(u64::MAX.to_le_bytes());
    assert!(matches!(
        StepTrace::from_bytes(&huge_name),
        Err(TraceError::Undecodable { .. })
    ));
    // A name that is not UTF-8.
    let mut not_utf8 = forge(0, 0, &[("ab".to_owned(), 1)]);
    not_utf8[32] = 0xff;
    assert!(matches!(
        StepTrace::from_bytes(&not_utf8),
        Err(TraceError::Undecodable { .. })
    ));

    // Within the byte limit, but past the caps.
    let many = vec![(String::new(), 0); MAX_TRACE_EFFECTS + 1];
    assert_eq!(
        StepTrace::from_bytes(&forge(0, 0, &many)),
        Err(TraceError::TooManyEffects {
            count: MAX_TRACE_EFFECTS + 1,
            max: MAX_TRACE_EFFECTS,
        })
    );
    let long = [("x".repeat(MAX_TRACE_NAME_BYTES + 1), 0)];
    assert_eq!(
        StepTrace::from_bytes(&forge(0, 0, &long)),
        Err(TraceError::NameTooLong {
            len: MAX_TRACE_NAME_BYTES + 1,
            max: MAX_TRACE_NAME_BYTES,
        })
    );
    // The caps hold for every serde format, not only the engine's bytes.
    let json = serde_json::json!({ "tick": 0, "start": 0, "effects": many }).to_string();
    assert!(serde_json::from_str::<StepTrace>(&json).is_err());
}
