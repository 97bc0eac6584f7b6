//! springlock-net: the wire protocol between peers and the relay, and the client session.
//!
//! Only the player's force inputs cross the wire; every peer runs [`springlock_sim`] itself.
//! The messages, codec and session are being built; today this crate only fixes the
//! dependency direction `sim <- net <- server, client-demo`.

pub use springlock_sim as sim;
