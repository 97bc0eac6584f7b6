//! The demo game: bots flying lattice ships in a zero-gravity arena, in lockstep over the
//! springlock relay. The library half holds the game (arena, bots, one peer's loop, the local
//! match); `main.rs` is the command line.

pub mod arena;
pub mod bots;
pub mod local;
pub mod peer;
pub mod render;
pub mod replay;
