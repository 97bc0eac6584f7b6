//! springlock-server: the relay that forwards each tick's inputs and compares state hashes.
//!
//! The server never runs the simulation. The relay itself is being built; the binary
//! refuses to start until it exists rather than pretend to serve.

pub use springlock_net as net;
