//! Static ground stops what falls on it, a kinematic body pushes others along its scripted
//! path, and neither is moved by any force; mobility is state like any other.

use springlock_sim::scenarios::{cube_on_plate_collision, cube_rain};
use springlock_sim::{
    Collisions, Error, Fixed, Lattice, LatticeNodes, Mobility, Node, NodeId, Pipeline, Scalar,
    Simulation, Snapshot, SnapshotError, SpringParams, Vec3, World,
};

/// The demo's time step.
const DT: (i64, i64) = (1, 60);

fn fx(v: f64) -> Fixed {
    Fixed::from_f64(v)
}

/// A box of nodes `dims`, ½ apart, radius ¼ (neighbours just touch), of `mass` kg each,
/// springs of stiffness `k` and damping `k / 100`.
fn block(dims: [u32; 3], mass: i32, k: i32) -> Lattice<Fixed> {
    let springs = SpringParams::new(Fixed::from_int(k), Fixed::from_int(k / 100));
    Lattice::new(dims, fx(0.5), Fixed::from_int(mass), springs).radius(fx(0.25))
}

/// The standard pipeline under gravity `g` with contacts of stiffness `k` and damping
/// `k / 100`.
fn with_contacts(g: f64, k: i32) -> Pipeline<Fixed> {
    let mut pipeline = Pipeline::standard(Vec3::new(Fixed::ZERO, fx(g), Fixed::ZERO));
    let contacts = Collisions::new(Fixed::from_int(k), Fixed::from_int(k / 100));
    pipeline
        .insert_before("external-forces", Box::new(contacts))
        .unwrap();
    pipeline
}

/// Highest and lowest `y` of `nodes`.
fn y_range(w: &World<Fixed>, nodes: &[NodeId]) -> (f64, f64) {
    nodes
        .iter()
        .map(|&n| w.position(n).unwrap().y.to_f64())
        .fold((f64::MIN, f64::MAX), |(hi, lo), y| (hi.max(y), lo.min(y)))
}

/// Highest and lowest `x` of `nodes`.
fn x_range(w: &World<Fixed>, nodes: &[NodeId]) -> (f64, f64) {
    nodes
        .iter()
        .map(|&n| w.position(n).unwrap().x.to_f64())
        .fold((f64::MIN, f64::MAX), |(hi, lo), x| (hi.max(x), lo.min(x)))
}

fn mean_velocity(w: &World<Fixed>, nodes: &[NodeId]) -> [f64; 3] {
    let sum = nodes.iter().fold([0.0; 3], |s, &n| {
        let v = w.velocity(n).unwrap().to_f64();
        [s[0] + v[0], s[1] + v[1], s[2] + v[2]]
    });
    sum.map(|c| c / nodes.len() as f64)
}

/// Every node's position and velocity, to compare bit for bit.
fn kinematic_state(w: &World<Fixed>, nodes: &[NodeId]) -> Vec<(Vec3<Fixed>, Vec3<Fixed>)> {
    nodes
        .iter()
        .map(|&n| (w.position(n).unwrap(), w.velocity(n).unwrap()))
        .collect()
}

/// A 120 kg crate (2×2×2 nodes of 15 kg) moving down at 14 m/s just above a 12×1×12 ground
/// of `ground` mobility and 50 kg nodes, under gravity, at the demo's time step.
fn heavy_drop(ground: Mobility) -> (Simulation<Fixed>, LatticeNodes, LatticeNodes) {
    let mut world = World::new(Fixed::from_ratio(DT.0, DT.1)).unwrap();
    let floor = world
        .add_lattice(&block([12, 1, 12], 50, 10_000).mobility(ground))
        .unwrap();
    let crate_at = Vec3::new(fx(1.75), fx(0.75), fx(1.75));
    let body = world
        .add_lattice(&block([2, 2, 2], 15, 10_000).at(crate_at))
        .unwrap();
    world
        .add_velocity(body.nodes(), Vec3::new(Fixed::ZERO, fx(-14.0), Fixed::ZERO))
        .unwrap();
    let sim = Simulation::new(world, with_contacts(-9.81, 30_000)).unwrap();
    (sim, floor, body)
}

#[test]
fn a_120_kg_body_at_14_m_s_stops_on_static_ground_and_rests() {
    let (mut sim, floor, body) = heavy_drop(Mobility::Static);
    let ground = kinematic_state(sim.world(), floor.nodes());
    for _ in 0..240 {
        sim.step();
        let w = sim.world();
        let (_, lowest) = y_range(w, body.nodes());
        assert!(
            lowest > 0.0,
            "{}: a node of the body went through",
            w.tick()
        );
        assert_eq!(
            kinematic_state(w, floor.nodes()),
            ground,
            "{}: the ground moved",
            w.tick()
        );
    }
    let w = sim.world();
    let v = mean_velocity(w, body.nodes());
    assert!(
        v.iter().all(|c| c.abs() < 0.05),
        "still moving after 4 s: {v:?}"
    );
    let (_, lowest) = y_range(w, body.nodes());
    assert!(lowest > 0.25, "resting in the ground, at {lowest}");
    // At rest the ground carries the crate's weight: the contacts push it down by 120 g.
    let on_ground: f64 = floor
        .nodes()
        .iter()
        .map(|&n| w.nodes().forces()[w.nodes().row_of(n).unwrap()].y.to_f64())
        .sum();
    assert!(
        (on_ground + 120.0 * 9.81).abs() < 0.05 * 120.0 * 9.81,
        "the ground carries {on_ground} N"
    );
}

#[test]
fn the_same_body_keeps_falling_through_an_anchored_plate_of_50_kg_nodes() {
    // What scenes had before there was static ground: a heavy plate held up by nothing but
    // its exemption from gravity. The crate punches through it.
    let (mut sim, _, body) = heavy_drop(Mobility::Anchored);
    sim.run(240);
    let w = sim.world();
    let (_, lowest) = y_range(w, body.nodes());
    let v = mean_velocity(w, body.nodes())[1];
    assert!(
        lowest < -1.0 && v < -1.0,
        "the body is down to {lowest}, a metre below the ground's top, falling at {v} m/s"
    );
}

/// A kinematic 1×4×4 paddle at x = 0 moving at 2 m/s along +x, and a soft 3×3×3 body at rest
/// just ahead of it, in zero gravity.
fn paddle_scene() -> (Simulation<Fixed>, LatticeNodes, LatticeNodes) {
    let mut world = World::new(Fixed::from_ratio(DT.0, DT.1)).unwrap();
    let paddle = world
        .add_lattice(&block([1, 4, 4], 5, 1000).mobility(Mobility::Kinematic))
        .unwrap();
    for &n in paddle.nodes() {
        world
            .set_velocity(n, Vec3::new(Fixed::from_int(2), Fixed::ZERO, Fixed::ZERO))
            .unwrap();
    }
    let soft_at = Vec3::new(fx(0.75), fx(0.25), fx(0.25));
    let soft = world
        .add_lattice(&block([3, 3, 3], 1, 500).at(soft_at))
        .unwrap();
    let sim = Simulation::new(world, with_contacts(0.0, 4000)).unwrap();
    (sim, paddle, soft)
}

#[test]
fn a_kinematic_paddle_pushes_a_soft_body_along_and_keeps_its_path() {
    let (mut sim, paddle, soft) = paddle_scene();
    let start = kinematic_state(sim.world(), paddle.nodes());
    let soft_start = sim.world().center_of_mass(soft.nodes()).unwrap().x.to_f64();
    let ticks = 120;
    let mut touched = 0;
    for _ in 0..ticks {
        sim.step();
        let w = sim.world();
        touched += usize::from(!w.events().contacts.is_empty());
        let front = x_range(w, paddle.nodes()).0;
        let back = x_range(w, soft.nodes()).1;
        assert!(
            back > front,
            "{}: the body went through the paddle",
            w.tick()
        );
    }
    let w = sim.world();
    // Every tick moved each paddle node by exactly v dt: contacts did not slow it down.
    let step = Fixed::from_int(2) * w.dt();
    let travelled = Vec3::new(step * Fixed::from_int(ticks), Fixed::ZERO, Fixed::ZERO);
    let expected: Vec<_> = start.iter().map(|&(x, v)| (x + travelled, v)).collect();
    assert_eq!(kinematic_state(w, paddle.nodes()), expected);
    assert!(touched > 0, "the paddle never touched the body");
    let soft_end = w.center_of_mass(soft.nodes()).unwrap().x.to_f64();
    assert!(
        soft_end - soft_start > 3.0,
        "the body moved {} m in 2 s ahead of a paddle moving 4 m",
        soft_end - soft_start
    );
    assert!(
        mean_velocity(w, soft.nodes())[0] > 2.0,
        "the body goes ahead of the paddle, faster than it"
    );
}

#[test]
fn static_plates_stay_bit_identical_under_falling_bodies() {
    let (mut drop, scene) = cube_on_plate_collision::<Fixed>(Pipeline::standard).unwrap();
    let plate = drop.sim.world().nodes_of(scene.plate).unwrap();
    let at_start = kinematic_state(drop.sim.world(), &plate);
    let mut rain = cube_rain::<Fixed>(Pipeline::standard, 9).unwrap();
    let floor = rain
        .sim
        .world()
        .nodes_of(rain.sim.world().structures().ids()[0])
        .unwrap();
    let floor_at_start = kinematic_state(rain.sim.world(), &floor);
    let (mut contacts, mut landed) = (0, 0);
    for _ in 0..720 {
        drop.step();
        rain.step();
        contacts += rain.sim.world().events().contacts.len();
        landed += drop.sim.world().events().contacts.len();
    }
    assert!(contacts > 1000, "the rain must land ({contacts} contacts)");
    assert!(landed > 100, "the cube must land ({landed} contacts)");
    assert_eq!(kinematic_state(drop.sim.world(), &plate), at_start);
    assert_eq!(kinematic_state(rain.sim.world(), &floor), floor_at_start);
}

#[test]
fn mobility_is_state_hashed_snapshotted_and_changeable() {
    let (mut sim, paddle, soft) = paddle_scene();
    sim.run(30);
    let snapshot = sim.snapshot();
    let mut copy = World::new(Fixed::from_ratio(DT.0, DT.1)).unwrap();
    copy.restore(&snapshot).unwrap();
    assert_eq!(copy.nodes().mobility(), sim.world().nodes().mobility());
    assert_eq!(copy.state_hash(), sim.state_hash());

    // The same world with one node anchored instead of dynamic hashes differently.
    let before = sim.state_hash();
    sim.world_mut()
        .set_mobility(&soft.nodes()[..1], Mobility::Anchored)
        .unwrap();
    assert_ne!(sim.state_hash(), before);

    // Stopping the paddle makes it static and still; freeing it again gives it its mass.
    sim.world_mut()
        .set_mobility(paddle.nodes(), Mobility::Static)
        .unwrap();
    let w = sim.world();
    assert!(
        paddle
            .nodes()
            .iter()
            .all(|&n| w.velocity(n).unwrap() == Vec3::ZERO)
    );
    sim.world_mut()
        .set_mobility(paddle.nodes(), Mobility::Dynamic)
        .unwrap();
    let n = paddle.nodes()[0];
    let row = sim.world().nodes().row_of(n).unwrap();
    assert_eq!(
        sim.world().nodes().inverse_masses()[row],
        Fixed::from_ratio(1, 5)
    );
}

#[test]
fn a_static_node_cannot_be_set_in_motion() {
    let mut world = World::new(Fixed::from_ratio(DT.0, DT.1)).unwrap();
    let s = world.add_structure().unwrap();
    let ground = Node {
        mobility: Mobility::Static,
        ..Node::new(Vec3::ZERO, Fixed::ONE)
    };
    let n = world.add_node(s, ground).unwrap();
    let v = Vec3::from_int(1, 0, 0);
    assert_eq!(world.set_velocity(n, v), Err(Error::StaticNode(n)));
    // Keeping it still is no motion.
    assert_eq!(world.set_velocity(n, Vec3::ZERO), Ok(()));
    assert_eq!(world.add_velocity(&[n], Vec3::ZERO), Ok(()));
    assert_eq!(world.add_velocity(&[n], v), Err(Error::StaticNode(n)));
    assert_eq!(
        world.add_spin(&[n], Vec3::from_int(0, 1, 0), v),
        Err(Error::StaticNode(n))
    );
    assert_eq!(world.velocity(n).unwrap(), Vec3::ZERO);
    let moving = Node { vel: v, ..ground };
    assert!(matches!(
        world.add_node(s, moving),
        Err(Error::InvalidParameter {
            name: "velocity of a static node",
            ..
        })
    ));
    assert_eq!(world.nodes().len(), 1, "nothing was added");
    assert_eq!(
        world.set_mobility(&[n, NodeId(99)], Mobility::Dynamic),
        Err(Error::NodeGone(NodeId(99)))
    );
    assert_eq!(
        world.nodes().mobility(),
        [Mobility::Static],
        "nothing changed"
    );
}

#[test]
fn static_and_kinematic_nodes_survive_the_encoding_and_step_on_alike() {
    let (mut sim, _, _) = paddle_scene();
    let ground = sim.world_mut().add_structure().unwrap();
    let still = Node {
        mobility: Mobility::Static,
        ..Node::new(Vec3::from_int(3, 0, 0), Fixed::ONE)
    };
    sim.world_mut().add_node(ground, still).unwrap();
    sim.run(20);
    let bytes = sim.snapshot().to_bytes();
    let mut copy = paddle_scene().0;
    copy.restore(&Snapshot::from_bytes(&bytes).unwrap())
        .unwrap();
    assert_eq!(
        copy.world().nodes().mobility(),
        sim.world().nodes().mobility()
    );
    assert_eq!(
        copy.world().nodes().inverse_masses(),
        sim.world().nodes().inverse_masses()
    );
    for tick in 0..100 {
        sim.step();
        copy.step();
        assert_eq!(
            copy.state_hash(),
            sim.state_hash(),
            "tick {tick} after the restore"
        );
    }
}

#[test]
fn a_mobility_byte_naming_nothing_is_refused_by_the_decoder() {
    let world = |mobility| {
        let mut w = World::new(Fixed::from_ratio(DT.0, DT.1)).unwrap();
        let s = w.add_structure().unwrap();
        let node = Node {
            mobility,
            ..Node::new(Vec3::ZERO, Fixed::ONE)
        };
        w.add_node(s, node).unwrap();
        w.snapshot().to_bytes()
    };
    // The encodings of one node dynamic and kinematic differ in its mobility byte alone.
    let (dynamic, kinematic) = (world(Mobility::Dynamic), world(Mobility::Kinematic));
    let at: Vec<usize> = (0..dynamic.len())
        .filter(|&i| dynamic[i] != kinematic[i])
        .collect();
    assert_eq!(at.len(), 1);
    assert_eq!((dynamic[at[0]], kinematic[at[0]]), (0, 3));
    for byte in [4, 255] {
        let mut forged = dynamic.clone();
        forged[at[0]] = byte;
        let err = Snapshot::<Fixed>::from_bytes(&forged).unwrap_err();
        assert!(
            matches!(err, Error::Snapshot(SnapshotError::Undecodable { .. })),
            "{err}"
        );
    }
}

#[test]
fn a_static_node_restored_with_a_velocity_stays_put() {
    // As a game could leave it by writing velocities directly, or a forged snapshot hold it.
    let (mut sim, floor, _) = heavy_drop(Mobility::Static);
    let n = floor.nodes()[5];
    let row = sim.world().nodes().row_of(n).unwrap();
    sim.world_mut().nodes_mut().velocities_mut()[row] = Vec3::from_int(0, 5, 0);
    let snapshot = sim.snapshot();
    let at = sim.world().position(n).unwrap();
    sim.restore(&snapshot).unwrap();
    sim.run(60);
    assert_eq!(sim.world().position(n).unwrap(), at);
}
