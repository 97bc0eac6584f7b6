//! A user's own effect, written outside the crate, with its own per-node and per-structure
//! data: the thesis's promise that modules bring their storage.

mod common;

use serde::{Deserialize, Serialize};
use springlock_sim::{
    Column, Effect, Error, Fixed, Lattice, NodeId, Pipeline, Scalar, Simulation, SnapshotError,
    SpringParams, Stage, Vec3, World,
};

/// Heat each node has absorbed: the sum of |force| it felt, one value per node.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Heat(Fixed);

/// Per structure: how many steps it has been heated for, and a label the user chose.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Furnace {
    steps: u32,
    label: String,
}

/// Heats nodes by the forces on them; must run after the force effects.
#[derive(Default)]
struct Heating {
    heat: Option<Column<Heat>>,
    furnace: Option<Column<Furnace>>,
}

impl Effect<Fixed> for Heating {
    fn name(&self) -> &str {
        "heating"
    }
    fn stage(&self) -> Stage {
        Stage::Integrate
    }
    fn attach(&mut self, world: &mut World<Fixed>) -> Result<(), Error> {
        self.heat = Some(match world.find_node_column("heat") {
            Some(c) => c,
            None => world.attach_node_column("heat", Heat::default())?,
        });
        self.furnace = Some(match world.find_structure_column("furnace") {
            Some(c) => c,
            None => world.attach_structure_column("furnace", Furnace::default())?,
        });
        Ok(())
    }
    fn apply(&mut self, world: &mut World<Fixed>) {
        let (heat, nodes) = world.node_column_mut(self.heat.unwrap()).unwrap();
        for (h, f) in heat.iter_mut().zip(nodes.forces()) {
            h.0 += f.length();
        }
        let (furnaces, _, _) = world.structure_column_mut(self.furnace.unwrap()).unwrap();
        for f in furnaces {
            f.steps += 1;
        }
    }
}

fn heated_world() -> (Simulation<Fixed>, Vec<NodeId>, Vec<NodeId>) {
    let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(300), Fixed::from_int(1));
    let a = world
        .add_lattice(&Lattice::new([3, 2, 2], Fixed::ONE, Fixed::ONE, springs))
        .unwrap();
    let b = world
        .add_lattice(
            &Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs).at(Vec3::from_int(5, 0, 0)),
        )
        .unwrap();
    let mut pipeline = Pipeline::standard(Vec3::from_int(0, -10, 0));
    pipeline
        .insert_before("symplectic-euler", Box::new(Heating::default()))
        .unwrap();
    let sim = Simulation::new(world, pipeline).unwrap();
    (sim, a.nodes().to_vec(), b.nodes().to_vec())
}

fn heat_of(w: &World<Fixed>, n: NodeId) -> Fixed {
    let key = w.find_node_column::<Heat>("heat").unwrap();
    w.node_value(key, n).unwrap().0
}

#[test]
fn column_values_follow_their_nodes_through_removal_and_reordering() {
    let (mut sim, a, b) = heated_world();
    sim.world_mut()
        .apply_force(a[4], Vec3::from_int(40, 0, 0))
        .unwrap();
    sim.run(30);
    let all: Vec<NodeId> = a.iter().chain(&b).copied().collect();
    let before: Vec<Fixed> = all.iter().map(|&n| heat_of(sim.world(), n)).collect();
    assert!(before.iter().any(|h| *h > Fixed::ZERO));
    assert_ne!(before[4], before[5], "the pushed node heated differently");

    let world = sim.world_mut();
    world.remove_nodes(&[a[0], a[7]]).unwrap();
    common::shuffle_storage(world, 9);
    for (i, &n) in all.iter().enumerate() {
        if n == a[0] || n == a[7] {
            assert!(
                world
                    .node_value(world.find_node_column::<Heat>("heat").unwrap(), n)
                    .is_err()
            );
        } else {
            assert_eq!(heat_of(world, n), before[i], "node {n}");
        }
    }
}

#[test]
fn structure_values_survive_a_join_on_the_surviving_side() {
    let (mut sim, a, b) = heated_world();
    let key = sim
        .world()
        .find_structure_column::<Furnace>("furnace")
        .unwrap();
    let (sa, sb) = (
        sim.world().structure_of(a[0]).unwrap(),
        sim.world().structure_of(b[0]).unwrap(),
    );
    let (furnaces, structures, _) = sim.world_mut().structure_column_mut(key).unwrap();
    let row = structures.row_of(sa).unwrap();
    furnaces[row].label = "kept".into();
    sim.run(5);
    let world = sim.world_mut();
    world.translate(&b, Vec3::from_int(-3, 0, 0)).unwrap();
    world
        .join(
            sa,
            sb,
            Fixed::from_ratio(11, 10),
            SpringParams::new(Fixed::from_int(100), Fixed::ZERO),
        )
        .unwrap();
    assert_eq!(world.structures().len(), 1);
    assert_eq!(
        world.structure_value(key, sa).unwrap(),
        &Furnace {
            steps: 5,
            label: "kept".into()
        }
    );
    assert!(matches!(
        world.structure_value(key, sb),
        Err(Error::StructureGone(_))
    ));
}

#[test]
fn columns_enter_the_hash_and_the_snapshot() {
    let (mut sim, a, _) = heated_world();
    sim.run(20);
    let snap = sim.snapshot();
    let hash = sim.state_hash();

    let key = sim.world().find_node_column::<Heat>("heat").unwrap();
    let (heat, nodes) = sim.world_mut().node_column_mut(key).unwrap();
    let row = nodes.row_of(a[2]).unwrap();
    heat[row].0 += Fixed::ULP;
    assert_ne!(sim.state_hash(), hash, "a column value is state");

    let (mut restored, _, _) = heated_world();
    restored.restore(&snap).unwrap();
    assert_eq!(restored.state_hash(), hash);
    assert_eq!(
        heat_of(restored.world(), a[2]) + Fixed::ULP,
        heat_of(sim.world(), a[2])
    );
}

#[test]
fn a_snapshot_needs_the_same_columns() {
    let (mut sim, _, _) = heated_world();
    sim.run(3);
    let snap = sim.snapshot();
    let mut plain = springlock_sim::scenarios::cube_on_plate::<Fixed>(Pipeline::standard).unwrap();
    let before = plain.sim.state_hash();
    assert_eq!(
        plain.sim.restore(&snap),
        Err(Error::Snapshot(SnapshotError::ColumnCount {
            kind: "node",
            found: 1,
            attached: 0
        }))
    );
    assert_eq!(
        plain.sim.state_hash(),
        before,
        "a failed restore changes nothing"
    );
}

#[test]
fn a_column_name_is_taken_once() {
    let (mut sim, _, _) = heated_world();
    let err = sim.world_mut().attach_node_column("heat", 0u8).unwrap_err();
    assert!(matches!(err, Error::ColumnExists { .. }), "{err}");
    assert!(
        sim.world().find_node_column::<u8>("heat").is_none(),
        "wrong type is not found"
    );
}

#[test]
fn an_effect_out_of_stage_order_is_refused() {
    let mut pipeline = Pipeline::<Fixed>::standard(Vec3::ZERO);
    let err = pipeline
        .insert_before("springs", Box::new(Heating::default()))
        .unwrap_err();
    assert!(matches!(err, Error::EffectOrder { .. }), "{err}");
    let err = pipeline
        .push(Box::new(springlock_sim::SpringForces))
        .unwrap_err();
    assert_eq!(
        err,
        Error::EffectExists {
            name: "springs".into()
        }
    );
    assert_eq!(
        pipeline.names().collect::<Vec<_>>(),
        ["springs", "gravity", "external-forces", "symplectic-euler"]
    );
}
