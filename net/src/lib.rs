//! springlock-net: the wire protocol between peers and the relay, and the client a game
//! embeds.
//!
//! Only the players' force inputs and state hashes cross the wire; every peer runs
//! [`springlock_sim`] itself. [`ClientMsg`] and [`ServerMsg`] are what is said, [`Codec`] how
//! it is framed, a [`Transport`] how it travels; [`Session`] is the poll-based client, and
//! [`Lockstep`] runs the simulation in step with it. [`Token`]s are minted by a game's backend
//! and checked by the relay, both with this crate.
//!
//! Words, each with one meaning here:
//! - a **tick** is one step of the simulation; a **frame** is a tick's inputs as the relay
//!   sealed them ([`ServerMsg::Frame`], [`Event::Frame`]), never a picture on a screen (a
//!   game *redraws*, at the display's rate);
//! - **settings** are the match settings: the bytes in the hello and the welcome that every
//!   peer builds its world from (a server's own knobs are its options);
//! - a player's **slot** is its [`PlayerId`] in a match (a node's place in storage is its row);
//! - the relay **closes** a connection with a [`CloseReason`] (a join it does not take, or a
//!   connection it drops), which a game sees as [`Event::Disconnected`]`(`[`Disconnect::Closed`]`)`;
//!   it **rejects** one message with a [`Rejection`] ([`Event::Rejected`]) and the
//!   connection goes on; [`Lockstep::push_input`] returns an [`InputError`] for what it will
//!   not send;
//! - a saved state *of tick t* (a checkpoint, a dump, a keyframe) is the world after tick t's
//!   frame, as `springlock_sim`'s `Save::after` names it; the relay's side of that exchange
//!   is [`Event::Transfer`], which a [`Lockstep`] settles itself.
//!
//! Features: `tokio-codec` makes [`Codec`] a tokio-util `Decoder`/`Encoder` (the relay uses
//! it); `tls` adds TLS to the TCP transport (`TcpTransport::connect_tls`, `TlsClient`: a
//! relay's certificate checked against roots, or pinned by its [`Fingerprint`]); `quic`
//! adds `QuicTransport` (the protocol on a QUIC stream, inputs and frames as datagrams beside
//! it, the wire in [`datagram`]; driven by a thread of its own).
#![forbid(unsafe_code)]

mod apply;
mod codec;
mod correction;
pub mod datagram;
mod dump;
mod error;
mod fingerprint;
mod force;
mod history;
mod ids;
mod input;
mod input_limits;
mod lockstep;
mod message;
mod ownership;
mod parts;
mod prediction;
mod route;
mod session;
mod smoothing;
mod sync_check;
mod token;
mod transport;
mod unacked;

pub use apply::{InputStats, apply_frame};
pub use codec::{
    Codec, DEFAULT_MAX_MESSAGE, Traffic, encoded_len, framed_len, framed_part, whole_messages,
};
pub use correction::Correction;
pub use dump::{Comparison, DesyncReport, Dump, DumpError, diff_dumps};
pub use error::Error;
pub use fingerprint::{BadFingerprint, Fingerprint};
pub use force::Force;
pub use history::{DEFAULT_HISTORY_BYTES, KEYFRAME_EVERY};
pub use ids::{NodeId, PlayerId, Tick};
pub use input::{CommandRule, Input, ignore_commands};
pub use input_limits::InputLimits;
pub use lockstep::{DEFAULT_HISTORY, InputError, Lockstep};
pub use message::{
    ClientMsg, CloseReason, Desync, EndReason, MAX_HASHES_PER_MESSAGE, MAX_NAME_LEN,
    MAX_SETTINGS_LEN, PROTOCOL_VERSION, Rejection, ServerMsg, Welcome,
};
pub use ownership::{OWNER_COLUMN, Owners};
pub use parts::{Assembly, MAX_PART, Part, PartError, split};
pub use prediction::{
    DEFAULT_PREDICTION_WINDOW, Prediction, PredictionStats, Predictor, RepeatForces,
};
pub use route::{ROUTE_KEY_LEN, route_key};
pub use session::{DEFAULT_SILENCE_TIMEOUT, Disconnect, Event, JoinRequest, Session, Transfer};
pub use smoothing::{DEFAULT_HALF_LIFE, DEFAULT_SNAP, Smoothing};
pub use sync_check::SyncFailure;
pub use token::{BadTokenText, Role, Token, TokenError, settings_digest};
#[cfg(all(target_family = "wasm", target_os = "unknown"))]
pub use transport::WebSocketTransport;
pub use transport::{MaybeSend, MemoryRelay, MemoryTransport, QUIC_ALPN, Transport};
#[cfg(all(feature = "quic", not(target_family = "wasm")))]
pub use transport::{
    QuicClient, QuicOptions, QuicSend, QuicTransport, quic_client_config, quic_transport_config,
};
#[cfg(not(target_family = "wasm"))]
pub use transport::{TcpTransport, tcp_keepalive};
#[cfg(all(feature = "tls", not(target_family = "wasm")))]
pub use transport::{TlsClient, TlsSetupError, certificate_host, tls_provider};

/// The relay's codec: reads client messages, writes server messages.
pub type ServerCodec = Codec<ClientMsg, ServerMsg>;
/// The client's codec.
pub type ClientCodec = Codec<ServerMsg, ClientMsg>;
