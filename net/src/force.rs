//! A player's push on one node, as it crosses the wire.

use serde::{Deserialize, Serialize};
use springlock_sim::{Fixed, NodeId, Vec3};

/// One push on one node for one tick: the node's stable id and the force's raw Q32.32 bits,
/// so it means the same on every peer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Force {
    /// The node pushed.
    pub node: NodeId,
    /// The force, as [`Fixed`] bits per axis.
    pub bits: [i64; 3],
}

impl Force {
    /// A push of `force` on `node`.
    pub fn new(node: NodeId, force: Vec3<Fixed>) -> Self {
        Self {
            node,
            bits: [force.x.to_bits(), force.y.to_bits(), force.z.to_bits()],
        }
    }

    /// The force as a fixed-point vector.
    pub fn vector(&self) -> Vec3<Fixed> {
        let [x, y, z] = self.bits.map(Fixed::from_bits);
        Vec3::new(x, y, z)
    }

    /// The largest magnitude of the three components, in bits: what the relay bounds.
    pub fn max_component_bits(&self) -> u64 {
        self.bits
            .iter()
            .map(|b| b.unsigned_abs())
            .max()
            .unwrap_or(0)
    }
}
