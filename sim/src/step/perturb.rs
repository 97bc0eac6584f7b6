//! A deliberate one-ulp error, for testing that desyncs are caught and traced.

use super::{Effect, Stage};
use crate::{Fixed, NodeId, Tick, World};

/// Nudges one node's x velocity by one ulp at the end of the step applying frame `tick`
/// (while the world's tick is still `tick`): a peer with a subtly broken build. Add it to one
/// peer's pipeline in a test; the desync must be reported at `tick`, naming that peer, and a
/// diff of the dumps must name `node`.
#[derive(Clone, Copy, Debug)]
pub struct Perturb {
    /// The frame whose step it corrupts.
    pub tick: Tick,
    /// The node nudged.
    pub node: NodeId,
}

impl Effect<Fixed> for Perturb {
    fn name(&self) -> &str {
        "perturb"
    }
    fn stage(&self) -> Stage {
        Stage::PostStep
    }
    fn apply(&mut self, world: &mut World<Fixed>) {
        if world.tick() == self.tick
            && let Ok(mut v) = world.velocity(self.node)
        {
            v.x += Fixed::ULP;
            let _ = world.set_velocity(self.node, v);
        }
    }
}
