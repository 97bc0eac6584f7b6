//! Collision response: bodies rest on each other instead of passing through, contact forces
//! cancel exactly, only ever push, and the broad phase chosen changes nothing.

use springlock_sim::Tick;
use springlock_sim::broad_phase::{BruteForce, Octree};
use springlock_sim::scenarios::cube_on_plate_collision;
use springlock_sim::{
    Collisions, Fixed, Node, NodeId, Pipeline, Scalar, Simulation, SpringParams, StructureId, Vec3,
    World,
};

fn mean_velocity_y(w: &World<Fixed>, s: StructureId) -> f64 {
    let nodes = w.nodes_of(s).unwrap();
    nodes
        .iter()
        .map(|&n| w.velocity(n).unwrap().y.to_f64())
        .sum::<f64>()
        / nodes.len() as f64
}

fn heights(w: &World<Fixed>, s: StructureId) -> Vec<f64> {
    w.nodes_of(s)
        .unwrap()
        .iter()
        .map(|&n| w.position(n).unwrap().y.to_f64())
        .collect()
}

#[test]
fn a_dropped_cube_comes_to_rest_on_the_plate() {
    let (mut scene, drop) = cube_on_plate_collision::<Fixed>(Pipeline::standard).unwrap();
    let mut touched = false;
    // It lands on top of the plate's nodes, slides into the hollows between them and settles
    // there by about 8 s.
    for _ in 0..2400 {
        scene.step();
        let w = scene.sim.world();
        touched |= !w.events().contacts.is_empty();
        let lowest_cube = heights(w, drop.cube).into_iter().fold(f64::MAX, f64::min);
        let highest_plate = heights(w, drop.plate).into_iter().fold(f64::MIN, f64::max);
        assert!(
            lowest_cube > highest_plate,
            "{}: the cube passed into the plate",
            w.tick()
        );
    }
    let w = scene.sim.world();
    assert!(
        touched && !w.events().contacts.is_empty(),
        "resting means touching"
    );
    let relative = mean_velocity_y(w, drop.cube) - mean_velocity_y(w, drop.plate);
    assert!(
        relative.abs() < 0.02,
        "still moving against the plate at {relative} m/s"
    );
    assert_eq!(w.structures().len(), 2, "nothing broke");
}

#[test]
fn contact_forces_cancel_exactly_so_momentum_exchange_is_symmetric() {
    let (mut scene, _) = cube_on_plate_collision::<Fixed>(Pipeline::standard).unwrap();
    let g = Vec3::new(Fixed::ZERO, Fixed::from_ratio(-981, 100), Fixed::ZERO);
    let mut contact_steps = 0;
    for _ in 0..600 {
        scene.step();
        let w = scene.sim.world();
        let n = w.nodes();
        let weight = n
            .masses()
            .iter()
            .zip(n.mobility())
            .filter(|(_, mobility)| mobility.feels_gravity())
            .fold(Vec3::ZERO, |sum, (&m, _)| sum + g * m);
        // Springs and contacts are pairs of +f and -f: only gravity remains, to the bit.
        assert_eq!(w.total_force(), weight, "{}", w.tick());
        contact_steps += usize::from(!w.events().contacts.is_empty());
    }
    assert!(
        contact_steps > 100,
        "the test must see contacts ({contact_steps} steps)"
    );
}

#[test]
fn every_broad_phase_gives_the_same_world() {
    let run = |replace: Option<Collisions<Fixed>>| {
        let (mut scene, _) = cube_on_plate_collision::<Fixed>(Pipeline::standard).unwrap();
        if let Some(c) = replace {
            scene.sim.replace_effect("collisions", Box::new(c)).unwrap();
        }
        scene.run_to(Tick(400));
        (
            scene.sim.state_hash(),
            scene.sim.world().events().contacts.clone(),
        )
    };
    let k = || Collisions::new(Fixed::from_int(10_000), Fixed::from_int(200));
    let grid = run(None);
    assert!(!grid.1.is_empty());
    assert_eq!(
        run(Some(k().with_broad_phase(Box::new(Octree::default())))),
        grid
    );
    assert_eq!(run(Some(k().with_broad_phase(Box::new(BruteForce)))), grid);
}

/// Two nodes of one structure, overlapping, optionally joined by a spring, with the given
/// velocities; one step of collisions only.
fn one_contact(joined: bool, va: Vec3<Fixed>, vb: Vec3<Fixed>) -> (World<Fixed>, NodeId) {
    let mut world = World::new(Fixed::from_ratio(1, 100)).unwrap();
    let s = world.add_structure().unwrap();
    let radius = Fixed::from_ratio(1, 2);
    let a = world
        .add_node(
            s,
            Node {
                radius,
                vel: va,
                ..Node::new(Vec3::ZERO, Fixed::ONE)
            },
        )
        .unwrap();
    let at = Vec3::new(Fixed::from_ratio(1, 2), Fixed::ZERO, Fixed::ZERO);
    let b = world
        .add_node(
            s,
            Node {
                radius,
                vel: vb,
                ..Node::new(at, Fixed::ONE)
            },
        )
        .unwrap();
    if joined {
        world
            .add_spring(a, b, SpringParams::new(Fixed::ONE, Fixed::ZERO))
            .unwrap();
    }
    let collisions = Collisions::new(Fixed::from_int(1000), Fixed::from_int(500));
    let pipeline = Pipeline::from_effects(vec![Box::new(collisions)]).unwrap();
    let mut sim = Simulation::new(world, pipeline).unwrap();
    sim.step();
    let world = sim.world().clone();
    (world, a)
}

#[test]
fn nodes_of_one_structure_collide_unless_a_spring_joins_them() {
    let (free, a) = one_contact(false, Vec3::ZERO, Vec3::ZERO);
    assert_eq!(free.events().contacts.len(), 1);
    assert!(
        free.nodes().forces()[free.nodes().row_of(a).unwrap()].x < Fixed::ZERO,
        "a is pushed away"
    );
    let (joined, _) = one_contact(true, Vec3::ZERO, Vec3::ZERO);
    assert!(joined.events().contacts.is_empty());
    assert_eq!(joined.total_force(), Vec3::ZERO);
}

#[test]
fn contact_damping_never_pulls_separating_nodes_together() {
    // Flying apart at 10 m/s: the damper alone would pull with 500 * 10 = 5000 N against a
    // push of 1000 * 0.5 = 500 N.
    let (w, a) = one_contact(false, Vec3::from_int(-5, 0, 0), Vec3::from_int(5, 0, 0));
    assert_eq!(w.nodes().forces()[w.nodes().row_of(a).unwrap()], Vec3::ZERO);
    assert_eq!(
        w.events().contacts.len(),
        1,
        "still in contact, just not pulling"
    );
}

#[test]
fn coincident_nodes_are_parted_deterministically() {
    let mut world = World::<Fixed>::new(Fixed::from_ratio(1, 100)).unwrap();
    let s = world.add_structure().unwrap();
    let node = Node {
        radius: Fixed::ONE,
        ..Node::new(Vec3::ZERO, Fixed::ONE)
    };
    let a = world.add_node(s, node).unwrap();
    world.add_node(s, node).unwrap();
    let pipeline = Pipeline::from_effects(vec![Box::new(Collisions::new(
        Fixed::from_int(10),
        Fixed::ZERO,
    ))])
    .unwrap();
    let mut sim = Simulation::new(world, pipeline).unwrap();
    sim.step();
    let f = sim.world().nodes().forces()[sim.world().nodes().row_of(a).unwrap()];
    assert_eq!(
        f,
        Vec3::from_int(-20, 0, 0),
        "k times the overlap of 2, along -x for the lower id"
    );
}

#[test]
fn the_suggested_contact_is_four_times_the_structure() {
    let c = Collisions::stiffer_than(SpringParams::new(Fixed::from_int(250), Fixed::from_int(3)));
    assert_eq!(
        (c.stiffness, c.damping),
        (Fixed::from_int(1000), Fixed::from_int(12))
    );
}
