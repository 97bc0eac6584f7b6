//! How a node moves: freely, free of gravity, never, or along a scripted velocity.

use serde::{Deserialize, Serialize};

/// How a node takes part in the step.
///
/// Static and kinematic nodes have infinite mass: their inverse mass is zero, so no force,
/// however large, changes their velocity, and a body that hits them meets a wall rather than a
/// heavy plate it can shove. They still push back: a contact or spring between such a node
/// and a dynamic one moves the dynamic one with the whole force. Their stored mass is kept for
/// when they become dynamic again; the diagnostics (energy, momentum, centre of mass) count
/// them at it.
///
/// Hashed and encoded by [`crate::Snapshot::to_bytes`] as one byte, `0..=3` in the order
/// below; the first two are the bytes the former "anchored" flag had, so hashes and the
/// engine's encoding of older worlds read the same (a self-describing format such as JSON
/// named the field `anchored` and does not).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "u8", try_from = "u8")]
pub enum Mobility {
    /// Moved by forces, gravity among them.
    #[default]
    Dynamic,
    /// Moved by forces, but exempt from gravity (the thesis's anchoring: a space station, a
    /// plate held up by nothing in particular).
    Anchored,
    /// No force and no step moves it: ground, walls. Its velocity is zero. (The tools can
    /// still place it: `translate`, `rotate`, `set_position`.)
    Static,
    /// Moves at its own velocity, which only the game changes between steps (a moving
    /// platform, a paddle): forces act on what it touches, not on it.
    Kinematic,
}

impl Mobility {
    /// Every mobility, in the order of their bytes.
    pub const ALL: [Self; 4] = [Self::Dynamic, Self::Anchored, Self::Static, Self::Kinematic];

    /// Whether gravity pulls on the node.
    pub fn feels_gravity(self) -> bool {
        self == Self::Dynamic
    }

    /// Whether forces change the node's velocity (false: infinite mass).
    pub fn moved_by_forces(self) -> bool {
        matches!(self, Self::Dynamic | Self::Anchored)
    }

    /// The one byte this mobility is hashed and encoded as.
    pub fn to_byte(self) -> u8 {
        self as u8
    }
}

impl From<Mobility> for u8 {
    fn from(m: Mobility) -> u8 {
        m.to_byte()
    }
}

impl TryFrom<u8> for Mobility {
    type Error = UnknownMobility;
    fn try_from(byte: u8) -> Result<Self, UnknownMobility> {
        Self::ALL
            .get(usize::from(byte))
            .copied()
            .ok_or(UnknownMobility(byte))
    }
}

/// A byte that names no [`Mobility`], as in a forged snapshot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("mobility {0} is none of 0 (dynamic), 1 (anchored), 2 (static), 3 (kinematic)")]
pub struct UnknownMobility(pub u8);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_round_trip_and_unknown_bytes_are_refused() {
        for m in Mobility::ALL {
            assert_eq!(Mobility::try_from(m.to_byte()), Ok(m));
        }
        assert_eq!(Mobility::Dynamic.to_byte(), 0);
        assert_eq!(Mobility::Anchored.to_byte(), 1);
        for byte in 4..=u8::MAX {
            assert_eq!(Mobility::try_from(byte), Err(UnknownMobility(byte)));
        }
    }
}
