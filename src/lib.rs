#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

#[cfg(feature = "harness")]
pub mod harness;

/// The wire protocol and client session.
pub use springlock_net as net;
/// The deterministic fixed-point mass-spring engine.
pub use springlock_sim as sim;
