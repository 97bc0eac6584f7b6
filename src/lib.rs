#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

#[cfg(feature = "harness")]
pub mod harness;

/// The wire protocol and client session.
pub use springlock_net as net;
/// The deterministic fixed-point mass-spring engine.
pub use springlock_sim as sim;

/// The guides under `docs/` that hold code, run as doctests so that their code stays true.
#[cfg(doctest)]
mod guides {
    #[doc = include_str!("../docs/embedding.md")]
    struct Embedding;
    #[doc = include_str!("../docs/hosting.md")]
    struct Hosting;
}
