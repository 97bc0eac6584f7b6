//! The keyboard as a thruster: the held arrow or WASD keys give a direction in the top view,
//! and the space bar braces the ship. Keys are named by their physical position as the web's
//! `KeyboardEvent.code` names them ("KeyW", "ArrowUp", "Space"), the names Bevy's `KeyCode`
//! prints, so the browser and the Bevy game share this.

use crate::bots::THRUST;

/// The direction keys held down.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Keys {
    left: bool,
    right: bool,
    up: bool,
    down: bool,
    /// The space bar went down since the last [`Keys::take_brace`].
    brace: bool,
}

impl Keys {
    /// A key went down or up (`KeyboardEvent.code`); whether it is one of ours.
    pub fn set(&mut self, code: &str, down: bool) -> bool {
        let key = match code {
            "ArrowLeft" | "KeyA" => &mut self.left,
            "ArrowRight" | "KeyD" => &mut self.right,
            "ArrowUp" | "KeyW" => &mut self.up,
            "ArrowDown" | "KeyS" => &mut self.down,
            "Space" => {
                self.brace |= down;
                return true;
            }
            _ => return false,
        };
        *key = down;
        true
    }

    /// Lets go of every key: the window lost focus, and the keys' ups will not come.
    pub fn release_all(&mut self) {
        *self = Self::default();
    }

    /// Whether a brace was asked for since the last call.
    pub fn take_brace(&mut self) -> bool {
        std::mem::take(&mut self.brace)
    }

    /// Newtons on each thruster node: full thrust towards the held direction (diagonals
    /// too), none when no key or two opposite keys are held. Up is the picture's up, −z.
    pub fn thrust(&self) -> Option<[f64; 3]> {
        let axis = |minus: bool, plus: bool| f64::from(i8::from(plus) - i8::from(minus));
        let (x, z) = (axis(self.left, self.right), axis(self.up, self.down));
        let len = x.hypot(z);
        (len > 0.0).then(|| [THRUST * x / len, 0.0, THRUST * z / len])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_keys_push_at_full_thrust_in_their_direction() {
        let mut keys = Keys::default();
        assert_eq!(keys.thrust(), None);
        assert!(keys.set("ArrowUp", true));
        assert_eq!(keys.thrust(), Some([0.0, 0.0, -THRUST]));
        assert!(keys.set("KeyD", true));
        let [x, _, z] = keys.thrust().unwrap();
        assert!((x.hypot(z) - THRUST).abs() < 1e-9 && x > 0.0 && z < 0.0);
        assert!(keys.set("KeyS", true), "down against up");
        assert_eq!(keys.thrust(), Some([THRUST, 0.0, 0.0]));
        keys.set("KeyD", false);
        assert_eq!(keys.thrust(), None, "opposite keys cancel");
        assert!(!keys.set("KeyQ", true));
        keys.set("KeyD", true);
        keys.release_all();
        assert_eq!(keys.thrust(), None);
    }

    #[test]
    fn the_space_bar_asks_for_one_brace() {
        let mut keys = Keys::default();
        assert!(!keys.take_brace());
        assert!(keys.set("Space", true));
        assert!(keys.set("Space", false));
        assert_eq!(keys.thrust(), None, "bracing is no thrust");
        assert!(keys.take_brace());
        assert!(!keys.take_brace(), "once");
    }
}
