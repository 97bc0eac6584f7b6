//! springlock-server: the relay that forwards each tick's inputs and compares state hashes.
//!
//! The server never runs the simulation. [`room`] is one match as a plain state machine; a
//! task per match owns one and runs its clock; a task per connection does the handshake and
//! relays between the socket and the match; [`run`] accepts connections under a limit and
//! shuts everything down cleanly. [`auth`] mints and checks join tokens, [`replay`] writes
//! and reads replay files.

pub mod auth;
mod config;
mod connection;
pub mod replay;
pub mod room;
mod room_task;
mod server;

pub use config::{ServerConfig, Stats};
pub use room_task::replay_file_name;
pub use server::run;
pub use springlock_net as net;
