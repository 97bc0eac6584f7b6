//! Ownership: a player's forces move only the structures that player owns, on every peer
//! alike; the owners are state (hashed, in snapshots) and pass to the pieces of a break.

use springlock_net::{Force, Input, InputStats, Owners, PlayerId, apply_frame, ignore_commands};
use springlock_sim::{
    Destruction, Fixed, Node, NodeId, Pipeline, Scalar, Simulation, SpringParams, StructureId,
    Vec3, World,
};

/// Two one-node structures, `a` and `b`, the second owned by `owner_of_b`; `a` is player 0's.
fn two_bodies(owner_of_b: Option<PlayerId>) -> (World<Fixed>, NodeId, NodeId) {
    let mut w = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let owners = Owners::attach(&mut w).unwrap();
    let body = |w: &mut World<Fixed>, x: i32| -> (StructureId, NodeId) {
        let s = w.add_structure().unwrap();
        let n = w
            .add_node(s, Node::new(Vec3::from_int(x, 0, 0), Fixed::ONE))
            .unwrap();
        (s, n)
    };
    let (sa, a) = body(&mut w, 0);
    let (sb, b) = body(&mut w, 5);
    owners.set(&mut w, sa, Some(PlayerId(0))).unwrap();
    owners.set(&mut w, sb, owner_of_b).unwrap();
    (w, a, b)
}

fn push(node: NodeId) -> Force {
    Force::new(node, Vec3::from_int(10, 0, 0))
}

/// Steps `w` with `inputs` applied under the rule, once; returns what became of them.
fn step(w: World<Fixed>, inputs: &[(PlayerId, Vec<Force>)]) -> (Simulation<Fixed>, InputStats) {
    let mut sim = Simulation::new(w, Pipeline::standard(Vec3::ZERO)).unwrap();
    let inputs: Vec<(PlayerId, Input)> =
        inputs.iter().map(|(p, f)| (*p, f.clone().into())).collect();
    let stats = apply_frame(sim.world_mut(), &inputs, ignore_commands);
    sim.step();
    (sim, stats)
}

#[test]
fn a_players_pushes_on_what_it_does_not_own_are_dropped_and_counted() {
    let (w, a, b) = two_bodies(Some(PlayerId(1)));
    let start_b = w.position(b).unwrap();
    let start_a = w.position(a).unwrap();
    // Player 0 pushes its own body and player 1's; player 2 pushes both, owning neither; a
    // push on a node that does not exist is void.
    let inputs = vec![
        (PlayerId(0), vec![push(a), push(b)]),
        (PlayerId(2), vec![push(a), push(b), push(NodeId(99))]),
    ];
    let (sim, stats) = step(w, &inputs);
    assert_eq!(
        stats,
        InputStats {
            forces_applied: 1,
            foreign_forces_dropped: 3,
            void_forces: 1,
            commands: 0,
        }
    );
    assert_eq!(sim.world().position(b).unwrap(), start_b, "b did not move");
    assert!(sim.world().position(a).unwrap().x > start_a.x, "a moved");
}

#[test]
fn a_structure_owned_by_nobody_moves_for_nobody_and_a_world_without_owners_for_everyone() {
    let (w, _, b) = two_bodies(None);
    let (_, stats) = step(w, &[(PlayerId(0), vec![push(b)])]);
    assert_eq!(stats.foreign_forces_dropped, 1);
    assert_eq!(stats.forces_applied, 0);

    let mut sandbox = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let s = sandbox.add_structure().unwrap();
    let n = sandbox
        .add_node(s, Node::new(Vec3::ZERO, Fixed::ONE))
        .unwrap();
    let (_, stats) = step(sandbox, &[(PlayerId(3), vec![push(n)])]);
    assert_eq!(stats.forces_applied, 1);
}

#[test]
fn owners_are_state_hashed_and_restored_from_snapshots() {
    let (w, _, _) = two_bodies(Some(PlayerId(1)));
    let (other, _, _) = two_bodies(Some(PlayerId(2)));
    assert_ne!(
        w.state_hash(),
        other.state_hash(),
        "the owner is in the hash"
    );

    // A world built from the same settings restores the snapshot's owners, not its own.
    let mut sim = Simulation::new(other, Pipeline::standard(Vec3::ZERO)).unwrap();
    let source = Simulation::new(w, Pipeline::standard(Vec3::ZERO)).unwrap();
    sim.restore(&source.snapshot()).unwrap();
    let owners = Owners::find(sim.world()).unwrap();
    assert_eq!(
        owners.of_node(sim.world(), NodeId(1)),
        Some(PlayerId(1)),
        "the snapshot's owner"
    );
    assert_eq!(sim.state_hash(), source.state_hash());
}

#[test]
fn the_pieces_of_a_broken_structure_keep_its_owner() {
    let mut w = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let owners = Owners::attach(&mut w).unwrap();
    let s = w.add_structure().unwrap();
    let a = w.add_node(s, Node::new(Vec3::ZERO, Fixed::ONE)).unwrap();
    let b = w
        .add_node(s, Node::new(Vec3::from_int(1, 0, 0), Fixed::ONE))
        .unwrap();
    let weak = SpringParams::new(Fixed::ONE, Fixed::ZERO).breaking_at(Fixed::from_ratio(11, 10));
    w.add_spring(a, b, weak).unwrap();
    owners.set(&mut w, s, Some(PlayerId(4))).unwrap();
    let mut pipeline = Pipeline::standard(Vec3::ZERO);
    pipeline.push(Box::new(Destruction)).unwrap();
    let mut sim = Simulation::new(w, pipeline).unwrap();
    // Player 4 pulls its two nodes apart until the spring breaks.
    for _ in 0..600 {
        if sim.world().structures().len() == 2 {
            break;
        }
        let pull = vec![
            Force::new(a, Vec3::from_int(-20, 0, 0)),
            Force::new(b, Vec3::from_int(20, 0, 0)),
        ];
        let stats = apply_frame(
            sim.world_mut(),
            &[(PlayerId(4), pull.into())],
            ignore_commands,
        );
        assert_eq!(stats.forces_applied, 2);
        sim.step();
    }
    let world = sim.world();
    assert_eq!(world.structures().len(), 2, "the spring broke");
    let (sa, sb) = (
        world.structure_of(a).unwrap(),
        world.structure_of(b).unwrap(),
    );
    assert_ne!(sa, sb);
    for piece in [sa, sb] {
        assert_eq!(owners.of(world, piece), Some(PlayerId(4)), "{piece:?}");
    }
}
