//! springlock-server: the relay that forwards each tick's inputs and compares state hashes.
//!
//! The server never runs the simulation. A [`Match`] is one match as a plain state machine
//! (joins, the players' messages, the clock in; messages and replay [`Record`]s out); a task
//! per match owns one and runs its clock; a task per connection does the handshake and relays
//! between the socket and the match; [`run`] accepts connections under a limit and shuts
//! everything down cleanly. [`ReplayWriter`] and [`Replay`] write and read replay files.
#![forbid(unsafe_code)]

mod admin;
mod admission;
mod admit;
#[cfg(feature = "agones")]
mod agones;
mod checkpoints;
mod config;
mod connection;
mod duration_histogram;
mod frames;
mod handshakes;
mod hashes;
pub mod http;
mod input_delay;
mod listener;
mod match_state;
mod match_task;
mod options;
mod payload_budget;
mod piece;
mod queue;
mod quic;
mod quic_route;
mod quic_stream;
mod registry;
mod replay;
mod replay_thread;
mod rtt;
mod server;
mod shards;
mod shared_socket;
mod spectators;
mod stats;
mod tls;
mod to_match;
mod upkeep;
mod websocket;
mod ws_socket;

pub use config::{Redacted, ServerConfig};
pub use duration_histogram::DurationHistogram;
pub use input_delay::DelayPolicy;
pub use listener::{Listener, Socket};
pub use match_state::{Held, Match, MatchConfig, Out, Phase, To};
pub use options::{LogFormat, MIN_SECRET_LEN, OptionsError, Overrides, ServerOptions};
pub use payload_budget::PayloadBudget;
pub use quic::Quic;
pub use quic_stream::QuicStream;
pub use replay::{
    Header, REPLAY_FORMAT, REPLAY_MAGIC, Record, Replay, ReplayError, ReplayWriter,
    replay_file_name,
};
pub use server::{run, run_signalled};
pub use stats::{Reason, Stats};
pub use tls::{Movable, Tls, TlsConfigError};
pub use websocket::WS_READ_BUFFER;
