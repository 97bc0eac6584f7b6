//! The client session a game embeds: engine-agnostic and poll-based.
//!
//! The game calls [`Session::poll`] from its own loop and reads [`Event`]s; it sends its
//! inputs with [`Session::send_input`] and its state hashes with [`Session::report_hash`]
//! (which rides along with the next input, so an idle tick is one small message).

use crate::{
    Assembly, ClientMsg, CloseReason, Desync, EndReason, Error, Input, MAX_HASHES_PER_MESSAGE,
    PROTOCOL_VERSION, Part, PlayerId, Rejection, ServerMsg, Tick, Token, Traffic, Transport,
    Welcome, split,
};
use bytes::Bytes;
use std::collections::BTreeMap;
use std::time::Duration;
// The browser has no monotonic clock behind `std::time::Instant`; web-time is std's on native.
use web_time::Instant;

/// How to join a match.
#[derive(Clone, Debug)]
pub struct JoinRequest {
    /// The match id.
    pub match_id: String,
    /// The join token from the game's backend; the player plays under the name it names.
    pub token: Token,
    /// The match settings, for the match's first join: at most [`crate::MAX_SETTINGS_LEN`]
    /// bytes (the relay closes a join with more).
    pub settings: Vec<u8>,
    /// The slot to take back, after a drop.
    pub rejoin: Option<PlayerId>,
}

/// Why a session's connection is gone: the one end of every connection, whoever ended it.
/// New reasons may come in a minor release: match with a catch-all arm.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Disconnect {
    /// The relay closed the connection, saying why: it did not take the join, or it dropped
    /// the connection. [`Disconnect::may_rejoin`] says whether coming back can help.
    #[error("closed by the relay: {0}")]
    Closed(CloseReason),
    /// The transport failed, or the relay went away without a word; the error, for people.
    #[error("connection lost: {0}")]
    Lost(String),
    /// No welcome within the join's timeout.
    #[error("no welcome from the relay within {0:?}")]
    NoWelcome(Duration),
    /// The relay sent something else before its welcome.
    #[error("the relay spoke before its welcome")]
    Unexpected,
    /// Nothing arrived for this long after the welcome, though the relay pings twice a
    /// second: the link is dead (a half-open connection the kernel has not noticed), and it
    /// is dropped so that the game can rejoin.
    #[error("nothing heard from the relay for {0:?}")]
    Silent(Duration),
}

impl Disconnect {
    /// Whether a rejoin (with the same token, or a fresh one for a token's own faults) may
    /// find the match again: false once the match is over, for a version or a settings
    /// mismatch, and for a join the match has no room for.
    pub fn may_rejoin(&self) -> bool {
        !matches!(
            self,
            Disconnect::Closed(
                CloseReason::MatchOver
                    | CloseReason::Version { .. }
                    | CloseReason::SettingsMismatch
                    | CloseReason::SettingsTooLarge { .. }
                    | CloseReason::MatchFull
                    | CloseReason::SpectatorsFull
                    | CloseReason::NoSuchMatch
                    | CloseReason::BadName { .. }
            )
        )
    }
}

/// What happened, as the game sees it: the match's events, and in [`Event::Transfer`] the
/// saved-state exchange a [`crate::Lockstep`] settles by itself. New events may come in a
/// minor release: match with a catch-all arm.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Event {
    /// Admitted: the slot, the tick rate, the settings to build the world from, and where the
    /// match stands. Always the last event of its poll, so that the game can build its world
    /// before the first frame arrives.
    Welcome(Welcome),
    /// Every player's input for a tick: apply, then step.
    Frame(Tick, Vec<(PlayerId, Input)>),
    /// A player joined.
    PlayerJoined(PlayerId, String),
    /// A player left or dropped.
    PlayerLeft(PlayerId),
    /// A player came back.
    PlayerRejoined(PlayerId),
    /// From tick `from` on, inputs are owed `delay` ticks ahead (the relay changed the
    /// match's input delay; [`Session::input_delay`] follows it).
    InputDelay {
        /// The first tick the new delay applies to.
        from: Tick,
        /// Ticks between an applied frame and the tick of the input it calls for.
        delay: u16,
    },
    /// Our input for `requested` will apply at `scheduled`.
    InputMoved {
        /// Sent for.
        requested: Tick,
        /// Applied at.
        scheduled: Tick,
    },
    /// Hashes disagreed: the tick, and who computed what.
    Desync(Desync),
    /// The desync traced to its cause from both sides' dumps: made by [`crate::Lockstep`]
    /// (a bare session never emits it), once per match.
    DesyncReport(Box<crate::DesyncReport>),
    /// Saved state asked for or sent by the relay: what a [`crate::Lockstep`] settles
    /// itself (it answers, restores and rewinds, then passes these on for a game to log). A
    /// game on a bare [`Session`] handles them.
    Transfer(Transfer),
    /// The relay rejected a message of ours; the session goes on.
    Rejected(Rejection),
    /// The match is over.
    Ended(EndReason),
    /// The connection is gone (the relay closed it, saying why, or it was lost); the session
    /// is closed, and a rejoin is a new session.
    Disconnected(Disconnect),
    /// A predicting [`crate::Lockstep`]'s update stopped stepping at its cap
    /// ([`crate::Prediction::max_steps_per_update`]): the world drawn is `behind` ticks short of
    /// where it should be (the tick after our newest input, or the window's edge if that is
    /// nearer), and catches up in the next updates. Made by the lockstep, never by a bare
    /// session.
    PredictionCapped {
        /// Ticks short.
        behind: u64,
    },
    /// A [`crate::Lockstep::with_sync_test`] peer stepped a confirmed tick again, from a save
    /// some ticks before it, and got another hash: state a save misses. Made by the lockstep.
    SyncTestFailed(crate::SyncFailure),
}

/// The relay's side of the saved-state exchange: dumps and checkpoints asked of us, and the
/// ones it sends. Every tick named is that of a world *after* the tick's frame. New kinds
/// may come in a minor release.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Transfer {
    /// The relay asks for our dump of the world after `tick`.
    DumpRequested(Tick),
    /// A player's dump of a tick, whole.
    Dump(PlayerId, Tick, Vec<u8>),
    /// The relay asks for our snapshot after `tick`'s frame, as the next checkpoint.
    CheckpointRequested(Tick),
    /// The match's checkpoint after `tick`'s frame, whole; restored, it must hash to `hash`.
    Checkpoint {
        /// The tick.
        tick: Tick,
        /// The majority-confirmed hash.
        hash: u64,
        /// The snapshot bytes.
        bytes: Vec<u8>,
    },
    /// The checkpoint we disputed is gone: restore this one instead, or start from the world
    /// as built.
    Fallback(Option<Tick>),
    /// The relay answers our resync: rewind to the checkpoint of this tick, whose parts and
    /// the frames after it follow.
    Resync(Tick),
    /// A checkpoint was disputed (by `reporter`, uploaded by `uploader`) and discarded.
    CheckpointDisputed {
        /// The checkpoint's tick.
        tick: Tick,
        /// Who uploaded it.
        uploader: PlayerId,
        /// Who found it wrong.
        reporter: PlayerId,
    },
}

/// A connection to one match: joining at first, then joined.
///
/// Nothing here blocks: [`Session::join`] returns at once, and [`Session::poll`] yields the
/// [`Event::Welcome`] (or [`Event::Disconnected`]) when it comes, then the match's events.
pub struct Session {
    transport: Box<dyn Transport>,
    /// `None` until the welcome arrives.
    welcome: Option<Welcome>,
    /// When to give up on a welcome (never, past what the clock can hold), and the timeout.
    join_deadline: (Option<Instant>, Duration),
    /// The input delay from each tick on: the welcome's, then each change announced.
    delays: Vec<(Tick, u16)>,
    /// Our round trip to the relay, as the relay measured it.
    rtt: Option<Duration>,
    /// Hashes reported and not yet sent: a run of consecutive ticks.
    hashes: Vec<(Tick, u64)>,
    sent_this_poll: bool,
    closed: bool,
    /// Why the connection broke while sending, until reported by `poll`: nothing more is
    /// sent, but what the relay sent before it closed (a `MatchEnded`, say) is still read.
    broken: Option<Disconnect>,
    /// Dumps and the checkpoint being received, part by part.
    incoming: BTreeMap<Incoming, Assembly>,
    /// How long the relay may be silent after the welcome before the link counts as dead.
    silence: Option<Duration>,
    /// When the relay was last heard from.
    heard: Instant,
}

/// How long a welcomed session waits without a message before it counts its link as dead
/// ([`Disconnect::Silent`]): ten of the relay's pings.
pub const DEFAULT_SILENCE_TIMEOUT: Duration = Duration::from_secs(5);

/// A payload being received.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Incoming {
    Dump(PlayerId, Tick),
    Checkpoint(Tick, u64),
}

impl Incoming {
    /// Whether this unfinished payload will never be finished once `new` starts: the relay
    /// sends one checkpoint at a time, and a dump of a later tick means that the senders of
    /// an earlier one's went away.
    fn superseded_by(&self, new: &Incoming) -> bool {
        match (self, new) {
            (Incoming::Checkpoint(..), Incoming::Checkpoint(..)) => self != new,
            (Incoming::Dump(_, old), Incoming::Dump(_, tick)) => old < tick,
            _ => false,
        }
    }
}

/// The largest dump or checkpoint a session accepts: the engine's snapshot limit.
const MAX_PAYLOAD: usize = springlock_sim::MAX_SNAPSHOT_BYTES;

impl Session {
    /// Says hello and returns at once. [`Session::poll`] yields [`Event::Welcome`], or
    /// [`Event::Disconnected`] if the relay closes the connection, the transport fails or no
    /// welcome comes within `timeout` (`Duration::MAX` waits for ever).
    pub fn join(transport: Box<dyn Transport>, request: JoinRequest, timeout: Duration) -> Self {
        let mut session = Self {
            transport,
            welcome: None,
            join_deadline: (Instant::now().checked_add(timeout), timeout),
            delays: Vec::new(),
            rtt: None,
            hashes: Vec::new(),
            sent_this_poll: false,
            closed: false,
            broken: None,
            incoming: BTreeMap::new(),
            silence: Some(DEFAULT_SILENCE_TIMEOUT),
            heard: Instant::now(),
        };
        session.send(ClientMsg::Hello {
            protocol: PROTOCOL_VERSION,
            match_id: request.match_id,
            token: request.token,
            settings: request.settings,
            rejoin: request.rejoin,
        });
        session
    }

    /// Counts the link as dead once nothing has arrived for `timeout` after the welcome
    /// (default [`DEFAULT_SILENCE_TIMEOUT`]); `None` never does (a simulation on a virtual
    /// clock, whose relay's pings keep no real time).
    #[must_use]
    pub fn with_silence_timeout(mut self, timeout: Option<Duration>) -> Self {
        self.silence = timeout;
        self
    }

    /// The welcome, once it has come: slot, tick rate, settings, roster, where the match stood.
    pub fn welcome(&self) -> Option<&Welcome> {
        self.welcome.as_ref()
    }
    /// Our slot, once welcomed.
    pub fn player(&self) -> Option<PlayerId> {
        self.welcome.as_ref().map(|w| w.player)
    }
    /// Whether the connection is gone.
    pub fn is_closed(&self) -> bool {
        self.closed
    }
    /// Bytes sent and received over this session's connection.
    pub fn traffic(&self) -> Traffic {
        self.transport.traffic()
    }
    /// Forgets the input-delay changes that no tick from `tick` on needs: all but the latest
    /// one at or before it. [`crate::Lockstep`] calls it as it applies frames, so a long
    /// match's changes do not pile up.
    pub fn forget_delays_before(&mut self, tick: Tick) {
        let applying = self.delays.partition_point(|&(from, _)| from <= tick);
        self.delays.drain(..applying.saturating_sub(1));
    }

    /// How many ticks ahead of the frame of `tick` our input is owed: the welcome's delay,
    /// or the latest change announced for a tick at or before `tick`.
    pub fn input_delay(&self, tick: Tick) -> u16 {
        let applies = self.delays.iter().rev().find(|&&(from, _)| from <= tick);
        let first = self.delays.first();
        applies.or(first).map_or(0, |&(_, delay)| delay)
    }
    /// Our round-trip time to the relay, as the relay last measured it (it pings each
    /// player a few times a second; the session answers in [`Session::poll`]).
    pub fn rtt(&self) -> Option<Duration> {
        self.rtt
    }

    /// Sends our input for `tick`, with the latest reported hash (a longer run of hashes
    /// goes just before it, in one message).
    pub fn send_input(&mut self, tick: Tick, input: impl Into<Input>) {
        if self.hashes.len() > 1 {
            self.flush_hashes();
        }
        let hash = self.hashes.pop();
        let Input { forces, command } = input.into();
        let msg = ClientMsg::Input {
            tick,
            forces,
            command,
            hash,
        };
        self.send(msg);
        self.sent_this_poll = true;
    }

    /// Reports our state hash after applying the frame of `tick`. One hash rides along with
    /// the next input; a run of them (a peer catching up) travels as one
    /// [`ClientMsg::Hashes`] per [`MAX_HASHES_PER_MESSAGE`]; whatever is left goes by the next
    /// [`Session::poll`].
    pub fn report_hash(&mut self, tick: Tick, hash: u64) {
        let follows = self.hashes.last().is_none_or(|&(t, _)| t.plus(1) == tick);
        if !follows || self.hashes.len() >= MAX_HASHES_PER_MESSAGE {
            self.flush_hashes();
        }
        self.hashes.push((tick, hash));
    }

    /// Sends the pending run of hashes.
    fn flush_hashes(&mut self) {
        let Some(&(first, _)) = self.hashes.first() else {
            return;
        };
        let hashes = self.hashes.drain(..).map(|(_, h)| h).collect();
        self.send(ClientMsg::Hashes { first, hashes });
    }

    /// Uploads our state dump of `tick`, in parts.
    pub fn upload_dump(&mut self, tick: Tick, bytes: &[u8]) {
        for part in split(Bytes::copy_from_slice(bytes)) {
            self.send(ClientMsg::Dump { tick, part });
        }
    }

    /// Uploads our snapshot after `tick`'s frame as the match's checkpoint, in parts, with
    /// the hash we computed for it.
    pub fn upload_checkpoint(&mut self, tick: Tick, hash: u64, bytes: &[u8]) {
        for part in split(Bytes::copy_from_slice(bytes)) {
            self.send(ClientMsg::Checkpoint { tick, hash, part });
        }
    }

    /// Tells the relay that the checkpoint of `tick` does not restore to its hash.
    pub fn report_bad_checkpoint(&mut self, tick: Tick) {
        self.send(ClientMsg::BadCheckpoint { tick });
    }

    /// Asks to start again from the match's newest checkpoint, as a desync's minority may.
    pub fn resync(&mut self) {
        self.send(ClientMsg::Resync);
    }

    /// Asks for the dumps the relay holds of `tick`.
    pub fn fetch_dumps(&mut self, tick: Tick) {
        self.send(ClientMsg::FetchDumps { tick });
    }

    /// Drops the connection without a goodbye, as a network failure would; the relay keeps
    /// the slot for a rejoin.
    pub fn drop_connection(&mut self) {
        self.transport = Box::new(Gone(self.transport.traffic()));
        self.closed = true;
    }

    /// Leaves the match for good, after sending the hashes not yet sent.
    pub fn leave(&mut self) {
        self.flush_hashes();
        self.send(ClientMsg::Leave);
        self.closed = true;
    }

    /// Everything that has arrived, as events; sends the hashes no input carried and
    /// answers the relay's pings. While joining, the poll that yields [`Event::Welcome`]
    /// ends with it: frames come from the next poll on.
    pub fn poll(&mut self) -> Vec<Event> {
        if !self.sent_this_poll {
            self.flush_hashes();
        }
        self.sent_this_poll = false;
        let mut events = Vec::new();
        let mut heard = false;
        while !self.closed {
            let msg = match self.transport.try_recv() {
                Ok(Some(msg)) => {
                    heard = true;
                    msg
                }
                Ok(None) => break,
                Err(e) => {
                    self.closed = true;
                    let why = self.broken.take();
                    events.push(Event::Disconnected(
                        why.unwrap_or(Disconnect::Lost(e.to_string())),
                    ));
                    break;
                }
            };
            if self.welcome.is_none() {
                let event = self.handshake(msg);
                let welcomed = matches!(event, Event::Welcome(_));
                events.push(event);
                if welcomed {
                    return events;
                }
            } else {
                events.extend(self.event(msg));
            }
        }
        if let Some(why) = self.broken.take()
            && !self.closed
        {
            self.closed = true;
            events.push(Event::Disconnected(why));
        }
        let now = Instant::now();
        if heard {
            self.heard = now;
        }
        let (deadline, timeout) = self.join_deadline;
        let late = deadline.is_some_and(|d| now >= d);
        if self.welcome.is_none() && !self.closed && late {
            self.closed = true;
            events.push(Event::Disconnected(Disconnect::NoWelcome(timeout)));
        }
        if let Some(silence) = self.silence
            && self.welcome.is_some()
            && !self.closed
            && now.saturating_duration_since(self.heard) > silence
        {
            self.drop_connection();
            events.push(Event::Disconnected(Disconnect::Silent(silence)));
        }
        events
    }

    /// The relay's answer to our hello: a welcome, or why not.
    fn handshake(&mut self, msg: ServerMsg) -> Event {
        match msg {
            ServerMsg::Welcome(welcome) => {
                self.delays = vec![(Tick(0), welcome.input_delay)];
                self.welcome = Some(welcome.clone());
                self.heard = Instant::now();
                Event::Welcome(welcome)
            }
            ServerMsg::Closing(r) => {
                self.closed = true;
                Event::Disconnected(Disconnect::Closed(r))
            }
            _ => {
                self.closed = true;
                Event::Disconnected(Disconnect::Unexpected)
            }
        }
    }

    /// A message of the joined match, as the game sees it (`None`: handled here, or a part
    /// of a payload still arriving).
    fn event(&mut self, msg: ServerMsg) -> Option<Event> {
        Some(match msg {
            ServerMsg::Frame { tick, inputs } => Event::Frame(tick, inputs),
            ServerMsg::PlayerJoined(p, name) => Event::PlayerJoined(p, name),
            ServerMsg::PlayerLeft(p) => Event::PlayerLeft(p),
            ServerMsg::PlayerRejoined(p) => Event::PlayerRejoined(p),
            ServerMsg::InputDelay { from, delay } => {
                self.delays.retain(|&(t, _)| t < from);
                self.delays.push((from, delay));
                Event::InputDelay { from, delay }
            }
            ServerMsg::InputMoved {
                requested,
                scheduled,
            } => Event::InputMoved {
                requested,
                scheduled,
            },
            ServerMsg::Desync(desync) => Event::Desync(desync),
            ServerMsg::DumpRequest { tick } => Event::Transfer(Transfer::DumpRequested(tick)),
            ServerMsg::Dump { player, tick, part } => {
                let bytes = self.assemble(Incoming::Dump(player, tick), part)?;
                Event::Transfer(Transfer::Dump(player, tick, bytes))
            }
            ServerMsg::CheckpointRequest { tick } => {
                Event::Transfer(Transfer::CheckpointRequested(tick))
            }
            ServerMsg::Checkpoint { tick, hash, part } => {
                let bytes = self.assemble(Incoming::Checkpoint(tick, hash), part)?;
                Event::Transfer(Transfer::Checkpoint { tick, hash, bytes })
            }
            ServerMsg::Fallback { checkpoint } => Event::Transfer(Transfer::Fallback(checkpoint)),
            ServerMsg::Resync { checkpoint } => Event::Transfer(Transfer::Resync(checkpoint)),
            ServerMsg::CheckpointDisputed {
                tick,
                uploader,
                reporter,
            } => Event::Transfer(Transfer::CheckpointDisputed {
                tick,
                uploader,
                reporter,
            }),
            ServerMsg::Rejected(r) => Event::Rejected(r),
            ServerMsg::Ping { nonce, rtt_us } => {
                self.rtt = rtt_us.map(|us| Duration::from_micros(u64::from(us)));
                self.send(ClientMsg::Pong { nonce });
                return None;
            }
            ServerMsg::MatchEnded(why) => {
                self.closed = true;
                Event::Ended(why)
            }
            ServerMsg::Closing(r) => {
                self.closed = true;
                Event::Disconnected(Disconnect::Closed(r))
            }
            ServerMsg::Welcome(_) => return None,
        })
    }

    /// Adds a part to its payload; the payload, once whole. A part that does not fit drops
    /// what was received of that payload (the relay sends it whole again if asked again).
    fn assemble(&mut self, key: Incoming, part: Part) -> Option<Vec<u8>> {
        let mut held = self.incoming.remove(&key);
        if held.is_none() {
            self.incoming.retain(|old, _| !old.superseded_by(&key));
        }
        let whole = Assembly::receive(&mut held, part, MAX_PAYLOAD)
            .ok()
            .flatten();
        if let Some(assembly) = held {
            self.incoming.insert(key, assembly);
        }
        whole
    }

    fn send(&mut self, msg: ClientMsg) {
        if self.closed || self.broken.is_some() {
            return;
        }
        if let Err(e) = self.transport.send(msg) {
            self.broken = Some(Disconnect::Lost(e.to_string()));
        }
    }
}

/// What a dropped session's transport becomes: it keeps the old one's traffic.
struct Gone(Traffic);

impl Transport for Gone {
    fn send(&mut self, _: ClientMsg) -> Result<(), Error> {
        Err(Error::Io(std::io::ErrorKind::NotConnected.into()))
    }
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        Err(Error::Io(std::io::ErrorKind::NotConnected.into()))
    }
    fn traffic(&self) -> Traffic {
        self.0
    }
}
