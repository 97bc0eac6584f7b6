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
    if range.is_empty() {
        // A world without springs skips clearing the chunk buffers too.
        return;
    }
    let mut m = Measured::<S>::default();
    let ends = springs.ends[range.clone()].chunks(CHUNK);
    let rests = springs.rest[range.clone()].chunks(CHUNK);
    let params = springs.params[range].chunks(CHUNK);
    for ((ends, rests), params) in ends.zip(rests).zip(params) {
        // Lengths and their reciprocals first, for a whole chunk: each is a long chain of
        // dependent instructions, and laying them side by side lets the CPU overlap them.
        for (&[a, b], i) in ends.iter().zip(0..CHUNK) {
            let d = pos[b as usize] - pos[a as usize];
            [m.x[i], m.y[i], m.z[i]] = [d.x, d.y, d.z];
            (m.len[i], m.inv[i]) = d.length_recip();
        }
        let springs = ends.iter().zip(rests).zip(params);
        for (((&[a, b], &rest), p), i) in springs.zip(0..CHUNK) {
            let (a, b) = (a as usize, b as usize);
            let (dir, magnitude) = spring_magnitude(
                Vec3::new(m.x[i], m.y[i], m.z[i]),
                (m.len[i], m.inv[i]),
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

/// A chunk's springs measured: each delta's components, the length and its reciprocal, each
/// in its own array. An array of vectors instead has LLVM pack adjacent components into vector
/// registers and unpack them again, for no gain.
struct Measured<S> {
    x: [S; CHUNK],
    y: [S; CHUNK],
    z: [S; CHUNK],
    len: [S; CHUNK],
    inv: [S; CHUNK],
}

impl<S: Scalar> Default for Measured<S> {
    fn default() -> Self {
        Self {
            x: [S::ZERO; CHUNK],
            y: [S::ZERO; CHUNK],
            z: [S::ZERO; CHUNK],
            len: [S::ZERO; CHUNK],
            inv: [S::ZERO; CHUNK],
        }
    }
}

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
    let (dir, magnitude) = spring_magnitude(
        delta,
        delta.length_recip(),
        vb - va,
        rest,
        stiffness,
        damping,
    );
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
