//! Moving, rotating and setting in motion a chosen set of nodes.

use crate::error::{Error, check};
use crate::{Mobility, NodeId, Scalar, Vec3, World};

/// A rotation as a 3×3 matrix, built from an axis and an angle with deterministic trig.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotation<S> {
    rows: [Vec3<S>; 3],
}

impl<S: Scalar> Rotation<S> {
    /// The rotation by `angle` radians about `axis` (any length but zero), right-handed.
    pub fn axis_angle(axis: Vec3<S>, angle: S) -> Result<Self, Error> {
        let len = axis.length();
        check(
            len > S::ZERO,
            "rotation axis",
            format!("{axis:?}"),
            "must not be zero",
        )?;
        let k = axis.normalized();
        let (s, c) = angle.sin_cos();
        let t = S::ONE - c;
        // Rodrigues: R = c I + s [k]x + t k kᵀ.
        let rows = [
            Vec3::new(
                c + t * k.x * k.x,
                t * k.x * k.y - s * k.z,
                t * k.x * k.z + s * k.y,
            ),
            Vec3::new(
                t * k.x * k.y + s * k.z,
                c + t * k.y * k.y,
                t * k.y * k.z - s * k.x,
            ),
            Vec3::new(
                t * k.x * k.z - s * k.y,
                t * k.y * k.z + s * k.x,
                c + t * k.z * k.z,
            ),
        ];
        Ok(Self { rows })
    }

    /// `v` rotated.
    pub fn apply(&self, v: Vec3<S>) -> Vec3<S> {
        Vec3::new(
            self.rows[0].dot(v),
            self.rows[1].dot(v),
            self.rows[2].dot(v),
        )
    }
}

impl<S: Scalar> World<S> {
    /// The storage rows of `nodes`, or the first gone id.
    fn rows_of(&self, nodes: &[NodeId]) -> Result<Vec<usize>, Error> {
        nodes.iter().map(|&id| self.node_row(id)).collect()
    }

    /// The rows of `nodes`, if none is static or the motion `by` is zero.
    pub(crate) fn movable_rows_of(
        &self,
        nodes: &[NodeId],
        by: Vec3<S>,
    ) -> Result<Vec<usize>, Error> {
        let rows = self.rows_of(nodes)?;
        let still = |&&s: &&usize| self.nodes.mobility[s] == Mobility::Static;
        match rows.iter().find(still).filter(|_| by != Vec3::ZERO) {
            Some(&s) => Err(Error::StaticNode(self.nodes.id[s])),
            None => Ok(rows),
        }
    }

    /// Moves `nodes` by `offset` (static ones too: this is placing, not motion).
    pub fn translate(&mut self, nodes: &[NodeId], offset: Vec3<S>) -> Result<(), Error> {
        for row in self.rows_of(nodes)? {
            self.nodes.pos[row] += offset;
        }
        Ok(())
    }

    /// Rotates `nodes` by `angle` about the line through `pivot` along `axis`; their
    /// velocities turn with them.
    pub fn rotate(
        &mut self,
        nodes: &[NodeId],
        pivot: Vec3<S>,
        axis: Vec3<S>,
        angle: S,
    ) -> Result<(), Error> {
        let rows = self.rows_of(nodes)?;
        let r = Rotation::axis_angle(axis, angle)?;
        for row in rows {
            self.nodes.pos[row] = pivot + r.apply(self.nodes.pos[row] - pivot);
            self.nodes.vel[row] = r.apply(self.nodes.vel[row]);
        }
        Ok(())
    }

    /// Adds `dv` to the velocity of `nodes`; refuses to set static nodes in motion.
    pub fn add_velocity(&mut self, nodes: &[NodeId], dv: Vec3<S>) -> Result<(), Error> {
        for row in self.movable_rows_of(nodes, dv)? {
            self.nodes.vel[row] += dv;
        }
        Ok(())
    }

    /// Sets `nodes` spinning with angular velocity `omega` (radians per unit time, along the
    /// axis) about `pivot`, on top of their current velocity: `v += omega × (x - pivot)`.
    /// Refuses to set static nodes spinning.
    pub fn add_spin(
        &mut self,
        nodes: &[NodeId],
        pivot: Vec3<S>,
        omega: Vec3<S>,
    ) -> Result<(), Error> {
        for row in self.movable_rows_of(nodes, omega)? {
            self.nodes.vel[row] += omega.cross(self.nodes.pos[row] - pivot);
        }
        Ok(())
    }

    /// The centre of mass of `nodes`; zero for none.
    pub fn center_of_mass(&self, nodes: &[NodeId]) -> Result<Vec3<S>, Error> {
        let mut weighted = Vec3::ZERO;
        let mut total = S::ZERO;
        for row in self.rows_of(nodes)? {
            weighted += self.nodes.pos[row] * self.nodes.mass[row];
            total += self.nodes.mass[row];
        }
        Ok(Vec3::new(
            weighted.x.div(total),
            weighted.y.div(total),
            weighted.z.div(total),
        ))
    }
}
