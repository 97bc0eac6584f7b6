//! Integrity: bodies that fall apart split into their connected pieces, with ids that depend
//! on node ids alone, and springs stretched too far break.

mod common;

use springlock_sim::Tick;
use springlock_sim::scenarios::satellite;
use springlock_sim::{
    Bracing, Destruction, Fixed, Lattice, LatticeNodes, Mobility, NodeId, Pipeline, Scalar,
    Simulation, SpringParams, StructureId, SymplecticEuler, Vec3, World,
};

fn springs() -> SpringParams<Fixed> {
    SpringParams::new(Fixed::from_int(100), Fixed::ONE)
}

/// A 4×3×3 lattice and the ids of the springs crossing the plane between x = 1 and x = 2.
fn lattice_and_cut(w: &mut World<Fixed>) -> (LatticeNodes, Vec<springlock_sim::SpringId>) {
    let l = w
        .add_lattice(
            &Lattice::new([4, 3, 3], Fixed::ONE, Fixed::ONE, springs()).braced(Bracing::Both),
        )
        .unwrap();
    let x = |row: u32| w.nodes().positions()[row as usize].x;
    let cut = w
        .springs()
        .ends()
        .iter()
        .zip(w.springs().ids())
        .filter(|(e, _)| {
            x(e[0]).min(x(e[1])) < Fixed::from_int(2) && x(e[0]).max(x(e[1])) >= Fixed::from_int(2)
        })
        .map(|(_, &id)| id)
        .collect();
    (l, cut)
}

/// Each structure's nodes, sorted, keyed by structure id.
fn pieces(w: &World<Fixed>) -> Vec<(StructureId, Vec<NodeId>)> {
    let mut out: Vec<_> = w
        .structures()
        .ids()
        .iter()
        .map(|&s| (s, w.nodes_of(s).unwrap()))
        .collect();
    out.sort();
    out
}

#[test]
fn cutting_one_plane_of_springs_splits_a_lattice_in_two() {
    let mut w = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let (l, cut) = lattice_and_cut(&mut w);
    w.remove_springs(&cut[1..]).unwrap();
    assert_eq!(w.structures().len(), 1, "one spring still holds it");
    w.remove_springs(&cut[..1]).unwrap();
    let got = pieces(&w);
    assert_eq!(got.len(), 2);
    let side = |near: bool| -> Vec<NodeId> {
        let mut v: Vec<NodeId> = (0..3)
            .flat_map(|z| (0..3).flat_map(move |y| (0..4).map(move |x| (x, y, z))))
            .filter(|&(x, _, _)| (x < 2) == near)
            .map(|(x, y, z)| l.at(x, y, z).unwrap())
            .collect();
        v.sort();
        v
    };
    assert_eq!(
        got[0],
        (l.structure, side(true)),
        "the piece with node 0 keeps the id"
    );
    assert_eq!(got[1].1, side(false));
    let split = &w.events().splits;
    assert_eq!(split.len(), 1);
    assert_eq!(split[0].pieces, [got[0].0, got[1].0]);
}

#[test]
fn removing_the_middle_of_a_chain_splits_it_in_two() {
    let mut w = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let chain = w
        .add_lattice(&Lattice::new([5, 1, 1], Fixed::ONE, Fixed::ONE, springs()))
        .unwrap();
    let n = chain.nodes().to_vec();
    w.remove_nodes(&[n[2]]).unwrap();
    let got = pieces(&w);
    assert_eq!(got.len(), 2);
    assert_eq!(got[0], (chain.structure, vec![n[0], n[1]]));
    assert_eq!(got[1].1, [n[3], n[4]]);
}

#[test]
fn piece_ids_do_not_depend_on_storage_order() {
    let reference = {
        let mut w = World::new(Fixed::from_ratio(1, 60)).unwrap();
        let (_, cut) = lattice_and_cut(&mut w);
        w.add_lattice(
            &Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs()).at(Vec3::from_int(9, 0, 0)),
        )
        .unwrap();
        w.remove_springs(&cut).unwrap();
        (pieces(&w), w.state_hash())
    };
    for mask in 0..30 {
        let mut w = World::new(Fixed::from_ratio(1, 60)).unwrap();
        let (_, cut) = lattice_and_cut(&mut w);
        w.add_lattice(
            &Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs()).at(Vec3::from_int(9, 0, 0)),
        )
        .unwrap();
        common::shuffle_storage(&mut w, mask);
        let mut cut = cut.clone();
        cut.reverse();
        w.remove_springs(&cut).unwrap();
        assert_eq!((pieces(&w), w.state_hash()), reference, "mask {mask}");
    }
}

#[test]
fn pieces_inherit_structure_columns_and_mobility() {
    let mut w = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let key = w.attach_structure_column("team", 0u8).unwrap();
    let (l, cut) = lattice_and_cut(&mut w);
    w.set_mobility(l.nodes(), Mobility::Kinematic).unwrap();
    let (values, structures, _) = w.structure_column_mut(key).unwrap();
    values[structures.row_of(l.structure).unwrap()] = 7;
    w.remove_springs(&cut).unwrap();
    for (s, nodes) in pieces(&w) {
        assert_eq!(*w.structure_value(key, s).unwrap(), 7);
        assert!(
            nodes
                .iter()
                .all(|&n| w.nodes().mobility()[w.nodes().row_of(n).unwrap()] == Mobility::Kinematic)
        );
    }
}

#[test]
fn an_overstretched_spring_breaks_and_the_body_splits_in_the_same_step() {
    let mut w = World::new(Fixed::from_ratio(1, 100)).unwrap();
    let weak = springs().breaking_at(Fixed::from_ratio(3, 2));
    let chain = w
        .add_lattice(&Lattice::new([3, 1, 1], Fixed::ONE, Fixed::ONE, weak))
        .unwrap();
    let n = chain.nodes().to_vec();
    // Pull the end away fast: the last spring passes 1.5 times its length within a step.
    w.set_position(n[2], Vec3::from_f64(2.6, 0.0, 0.0)).unwrap();
    let pipeline =
        Pipeline::from_effects(vec![Box::new(SymplecticEuler), Box::new(Destruction)]).unwrap();
    let mut sim = Simulation::new(w, pipeline).unwrap();
    sim.step();
    let w = sim.world();
    assert_eq!(w.events().breaks.len(), 1);
    assert_eq!(w.events().breaks[0].nodes, [n[1], n[2]]);
    assert_eq!(w.springs().len(), 1);
    assert_eq!(w.events().splits.len(), 1);
    assert_ne!(w.structure_of(n[2]).unwrap(), w.structure_of(n[0]).unwrap());
    sim.step();
    assert!(
        sim.world().events().breaks.is_empty(),
        "events last one step"
    );
}

#[test]
fn the_satellite_is_cut_into_large_parts_and_fragments() {
    let mut scene = satellite::<Fixed>(Pipeline::standard).unwrap();
    scene.run_to(Tick(240));
    let w = scene.sim.world();
    let mut sizes: Vec<usize> = w
        .structures()
        .ids()
        .iter()
        .map(|&s| w.nodes_of(s).unwrap().len())
        .collect();
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    // The blade (48 nodes) stays whole; the 104-node satellite ends in two or more large parts
    // and small fragments.
    assert_eq!(sizes[0], 48, "{sizes:?}");
    let large = sizes[1..].iter().filter(|&&s| s >= 10).count();
    let fragments = sizes.iter().filter(|&&s| s <= 3).count();
    assert!(large >= 2 && fragments >= 1, "{sizes:?}");
    assert_eq!(sizes.iter().sum::<usize>(), 48 + 104, "no node lost");
}
