//! The client session a game embeds: engine-agnostic and poll-based.
//!
//! The game calls [`Session::poll`] from its own loop and reads [`Event`]s; it sends its
//! inputs with [`Session::send_input`] and its state hashes with [`Session::report_hash`]
//! (which rides along with the next input, so an idle tick is one small message).

use crate::{
    Assembly, ClientMsg, Desync, EndReason, Error, Force, MAX_HASHES_PER_MESSAGE, PROTOCOL_VERSION,
    Part, PlayerId, Refusal, Rejection, ServerMsg, Tick, Token, Traffic, Transport, Welcome, split,
};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How to join a match.
#[derive(Clone, Debug)]
pub struct JoinRequest {
    /// The match id.
    pub match_id: String,
    /// The join token from the game's backend; the player plays under the name it names.
    pub token: Token,
    /// The match settings, for the match's first join.
    pub settings: Vec<u8>,
    /// The slot to take back, after a drop.
    pub rejoin: Option<PlayerId>,
}

/// Why a session could not start or went on no longer.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The relay refused the join.
    #[error("refused: {0}")]
    Refused(Refusal),
    /// No welcome in time.
    #[error("no answer from the relay within {0:?}")]
    Timeout(Duration),
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] Error),
    /// The relay said something out of place.
    #[error("unexpected message during the handshake: {0:?}")]
    Unexpected(Box<ServerMsg>),
}

/// What happened, as the game sees it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Event {
    /// Every player's input for a tick: apply, then step.
    Frame(Tick, Vec<(PlayerId, Vec<Force>)>),
    /// A player joined.
    PlayerJoined(PlayerId, String),
    /// A player left or dropped.
    PlayerLeft(PlayerId),
    /// A player came back.
    PlayerRejoined(PlayerId),
    /// Our input for `requested` will apply at `scheduled`.
    InputMoved {
        /// Sent for.
        requested: Tick,
        /// Applied at.
        scheduled: Tick,
    },
    /// Hashes disagreed: the tick, and who computed what.
    Desync(Desync),
    /// The relay asks for our state dump of `tick`.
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
    /// The checkpoint we disputed is gone: restore this one instead, or start from tick 0.
    Fallback(Option<Tick>),
    /// A checkpoint was disputed (by `reporter`, uploaded by `uploader`) and discarded.
    CheckpointDisputed {
        /// The checkpoint's tick.
        tick: Tick,
        /// Who uploaded it.
        uploader: PlayerId,
        /// Who found it wrong.
        reporter: PlayerId,
    },
    /// The relay rejected a message of ours; the session goes on.
    Rejected(Rejection),
    /// The match is over.
    Ended(EndReason),
    /// The relay closed the connection, saying why.
    Refused(Refusal),
    /// The connection is gone (the transport's error, for people).
    Disconnected(String),
}

/// A joined match.
pub struct Session {
    transport: Box<dyn Transport>,
    welcome: Welcome,
    /// Hashes reported and not yet sent: a run of consecutive ticks.
    hashes: Vec<(Tick, u64)>,
    sent_this_poll: bool,
    closed: bool,
    /// Why the transport failed, until reported by `poll`.
    broken: Option<String>,
    /// Dumps and the checkpoint being received, part by part.
    incoming: BTreeMap<Incoming, Assembly>,
}

/// A payload being received.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Incoming {
    Dump(PlayerId, Tick),
    Checkpoint(Tick, u64),
}

/// The largest dump or checkpoint a session accepts: the engine's snapshot limit.
const MAX_PAYLOAD: usize = springlock_sim::MAX_SNAPSHOT_BYTES;

impl Session {
    /// Says hello and waits (up to `timeout`) for the welcome.
    pub fn join(
        mut transport: Box<dyn Transport>,
        request: JoinRequest,
        timeout: Duration,
    ) -> Result<Self, SessionError> {
        let hello = ClientMsg::Hello {
            protocol: PROTOCOL_VERSION,
            match_id: request.match_id,
            token: request.token,
            settings: request.settings,
            rejoin: request.rejoin,
        };
        transport.send(hello)?;
        let deadline = Instant::now() + timeout;
        loop {
            match transport.try_recv()? {
                Some(ServerMsg::Welcome(welcome)) => {
                    return Ok(Self {
                        transport,
                        welcome,
                        hashes: Vec::new(),
                        sent_this_poll: false,
                        closed: false,
                        broken: None,
                        incoming: BTreeMap::new(),
                    });
                }
                Some(ServerMsg::Refused(r)) => return Err(SessionError::Refused(r)),
                Some(other) => return Err(SessionError::Unexpected(Box::new(other))),
                None if Instant::now() >= deadline => return Err(SessionError::Timeout(timeout)),
                None => std::thread::sleep(Duration::from_millis(1)),
            }
        }
    }

    /// Our slot.
    pub fn player(&self) -> PlayerId {
        self.welcome.player
    }
    /// The welcome: tick rate, input delay, settings, roster, where the match stood.
    pub fn welcome(&self) -> &Welcome {
        &self.welcome
    }
    /// Whether the connection is gone.
    pub fn is_closed(&self) -> bool {
        self.closed
    }
    /// Bytes sent and received over this session's connection.
    pub fn traffic(&self) -> Traffic {
        self.transport.traffic()
    }

    /// Sends our input for `tick`, with the latest reported hash (a longer run of hashes
    /// goes just before it, in one message).
    pub fn send_input(&mut self, tick: Tick, forces: Vec<Force>) {
        if self.hashes.len() > 1 {
            self.flush_hashes();
        }
        let hash = self.hashes.pop();
        let msg = ClientMsg::Input { tick, forces, hash };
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
        for part in split(bytes) {
            self.send(ClientMsg::Dump { tick, part });
        }
    }

    /// Uploads our snapshot after `tick`'s frame as the match's checkpoint, in parts, with
    /// the hash we computed for it.
    pub fn upload_checkpoint(&mut self, tick: Tick, hash: u64, bytes: &[u8]) {
        for part in split(bytes) {
            self.send(ClientMsg::Checkpoint { tick, hash, part });
        }
    }

    /// Tells the relay that the checkpoint of `tick` does not restore to its hash.
    pub fn report_bad_checkpoint(&mut self, tick: Tick) {
        self.send(ClientMsg::BadCheckpoint { tick });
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

    /// Everything that has arrived, as events; sends the hashes no input carried.
    pub fn poll(&mut self) -> Vec<Event> {
        if !self.sent_this_poll {
            self.flush_hashes();
        }
        self.sent_this_poll = false;
        let mut events = Vec::new();
        if let Some(why) = self.broken.take() {
            events.push(Event::Disconnected(why));
        }
        while !self.closed {
            let msg = match self.transport.try_recv() {
                Ok(Some(msg)) => msg,
                Ok(None) => break,
                Err(e) => {
                    self.closed = true;
                    events.push(Event::Disconnected(e.to_string()));
                    break;
                }
            };
            events.extend(match msg {
                ServerMsg::Frame { tick, inputs } => Some(Event::Frame(tick, inputs)),
                ServerMsg::PlayerJoined(p, name) => Some(Event::PlayerJoined(p, name)),
                ServerMsg::PlayerLeft(p) => Some(Event::PlayerLeft(p)),
                ServerMsg::PlayerRejoined(p) => Some(Event::PlayerRejoined(p)),
                ServerMsg::InputMoved {
                    requested,
                    scheduled,
                } => Some(Event::InputMoved {
                    requested,
                    scheduled,
                }),
                ServerMsg::Desync(desync) => Some(Event::Desync(desync)),
                ServerMsg::DumpRequest { tick } => Some(Event::DumpRequested(tick)),
                ServerMsg::Dump { player, tick, part } => {
                    let done = self.assemble(Incoming::Dump(player, tick), part);
                    done.map(|bytes| Event::Dump(player, tick, bytes))
                }
                ServerMsg::CheckpointRequest { tick } => Some(Event::CheckpointRequested(tick)),
                ServerMsg::Checkpoint { tick, hash, part } => {
                    let done = self.assemble(Incoming::Checkpoint(tick, hash), part);
                    done.map(|bytes| Event::Checkpoint { tick, hash, bytes })
                }
                ServerMsg::Fallback { checkpoint } => Some(Event::Fallback(checkpoint)),
                ServerMsg::CheckpointDisputed {
                    tick,
                    uploader,
                    reporter,
                } => Some(Event::CheckpointDisputed {
                    tick,
                    uploader,
                    reporter,
                }),
                ServerMsg::Rejected(r) => Some(Event::Rejected(r)),
                ServerMsg::MatchEnded(why) => {
                    self.closed = true;
                    Some(Event::Ended(why))
                }
                ServerMsg::Refused(r) => {
                    self.closed = true;
                    Some(Event::Refused(r))
                }
                ServerMsg::Pong { .. } | ServerMsg::Welcome(_) => None,
            });
        }
        events
    }

    /// Adds a part to its payload; the payload, once whole. A part that does not fit drops
    /// what was received of that payload (the relay sends it whole again if asked again).
    fn assemble(&mut self, key: Incoming, part: Part) -> Option<Vec<u8>> {
        let mut slot = self.incoming.remove(&key);
        let whole = Assembly::receive(&mut slot, part, MAX_PAYLOAD)
            .ok()
            .flatten();
        if let Some(assembly) = slot {
            self.incoming.insert(key, assembly);
        }
        whole
    }

    fn send(&mut self, msg: ClientMsg) {
        if self.closed {
            return;
        }
        if let Err(e) = self.transport.send(msg) {
            self.closed = true;
            self.broken = Some(e.to_string());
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
