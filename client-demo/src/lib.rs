//! The demo game: bots flying lattice ships in a zero-gravity arena, in lockstep over the
//! springlock relay. The library half holds the game (arena, bots, one peer's loop, the local
//! match); `main.rs` is the command line.
//!
//! Without the default `native` feature only [`arena`], [`bots`], [`brace`], [`keys`] and [`view`] are built: the game
//! itself, which needs no threads, sockets or files, for the browser client and for the
//! cross-target runs.
#![forbid(unsafe_code)]

pub mod arena;
pub mod bots;
pub mod brace;
pub mod keys;
#[cfg(feature = "native")]
pub mod local;
#[cfg(feature = "native")]
pub mod peer;
#[cfg(feature = "native")]
pub mod render;
#[cfg(feature = "native")]
pub mod replay;
pub mod view;
#[cfg(feature = "native")]
pub mod web;
