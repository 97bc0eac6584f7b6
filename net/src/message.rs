//! The messages of the protocol: what a client says to the relay, and what the relay says back.
//!
//! Only inputs, hashes and control cross the wire; every peer simulates on its own. Integers
//! are varint-encoded by the codec, so the common message, an empty input with a hash, is a
//! handful of bytes.

use crate::{Force, Input, InputLimits, NodeId, Part, PartError, PlayerId, Role, Tick, Token};
use serde::{Deserialize, Serialize};

/// The protocol version; a peer of another version is closed with both versions named.
/// (2: rejections, closing reasons and the end of a match are typed; 3: ticks are 64-bit, the relay
/// pings and may change the input delay mid-match; 4: a draining server starts no new match;
/// 5: a hello's settings are bounded, [`CloseReason::SettingsTooLarge`]; 6: a token may bind the
/// match settings, [`CloseReason::SettingsMismatch`], and a spectator starts no match,
/// [`CloseReason::NoSuchMatch`]; 7: an upload may be rejected for want of room,
/// [`Rejection::NoRoom`]; 8: the welcome carries the input limits, [`Welcome::limits`]; 9: an
/// input carries a command beside its forces, [`Input`], the relay drops an idle
/// connection, [`CloseReason::Idle`], and a desync's minority may resync, [`ClientMsg::Resync`].)
pub const PROTOCOL_VERSION: u32 = 9;

/// The most hashes one [`ClientMsg::Hashes`] may carry.
pub const MAX_HASHES_PER_MESSAGE: usize = 512;

/// Longest match id and player name accepted, in bytes.
pub const MAX_NAME_LEN: usize = 64;

/// The largest settings a hello may carry, in bytes. Every welcome repeats the match's
/// settings, so they must leave room in the message every client reads
/// ([`crate::DEFAULT_MAX_MESSAGE`], 1 MiB) for the rest of the welcome, its roster of up to
/// 255 players included.
pub const MAX_SETTINGS_LEN: usize = 64 * 1024;

/// What a client sends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ClientMsg {
    /// The first message of every connection.
    Hello {
        /// [`PROTOCOL_VERSION`] of the client.
        protocol: u32,
        /// The match to join (created by its first valid join).
        match_id: String,
        /// Proof of admission; the player's name is the one it names.
        token: Token,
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
        /// The game's command for the tick, opaque to the relay; usually empty.
        command: Vec<u8>,
        /// `(tick, hash)` of a tick this client has simulated.
        hash: Option<(Tick, u64)>,
    },
    /// State hashes of a run of consecutive ticks, `first` onwards: how a peer catching up
    /// reports hundreds of ticks without hundreds of messages. At most
    /// [`MAX_HASHES_PER_MESSAGE`].
    Hashes {
        /// The tick of the first hash.
        first: Tick,
        /// One hash per tick.
        hashes: Vec<u64>,
    },
    /// Start the match now, with the players present.
    Start,
    /// Part of a state dump of `tick` (the snapshot after that tick's frame), answering
    /// [`ServerMsg::DumpRequest`].
    Dump {
        /// The tick.
        tick: Tick,
        /// The piece of the snapshot bytes.
        part: Part,
    },
    /// Part of this peer's snapshot after `tick`'s frame, answering
    /// [`ServerMsg::CheckpointRequest`]; `hash` is the state hash it claims for it.
    Checkpoint {
        /// The tick.
        tick: Tick,
        /// The claimed state hash of that tick.
        hash: u64,
        /// The piece of the snapshot bytes.
        part: Part,
    },
    /// The checkpoint of `tick` this peer restored does not have its hash: forged or
    /// corrupt. The relay discards it and sends a [`ServerMsg::Fallback`].
    BadCheckpoint {
        /// The checkpoint's tick.
        tick: Tick,
    },
    /// Ask for the dumps the server holds of a desynced tick, and each one still to come.
    /// Answered once per name in a match: asking again, from this connection or a rejoin,
    /// sends nothing.
    FetchDumps {
        /// The tick.
        tick: Tick,
    },
    /// The answer to [`ServerMsg::Ping`], sent as soon as the ping is read.
    Pong {
        /// The ping's nonce.
        nonce: u64,
    },
    /// Leaving for good.
    Leave,
    /// Start again from the match's newest checkpoint: a player the relay found in a
    /// desync's minority, once per name in a match. Answered with [`ServerMsg::Resync`], the
    /// checkpoint's parts and the frames after it (when the first checkpoint is kept, if
    /// none is yet), or [`Rejection::CannotResync`].
    Resync,
}

/// Where a match stands and who is in it, sent on joining.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Welcome {
    /// The slot the server gave this connection (a spectator's is past the players' slots).
    pub player: PlayerId,
    /// Playing or watching, as the token said.
    pub role: Role,
    /// Ticks per second.
    pub tick_rate: u16,
    /// How many ticks after an applied frame the input it calls for is meant for (the relay
    /// may change it later with [`ServerMsg::InputDelay`]).
    pub input_delay: u16,
    /// The match's settings (its first join's).
    pub settings: Vec<u8>,
    /// What one input may push: past it, the relay rejects the input's forces.
    pub limits: InputLimits,
    /// Every player in the match, this one included (spectators are not listed).
    pub roster: Vec<(PlayerId, String)>,
    /// The tick of the next frame (0 before the match starts).
    pub next_tick: Tick,
    /// A checkpoint of this tick follows (as [`ServerMsg::Checkpoint`] parts), then every
    /// frame after it; without one, every frame since tick 0 follows.
    pub checkpoint: Option<Tick>,
}

/// Why the relay closed a connection: a join it did not take, or a connection it dropped.
/// Closing is the end of a connection; a message the relay does not take while the
/// connection goes on is a [`Rejection`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub enum CloseReason {
    /// Protocol versions differ.
    #[error("protocol version {client} is not the server's {server}")]
    Version {
        /// The client's.
        client: u32,
        /// The server's.
        server: u32,
    },
    /// The token was not minted with the server's secret (forged or altered).
    #[error("the token was not minted with this server's secret")]
    BadToken,
    /// The token is for another match.
    #[error("the token is for another match")]
    TokenForOtherMatch,
    /// The token has expired.
    #[error("the token has expired")]
    TokenExpired,
    /// A rejoin with the token of another player than the slot's.
    #[error("that slot belongs to another player")]
    NotYourSlot,
    /// A player of this name is connected already.
    #[error("a player of that name is in the match")]
    NameTaken,
    /// Every slot is taken.
    #[error("every slot of the match is taken")]
    MatchFull,
    /// The match has as many spectators as it admits.
    #[error("the match has all the spectators it admits")]
    SpectatorsFull,
    /// The match has ended.
    #[error("the match is over")]
    MatchOver,
    /// A rejoin named a slot that is not free to rejoin.
    #[error("that slot is not free to rejoin")]
    NoSuchSlot,
    /// The first message was not a hello.
    #[error("the first message must be a hello")]
    NotHello,
    /// The hello did not arrive in time.
    #[error("no hello in time")]
    HelloTimeout,
    /// The match id is empty or too long.
    #[error("the match id must be 1 to {max_len} bytes")]
    BadName {
        /// The longest accepted, in bytes ([`MAX_NAME_LEN`]).
        max_len: usize,
    },
    /// The bytes received are not messages (oversized, garbled); `reason` is for people.
    #[error("unreadable stream: {reason}")]
    Unreadable {
        /// What was wrong.
        reason: String,
    },
    /// The client sent more messages than it may.
    #[error("more than {max_per_second} messages a second")]
    MessageRate {
        /// The limit.
        max_per_second: u32,
    },
    /// The server is at its connection limit or shutting down; or the match cannot bring a
    /// joiner up to date until its next checkpoint (every one held was disputed), or a
    /// spectator reported its checkpoint bad: try again later.
    #[error("the server is unavailable")]
    Unavailable,
    /// The server is draining before it stops: its running matches go on, but it starts no
    /// new one (a game's backend sends new matches to another server).
    #[error("the server is draining and starts no new match")]
    Draining,
    /// The hello's settings are longer than [`MAX_SETTINGS_LEN`].
    #[error("the settings must be at most {max_len} bytes")]
    SettingsTooLarge {
        /// The longest accepted, in bytes.
        max_len: usize,
    },
    /// A spectator's hello for a match that is not running: spectators never start one.
    #[error("no such match is running (a spectator starts none)")]
    NoSuchMatch,
    /// The token names the match's settings (their digest) and the hello's, or the match's,
    /// are other ones.
    #[error("the settings are not the ones the token was minted for")]
    SettingsMismatch,
    /// Nothing arrived from this connection for `seconds`, though the relay pings it twice a
    /// second: it counts as dropped (a player's slot waits for its rejoin).
    #[error("nothing heard for {seconds} s")]
    Idle {
        /// The relay's idle timeout.
        seconds: u32,
    },
}

impl CloseReason {
    /// A short, stable name for the reason, for metrics and logs.
    pub fn kind(&self) -> &'static str {
        match self {
            CloseReason::Version { .. } => "version",
            CloseReason::BadToken => "bad_token",
            CloseReason::TokenForOtherMatch => "token_for_other_match",
            CloseReason::TokenExpired => "token_expired",
            CloseReason::NotYourSlot => "not_your_slot",
            CloseReason::NameTaken => "name_taken",
            CloseReason::MatchFull => "match_full",
            CloseReason::SpectatorsFull => "spectators_full",
            CloseReason::MatchOver => "match_over",
            CloseReason::NoSuchSlot => "no_such_slot",
            CloseReason::NotHello => "not_hello",
            CloseReason::HelloTimeout => "hello_timeout",
            CloseReason::BadName { .. } => "bad_name",
            CloseReason::Unreadable { .. } => "unreadable",
            CloseReason::MessageRate { .. } => "message_rate",
            CloseReason::Unavailable => "unavailable",
            CloseReason::Draining => "draining",
            CloseReason::SettingsTooLarge { .. } => "settings_too_large",
            CloseReason::NoSuchMatch => "no_such_match",
            CloseReason::SettingsMismatch => "settings_mismatch",
            CloseReason::Idle { .. } => "idle",
        }
    }
}

/// Why the relay rejected one message; the connection goes on.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub enum Rejection {
    /// A force component exceeds the match's bound; the input was dropped (a hash riding
    /// along still counts).
    #[error("force on {node} exceeds the bound of {max_bits} bits")]
    ForceTooLarge {
        /// The node pushed.
        node: NodeId,
        /// The largest component accepted, in Q32.32 bits.
        max_bits: i64,
    },
    /// An input for a tick too far ahead; it was dropped.
    #[error("input for {tick} is beyond the window of {window} ticks after {next_tick}")]
    BeyondWindow {
        /// The tick it was for.
        tick: Tick,
        /// The tick of the relay's next frame.
        next_tick: Tick,
        /// How far ahead an input may be.
        window: u64,
    },
    /// More forces for one tick than a player may send; the input was dropped.
    #[error("more than {max} forces for {tick}")]
    TooManyForces {
        /// The tick the forces were for.
        tick: Tick,
        /// The most forces a player may send for one tick.
        max: u32,
    },
    /// A dump nobody asked for.
    #[error("no dump was asked for {tick}")]
    NoDumpRequested {
        /// The tick of the dump.
        tick: Tick,
    },
    /// A checkpoint upload nobody asked for (of this player, for this tick).
    #[error("no checkpoint was asked for {tick}")]
    NoCheckpointRequested {
        /// The tick of the upload.
        tick: Tick,
    },
    /// The hash claimed for an uploaded checkpoint is not the tick's majority hash.
    #[error("the checkpoint of {tick} does not claim the tick's agreed hash")]
    WrongCheckpointHash {
        /// The tick of the upload.
        tick: Tick,
    },
    /// A part of an upload was rejected, and the upload with it.
    #[error("upload of {tick}: {error}")]
    BadPart {
        /// The tick of the upload.
        tick: Tick,
        /// What was wrong.
        error: PartError,
    },
    /// More hashes in one message than [`MAX_HASHES_PER_MESSAGE`]; none was taken.
    #[error("more than {max} hashes in one message")]
    TooManyHashes {
        /// The most accepted.
        max: usize,
    },
    /// A hello on a connection that has joined.
    #[error("already joined")]
    AlreadyJoined,
    /// Forces, a start, a dump or a checkpoint from a spectator: spectators only watch (one
    /// that disputes a checkpoint is closed with [`CloseReason::Unavailable`] instead, and comes back
    /// later).
    #[error("spectators send no inputs")]
    Spectating,
    /// An upload (a checkpoint or a dump) the relay has no room for now: the checkpoints and
    /// dumps of all its matches fill its budget (dumps may fill half of it). The match goes
    /// on; a checkpoint is asked for again at the next interval.
    #[error("upload of {tick}: the relay has no room for {total} bytes now")]
    NoRoom {
        /// The tick of the upload.
        tick: Tick,
        /// The upload's announced size.
        total: u32,
    },
    /// A command longer than [`InputLimits::max_command_bytes`]; the input was dropped.
    #[error("a command of {len} bytes for {tick}, over the limit of {max}")]
    CommandTooLong {
        /// The tick the input was for.
        tick: Tick,
        /// The command's length.
        len: usize,
        /// The longest command accepted.
        max: u16,
    },
    /// A resync the relay cannot give: this player is not in a desync's minority, or it
    /// has resynced once in this match already. (Asked before any checkpoint is held, it
    /// is granted with the first.)
    #[error("no resync: not in a desync's minority, or resynced once already")]
    CannotResync,
    /// A second command for one tick (a late input moved onto a tick that holds one): one
    /// command per player per tick; the input was dropped.
    #[error("{tick} holds this player's command already")]
    CommandTaken {
        /// The tick that holds it.
        tick: Tick,
    },
}

/// Why a match ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub enum EndReason {
    /// Nobody was connected any more (every player left or dropped).
    #[error("every player left")]
    EveryoneLeft,
    /// The match reached the server's tick limit.
    #[error("the tick limit was reached")]
    TickLimit,
    /// The server is shutting down.
    #[error("the server is shutting down")]
    ServerShutdown,
}

/// Hashes of one tick disagree: who computed what.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Desync {
    /// The first tick found to differ.
    pub tick: Tick,
    /// The players grouped by the hash they reported, largest group first (ties: the group
    /// holding the smallest player id first).
    pub groups: Vec<Vec<PlayerId>>,
}

impl Desync {
    /// Whether one hash is held by more players than any other.
    pub fn has_majority(&self) -> bool {
        match &self.groups[..] {
            [first, second, ..] => first.len() > second.len(),
            _ => true,
        }
    }

    /// The players who differ from the majority; with no majority, every player.
    pub fn disagreeing(&self) -> Vec<PlayerId> {
        let skip = usize::from(self.has_majority());
        let mut players: Vec<PlayerId> = self.groups.iter().skip(skip).flatten().copied().collect();
        players.sort();
        players
    }
}

/// What the server sends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ServerMsg {
    /// Admitted.
    Welcome(Welcome),
    /// The relay closes the connection (a join it does not take, or a connection it drops),
    /// saying why; nothing follows.
    Closing(CloseReason),
    /// Every player's input for `tick`, sorted by player id.
    Frame {
        /// The tick.
        tick: Tick,
        /// Inputs, by player id; players with no input are absent.
        inputs: Vec<(PlayerId, Input)>,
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
    /// Hashes of a tick disagree (announced once per match, for the first such tick).
    Desync(Desync),
    /// Please send a state dump of `tick`.
    DumpRequest {
        /// The tick.
        tick: Tick,
    },
    /// Part of a dump another player uploaded.
    Dump {
        /// Whose.
        player: PlayerId,
        /// Of which tick.
        tick: Tick,
        /// The piece of the snapshot bytes.
        part: Part,
    },
    /// Please upload your snapshot after `tick`'s frame ([`ClientMsg::Checkpoint`]): the
    /// match's next checkpoint, once its hash is confirmed by the majority.
    CheckpointRequest {
        /// The tick.
        tick: Tick,
    },
    /// Part of the match's checkpoint after `tick`'s frame, for a joiner to restore; `hash`
    /// is the majority-confirmed state hash the restored world must have.
    Checkpoint {
        /// The tick.
        tick: Tick,
        /// The confirmed hash.
        hash: u64,
        /// The piece of the snapshot bytes.
        part: Part,
    },
    /// The checkpoint this joiner disputed is gone: start again from `checkpoint` (its parts
    /// follow), or from tick 0 if `None`; the frames after it follow.
    Fallback {
        /// The checkpoint to restore instead.
        checkpoint: Option<Tick>,
    },
    /// A joiner found a checkpoint's hash wrong: the relay discarded it. Either the uploader
    /// sent a forged or corrupt snapshot, or the reporter lies; both are named.
    CheckpointDisputed {
        /// The checkpoint's tick.
        tick: Tick,
        /// Who uploaded it.
        uploader: PlayerId,
        /// Who reported it.
        reporter: PlayerId,
    },
    /// A message of this player's was rejected; the connection goes on.
    Rejected(Rejection),
    /// A round-trip probe: answer with [`ClientMsg::Pong`] at once. The relay measures each
    /// player's round trip this way, to choose the match's input delay.
    Ping {
        /// Echo it in the pong.
        nonce: u64,
        /// This player's smoothed round trip as the relay measured it so far, in microseconds.
        rtt_us: Option<u32>,
    },
    /// From the frame of `from` on, this peer owes its input `delay` ticks ahead. Each
    /// player's delay follows its own round trip; announced ahead of `from`, so that the
    /// switch lines up with the frames.
    InputDelay {
        /// The first tick the delay applies to.
        from: Tick,
        /// The new delay, in ticks.
        delay: u16,
    },
    /// The match is over; the connection closes after this.
    MatchEnded(EndReason),
    /// The answer to [`ClientMsg::Resync`]: rewind to the checkpoint of `checkpoint` (its
    /// parts follow, then the frames after it); this player's hashes count again from there.
    Resync {
        /// The checkpoint to restore.
        checkpoint: Tick,
    },
}
