//! Modelling tools (the thesis's `StructureHelper` and `NodeHelper`): generate lattices, move
//! and rotate nodes, join structures, fix a deformed shape as the new rest shape.
//!
//! Every tool visits nodes in id order, so what it creates (and the ids it issues) does not
//! depend on how the world happens to be stored.

mod join;
mod lattice;
mod shape;
mod transform;

pub use lattice::{Bracing, Lattice, LatticeNodes};
pub use transform::Rotation;
