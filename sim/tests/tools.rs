//! The modelling tools: lattices, transforms, joins, fixing a shape, and stable handles.

use springlock_sim::{Bracing, Fixed, Lattice, Node, Scalar, SpringParams, Vec3, World};

fn fx(n: i32) -> Fixed {
    Fixed::from_int(n)
}

fn world() -> World<Fixed> {
    World::new(Fixed::from_ratio(1, 60)).unwrap()
}

fn lattice(dims: [u32; 3], bracing: Bracing) -> Lattice<Fixed> {
    Lattice::new(dims, fx(1), fx(1), SpringParams::new(fx(100), fx(1))).braced(bracing)
}

/// Springs of an a×b×c lattice, counted by kind: edges, face diagonals (2 per square) and body
/// diagonals (4 per cube).
fn expected_springs([a, b, c]: [usize; 3], bracing: Bracing) -> usize {
    let edges = (a - 1) * b * c + a * (b - 1) * c + a * b * (c - 1);
    let squares = (a - 1) * (b - 1) * c + (a - 1) * b * (c - 1) + a * (b - 1) * (c - 1);
    let cubes = (a - 1) * (b - 1) * (c - 1);
    edges
        + match bracing {
            Bracing::None => 0,
            Bracing::FaceDiagonals => 2 * squares,
            Bracing::BodyDiagonals => 4 * cubes,
            Bracing::Both => 2 * squares + 4 * cubes,
        }
}

#[test]
fn lattices_have_the_thesis_springs() {
    for dims in [[1, 1, 1], [2, 1, 1], [3, 3, 3], [3, 3, 2], [4, 2, 5]] {
        for bracing in [
            Bracing::None,
            Bracing::FaceDiagonals,
            Bracing::BodyDiagonals,
            Bracing::Both,
        ] {
            let mut w = world();
            let l = w.add_lattice(&lattice(dims, bracing)).unwrap();
            let d = dims.map(|d| d as usize);
            assert_eq!(l.nodes().len(), d[0] * d[1] * d[2]);
            assert_eq!(
                w.springs().len(),
                expected_springs(d, bracing),
                "{dims:?} {bracing:?}"
            );
            assert_eq!(w.deformation(), Fixed::ZERO, "built at rest");
        }
    }
}

#[test]
fn an_inner_node_of_a_fully_braced_lattice_has_26_springs() {
    let mut w = world();
    let l = w.add_lattice(&lattice([3, 3, 3], Bracing::Both)).unwrap();
    let centre = w.nodes().row_of(l.at(1, 1, 1).unwrap()).unwrap() as u32;
    let touching = w
        .springs()
        .ends()
        .iter()
        .filter(|e| e.contains(&centre))
        .count();
    assert_eq!(touching, 26);
}

#[test]
fn lattice_coordinates_address_nodes() {
    let mut w = world();
    let l = w
        .add_lattice(&lattice([3, 4, 5], Bracing::None).at(Vec3::from_int(10, 0, 0)))
        .unwrap();
    assert_eq!(
        w.position(l.at(2, 3, 4).unwrap()).unwrap(),
        Vec3::from_int(12, 3, 4)
    );
    assert_eq!(l.at(3, 0, 0), None);
}

#[test]
fn rotation_keeps_distances_and_quarter_turns_are_exact_enough() {
    let mut w = world();
    let l = w.add_lattice(&lattice([3, 3, 3], Bracing::Both)).unwrap();
    let pivot = Vec3::from_int(1, 1, 1);
    let axis = Vec3::from_int(1, 2, 3);
    w.rotate(l.nodes(), pivot, axis, Fixed::from_ratio(7, 10))
        .unwrap();
    assert!(
        w.mean_abs_strain().to_f64() < 1e-8,
        "rigid: {}",
        w.mean_abs_strain()
    );
    assert_eq!(
        w.position(l.at(1, 1, 1).unwrap()).unwrap(),
        pivot,
        "the pivot stays"
    );

    let mut w = world();
    let l = w.add_lattice(&lattice([2, 1, 1], Bracing::None)).unwrap();
    let half_pi = Fixed::from_f64(std::f64::consts::FRAC_PI_2);
    w.rotate(l.nodes(), Vec3::ZERO, Vec3::from_int(0, 0, 1), half_pi)
        .unwrap();
    let p = w.position(l.at(1, 0, 0).unwrap()).unwrap().to_f64();
    assert!(p[0].abs() < 1e-8 && (p[1] - 1.0).abs() < 1e-8, "{p:?}");
}

#[test]
fn rotation_turns_velocities_with_positions() {
    let mut w = world();
    let s = w.add_structure().unwrap();
    let mut node = Node::new(Vec3::from_int(1, 0, 0), fx(1));
    node.vel = Vec3::from_int(0, 1, 0);
    let n = w.add_node(s, node).unwrap();
    w.rotate(
        &[n],
        Vec3::ZERO,
        Vec3::from_int(0, 0, 1),
        Fixed::from_f64(std::f64::consts::PI),
    )
    .unwrap();
    let v = w.velocity(n).unwrap().to_f64();
    assert!((v[1] + 1.0).abs() < 1e-8, "{v:?}");
}

#[test]
fn spin_gives_each_node_omega_cross_r() {
    let mut w = world();
    let l = w.add_lattice(&lattice([3, 1, 1], Bracing::None)).unwrap();
    w.add_spin(l.nodes(), Vec3::from_int(1, 0, 0), Vec3::from_int(0, 0, 2))
        .unwrap();
    assert_eq!(
        w.velocity(l.at(2, 0, 0).unwrap()).unwrap(),
        Vec3::from_int(0, 2, 0)
    );
    assert_eq!(
        w.velocity(l.at(0, 0, 0).unwrap()).unwrap(),
        Vec3::from_int(0, -2, 0)
    );
    assert_eq!(w.momentum(), Vec3::ZERO);
}

#[test]
fn join_links_close_pairs_and_merges() {
    let mut w = world();
    let a = w.add_lattice(&lattice([2, 2, 2], Bracing::None)).unwrap();
    let b = w
        .add_lattice(&lattice([2, 2, 2], Bracing::None).at(Vec3::from_int(2, 0, 0)))
        .unwrap();
    let before = w.springs().len();
    let new = w
        .join(
            a.structure,
            b.structure,
            fx(1),
            SpringParams::new(fx(50), fx(0)),
        )
        .unwrap();
    assert_eq!(new.len(), 4, "the four facing pairs, 1 apart");
    assert_eq!(w.springs().len(), before + 4);
    assert_eq!(w.structures().ids(), [a.structure]);
    assert!(
        b.nodes()
            .iter()
            .all(|&n| w.structure_of(n).unwrap() == a.structure)
    );
    assert_eq!(w.nodes_of(a.structure).unwrap().len(), 16);
}

#[test]
fn fixing_a_shape_makes_it_the_rest_shape() {
    let mut w = world();
    let l = w
        .add_lattice(&lattice([3, 3, 3], Bracing::FaceDiagonals))
        .unwrap();
    w.translate(&[l.at(2, 2, 2).unwrap()], Vec3::from_f64(0.3, -0.2, 0.1))
        .unwrap();
    assert!(w.mean_abs_strain() > Fixed::ZERO);
    w.fix_shape(l.structure).unwrap();
    assert_eq!(w.mean_abs_strain(), Fixed::ZERO);
}

#[test]
fn handles_survive_removal_and_are_never_reused() {
    let mut w = world();
    let l = w.add_lattice(&lattice([3, 1, 1], Bracing::None)).unwrap();
    let [a, b, c] = [0, 1, 2].map(|x| l.at(x, 0, 0).unwrap());
    let pc = w.position(c).unwrap();
    w.remove_nodes(&[a]).unwrap();
    assert!(!w.contains_node(a));
    assert_eq!(
        w.position(c).unwrap(),
        pc,
        "c moved row but its handle still finds it"
    );
    assert_eq!(w.springs().len(), 1, "a's spring went with it");
    let s = w.structure_of(b).unwrap();
    let newcomer = w.add_node(s, Node::new(Vec3::ZERO, fx(1))).unwrap();
    assert!(newcomer > c && newcomer != a, "ids are never reused");
    assert!(!w.contains_node(a));
}

#[test]
fn a_structure_with_no_nodes_left_is_removed() {
    let mut w = world();
    let l = w.add_lattice(&lattice([2, 1, 1], Bracing::None)).unwrap();
    w.remove_nodes(l.nodes()).unwrap();
    assert!(w.structures().is_empty());
    assert!(w.nodes_of(l.structure).is_err());
}

#[test]
fn external_forces_last_one_step() {
    let mut w = World::new(Fixed::from_ratio(1, 64)).unwrap();
    let l = w.add_lattice(&lattice([1, 1, 1], Bracing::None)).unwrap();
    let n = l.nodes()[0];
    w.apply_force(n, Vec3::from_int(64, 0, 0)).unwrap();
    w.apply_force(n, Vec3::from_int(64, 0, 0)).unwrap();
    let mut sim = springlock_sim::Simulation::standard(w, Vec3::ZERO).unwrap();
    sim.step();
    let v = sim.world().velocity(n).unwrap();
    assert_eq!(
        v,
        Vec3::from_int(2, 0, 0),
        "both pushes, 128 N for 1/64 s on 1 kg"
    );
    assert!(sim.world().pending_forces().is_empty());
    sim.step();
    assert_eq!(sim.world().velocity(n).unwrap(), v, "gone after one step");
}
