//! The messages of the protocol: what a client says to the relay, and what the relay says back.
//!
//! Only inputs, hashes and control cross the wire; every peer simulates on its own. Integers
//! are varint-encoded by the codec, so the common message, an empty input with a hash, is a
//! handful of bytes.

use serde::{Deserialize, Serialize};
pub use springlock_sim::NodeId;

/// The protocol version; a peer of another version is refused with both versions named.
pub const PROTOCOL_VERSION: u32 = 1;

/// Longest match id, player name and error text accepted, in bytes.
pub const MAX_NAME_LEN: usize = 64;

/// A simulation tick number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Tick(pub u32);

impl Tick {
    /// The tick `n` later, saturating.
    pub fn plus(self, n: u32) -> Tick {
        Tick(self.0.saturating_add(n))
    }
}

/// A player's slot in a match, assigned by the server.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PlayerId(pub u8);

/// A join token: an HMAC of the match id under the server's secret, minted by the game's
/// backend (or `springlock-server token`).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Token(pub [u8; 32]);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(..)")
    }
}

/// One push on one node for one tick: the node's stable id and the force's raw Q32.32 bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Force {
    /// The node pushed.
    pub node: NodeId,
    /// The force, as [`springlock_sim::Fixed`] bits per axis.
    pub bits: [i64; 3],
}

/// Turns a force's wire bits back into a vector.
pub trait Vec3Bits {
    /// The force as fixed-point values.
    fn to_vec3(&self) -> springlock_sim::Vec3<springlock_sim::Fixed>;
}

impl Vec3Bits for [i64; 3] {
    fn to_vec3(&self) -> springlock_sim::Vec3<springlock_sim::Fixed> {
        let f = springlock_sim::Fixed::from_bits;
        springlock_sim::Vec3::new(f(self[0]), f(self[1]), f(self[2]))
    }
}

/// What a client sends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ClientMsg {
    /// The first message of every connection.
    Hello {
        /// [`PROTOCOL_VERSION`] of the client.
        protocol: u32,
        /// The match to join (created by its first valid join).
        match_id: String,
        /// Proof of admission.
        token: Token,
        /// Display name.
        name: String,
        /// The game's scenario and seed, opaque to the server; the first join's is the
        /// match's, later joins may send it empty.
        settings: Vec<u8>,
        /// To rejoin after a drop: the slot held before.
        rejoin: Option<PlayerId>,
    },
    /// This player's input for `tick`, and its state hash of an earlier tick.
    Input {
        /// The tick the input is for.
        tick: Tick,
        /// The pushes; usually none.
        forces: Vec<Force>,
        /// `(tick, hash)` of a tick this client has simulated.
        hash: Option<(Tick, u64)>,
    },
    /// Start the match now, with the players present.
    Start,
    /// A state dump of `tick`, answering [`ServerMsg::DumpRequest`].
    Dump {
        /// The tick it was taken at.
        tick: Tick,
        /// The snapshot bytes.
        bytes: Vec<u8>,
    },
    /// Ask for the dumps the server holds of a desynced tick.
    FetchDumps {
        /// The tick.
        tick: Tick,
    },
    /// Round-trip probe.
    Ping {
        /// Echoed back.
        nonce: u64,
    },
    /// Leaving for good.
    Leave,
}

/// Where a match stands and who is in it, sent on joining.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Welcome {
    /// The slot the server gave this connection.
    pub player: PlayerId,
    /// Ticks per second.
    pub tick_rate: u16,
    /// How many ticks ahead of the current one inputs are scheduled.
    pub input_delay: u16,
    /// The match's settings (its first join's).
    pub settings: Vec<u8>,
    /// Everyone in the match, this player included.
    pub roster: Vec<(PlayerId, String)>,
    /// The tick of the next frame (0 before the match starts); every earlier frame follows.
    pub next_tick: Tick,
}

/// Why a connection was refused or closed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Refusal {
    /// Protocol versions differ.
    Version {
        /// The client's.
        client: u32,
        /// The server's.
        server: u32,
    },
    /// The token is not valid for this match.
    BadToken,
    /// Every slot is taken.
    MatchFull,
    /// The match has ended.
    MatchOver,
    /// A rejoin named a slot that is not free to rejoin.
    NoSuchSlot,
    /// The first message was not a hello, or a name or id was malformed or too long.
    BadHello(String),
    /// The server is at its connection limit or shutting down.
    Unavailable,
}

/// What the server sends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ServerMsg {
    /// Admitted.
    Welcome(Welcome),
    /// Not admitted, or thrown out; the connection closes after this.
    Refused(Refusal),
    /// Every player's input for `tick`, sorted by player id.
    Frame {
        /// The tick.
        tick: Tick,
        /// Inputs, by player id; players with no input are absent.
        inputs: Vec<(PlayerId, Vec<Force>)>,
    },
    /// Your input for `requested` arrived late and was scheduled for `scheduled`.
    InputMoved {
        /// The tick it was sent for.
        requested: Tick,
        /// The tick it will be applied at.
        scheduled: Tick,
    },
    /// Someone joined.
    PlayerJoined(PlayerId, String),
    /// Someone left or dropped.
    PlayerLeft(PlayerId),
    /// Someone came back to their slot.
    PlayerRejoined(PlayerId),
    /// Hashes of `tick` disagree: these players differ from the majority.
    Desync {
        /// The first tick found to differ.
        tick: Tick,
        /// The players whose hash differs from the majority's.
        disagreeing: Vec<PlayerId>,
    },
    /// Please send a state dump of `tick`.
    DumpRequest {
        /// The tick.
        tick: Tick,
    },
    /// A dump another player uploaded.
    Dump {
        /// Whose.
        player: PlayerId,
        /// Of which tick.
        tick: Tick,
        /// The snapshot bytes.
        bytes: Vec<u8>,
    },
    /// A message was rejected, but the connection goes on.
    Error(String),
    /// Answer to a ping.
    Pong {
        /// The ping's nonce.
        nonce: u64,
    },
    /// The match is over; the connection closes after this.
    MatchEnded(String),
}
