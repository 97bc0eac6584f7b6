//! Spring forces: the seed's Hooke spring with a damper along the spring.

use super::{Effect, Stage};
use crate::{Scalar, Vec3, World};

/// Adds every spring's force to its two nodes (the seed's `EffectEulerSpringForce`).
#[derive(Clone, Copy, Debug, Default)]
pub struct SpringForces;

impl<S: Scalar> Effect<S> for SpringForces {
    fn name(&self) -> &str {
        "springs"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<S>) {
        let springs = &world.springs;
        let nodes = &mut world.nodes;
        for ((&[a, b], &rest), p) in springs.ends.iter().zip(&springs.rest).zip(&springs.params) {
            let (a, b) = (a as usize, b as usize);
            let f = pair_force(
                nodes.pos[a],
                nodes.pos[b],
                nodes.vel[a],
                nodes.vel[b],
                rest,
                p.stiffness,
                p.damping,
            );
            nodes.force[a] += f;
            nodes.force[b] -= f;
        }
    }
}

/// The force on node `a` of a spring-damper between `a` and `b`; `b` gets its negation.
///
/// With `d` the unit vector from `a` to `b`: `k (|xb - xa| - rest) d + s ((vb - va) · d) d`,
/// the seed's `Fs + Fd`. It is computed once per pair and applied as `+f` and `-f`, so the
/// pair's forces cancel exactly. Coincident nodes have no direction and get no force.
#[inline(always)]
pub fn pair_force<S: Scalar>(
    xa: Vec3<S>,
    xb: Vec3<S>,
    va: Vec3<S>,
    vb: Vec3<S>,
    rest: S,
    stiffness: S,
    damping: S,
) -> Vec3<S> {
    let delta = xb - xa;
    let len = delta.length();
    if len == S::ZERO {
        return Vec3::ZERO;
    }
    let dir = delta * len.recip();
    let stretching_speed = (vb - va).dot(dir);
    dir * (stiffness * (len - rest) + damping * stretching_speed)
}
