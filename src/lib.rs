//! springlock: deterministic lockstep multiplayer for soft-body, destructible physics.
//!
//! This facade re-exports the workspace's crates so a game needs one dependency:
//! [`sim`] is the fixed-point mass-spring engine, [`net`] the wire protocol and client.

pub use springlock_net as net;
pub use springlock_sim as sim;
