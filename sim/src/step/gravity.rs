//! Gravity in any direction on dynamic nodes (the thesis's `EffectGravity`).

use super::{Effect, Stage};
use crate::{Scalar, Vec3, World};

/// Adds `m g` to every node whose [`crate::Mobility`] feels gravity: dynamic ones.
#[derive(Clone, Copy, Debug)]
pub struct Gravity<S> {
    /// The acceleration of gravity.
    pub g: Vec3<S>,
}

impl<S: Scalar> Gravity<S> {
    /// Gravity of acceleration `g`.
    pub fn new(g: Vec3<S>) -> Self {
        Self { g }
    }
}

impl<S: Scalar> Effect<S> for Gravity<S> {
    fn name(&self) -> &str {
        "gravity"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<S>) {
        let n = &mut world.nodes;
        for ((f, &m), &mobility) in n.force.iter_mut().zip(&n.mass).zip(&n.mobility) {
            if mobility.feels_gravity() {
                *f += self.g * m;
            }
        }
    }
}
