//! Node storage: one column per attribute (struct of arrays), indexed by storage row.

use crate::ids::IdTable;
use crate::shared::Shared;
use crate::{Mobility, NodeId, Scalar, StructureId, Vec3};

/// All nodes of a world, one array per attribute; row `i` of every array is one node.
///
/// Rows change when nodes are removed or reordered; [`NodeId`]s do not. Effects loop over
/// rows; everything the user keeps refers to ids. Read access is free; write access is given
/// to the kinematic state only, so no effect can break the alignment of the arrays.
#[derive(Debug, Default)]
///
/// What a step writes (positions, velocities, forces) is plain; what only edits write (ids,
/// masses, radii, mobility, structures) is shared with the world's saves until written.
pub struct Nodes<S> {
    pub(crate) id: Shared<Vec<NodeId>>,
    pub(crate) pos: Vec<Vec3<S>>,
    pub(crate) vel: Vec<Vec3<S>>,
    /// Accumulated force of the current step; cleared when a step begins.
    pub(crate) force: Vec<Vec3<S>>,
    pub(crate) mass: Shared<Vec<S>>,
    /// Kept beside `mass` so integrators multiply instead of divide; zero for the nodes of
    /// infinite mass (static and kinematic).
    pub(crate) inv_mass: Shared<Vec<S>>,
    pub(crate) radius: Shared<Vec<S>>,
    /// How each node moves (a joined body may mix them, like a cube joined to static ground).
    pub(crate) mobility: Shared<Vec<Mobility>>,
    pub(crate) structure: Shared<Vec<StructureId>>,
    pub(crate) ids: Shared<IdTable>,
}

impl<S: Clone + Default> Clone for Nodes<S> {
    fn clone(&self) -> Self {
        let mut copy = Self::default();
        copy.clone_from(self);
        copy
    }

    /// Copies into the arrays already held, so that a save reused every tick allocates
    /// nothing once its arrays are as large as the world's.
    fn clone_from(&mut self, from: &Self) {
        self.id.clone_from(&from.id);
        self.pos.clone_from(&from.pos);
        self.vel.clone_from(&from.vel);
        self.force.clone_from(&from.force);
        self.mass.clone_from(&from.mass);
        self.inv_mass.clone_from(&from.inv_mass);
        self.radius.clone_from(&from.radius);
        self.mobility.clone_from(&from.mobility);
        self.structure.clone_from(&from.structure);
        self.ids.clone_from(&from.ids);
    }
}

/// The kinematic arrays an integrator writes, borrowed together.
pub struct Kinematics<'a, S> {
    /// Positions, written.
    pub pos: &'a mut [Vec3<S>],
    /// Velocities, written.
    pub vel: &'a mut [Vec3<S>],
    /// This step's accumulated forces.
    pub force: &'a [Vec3<S>],
    /// Inverse masses: zero for static and kinematic nodes, so no force moves them.
    pub inv_mass: &'a [S],
    /// How each node moves: an integrator leaves static nodes where they are.
    pub mobility: &'a [Mobility],
}

impl<S: Scalar> Nodes<S> {
    /// Number of live nodes.
    pub fn len(&self) -> usize {
        self.id.len()
    }
    /// Whether there are no nodes.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// The storage row of a node, or `None` if it is gone.
    #[inline]
    pub fn row_of(&self, id: NodeId) -> Option<usize> {
        self.ids.row_of(id)
    }
    /// Node ids, by row.
    pub fn ids(&self) -> &[NodeId] {
        &self.id
    }
    /// Positions, by row.
    pub fn positions(&self) -> &[Vec3<S>] {
        &self.pos
    }
    /// Velocities, by row.
    pub fn velocities(&self) -> &[Vec3<S>] {
        &self.vel
    }
    /// Forces accumulated so far in the current (or last) step, by row.
    pub fn forces(&self) -> &[Vec3<S>] {
        &self.force
    }
    /// Masses, by row.
    pub fn masses(&self) -> &[S] {
        &self.mass
    }
    /// Inverse masses, by row.
    pub fn inverse_masses(&self) -> &[S] {
        &self.inv_mass
    }
    /// Collision radii, by row.
    pub fn radii(&self) -> &[S] {
        &self.radius
    }
    /// How each node moves, by row.
    pub fn mobility(&self) -> &[Mobility] {
        &self.mobility
    }
    /// The structure each node belongs to, by row.
    pub fn structures(&self) -> &[StructureId] {
        &self.structure
    }
    /// Positions, writable.
    pub fn positions_mut(&mut self) -> &mut [Vec3<S>] {
        &mut self.pos
    }
    /// Velocities, writable. A kinematic node's velocity is its scripted motion; a static
    /// node's should stay zero (the built-in integrators do not move it whatever it holds).
    pub fn velocities_mut(&mut self) -> &mut [Vec3<S>] {
        &mut self.vel
    }
    /// Forces, writable: force effects add to them.
    pub fn forces_mut(&mut self) -> &mut [Vec3<S>] {
        &mut self.force
    }
    /// Positions and velocities writable, forces and inverse masses readable, at once.
    pub fn kinematics_mut(&mut self) -> Kinematics<'_, S> {
        Kinematics {
            pos: &mut self.pos,
            vel: &mut self.vel,
            force: &self.force,
            inv_mass: &self.inv_mass,
            mobility: &self.mobility,
        }
    }

    pub(crate) fn push(&mut self, id: NodeId, row: NodeRow<S>) {
        self.id.make_mut().push(id);
        self.pos.push(row.pos);
        self.vel.push(row.vel);
        self.force.push(Vec3::ZERO);
        self.mass.make_mut().push(row.mass);
        self.inv_mass
            .make_mut()
            .push(inverse_mass(row.mass, row.mobility));
        self.radius.make_mut().push(row.radius);
        self.mobility.make_mut().push(row.mobility);
        self.structure.make_mut().push(row.structure);
    }

    /// Removes the node at `row`, moving the last node into it.
    pub(crate) fn swap_remove(&mut self, row: usize) {
        let gone = self.id.make_mut().swap_remove(row);
        self.ids.make_mut().retire(gone);
        self.pos.swap_remove(row);
        self.vel.swap_remove(row);
        self.force.swap_remove(row);
        self.mass.make_mut().swap_remove(row);
        self.inv_mass.make_mut().swap_remove(row);
        self.radius.make_mut().swap_remove(row);
        self.mobility.make_mut().swap_remove(row);
        self.structure.make_mut().swap_remove(row);
        if let Some(&moved) = self.id.get(row) {
            self.ids.make_mut().moved(moved, row);
        }
    }

    /// Reorders storage so that new row `i` holds the node at old row `order[i]`.
    pub(crate) fn permute(&mut self, order: &[usize]) {
        permute(self.id.make_mut(), order);
        permute(&mut self.pos, order);
        permute(&mut self.vel, order);
        permute(&mut self.force, order);
        permute(self.mass.make_mut(), order);
        permute(self.inv_mass.make_mut(), order);
        permute(self.radius.make_mut(), order);
        permute(self.mobility.make_mut(), order);
        permute(self.structure.make_mut(), order);
        for (row, &id) in self.id.iter().enumerate() {
            self.ids.make_mut().moved(id, row);
        }
    }
}

/// One node's stored attributes, as snapshots carry them.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "S: Scalar")]
pub(crate) struct NodeRow<S> {
    pub(crate) pos: Vec3<S>,
    pub(crate) vel: Vec3<S>,
    pub(crate) mass: S,
    pub(crate) radius: S,
    pub(crate) mobility: Mobility,
    pub(crate) structure: StructureId,
}

impl<S: Scalar> Nodes<S> {
    pub(crate) fn row(&self, row: usize) -> NodeRow<S> {
        NodeRow {
            pos: self.pos[row],
            vel: self.vel[row],
            mass: self.mass[row],
            radius: self.radius[row],
            mobility: self.mobility[row],
            structure: self.structure[row],
        }
    }
}

/// The inverse mass a node of `mass` moves with: zero if nothing moves it.
pub(crate) fn inverse_mass<S: Scalar>(mass: S, mobility: Mobility) -> S {
    if mobility.moved_by_forces() {
        mass.recip()
    } else {
        S::ZERO
    }
}

/// `v` reordered so that new index `i` holds old element `order[i]`.
pub(crate) fn permute<T: Clone>(v: &mut Vec<T>, order: &[usize]) {
    *v = order.iter().map(|&i| v[i].clone()).collect();
}
