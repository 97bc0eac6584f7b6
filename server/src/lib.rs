//! springlock-server: the relay that forwards each tick's inputs and compares state hashes.
//!
//! The server never runs the simulation. [`room`] is one match as a plain state machine;
//! the tokio layer around it is being built.

pub mod room;

pub use springlock_net as net;
