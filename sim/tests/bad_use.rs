//! Invalid parameters and stale handles give clear errors, never panics, and change nothing.

use springlock_sim::{
    Error, Fixed, Lattice, Node, NodeId, Rotation, Scalar, SnapshotError, SpringId, SpringParams,
    StructureId, Vec3, World,
};

fn fx(n: i32) -> Fixed {
    Fixed::from_int(n)
}

fn world() -> World<Fixed> {
    World::new(Fixed::from_ratio(1, 60)).unwrap()
}

fn springs() -> SpringParams<Fixed> {
    SpringParams::new(fx(100), fx(1))
}

fn invalid(result: Result<impl std::fmt::Debug, Error>, name: &str) {
    match result {
        Err(Error::InvalidParameter { name: n, .. }) if n == name => {}
        other => panic!("expected an invalid {name}, got {other:?}"),
    }
}

#[test]
fn a_world_needs_a_positive_time_step() {
    invalid(World::new(Fixed::ZERO), "time step");
    invalid(World::new(fx(-1)), "time step");
    invalid(World::<f64>::new(f64::NAN), "time step");
}

#[test]
fn nodes_need_positive_mass_and_non_negative_radius() {
    let mut w = world();
    let s = w.add_structure().unwrap();
    invalid(w.add_node(s, Node::new(Vec3::ZERO, Fixed::ZERO)), "mass");
    invalid(w.add_node(s, Node::new(Vec3::ZERO, fx(-2))), "mass");
    invalid(
        w.add_node(
            s,
            Node {
                radius: fx(-1),
                ..Node::new(Vec3::ZERO, fx(1))
            },
        ),
        "radius",
    );
    assert!(matches!(
        w.add_node(StructureId(99), Node::new(Vec3::ZERO, fx(1))),
        Err(Error::StructureGone(StructureId(99)))
    ));
    assert!(w.nodes().is_empty());
}

#[test]
fn springs_need_a_length_two_nodes_and_sane_parameters() {
    let mut w = world();
    let s = w.add_structure().unwrap();
    let a = w.add_node(s, Node::new(Vec3::ZERO, fx(1))).unwrap();
    let b = w.add_node(s, Node::new(Vec3::ZERO, fx(1))).unwrap();
    let c = w
        .add_node(s, Node::new(Vec3::from_int(1, 0, 0), fx(1)))
        .unwrap();
    invalid(w.add_spring(a, b, springs()), "rest length");
    invalid(
        w.add_spring_with_rest(a, c, fx(-1), springs()),
        "rest length",
    );
    assert_eq!(w.add_spring(a, a, springs()), Err(Error::SelfSpring(a)));
    invalid(
        w.add_spring(a, c, SpringParams::new(fx(-1), fx(0))),
        "stiffness",
    );
    invalid(
        w.add_spring(a, c, SpringParams::new(fx(1), fx(-1))),
        "damping",
    );
    invalid(
        w.add_spring(a, c, springs().breaking_at(fx(1))),
        "break ratio",
    );
    assert_eq!(
        w.add_spring(a, NodeId(42), springs()),
        Err(Error::NodeGone(NodeId(42)))
    );
    let other = w.add_structure().unwrap();
    let d = w
        .add_node(other, Node::new(Vec3::from_int(0, 1, 0), fx(1)))
        .unwrap();
    assert_eq!(
        w.add_spring(a, d, springs()),
        Err(Error::CrossStructureSpring { a, b: d })
    );
    assert!(w.springs().is_empty());
}

#[test]
fn lattices_are_checked_before_anything_is_built() {
    let mut w = world();
    invalid(
        w.add_lattice(&Lattice::new([0, 3, 3], fx(1), fx(1), springs())),
        "lattice size",
    );
    invalid(
        w.add_lattice(&Lattice::new([5000, 5000, 5000], fx(1), fx(1), springs())),
        "lattice size",
    );
    invalid(
        w.add_lattice(&Lattice::new([2, 2, 2], fx(0), fx(1), springs())),
        "spacing",
    );
    invalid(
        w.add_lattice(&Lattice::new([2, 2, 2], fx(1), fx(0), springs())),
        "mass",
    );
    invalid(
        w.add_lattice(&Lattice::new(
            [2, 2, 2],
            fx(1),
            fx(1),
            SpringParams::new(fx(-5), fx(0)),
        )),
        "stiffness",
    );
    assert!(w.structures().is_empty() && w.nodes().is_empty());
}

#[test]
fn gone_handles_answer_gone_everywhere() {
    let mut w = world();
    let l = w
        .add_lattice(&Lattice::new([2, 2, 1], fx(1), fx(1), springs()))
        .unwrap();
    let n = l.at(0, 0, 0).unwrap();
    w.remove_nodes(&[n]).unwrap();
    let gone = Err(Error::NodeGone(n));
    assert_eq!(w.position(n), gone.clone().map(|_: ()| Vec3::ZERO));
    assert_eq!(w.apply_force(n, Vec3::ZERO), gone.clone());
    assert_eq!(w.set_velocity(n, Vec3::ZERO), gone.clone());
    assert_eq!(w.translate(&[n], Vec3::ZERO), gone.clone());
    assert_eq!(w.remove_nodes(&[n]), gone.clone());
    assert_eq!(
        w.remove_springs(&[SpringId(999)]),
        Err(Error::SpringGone(SpringId(999)))
    );
    assert_eq!(
        w.nodes_of(StructureId(7)),
        Err(Error::StructureGone(StructureId(7)))
    );
}

#[test]
fn a_failed_edit_changes_nothing() {
    let mut w = world();
    let l = w
        .add_lattice(&Lattice::new([2, 2, 2], fx(1), fx(1), springs()))
        .unwrap();
    let hash = w.state_hash();
    assert!(
        w.remove_nodes(&[l.at(0, 0, 0).unwrap(), NodeId(1234)])
            .is_err()
    );
    assert!(
        w.translate(
            &[l.at(1, 0, 0).unwrap(), NodeId(1234)],
            Vec3::from_int(1, 0, 0)
        )
        .is_err()
    );
    assert!(w.rotate(l.nodes(), Vec3::ZERO, Vec3::ZERO, fx(1)).is_err());
    assert_eq!(w.state_hash(), hash);
}

#[test]
fn reordering_needs_an_exact_permutation() {
    let mut w = world();
    let l = w
        .add_lattice(&Lattice::new([2, 1, 1], fx(1), fx(1), springs()))
        .unwrap();
    let [a, b] = [l.nodes()[0], l.nodes()[1]];
    for order in [vec![a], vec![a, a], vec![a, NodeId(77)], vec![a, b, b]] {
        assert!(
            matches!(w.reorder_nodes(&order), Err(Error::NotAPermutation { .. })),
            "{order:?}"
        );
    }
    w.reorder_nodes(&[b, a]).unwrap();
    assert_eq!(w.nodes().ids(), [b, a]);
}

#[test]
fn joins_need_two_structures_and_a_close_pair() {
    let mut w = world();
    let a = w
        .add_lattice(&Lattice::new([2, 2, 2], fx(1), fx(1), springs()))
        .unwrap();
    let b = w
        .add_lattice(&Lattice::new([2, 2, 2], fx(1), fx(1), springs()).at(Vec3::from_int(10, 0, 0)))
        .unwrap();
    assert_eq!(
        w.join(a.structure, a.structure, fx(1), springs()),
        Err(Error::SelfJoin(a.structure))
    );
    assert_eq!(
        w.join(a.structure, b.structure, fx(1), springs()),
        Err(Error::NothingToJoin {
            into: a.structure,
            from: b.structure,
            max_distance: "1".into(),
        })
    );
    invalid(
        w.join(a.structure, b.structure, fx(0), springs()),
        "join distance",
    );
    assert_eq!(w.structures().len(), 2, "nothing merged");
}

#[test]
fn a_zero_axis_is_no_rotation() {
    invalid(
        Rotation::axis_angle(Vec3::<Fixed>::ZERO, fx(1)),
        "rotation axis",
    );
}

#[test]
fn errors_read_well() {
    let e = Error::NodeGone(NodeId(5));
    assert_eq!(
        e.to_string(),
        "node n5 does not exist (removed, or never created)"
    );
    let mut w = world();
    let s = w.add_structure().unwrap();
    let e = w.add_node(s, Node::new(Vec3::ZERO, fx(-3))).unwrap_err();
    assert_eq!(e.to_string(), "invalid mass: -3 (must be greater than 0)");
    let e = Error::Snapshot(SnapshotError::InvalidNode {
        id: NodeId(3),
        cause: Box::new(e),
    });
    assert_eq!(
        e.to_string(),
        "snapshot: node n3: invalid mass: -3 (must be greater than 0)"
    );
    assert_eq!(Fixed::NAME, "fixed");
}
