//! External forces: pushes from outside the simulation, such as player inputs.

use super::{Effect, Stage};
use crate::{Scalar, World};

/// Adds the forces given by [`World::apply_force`] since the last step. They last one step.
///
/// Forces on one node add up; fixed-point addition is associative, so the order in which the
/// inputs arrived cannot change the result.
#[derive(Clone, Copy, Debug, Default)]
pub struct ExternalForces;

impl<S: Scalar> Effect<S> for ExternalForces {
    fn name(&self) -> &str {
        "external-forces"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<S>) {
        for &(id, f) in &world.external {
            if let Some(row) = world.nodes.row_of(id) {
                world.nodes.force[row] += f;
            }
        }
    }
}
