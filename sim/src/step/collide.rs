//! Collisions: nodes whose spheres overlap push each other apart (the thesis's
//! `EffectGlobalCollision` reporting pairs to `EffectNodeSpringCollision`).

use super::springs::spring_magnitude;
use super::{Effect, Stage};
use crate::broad_phase::{BroadPhase, UniformGrid, overlapping_pairs};
use crate::events::Contact;
use crate::{Scalar, Vec3, World, parallel};

/// Finds overlapping nodes with a [`BroadPhase`] and joins each such pair, for this step only,
/// by a repulsive spring-damper whose rest length is the sum of their radii.
///
/// Springs are ignored as obstacles; nodes joined by a spring do not collide with each
/// other, but other nodes of the same structure do, so a body cannot fold through itself. The
/// force only ever pushes apart: a damper that would pull separating nodes together is cut to
/// zero. Contacts are reported in [`crate::StepEvents::contacts`].
pub struct Collisions<S: Scalar> {
    /// Stiffness of the contact spring; a few times the structural springs' is typical.
    pub stiffness: S,
    /// Damping of the contact spring.
    pub damping: S,
    broad_phase: Box<dyn BroadPhase<S>>,
    pairs: Vec<(u32, u32)>,
}

impl<S: Scalar> Collisions<S> {
    /// Collisions with the given contact stiffness and damping, found by a [`UniformGrid`].
    pub fn new(stiffness: S, damping: S) -> Self {
        Self {
            stiffness,
            damping,
            broad_phase: Box::new(UniformGrid::default()),
            pairs: Vec::new(),
        }
    }

    /// Contacts four times as stiff and as damped as the structural springs `springs`: a
    /// sensible default. (There is no implicit default read from the world: every peer must
    /// configure the same stiffness, whatever its world holds when the pipeline is built.)
    pub fn stiffer_than(springs: crate::SpringParams<S>) -> Self {
        let four = S::from_int(4);
        Self::new(springs.stiffness * four, springs.damping * four)
    }

    /// The same, finding pairs with another broad phase.
    pub fn with_broad_phase(self, broad_phase: Box<dyn BroadPhase<S>>) -> Self {
        Self {
            broad_phase,
            ..self
        }
    }
}

impl<S: Scalar> Effect<S> for Collisions<S> {
    fn name(&self) -> &str {
        "collisions"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<S>) {
        let n = &mut world.nodes;
        overlapping_pairs(
            self.broad_phase.as_mut(),
            &n.pos,
            &n.radius,
            &mut self.pairs,
        );
        let (pairs, springs) = (&self.pairs, &world.springs);
        let (stiffness, damping) = (self.stiffness, self.damping);
        let (id, pos, vel, radius, structure) = (&n.id, &n.pos, &n.vel, &n.radius, &n.structure);
        let contacts = &mut world.events.contacts;
        let found = parallel::sum_forces(
            &mut n.force,
            pairs.len(),
            contacts,
            |range, force, contacts| {
                for &(i, j) in &pairs[range] {
                    let (i, j) = (i as usize, j as usize);
                    let (a, b) = if id[i] < id[j] { (i, j) } else { (j, i) };
                    if springs.joins(id, id[a], id[b]) {
                        continue;
                    }
                    let delta = pos[b] - pos[a];
                    let (len, inv_len) = delta.length_recip();
                    // Coincident nodes have no direction; part them along x, lower id first.
                    let (delta, inv_len) = if len == S::ZERO {
                        (Vec3::new(S::ONE, S::ZERO, S::ZERO), S::ONE)
                    } else {
                        (delta, inv_len)
                    };
                    let (dir, magnitude) = spring_magnitude(
                        delta,
                        (len, inv_len),
                        vel[b] - vel[a],
                        radius[a] + radius[b],
                        stiffness,
                        damping,
                    );
                    let f = dir * magnitude.at_most(S::ZERO);
                    force[a] += f;
                    force[b] -= f;
                    contacts.push(Contact {
                        a: id[a],
                        b: id[b],
                        structures: [structure[a], structure[b]],
                    });
                }
            },
        );
        contacts.extend(found.into_iter().flatten());
        contacts.sort_unstable();
    }
}
