//! The world: every node, spring and structure, and the operations that add and read them.

use crate::columns::{Column, ColumnValue, Columns};
use crate::error::{Error, check};
use crate::events::StepEvents;
use crate::nodes::{NodeRow, inverse_mass};
use crate::shared::Shared;
use crate::{
    Mobility, NodeId, Nodes, Scalar, SpringId, SpringParams, Springs, StructureId, Structures,
    Tick, Vec3,
};

/// A node to add: where it is, how it moves, how heavy and how big it is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node<S> {
    /// Position.
    pub pos: Vec3<S>,
    /// Velocity.
    pub vel: Vec3<S>,
    /// Mass, greater than zero.
    pub mass: S,
    /// Collision radius, at least zero.
    pub radius: S,
    /// How it moves; a static node's velocity must be zero.
    pub mobility: Mobility,
}

impl<S: Scalar> Node<S> {
    /// A dynamic node at rest at `pos` with mass `mass`, radius zero.
    pub fn new(pos: Vec3<S>, mass: S) -> Self {
        Self {
            pos,
            vel: Vec3::ZERO,
            mass,
            radius: S::ZERO,
            mobility: Mobility::Dynamic,
        }
    }
}

/// The state of a simulation: nodes, springs, structures, their attached columns, the clock.
///
/// A world holds no behaviour; a [`crate::Simulation`] pairs it with the pipeline of effects
/// that steps it. Everything here is addressed by stable id. Storage order is an internal
/// matter: [`World::reorder_nodes`] and friends may change it, and nothing observable through
/// ids, the hash or (for [`crate::Fixed`]) the future of the world depends on it.
#[derive(Debug)]
pub struct World<S: Scalar> {
    pub(crate) dt: S,
    pub(crate) tick: Tick,
    pub(crate) nodes: Nodes<S>,
    pub(crate) springs: Shared<Springs<S>>,
    pub(crate) structures: Shared<Structures>,
    pub(crate) node_columns: Columns,
    pub(crate) structure_columns: Columns,
    /// Forces to apply in the next step only (player inputs), by node.
    pub(crate) external: Vec<(NodeId, Vec3<S>)>,
    /// What happened in the last step and the edits since; derived, so not part of the state.
    pub(crate) events: StepEvents,
}

impl<S: Scalar> Clone for World<S> {
    fn clone(&self) -> Self {
        let mut copy = Self::empty(self.dt);
        copy.clone_from(self);
        copy
    }

    /// Copies the node arrays into those already held and shares the rest: what
    /// [`crate::Simulation::save_into`] and [`crate::Simulation::load`] cost.
    fn clone_from(&mut self, from: &Self) {
        self.dt = from.dt;
        self.tick = from.tick;
        self.nodes.clone_from(&from.nodes);
        self.springs.clone_from(&from.springs);
        self.structures.clone_from(&from.structures);
        self.node_columns.clone_from(&from.node_columns);
        self.structure_columns.clone_from(&from.structure_columns);
        self.external.clone_from(&from.external);
        self.events.clone_from(&from.events);
    }
}

impl<S: Scalar> World<S> {
    /// An empty world stepping `dt` per tick; `dt` must be positive.
    pub fn new(dt: S) -> Result<Self, Error> {
        check(dt > S::ZERO, "time step", dt, "must be greater than 0")?;
        Ok(Self::empty(dt))
    }

    fn empty(dt: S) -> Self {
        Self {
            dt,
            tick: Tick(0),
            nodes: Nodes::default(),
            springs: Shared::default(),
            structures: Shared::default(),
            node_columns: Columns::default(),
            structure_columns: Columns::default(),
            external: Vec::new(),
            events: StepEvents::default(),
        }
    }

    /// The time step.
    pub fn dt(&self) -> S {
        self.dt
    }
    /// How many steps have run: the tick the next step applies. A world after tick t's
    /// frame is at tick t + 1; [`World::after`] names it t, as saved states are named.
    pub fn tick(&self) -> Tick {
        self.tick
    }
    /// The last tick stepped, whose frame this world comes after; `None` before the first step.
    pub fn after(&self) -> Option<Tick> {
        self.tick.0.checked_sub(1).map(Tick)
    }
    /// All nodes, by storage row.
    pub fn nodes(&self) -> &Nodes<S> {
        &self.nodes
    }
    /// All nodes, with their kinematic state writable.
    pub fn nodes_mut(&mut self) -> &mut Nodes<S> {
        &mut self.nodes
    }
    /// All springs, by storage row.
    pub fn springs(&self) -> &Springs<S> {
        &self.springs
    }
    /// All structures, by storage row.
    pub fn structures(&self) -> &Structures {
        &self.structures
    }
    /// Contacts, breaks and splits of the last step (and of edits made since).
    pub fn events(&self) -> &StepEvents {
        &self.events
    }

    /// A new, empty structure.
    pub fn add_structure(&mut self) -> Result<StructureId, Error> {
        let structures = self.structures.make_mut();
        let row = structures.len();
        let Some(id) = structures.ids.issue(row) else {
            return Err(Error::IdsExhausted("structure"));
        };
        structures.id.push(id);
        self.structure_columns.push_default();
        Ok(id)
    }

    /// Adds a node to `structure`.
    pub fn add_node(&mut self, structure: StructureId, node: Node<S>) -> Result<NodeId, Error> {
        let values = NodeRow {
            pos: node.pos,
            vel: node.vel,
            mass: node.mass,
            radius: node.radius,
            mobility: node.mobility,
            structure,
        };
        self.check_node(&values)?;
        check_still(values.mobility, values.vel)?;
        let row = self.nodes.len();
        let Some(id) = self.nodes.ids.make_mut().issue(row) else {
            return Err(Error::IdsExhausted("node"));
        };
        self.nodes.push(id, values);
        self.node_columns.push_default();
        Ok(id)
    }

    /// A spring between two nodes of one structure, at rest in their current positions.
    pub fn add_spring(
        &mut self,
        a: NodeId,
        b: NodeId,
        params: SpringParams<S>,
    ) -> Result<SpringId, Error> {
        let rest = self.distance(a, b)?;
        self.add_spring_with_rest(a, b, rest, params)
    }

    /// A spring between two nodes of one structure with the given rest length.
    pub fn add_spring_with_rest(
        &mut self,
        a: NodeId,
        b: NodeId,
        rest: S,
        params: SpringParams<S>,
    ) -> Result<SpringId, Error> {
        let [sa, sb] = self.check_spring([a, b], rest, &params)?;
        let springs = self.springs.make_mut();
        let row = springs.len();
        let Some(id) = springs.ids.issue(row) else {
            return Err(Error::IdsExhausted("spring"));
        };
        springs.push(id, [sa as u32, sb as u32], rest, params);
        Ok(id)
    }

    /// The distance between two nodes.
    pub fn distance(&self, a: NodeId, b: NodeId) -> Result<S, Error> {
        Ok((self.position(b)? - self.position(a)?).length())
    }

    /// A node's position.
    pub fn position(&self, id: NodeId) -> Result<Vec3<S>, Error> {
        Ok(self.nodes.pos[self.node_row(id)?])
    }
    /// A node's velocity.
    pub fn velocity(&self, id: NodeId) -> Result<Vec3<S>, Error> {
        Ok(self.nodes.vel[self.node_row(id)?])
    }
    /// Moves a node.
    pub fn set_position(&mut self, id: NodeId, pos: Vec3<S>) -> Result<(), Error> {
        let row = self.node_row(id)?;
        self.nodes.pos[row] = pos;
        Ok(())
    }
    /// Sets a node's velocity: also how a game scripts a kinematic node between steps.
    /// Refuses to set a static node in motion.
    pub fn set_velocity(&mut self, id: NodeId, vel: Vec3<S>) -> Result<(), Error> {
        for row in self.movable_rows_of(&[id], vel)? {
            self.nodes.vel[row] = vel;
        }
        Ok(())
    }
    /// The structure a node belongs to.
    pub fn structure_of(&self, id: NodeId) -> Result<StructureId, Error> {
        Ok(self.nodes.structure[self.node_row(id)?])
    }
    /// Whether the node still exists.
    pub fn contains_node(&self, id: NodeId) -> bool {
        self.nodes.row_of(id).is_some()
    }

    /// The nodes of a structure, in id order.
    pub fn nodes_of(&self, structure: StructureId) -> Result<Vec<NodeId>, Error> {
        self.structure_row(structure)?;
        Ok(self
            .nodes
            .ids
            .live_rows()
            .filter(|&s| self.nodes.structure[s] == structure)
            .map(|s| self.nodes.id[s])
            .collect())
    }

    /// Makes `nodes` move as `mobility` says (a whole body: [`World::nodes_of`]). Making a
    /// node static stops it (its velocity becomes zero); making it kinematic keeps its
    /// velocity, which it then keeps until the game changes it; making it dynamic or anchored
    /// gives it back its stored mass. On error nothing changes.
    pub fn set_mobility(&mut self, nodes: &[NodeId], mobility: Mobility) -> Result<(), Error> {
        let rows: Vec<usize> = nodes
            .iter()
            .map(|&id| self.node_row(id))
            .collect::<Result<_, _>>()?;
        let n = &mut self.nodes;
        let (masses, inv_mass, mobilities) =
            (&n.mass, n.inv_mass.make_mut(), n.mobility.make_mut());
        for row in rows {
            mobilities[row] = mobility;
            inv_mass[row] = inverse_mass(masses[row], mobility);
            if mobility == Mobility::Static {
                n.vel[row] = Vec3::ZERO;
            }
        }
        Ok(())
    }

    /// Pushes on a node with `force` during the next step only: what a player input becomes.
    /// Several pushes on one node add up. Applied by the external-forces effect.
    pub fn apply_force(&mut self, id: NodeId, force: Vec3<S>) -> Result<(), Error> {
        self.node_row(id)?;
        self.external.push((id, force));
        Ok(())
    }

    /// The forces waiting for the next step.
    pub fn pending_forces(&self) -> &[(NodeId, Vec3<S>)] {
        &self.external
    }

    /// Attaches a per-node column named `name`, every node starting at `default`.
    pub fn attach_node_column<T: ColumnValue>(
        &mut self,
        name: &str,
        default: T,
    ) -> Result<Column<T>, Error> {
        self.node_columns
            .attach("node", name, default, self.nodes.len())
    }
    /// The per-node column `name`, if attached with type `T`: an effect re-finds its data here.
    pub fn find_node_column<T: ColumnValue>(&self, name: &str) -> Option<Column<T>> {
        self.node_columns.find(name)
    }
    /// A node column's values, by node row.
    pub fn node_column<T: ColumnValue>(&self, key: Column<T>) -> Result<&[T], Error> {
        self.node_columns.get(key)
    }
    /// A node column's values writable, with the nodes beside them, for an effect's loop.
    pub fn node_column_mut<T: ColumnValue>(
        &mut self,
        key: Column<T>,
    ) -> Result<(&mut [T], &mut Nodes<S>), Error> {
        Ok((self.node_columns.get_mut(key)?, &mut self.nodes))
    }
    /// One node's value in a node column.
    pub fn node_value<T: ColumnValue>(&self, key: Column<T>, id: NodeId) -> Result<&T, Error> {
        Ok(&self.node_columns.get(key)?[self.node_row(id)?])
    }

    /// Attaches a per-structure column named `name`, every structure starting at `default`.
    pub fn attach_structure_column<T: ColumnValue>(
        &mut self,
        name: &str,
        default: T,
    ) -> Result<Column<T>, Error> {
        self.structure_columns
            .attach("structure", name, default, self.structures.len())
    }
    /// The per-structure column `name`, if attached with type `T`.
    pub fn find_structure_column<T: ColumnValue>(&self, name: &str) -> Option<Column<T>> {
        self.structure_columns.find(name)
    }
    /// A structure column's values, by structure row.
    pub fn structure_column<T: ColumnValue>(&self, key: Column<T>) -> Result<&[T], Error> {
        self.structure_columns.get(key)
    }
    /// A structure column's values writable, with the nodes beside them.
    pub fn structure_column_mut<T: ColumnValue>(
        &mut self,
        key: Column<T>,
    ) -> Result<(&mut [T], &Structures, &mut Nodes<S>), Error> {
        Ok((
            self.structure_columns.get_mut(key)?,
            &self.structures,
            &mut self.nodes,
        ))
    }
    /// One structure's value in a structure column.
    pub fn structure_value<T: ColumnValue>(
        &self,
        key: Column<T>,
        id: StructureId,
    ) -> Result<&T, Error> {
        Ok(&self.structure_columns.get(key)?[self.structure_row(id)?])
    }

    /// The checks every node passes to enter the world, added or restored: its structure
    /// exists, and its mass and radius are valid (see [`check_node_attributes`]).
    pub(crate) fn check_node(&self, row: &NodeRow<S>) -> Result<(), Error> {
        self.structure_row(row.structure)?;
        check_node_attributes(row.mass, row.radius)
    }

    /// The checks every spring passes to enter the world, added or restored: its ends exist,
    /// are two nodes of one structure, and its rest length and parameters are valid. Returns
    /// the ends' storage rows.
    pub(crate) fn check_spring(
        &self,
        [a, b]: [NodeId; 2],
        rest: S,
        params: &SpringParams<S>,
    ) -> Result<[usize; 2], Error> {
        let (sa, sb) = (self.node_row(a)?, self.node_row(b)?);
        if a == b {
            return Err(Error::SelfSpring(a));
        }
        if self.nodes.structure[sa] != self.nodes.structure[sb] {
            return Err(Error::CrossStructureSpring { a, b });
        }
        check(
            rest > S::ZERO,
            "rest length",
            rest,
            "must be greater than 0",
        )?;
        params.validate()?;
        Ok([sa, sb])
    }

    // Not `ok_or`: an `Error` has drop glue, so one made only to be dropped costs every
    // call (a fifth of building a lattice, as measured); these run once per node or spring.
    pub(crate) fn node_row(&self, id: NodeId) -> Result<usize, Error> {
        let Some(row) = self.nodes.row_of(id) else {
            return Err(Error::NodeGone(id));
        };
        Ok(row)
    }
    pub(crate) fn structure_row(&self, id: StructureId) -> Result<usize, Error> {
        let Some(row) = self.structures.row_of(id) else {
            return Err(Error::StructureGone(id));
        };
        Ok(row)
    }
}

/// A static node added with a velocity would stand still while claiming to move. (A restored
/// one is taken as it is: the integrators do not move it, and a world's own snapshot must
/// restore even if a game wrote a static node's velocity.)
pub(crate) fn check_still<S: Scalar>(mobility: Mobility, vel: Vec3<S>) -> Result<(), Error> {
    // The velocity is written out only for the error: every node added passes here.
    if mobility != Mobility::Static || vel == Vec3::ZERO {
        return Ok(());
    }
    check(
        false,
        "velocity of a static node",
        format!("{vel:?}"),
        "must be zero",
    )
}

/// A node's own attributes: mass greater than zero, radius at least zero. Part of
/// [`World::check_node`]; on its own for builders that check before adding anything.
pub(crate) fn check_node_attributes<S: Scalar>(mass: S, radius: S) -> Result<(), Error> {
    check(mass > S::ZERO, "mass", mass, "must be greater than 0")?;
    check(radius >= S::ZERO, "radius", radius, "must be at least 0")
}
