//! The relay's bounds on one player's input, told in the welcome: a client checks its input
//! against them before sending, as the relay does on arrival, so a game learns of an input
//! the relay would drop when it pushes it, not a round trip later.

use crate::{Input, Rejection, Tick};
use serde::{Deserialize, Serialize};

/// How much one player's input for one tick may push.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputLimits {
    /// The most forces one player may send for one tick.
    pub max_forces_per_tick: u32,
    /// The largest force component accepted, in Q32.32 bits.
    pub max_force_bits: i64,
    /// The longest command accepted, in bytes (0: the match takes no commands).
    pub max_command_bytes: u16,
}

impl InputLimits {
    /// Why the relay would reject `input` for `tick`, if it would.
    pub fn check(&self, tick: Tick, input: &Input) -> Result<(), Rejection> {
        let (forces, len) = (&input.forces, input.command.len());
        let max = self.max_command_bytes;
        if len > usize::from(max) {
            return Err(Rejection::CommandTooLong { tick, len, max });
        }
        let max_bits = self.max_force_bits;
        let too_large = |f: &&crate::Force| f.max_component_bits() > max_bits.unsigned_abs();
        if let Some(f) = forces.iter().find(too_large) {
            let node = f.node;
            return Err(Rejection::ForceTooLarge { node, max_bits });
        }
        let max = self.max_forces_per_tick;
        if forces.len() > max as usize {
            return Err(Rejection::TooManyForces { tick, max });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NodeId;

    use crate::Force;

    #[test]
    fn inputs_past_any_bound_are_named() {
        let limits = InputLimits {
            max_forces_per_tick: 2,
            max_force_bits: 100,
            max_command_bytes: 3,
        };
        let force = |node, bits| Force {
            node: NodeId(node),
            bits: [0, bits, 0],
        };
        let check = |forces: Vec<Force>| limits.check(Tick(7), &Input::from(forces));
        let tick = Tick(7);
        assert_eq!(check(vec![force(1, 100), force(2, -100)]), Ok(()));
        let strong = check(vec![force(1, 5), force(3, -101)]);
        let max_bits = 100;
        let node = NodeId(3);
        assert_eq!(strong, Err(Rejection::ForceTooLarge { node, max_bits }));
        let many = check(vec![force(1, 1), force(2, 1), force(3, 1)]);
        assert_eq!(many, Err(Rejection::TooManyForces { tick, max: 2 }));
        let command = |len| Input {
            forces: vec![],
            command: vec![9; len],
        };
        assert_eq!(limits.check(tick, &command(3)), Ok(()));
        let long = limits.check(tick, &command(4));
        assert_eq!(
            long,
            Err(Rejection::CommandTooLong {
                tick,
                len: 4,
                max: 3
            })
        );
    }
}
