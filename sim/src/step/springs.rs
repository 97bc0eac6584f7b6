//! Spring forces: the thesis's Hooke spring with a damper along the spring.

use super::{Effect, Stage};
use crate::springs::Springs;
use crate::{Scalar, Vec3, World, parallel};
use std::ops::Range;

/// Adds every spring's force to its two nodes (the thesis's `EffectEulerSpringForce`).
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
        let (pos, vel) = (&nodes.pos, &nodes.vel);
        parallel::sum_forces(
            &mut nodes.force,
            springs.len(),
            &mut (),
            |range, force, _| {
                add_forces(springs, pos, vel, range, force);
            },
        );
    }
}

/// Adds the forces of the springs in `range` to `force`.
fn add_forces<S: Scalar>(
    springs: &Springs<S>,
    pos: &[Vec3<S>],
    vel: &[Vec3<S>],
    range: Range<usize>,
    force: &mut [Vec3<S>],
) {
    let mut deltas = [Vec3::ZERO; CHUNK];
    let mut lengths = [S::ZERO; CHUNK];
    let mut inverses = [S::ZERO; CHUNK];
    let ends = springs.ends[range.clone()].chunks(CHUNK);
    let rests = springs.rest[range.clone()].chunks(CHUNK);
    let params = springs.params[range].chunks(CHUNK);
    for ((ends, rests), params) in ends.zip(rests).zip(params) {
        // Lengths and their reciprocals first, for a whole chunk: each is a long chain of
        // dependent instructions, and laying them side by side lets the CPU overlap them.
        let measured = deltas.iter_mut().zip(&mut lengths).zip(&mut inverses);
        for (&[a, b], ((delta, len), inv)) in ends.iter().zip(measured) {
            *delta = pos[b as usize] - pos[a as usize];
            *len = delta.length();
            *inv = len.recip();
        }
        let measured = deltas.iter().zip(&lengths).zip(&inverses);
        let springs = ends.iter().zip(rests).zip(params).zip(measured);
        for (((&[a, b], &rest), p), ((&delta, &len), &inv)) in springs {
            let (a, b) = (a as usize, b as usize);
            let (dir, magnitude) = spring_magnitude(
                delta,
                (len, inv),
                vel[b] - vel[a],
                rest,
                p.stiffness,
                p.damping,
            );
            let f = dir * magnitude;
            force[a] += f;
            force[b] -= f;
        }
    }
}

/// Springs per batch of the force loop.
const CHUNK: usize = 16;

/// The force on node `a` of a spring-damper between `a` and `b`; `b` gets its negation.
///
/// With `d` the unit vector from `a` to `b`: `k (|xb - xa| - rest) d + s ((vb - va) · d) d`,
/// the thesis's `Fs + Fd`. It is computed once per pair and applied as `+f` and `-f`, so the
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
    let (dir, magnitude) =
        spring_magnitude(delta, (len, len.recip()), vb - va, rest, stiffness, damping);
    dir * magnitude
}

/// The unit direction from `a` to `b` and the signed force along it (positive pulls the
/// nodes together). A zero length has a zero reciprocal, so the direction, and the force, are
/// zero.
#[inline(always)]
pub(crate) fn spring_magnitude<S: Scalar>(
    delta: Vec3<S>,
    (len, inv_len): (S, S),
    relative_velocity: Vec3<S>,
    rest: S,
    stiffness: S,
    damping: S,
) -> (Vec3<S>, S) {
    let dir = delta * inv_len;
    let stretching_speed = relative_velocity.dot(dir);
    (dir, stiffness * (len - rest) + damping * stretching_speed)
}
