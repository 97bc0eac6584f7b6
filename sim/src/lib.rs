//! springlock-sim: a deterministic mass-spring engine for soft, breakable bodies.
//!
//! The world is point masses (nodes) joined by springs, grouped into structures (bodies), as
//! in the modular engine this design comes from. A [`Simulation`] steps a [`World`] through
//! a [`Pipeline`] of [`Effect`]s: springs, gravity, external forces, an integrator, and any
//! effect of your own. On the [`Fixed`] scalar every step is integer arithmetic, so every
//! peer computes the same bits on every platform and in any node order, and
//! [`World::state_hash`] tells in 64 bits whether two peers agree. A simulation may step on
//! several threads ([`Simulation::with_threads`]): its force sums wrap, so they do not depend
//! on how they are split, and the bits are the same on any number of threads.
//!
//! ```
//! use springlock_sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};
//!
//! let mut world = World::new(Fixed::from_ratio(1, 60))?;
//! let springs = SpringParams::new(Fixed::from_int(500), Fixed::from_int(2));
//! let cube = world.add_lattice(&Lattice::new([3, 3, 3], Fixed::ONE, Fixed::ONE, springs))?;
//! let mut sim = Simulation::standard(world, Vec3::from_int(0, -10, 0))?;
//! let corner = cube.at(2, 2, 2).unwrap();
//! sim.world_mut().apply_force(corner, Vec3::from_int(50, 0, 0))?;
//! sim.run(60);
//! assert_eq!(sim.world().tick(), springlock_sim::Tick(60));
//! println!("hash after one second: {:016x}", sim.state_hash());
//! # Ok::<(), springlock_sim::Error>(())
//! ```
//!
//! # Features
//!
//! Both are off by default; a game needs neither.
//!
//! - `fixtures`: test kit for tests, benches and tooling. The reference scenes
//!   (`scenarios`, whose hashes the golden tests pin), `Perturb` (an effect that makes one
//!   peer deliberately desync by one ulp, to test that desyncs are caught and traced) and
//!   `exact` (the exact integer roots behind [`Fixed`]).
//! - `experiments`: the thesis's five experiments (`experiments`), as functions returning
//!   their measurements. Enables `fixtures`.

#![cfg_attr(docsrs, feature(doc_cfg))]

pub mod broad_phase;
mod build;
mod columns;
mod diagnostics;
mod diff;
mod edit;
mod error;
mod events;
#[cfg(feature = "experiments")]
#[cfg_attr(docsrs, doc(cfg(feature = "experiments")))]
pub mod experiments;
mod hash;
mod ids;
mod mobility;
mod nodes;
mod parallel;
mod save;
mod scalar;
#[cfg(feature = "fixtures")]
#[cfg_attr(docsrs, doc(cfg(feature = "fixtures")))]
pub mod scenarios;
mod shared;
mod simulation;
mod snapshot;
mod split;
mod springs;
mod step;
mod structures;
mod sync_test;
mod tick;
mod trace;
mod vec3;
mod wire;
mod world;

pub use build::{Bracing, Lattice, LatticeNodes, Rotation};
pub use columns::{Column, ColumnValue};
pub use diff::Difference;
pub use error::{Error, SnapshotError};
pub use events::{Break, Contact, Split, StepEvents};
pub use ids::{MAX_IDS, NodeId, SpringId, StructureId};
pub use mobility::{Mobility, UnknownMobility};
pub use nodes::{Kinematics, Nodes};
pub use save::{EffectState, Save};
pub use scalar::{Fixed, Scalar};
pub use simulation::Simulation;
pub use snapshot::{MAX_SNAPSHOT_BYTES, SNAPSHOT_FORMAT, Snapshot};
pub use springs::{SpringParams, Springs};
#[cfg(feature = "fixtures")]
#[cfg_attr(docsrs, doc(cfg(feature = "fixtures")))]
pub use step::Perturb;
pub use step::{
    Collisions, Destruction, Effect, ExplicitEuler, ExternalForces, Gravity, Pipeline,
    SpringForces, Stage, SymplecticEuler, pair_force,
};
pub use structures::Structures;
pub use sync_test::{DEFAULT_SYNC_TEST_DEPTH, SyncTestError, sync_test};
pub use tick::Tick;
pub use trace::{
    MAX_TRACE_BYTES, MAX_TRACE_EFFECTS, MAX_TRACE_NAME_BYTES, StepTrace, TraceDifference,
    TraceError,
};
pub use vec3::Vec3;
pub use wire::{MAX_BOUNDED_INPUT, decode_bounded};
pub use world::{Node, World};

/// The exact integer roots behind [`Fixed`]'s `sqrt`, `hypot3` and `recip`, for testing.
#[cfg(feature = "fixtures")]
#[cfg_attr(docsrs, doc(cfg(feature = "fixtures")))]
pub mod exact {
    pub use crate::scalar::{hypot3_bits, isqrt_u128, recip_bits};
}
