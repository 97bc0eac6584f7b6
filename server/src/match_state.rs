//! One match, as a plain state machine: fed joins, the players' messages and clock ticks, it
//! returns the messages to send and the records to keep. No sockets and no tasks, and its
//! time is the driver's ([`Match::set_now`]): the tokio layer wraps it, and tests and the
//! simulated-peer harness drive it directly.

use crate::checkpoints::{Checkpoints, Outcome};
use crate::frames::FrameLog;
use crate::hashes::{HashVotes, Verdict};
use crate::input_delay::{DelayPolicy, InputDelay};
use crate::payload_budget::{PayloadBudget, Reserved, Use};
use crate::replay::Record;
use crate::rtt::Rtt;
use crate::spectators::SpectatorChecks;
use bytes::Bytes;
use springlock_net::{
    Assembly, ClientMsg, CloseReason, Desync, EndReason, Input, InputLimits,
    MAX_HASHES_PER_MESSAGE, Part, PlayerId, Rejection, Role, ServerMsg, Tick, Welcome, split,
};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// How a match runs; the same for every match of a server.
#[derive(Clone, Debug)]
pub struct MatchConfig {
    /// Ticks per second.
    pub tick_rate: u16,
    /// How the input delay is chosen: fixed, or from the players' round trips.
    pub input_delay: DelayPolicy,
    /// Slots in a match.
    pub max_players: u8,
    /// Players that start the match by joining (at most `max_players`).
    pub start_players: u8,
    /// The largest force component accepted, in Q32.32 bits.
    pub max_force_bits: i64,
    /// The most forces one player may send for one tick.
    pub max_forces_per_tick: u32,
    /// The longest command one player may send for one tick, in bytes.
    pub max_command_bytes: u16,
    /// How far ahead of the next frame an input may be, in ticks.
    pub input_window: u64,
    /// How long a dropped player's slot is kept for a rejoin, in ticks.
    pub rejoin_grace: u64,
    /// The match ends at this tick, if set.
    pub tick_limit: Option<u64>,
    /// Ticks between checkpoints (0: none, and every frame is held for joiners).
    pub checkpoint_every: u64,
    /// The largest snapshot accepted as a checkpoint or a dump, in bytes.
    pub max_snapshot_bytes: usize,
    /// Spectators a match admits at once (their ids follow the players' slots, so
    /// `max_players + max_spectators` is at most 256).
    pub max_spectators: u8,
    /// A connected player from whom no hash report has arrived for this many ticks is no
    /// longer waited for: the ticks it has not reported are judged without it (and
    /// checkpoints confirmed) until it reports again.
    pub hash_silence: u64,
}

impl MatchConfig {
    /// What one player's input may push, as told in the welcome.
    pub fn limits(&self) -> InputLimits {
        InputLimits {
            max_forces_per_tick: self.max_forces_per_tick,
            max_force_bits: self.max_force_bits,
            max_command_bytes: self.max_command_bytes,
        }
    }
}

impl Default for MatchConfig {
    fn default() -> Self {
        Self {
            tick_rate: 30,
            input_delay: DelayPolicy::default(),
            max_players: 8,
            start_players: 2,
            max_force_bits: 1_000_000 << 32,
            max_forces_per_tick: 64,
            max_command_bytes: 64,
            input_window: 300,
            rejoin_grace: 30 * 30,
            tick_limit: None,
            checkpoint_every: 300,
            max_snapshot_bytes: 64 << 20,
            max_spectators: 16,
            hash_silence: 10 * 30,
        }
    }
}

/// Who a message is for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum To {
    /// One player.
    One(PlayerId),
    /// Every connected player.
    All,
    /// Every connected player but one.
    AllBut(PlayerId),
    /// These players (sorted): a message for several, encoded once for them all.
    Some(Vec<PlayerId>),
}

impl To {
    /// Whether `player` (if connected) is among the recipients.
    pub fn includes(&self, player: PlayerId) -> bool {
        match self {
            To::One(p) => *p == player,
            To::All => true,
            To::AllBut(p) => *p != player,
            To::Some(players) => players.binary_search(&player).is_ok(),
        }
    }
}

/// What the match wants done.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Out {
    /// Send a message.
    Send(To, ServerMsg),
    /// Keep this in the replay.
    Record(Record),
    /// Close this player's connection (after what was sent to it).
    Close(PlayerId),
    /// This player has reported no hash for [`MatchConfig::hash_silence`] ticks: the
    /// match no longer waits for its hashes (until it reports again). For the logs.
    Silent(PlayerId),
}

/// Whether a player in a slot is here. A player gone for good has no slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Presence {
    Connected,
    /// The connection was lost at this tick; the slot waits for a rejoin until the grace ends.
    Dropped {
        at: Tick,
    },
}

#[derive(Clone, Debug)]
struct Player {
    name: String,
    presence: Presence,
    /// The first tick whose hash it will report: it was sent the checkpoint before it.
    from: Tick,
    /// The checkpoint it was sent as it joined or fell back: the only one it may dispute.
    checkpoint_sent: Option<Tick>,
    /// The match's next tick when its last hash report arrived (or it joined).
    heard: Tick,
    /// Whether it has been silent for too long: its hashes are not waited for.
    silent: bool,
    /// Whether its hashes were in a minority since it joined: they no longer count.
    desynced: bool,
    /// Whether it asked to resync before any checkpoint was held: it is sent the first.
    resync_wanted: bool,
    /// Its round trip, measured by pings.
    rtt: Rtt,
    /// Its own input delay: its round trip's, so that a slow (or lying) link delays only
    /// the inputs that cross it.
    delay: InputDelay,
    role: Role,
}

/// What a match holds in memory for joiners.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Held {
    /// Frames held.
    pub frames: usize,
    /// Bytes of frames (as encoded) and checkpoint snapshots.
    pub bytes: usize,
}

/// Where a match is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for players: no frames yet.
    Waiting,
    /// Producing a frame every tick.
    Running,
    /// Over; nobody joins any more.
    Ended,
}

/// One match's state.
#[derive(Debug)]
pub struct Match {
    config: MatchConfig,
    settings: Vec<u8>,
    players: BTreeMap<PlayerId, Player>,
    phase: Phase,
    next_tick: Tick,
    /// Inputs received for ticks whose frame is not out yet.
    pending: BTreeMap<Tick, BTreeMap<PlayerId, Input>>,
    /// The frames a joiner may need.
    frames: FrameLog,
    checkpoints: Checkpoints,
    hashes: HashVotes,
    desync: Option<Tick>,
    /// Dumps of the desynced tick, whole, and those still arriving, each with its room in
    /// the budget.
    dumps: BTreeMap<PlayerId, (Bytes, Reserved)>,
    dump_uploads: BTreeMap<PlayerId, (Assembly, Reserved)>,
    /// The relay's room for checkpoints and dumps, shared with its other matches.
    budget: PayloadBudget,
    /// The players asked for a dump of the desynced tick: only theirs are taken.
    dump_requested: BTreeSet<PlayerId>,
    /// Players who asked for the dumps: each new one is sent to them as it completes.
    dump_watchers: BTreeSet<PlayerId>,
    /// The names that have asked for the dumps (each may once).
    dump_fetchers: BTreeSet<String>,
    /// The driver's clock, as last set.
    now: Duration,
    /// The nonce of the next round of pings.
    next_ping: u64,
    /// Clock ticks spent waiting for the match to start: when to ping meanwhile.
    waited: u64,
    spectators: SpectatorChecks,
    /// While waiting: since when nobody has been connected.
    empty_since: Option<Duration>,
    /// Whether [`Out::Record`]s are made: not when no replay keeps them.
    recording: bool,
    /// The names that have disputed a checkpoint: each may once in a match, so that a
    /// player cannot discard checkpoints by rejoining and disputing again.
    disputers: BTreeSet<String>,
    /// The names that have resynced: each may once in a match (a resync sends a checkpoint
    /// and the frames after it).
    resynced: BTreeSet<String>,
}

impl Match {
    /// A match with the settings of its first join, its checkpoints and dumps unbounded but
    /// by its own config.
    pub fn new(config: MatchConfig, settings: Vec<u8>) -> Self {
        Self::with_budget(config, settings, PayloadBudget::unlimited())
    }

    /// A match whose checkpoints and dumps are held within `budget`, shared with the
    /// relay's other matches: an upload beyond it is refused [`Rejection::NoRoom`].
    pub fn with_budget(config: MatchConfig, settings: Vec<u8>, budget: PayloadBudget) -> Self {
        let (every, max) = (config.checkpoint_every, config.max_snapshot_bytes);
        let checkpoints = Checkpoints::new(every, max, budget.clone());
        Self {
            config,
            settings,
            players: BTreeMap::new(),
            phase: Phase::Waiting,
            next_tick: Tick(0),
            pending: BTreeMap::new(),
            frames: FrameLog::default(),
            checkpoints,
            hashes: HashVotes::default(),
            desync: None,
            dumps: BTreeMap::new(),
            dump_uploads: BTreeMap::new(),
            budget,
            dump_requested: BTreeSet::new(),
            dump_watchers: BTreeSet::new(),
            dump_fetchers: BTreeSet::new(),
            now: Duration::ZERO,
            next_ping: 0,
            waited: 0,
            spectators: SpectatorChecks::default(),
            empty_since: None,
            recording: true,
            disputers: BTreeSet::new(),
            resynced: BTreeSet::new(),
        }
    }

    /// Whether the match makes [`Out::Record`]s (it does unless told otherwise): a driver
    /// that keeps no replay spares their making.
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on;
    }

    /// `record()` as an [`Out`], if records are made.
    fn record(&self, record: impl FnOnce() -> Record) -> Option<Out> {
        self.recording.then(|| Out::Record(record()))
    }

    /// Sets the match's clock: the driver's time, before it hands over messages or ticks.
    /// Pings are timed by it, to measure round trips; time never goes back (an earlier time
    /// is ignored).
    pub fn set_now(&mut self, now: Duration) {
        self.now = self.now.max(now);
    }

    /// The match's settings blob.
    pub fn settings(&self) -> &[u8] {
        &self.settings
    }
    /// The tick of the next frame.
    pub fn next_tick(&self) -> Tick {
        self.next_tick
    }
    /// Where the match is in its life.
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// Players currently connected (spectators not counted).
    pub fn connected(&self) -> usize {
        self.connected_ids().len()
    }
    /// Spectators currently watching.
    pub fn spectators(&self) -> usize {
        let spectators = self.players.values().filter(|p| p.role == Role::Spectator);
        spectators.count()
    }
    /// Whether `player` is connected now.
    pub fn is_connected(&self, player: PlayerId) -> bool {
        self.players
            .get(&player)
            .is_some_and(|p| p.presence == Presence::Connected)
    }
    /// The input delay in effect for `player`'s input for the frame of `tick` (as far as
    /// announced): each player's follows its own round trip. The policy's start for a
    /// player not in the match.
    pub fn input_delay(&self, player: PlayerId, tick: Tick) -> u16 {
        let delay = self.players.get(&player).map(|p| p.delay.at(tick));
        delay.unwrap_or(self.config.input_delay.start())
    }
    /// The first tick whose hashes disagreed, if any.
    pub fn desync(&self) -> Option<Tick> {
        self.desync
    }
    /// The dumps uploaded of `tick`, by player.
    pub fn dumps(&self, tick: Tick) -> impl Iterator<Item = (PlayerId, &[u8])> {
        let of_tick = (self.desync == Some(tick)).then_some(&self.dumps);
        let dumps = of_tick.into_iter().flatten();
        dumps.map(|(&p, (bytes, _))| (p, bytes.as_ref()))
    }
    /// The tick of the newest accepted checkpoint.
    pub fn checkpoint(&self) -> Option<Tick> {
        self.checkpoints.newest().map(|c| c.tick)
    }
    /// What the match holds for joiners: bounded by the checkpoint interval, not by the
    /// match's length.
    pub fn held(&self) -> Held {
        let frames = self.frames.len();
        let bytes = self.frames.bytes() + self.checkpoints.bytes();
        Held { frames, bytes }
    }

    /// The players (not spectators) connected now.
    fn connected_ids(&self) -> Vec<PlayerId> {
        let players = self.players.iter();
        let connected = players.filter(|(_, p)| p.plays() && p.presence == Presence::Connected);
        connected.map(|(&id, _)| id).collect()
    }

    /// Admits the player `name` (as its token names it) and catches it up: into its own
    /// slot if it dropped and `rejoin` names that slot (or names none), or if `rejoin` names
    /// it while its old connection is still held (which that replaces), else into a free
    /// slot.
    pub fn join(
        &mut self,
        name: String,
        rejoin: Option<PlayerId>,
    ) -> Result<(PlayerId, Vec<Out>), CloseReason> {
        if self.phase == Phase::Ended {
            return Err(CloseReason::MatchOver);
        }
        if !self.can_catch_up() {
            return Err(CloseReason::Unavailable);
        }
        // Names are unique across roles, and a player's comes first: a spectator watching
        // under it is sent away (once the player is seated) rather than locking it out.
        let mut spectators = self.players.iter();
        let watching = spectators.find(|(_, p)| !p.plays() && p.name == name);
        let watching = watching.map(|(&id, _)| id);
        let mut players = self.players.iter();
        let own_slot = players.find(|(_, p)| p.plays() && p.name == name);
        let rejoin = match (rejoin, own_slot.map(|(&id, p)| (id, p.presence))) {
            (Some(id), Some((own, Presence::Connected))) if id == own => {
                self.replace_connection(own);
                Some(id)
            }
            (_, Some((_, Presence::Connected))) => return Err(CloseReason::NameTaken),
            (Some(id), _) => Some(id),
            (None, Some((id, Presence::Dropped { .. }))) => Some(id),
            (None, None) => None,
        };
        let mut out = Vec::new();
        let player = match rejoin {
            Some(id) => {
                self.take_back(id, &name)?;
                out.push(Out::Send(To::AllBut(id), ServerMsg::PlayerRejoined(id)));
                id
            }
            None => {
                let id = (0..self.config.max_players)
                    .map(PlayerId)
                    .find(|id| !self.players.contains_key(id))
                    .ok_or(CloseReason::MatchFull)?;
                let player = Player::new(&name, Role::Player, &self.config);
                self.players.insert(id, player);
                out.push(Out::Send(To::AllBut(id), ServerMsg::PlayerJoined(id, name)));
                id
            }
        };
        if let Some(spectator) = watching {
            out.extend(self.send_away(spectator, CloseReason::NameTaken));
        }
        let name = self.players[&player].name.clone();
        out.extend(self.record(|| Record::Joined(player, name)));
        out.extend(self.welcome(player, Role::Player));
        if self.phase == Phase::Waiting
            && self.connected() >= usize::from(self.config.start_players)
        {
            self.phase = Phase::Running;
        }
        Ok((player, out))
    }

    /// Admits the spectator `name` (as its token names it): it watches from the newest
    /// checkpoint (or tick 0) and is never counted; players are not told.
    pub fn watch(&mut self, name: String) -> Result<(PlayerId, Vec<Out>), CloseReason> {
        if self.phase == Phase::Ended {
            return Err(CloseReason::MatchOver);
        }
        if !self.can_catch_up() {
            return Err(CloseReason::Unavailable);
        }
        if self.players.values().any(|p| p.name == name) {
            return Err(CloseReason::NameTaken);
        }
        let first = u16::from(self.config.max_players);
        let last = (first + u16::from(self.config.max_spectators)).min(256);
        let id = (first..last)
            .map(|i| PlayerId(i as u8))
            .find(|id| !self.players.contains_key(id))
            .ok_or(CloseReason::SpectatorsFull)?;
        let spectator = Player::new(&name, Role::Spectator, &self.config);
        self.players.insert(id, spectator);
        Ok((id, self.welcome(id, Role::Spectator)))
    }

    /// The welcome of a joiner and what brings it up to date.
    fn welcome(&mut self, player: PlayerId, role: Role) -> Vec<Out> {
        let players = self.players.iter().filter(|(_, p)| p.plays());
        let delay = self.players.get(&player).map(|p| &p.delay);
        let welcome = Welcome {
            player,
            role,
            tick_rate: self.config.tick_rate,
            input_delay: self.input_delay(player, self.next_tick),
            settings: self.settings.clone(),
            limits: self.config.limits(),
            roster: players.map(|(&id, p)| (id, p.name.clone())).collect(),
            next_tick: self.next_tick,
            checkpoint: self.checkpoint(),
        };
        let pending = delay.and_then(|d| d.pending(self.next_tick));
        let mut out = vec![send(player, ServerMsg::Welcome(welcome))];
        if let Some((from, delay)) = pending {
            out.push(send(player, ServerMsg::InputDelay { from, delay }));
        }
        out.extend(self.catch_up(player));
        out
    }

    /// Whether a joiner can be brought up to date: from a checkpoint, or from tick 0 while
    /// every frame is held. Not when every checkpoint was disputed after frames were dropped;
    /// then not until the next checkpoint.
    fn can_catch_up(&self) -> bool {
        self.checkpoints.newest().is_some() || self.frames.first() == Tick(0)
    }

    /// What brings `player` to the present: the newest checkpoint's parts and the frames
    /// after it (every frame, without one). Its hash reports count from there: it is heard
    /// now, neither silent nor desynced.
    fn catch_up(&mut self, player: PlayerId) -> Vec<Out> {
        let newest = self.checkpoints.newest();
        let mut out = Vec::new();
        if let Some(c) = newest {
            let (tick, hash) = (c.tick, c.hash);
            let parts = split(c.bytes.clone()).into_iter();
            out.extend(parts.map(|part| send(player, ServerMsg::Checkpoint { tick, hash, part })));
        }
        let after = newest.map(|c| c.tick);
        out.extend(self.frames.after(after).map(|f| send(player, f.clone())));
        let heard = self.next_tick;
        if let Some(p) = self.players.get_mut(&player) {
            p.from = after.map_or(Tick(0), |t| t.plus(1));
            p.checkpoint_sent = after;
            (p.heard, p.silent, p.desynced, p.resync_wanted) = (heard, false, false, false);
        }
        out
    }

    /// A player of a desync's minority asks to start again from the newest checkpoint, which
    /// the majority's hashes confirmed; once per name in a match. Granted now, or as soon as
    /// a checkpoint is kept if none is yet.
    fn resync(&mut self, player: PlayerId) -> Vec<Out> {
        let Some(p) = self.players.get_mut(&player) else {
            return Vec::new();
        };
        if !p.desynced || !self.resynced.insert(p.name.clone()) {
            return vec![reject(player, Rejection::CannotResync)];
        }
        p.resync_wanted = true;
        self.grant_resync(player)
    }

    /// Sends a player that asked to resync the newest checkpoint and the frames after it, as
    /// a joiner gets them, if one is held; its hashes count again from there.
    fn grant_resync(&mut self, player: PlayerId) -> Vec<Out> {
        let Some(checkpoint) = self.checkpoint() else {
            return Vec::new();
        };
        let mut out = vec![send(player, ServerMsg::Resync { checkpoint })];
        out.extend(self.catch_up(player));
        out
    }

    /// Whether `slot` is the player `name`'s (held or waiting for its rejoin).
    pub fn is_slot_of(&self, slot: PlayerId, name: &str) -> bool {
        self.players
            .get(&slot)
            .is_some_and(|p| p.plays() && p.name == name)
    }

    /// A rejoin, with the player's token, naming the slot whose connection the relay still
    /// holds: to the player that link is dead (half-open: its silence timer saw nothing
    /// arrive), so the newer connection takes the slot over, as from a drop this tick, and
    /// the old one is closed as its outbox is replaced. Nobody else is told it left.
    fn replace_connection(&mut self, id: PlayerId) {
        self.dump_watchers.remove(&id);
        if let Some(p) = self.players.get_mut(&id) {
            p.presence = Presence::Dropped { at: self.next_tick };
        }
    }

    /// Gives a dropped slot back to the player it belongs to, within the grace period.
    fn take_back(&mut self, id: PlayerId, name: &str) -> Result<(), CloseReason> {
        let grace = self.config.rejoin_grace;
        let now = self.next_tick;
        let p = self.players.get_mut(&id).ok_or(CloseReason::NoSuchSlot)?;
        if p.name != name {
            return Err(CloseReason::NotYourSlot);
        }
        match p.presence {
            Presence::Dropped { at } if now.since(at) <= grace => {}
            _ => return Err(CloseReason::NoSuchSlot),
        }
        p.presence = Presence::Connected;
        Ok(())
    }

    /// Everything a joined player says, after its connection admitted it: the one place each
    /// message is handled. A player who is not connected is not listened to.
    pub fn handle(&mut self, player: PlayerId, msg: ClientMsg) -> Vec<Out> {
        if !self.is_connected(player) {
            return Vec::new();
        }
        if !self.players[&player].plays() {
            return self.handle_spectator(player, msg);
        }
        match msg {
            ClientMsg::Input {
                tick,
                forces,
                command,
                hash,
            } => self.input(player, tick, Input { forces, command }, hash),
            ClientMsg::Hashes { first, hashes } => self.hashes(player, first, &hashes),
            ClientMsg::Start => self.start(),
            ClientMsg::Dump { tick, part } => self.dump(player, tick, part),
            ClientMsg::Checkpoint { tick, hash, part } => {
                let outcome = self.checkpoints.part(player, tick, hash, part);
                self.checkpoint_outcome(outcome)
            }
            ClientMsg::BadCheckpoint { tick } => self.dispute(player, tick),
            ClientMsg::FetchDumps { tick } => self.fetch_dumps(player, tick),
            ClientMsg::Resync => self.resync(player),
            ClientMsg::Pong { nonce } => {
                self.pong(player, nonce);
                Vec::new()
            }
            ClientMsg::Leave => {
                let mut out = self.depart(player, None);
                out.push(Out::Close(player));
                out
            }
            ClientMsg::Hello { .. } => vec![reject(player, Rejection::AlreadyJoined)],
        }
    }

    /// What a spectator may say: its hashes, pongs, and goodbye. It sends no inputs (a hash
    /// riding on one still counts), uploads nothing and disputes nothing: a spectator whose
    /// checkpoint does not restore is sent away to come back later.
    fn handle_spectator(&mut self, spectator: PlayerId, msg: ClientMsg) -> Vec<Out> {
        let mut out = Vec::new();
        match msg {
            ClientMsg::Input {
                forces,
                command,
                hash,
                ..
            } => {
                if let Some((tick, hash)) = hash {
                    out.extend(self.hash(spectator, tick, hash));
                }
                if !forces.is_empty() || !command.is_empty() {
                    out.push(reject(spectator, Rejection::Spectating));
                }
            }
            ClientMsg::Hashes { first, hashes } => {
                out.extend(self.hashes(spectator, first, &hashes))
            }
            ClientMsg::Pong { nonce } => self.pong(spectator, nonce),
            ClientMsg::FetchDumps { tick } => out.extend(self.fetch_dumps(spectator, tick)),
            ClientMsg::BadCheckpoint { .. } => {
                out.extend(self.send_away(spectator, CloseReason::Unavailable));
            }
            ClientMsg::Leave => {
                out.extend(self.depart(spectator, None));
                out.push(Out::Close(spectator));
            }
            ClientMsg::Hello { .. } => out.push(reject(spectator, Rejection::AlreadyJoined)),
            ClientMsg::Start
            | ClientMsg::Dump { .. }
            | ClientMsg::Checkpoint { .. }
            | ClientMsg::Resync => {
                out.push(reject(spectator, Rejection::Spectating));
            }
        }
        out
    }

    /// A spectator's hash of `tick`: checked against the players' majority, never counted.
    fn spectator_hash(&mut self, spectator: PlayerId, tick: Tick, hash: u64) -> Vec<Out> {
        if self.spectators.report(tick, spectator, hash) {
            return vec![self.spectator_desync(spectator, tick)];
        }
        Vec::new()
    }

    /// A pong: the round trip of `player`'s ping, timed by the match's clock.
    fn pong(&mut self, player: PlayerId, nonce: u64) {
        let now = self.now;
        if let Some(p) = self.players.get_mut(&player) {
            p.rtt.answered(nonce, now);
        }
    }

    /// Tells a spectator, and only it, that its hash of `tick` is not the players'.
    fn spectator_desync(&self, spectator: PlayerId, tick: Tick) -> Out {
        let players = self.players.iter();
        let agreed = players.filter(|(_, p)| p.plays() && p.from <= tick);
        let agreed: Vec<PlayerId> = agreed.map(|(&id, _)| id).collect();
        let groups = vec![agreed, vec![spectator]];
        send(spectator, ServerMsg::Desync(Desync { tick, groups }))
    }

    /// A player's connection was lost: its slot waits for a rejoin.
    pub fn drop_player(&mut self, player: PlayerId) -> Vec<Out> {
        let at = self.next_tick;
        let plays = self.players.get(&player).is_some_and(Player::plays);
        // A spectator has no slot to come back to.
        let presence = plays.then_some(Presence::Dropped { at });
        self.depart(player, presence)
    }

    /// The server is going away: the match ends, and every player is told.
    pub fn shut_down(&mut self) -> Vec<Out> {
        self.end(EndReason::ServerShutdown)
    }

    /// The clock: emits the next frame if the match is running, and ends it at the limit.
    pub fn tick(&mut self) -> Vec<Out> {
        if self.phase == Phase::Waiting {
            self.waited += 1;
            let mut out = self.wait();
            if self.phase == Phase::Waiting && self.waited.is_multiple_of(self.ping_every()) {
                out.extend(self.ping());
            }
            return out;
        }
        if self.phase != Phase::Running {
            return Vec::new();
        }
        let tick = self.next_tick;
        let inputs: Vec<(PlayerId, Input)> = self
            .pending
            .remove(&tick)
            .unwrap_or_default()
            .into_iter()
            .collect();
        // The record goes first: it is in the file before the frame is sent.
        let mut out: Vec<Out> = self
            .record(|| Record::Frame(tick, inputs.clone()))
            .into_iter()
            .collect();
        let frame = ServerMsg::Frame { tick, inputs };
        self.frames.push(frame.clone());
        self.next_tick = tick.plus(1);
        out.push(Out::Send(To::All, frame));
        out.extend(self.ping_and_pace(tick));
        if self.checkpoints.due(tick) {
            let candidates = self.connected_ids();
            if let Some(uploader) = self.checkpoints.request(tick, &candidates) {
                out.push(send(uploader, ServerMsg::CheckpointRequest { tick }));
            }
        }
        // A slot whose player did not come back in time is free again.
        let grace = self.config.rejoin_grace;
        let next = self.next_tick;
        self.players.retain(|_, p| match p.presence {
            Presence::Dropped { at } => next.since(at) <= grace,
            Presence::Connected => true,
        });
        let limit = self.config.tick_limit;
        if limit.is_some_and(|limit| self.next_tick.0 >= limit) {
            out.extend(self.end(EndReason::TickLimit));
        }
        out
    }

    /// Twice a second: pings every connected player (telling it its round trip so far), and
    /// lets each player's input delay follow its own round trip, announced to it alone.
    fn ping_and_pace(&mut self, tick: Tick) -> Vec<Out> {
        if !tick.0.is_multiple_of(self.ping_every()) {
            return Vec::new();
        }
        let mut out = self.ping();
        let (next, silence) = (self.next_tick, self.config.hash_silence);
        for (&id, p) in &mut self.players {
            if p.presence != Presence::Connected || !p.plays() {
                continue;
            }
            let estimate = p.rtt.estimate();
            if let Some((from, delay)) = p.delay.evaluate(next, estimate.into_iter()) {
                out.push(send(id, ServerMsg::InputDelay { from, delay }));
                if self.recording {
                    out.push(Out::Record(Record::InputDelay(id, from, delay)));
                }
            }
            if p.counted() && next.since(p.heard) > silence {
                p.silent = true;
                out.push(Out::Silent(id));
            }
        }
        out
    }

    /// Clock ticks between pings: two a second.
    fn ping_every(&self) -> u64 {
        u64::from(self.config.tick_rate / 2).max(1)
    }

    /// Pings every connected player and spectator: their round trips, and what keeps their
    /// silence timers quiet (while the match waits to start, too).
    fn ping(&mut self) -> Vec<Out> {
        let nonce = self.next_ping;
        self.next_ping += 1;
        let mut out = Vec::new();
        for (&id, p) in &mut self.players {
            if p.presence != Presence::Connected {
                continue;
            }
            let rtt = p.rtt.estimate().map(|e| e.mean.as_micros());
            let rtt_us = rtt.map(|us| us.min(u32::MAX.into()) as u32);
            out.push(send(id, ServerMsg::Ping { nonce, rtt_us }));
            p.rtt.sent(nonce, self.now);
        }
        out
    }

    /// Starts the match with whoever is present.
    fn start(&mut self) -> Vec<Out> {
        if self.phase == Phase::Waiting {
            self.phase = Phase::Running;
        }
        Vec::new()
    }

    /// A connected player is gone: for now (`Some` presence: dropped, the slot waits), or for
    /// good (`None`: the slot is free for a newcomer).
    fn depart(&mut self, player: PlayerId, presence: Option<Presence>) -> Vec<Out> {
        let Some(p) = self.players.get_mut(&player) else {
            return Vec::new();
        };
        if p.presence != Presence::Connected {
            return Vec::new();
        }
        // A connection gone takes no more dumps (nor does its rejoin: its name fetched them).
        self.dump_watchers.remove(&player);
        if !p.plays() {
            self.players.remove(&player);
            self.spectators.forget(player);
            return Vec::new();
        }
        match presence {
            Some(presence) => p.presence = presence,
            None => {
                // The slot may go to a newcomer, who was asked for nothing.
                self.players.remove(&player);
                self.dump_requested.remove(&player);
                self.dump_uploads.remove(&player);
            }
        }
        let mut out = vec![Out::Send(To::AllBut(player), ServerMsg::PlayerLeft(player))];
        out.extend(self.record(|| Record::Left(player)));
        if self.phase == Phase::Running && self.connected() == 0 {
            out.extend(self.end(EndReason::EveryoneLeft));
        }
        out
    }

    /// A player's input for `tick` and its hash of an earlier tick.
    fn input(
        &mut self,
        player: PlayerId,
        tick: Tick,
        input: Input,
        hash: Option<(Tick, u64)>,
    ) -> Vec<Out> {
        let mut out = Vec::new();
        if let Some((t, h)) = hash {
            out.extend(self.hash(player, t, h));
        }
        if input.is_empty() {
            return out;
        }
        let scheduled = tick.max(self.next_tick);
        if let Err(rejection) = self.config.limits().check(scheduled, &input) {
            out.push(reject(player, rejection));
            return out;
        }
        let window = self.config.input_window;
        if tick > self.next_tick.plus(window) {
            let next_tick = self.next_tick;
            let beyond = Rejection::BeyondWindow {
                tick,
                next_tick,
                window,
            };
            out.push(reject(player, beyond));
            return out;
        }
        // With what it sent for that tick already (a late input moved onto it): the forces
        // add up under the one limit, and the tick holds one command.
        let queued = self.pending.get(&scheduled).and_then(|p| p.get(&player));
        let max = self.config.max_forces_per_tick;
        if queued.map_or(0, |q| q.forces.len()) + input.forces.len() > max as usize {
            let tick = scheduled;
            out.push(reject(player, Rejection::TooManyForces { tick, max }));
            return out;
        }
        if queued.is_some_and(|q| !q.command.is_empty()) && !input.command.is_empty() {
            let tick = scheduled;
            out.push(reject(player, Rejection::CommandTaken { tick }));
            return out;
        }
        let pending = self.pending.entry(scheduled).or_default();
        let queued = pending.entry(player).or_default();
        queued.forces.extend(input.forces);
        if !input.command.is_empty() {
            queued.command = input.command;
        }
        if scheduled != tick {
            let requested = tick;
            out.push(send(
                player,
                ServerMsg::InputMoved {
                    requested,
                    scheduled,
                },
            ));
        }
        out
    }

    /// A player's hashes of a run of ticks from `first`.
    fn hashes(&mut self, player: PlayerId, first: Tick, hashes: &[u64]) -> Vec<Out> {
        if hashes.len() > MAX_HASHES_PER_MESSAGE {
            let max = MAX_HASHES_PER_MESSAGE;
            return vec![reject(player, Rejection::TooManyHashes { max })];
        }
        // Ticks past the last one there can be are no ticks at all.
        let ticks = (0..).map_while(|i| first.0.checked_add(i).map(Tick));
        let reports = ticks.zip(hashes);
        reports
            .flat_map(|(t, &h)| self.hash(player, t, h))
            .collect()
    }

    /// A player's state hash of `tick`. Each player's first report of a tick counts (and is
    /// recorded); repeats, and ticks already judged, are ignored. A tick is judged once every
    /// connected player who can report it has (not those silent for too long, nor those
    /// whose hashes were in a minority: judging, and checkpoints, go on without them). The
    /// first disagreement is announced with who computed what (a majority, or none), and one
    /// player of each of the two largest groups is asked for a state dump. A spectator's goes
    /// to the spectators' checks instead.
    fn hash(&mut self, player: PlayerId, tick: Tick, hash: u64) -> Vec<Out> {
        if tick >= self.next_tick {
            return Vec::new();
        }
        let next_tick = self.next_tick;
        let Some(p) = self.players.get_mut(&player) else {
            return Vec::new();
        };
        if !p.plays() {
            return self.spectator_hash(player, tick, hash);
        }
        (p.heard, p.silent) = (next_tick, false);
        if p.desynced {
            return Vec::new();
        }
        // Those who joined from a later checkpoint never report this tick.
        let players = self.players.iter();
        let required = players.filter(|(_, p)| p.counted() && p.from <= tick);
        let required = required.map(|(&id, _)| id);
        let Some(verdict) = self.hashes.report(tick, player, hash, required) else {
            return Vec::new();
        };
        let mut out: Vec<Out> = self
            .record(|| Record::Hash(tick, player, hash))
            .into_iter()
            .collect();
        let (groups, majority) = match verdict {
            Verdict::Pending => return out,
            Verdict::Agree(hash) => (Vec::new(), Some(hash)),
            Verdict::Disagree { groups, majority } => (groups, majority),
        };
        let outcome = self.checkpoints.confirm(tick, majority);
        out.extend(self.checkpoint_outcome(outcome));
        if let Some(hash) = majority {
            let wrong = self.spectators.decided(tick, hash);
            out.extend(wrong.into_iter().map(|s| self.spectator_desync(s, tick)));
            // The minority's hashes no longer count (those already in for later ticks
            // neither): the majority goes on without them.
            for &id in groups.iter().skip(1).flatten() {
                if let Some(p) = self.players.get_mut(&id) {
                    p.desynced = true;
                    self.hashes.forget(id);
                }
            }
        }
        if groups.is_empty() {
            return out;
        }
        let desync = Desync { tick, groups };
        if self.desync.is_some() {
            // A later minority is recorded (it counts no more); a tie, as the first
            // desync's was, would be recorded again every tick.
            if majority.is_some() {
                out.extend(self.record(|| Record::Desync(tick, desync.disagreeing())));
            }
            return out;
        }
        out.extend(self.record(|| Record::Desync(tick, desync.disagreeing())));
        self.desync = Some(tick);
        // A dump from each of the two largest groups: what most computed, and the nearest rival.
        let dump_from: Vec<PlayerId> = desync.groups.iter().take(2).map(|g| g[0]).collect();
        out.push(Out::Send(To::All, ServerMsg::Desync(desync)));
        for p in dump_from {
            self.dump_requested.insert(p);
            out.push(send(p, ServerMsg::DumpRequest { tick }));
        }
        out
    }

    /// A part of a state dump uploaded by `player`; kept only for the desynced tick, and only
    /// from a player asked for it (so the dumps held are at most two).
    fn dump(&mut self, player: PlayerId, tick: Tick, part: Part) -> Vec<Out> {
        if self.desync != Some(tick) || !self.dump_requested.contains(&player) {
            return vec![reject(player, Rejection::NoDumpRequested { tick })];
        }
        if self.dumps.contains_key(&player) {
            return Vec::new();
        }
        let max = self.config.max_snapshot_bytes;
        let (mut held, room) = match self.dump_uploads.remove(&player) {
            Some((assembly, room)) => (Some(assembly), room),
            // Past `max`, the assembly refuses it: no more is reserved.
            None => match self
                .budget
                .reserve((part.total as usize).min(max), Use::Dump)
            {
                Some(room) => (None, room),
                // The rest of an upload refused at its first part: refused once.
                None if part.offset != 0 => return Vec::new(),
                None => {
                    let total = part.total;
                    return vec![reject(player, Rejection::NoRoom { tick, total })];
                }
            },
        };
        let bytes = match Assembly::receive(&mut held, part, max) {
            Ok(Some(bytes)) => Bytes::from(bytes),
            Ok(None) => {
                let assembly = held.expect("an incomplete payload is held");
                self.dump_uploads.insert(player, (assembly, room));
                return Vec::new();
            }
            Err(error) => return vec![reject(player, Rejection::BadPart { tick, error })],
        };
        // One message for every watcher: encoded once, the same bytes in every outbox.
        let watchers: Vec<PlayerId> = self.dump_watchers.iter().copied().collect();
        let out = match watchers.is_empty() {
            true => Vec::new(),
            false => dump_parts(To::Some(watchers), player, tick, &bytes),
        };
        self.dumps.insert(player, (bytes, room));
        out
    }

    /// Sends `player` the dumps held for `tick`, in parts, and each one still to come. Once
    /// per name in a match: each fetch queues a copy of up to `max_snapshot_bytes` per dump
    /// for that connection, and a name rejoining to fetch again would queue one per rejoin.
    fn fetch_dumps(&mut self, player: PlayerId, tick: Tick) -> Vec<Out> {
        let Some(name) = self.players.get(&player).map(|p| &p.name) else {
            return Vec::new();
        };
        if self.desync != Some(tick) || self.dump_fetchers.contains(name) {
            return Vec::new();
        }
        self.dump_fetchers.insert(name.clone());
        self.dump_watchers.insert(player);
        let dumps = self.dumps.iter();
        let out =
            dumps.flat_map(|(&from, (bytes, _))| dump_parts(To::One(player), from, tick, bytes));
        out.collect()
    }

    /// Carries out what became of a checkpoint upload: an accepted one lets older frames go.
    fn checkpoint_outcome(&mut self, outcome: Outcome) -> Vec<Out> {
        match outcome {
            Outcome::Pending => Vec::new(),
            Outcome::Accepted { keep_after } => {
                if let Some(tick) = keep_after {
                    self.frames.forget_through(tick);
                }
                let waiting = self
                    .players
                    .iter()
                    .filter(|(_, p)| p.resync_wanted && p.presence == Presence::Connected);
                let waiting: Vec<PlayerId> = waiting.map(|(&id, _)| id).collect();
                waiting
                    .into_iter()
                    .flat_map(|id| self.grant_resync(id))
                    .collect()
            }
            Outcome::Rejected(uploader, rejection) => vec![reject(uploader, rejection)],
        }
    }

    /// `reporter` restored the checkpoint of `tick` and found the wrong hash: it is
    /// discarded (that one alone), everyone hears who uploaded and who reported it, its
    /// uploader is asked for no more checkpoints while others can be, and the reporter starts
    /// again from the checkpoint left (or tick 0). Only the checkpoint the reporter was sent
    /// may be disputed, and only once by each name in a match; any other dispute, or one that
    /// leaves nothing to start from, sends the reporter away (it may rejoin later).
    fn dispute(&mut self, reporter: PlayerId, tick: Tick) -> Vec<Out> {
        let Some(p) = self.players.get_mut(&reporter) else {
            return Vec::new();
        };
        if p.checkpoint_sent != Some(tick) || self.disputers.contains(&p.name) {
            return self.send_away(reporter, CloseReason::Unavailable);
        }
        p.checkpoint_sent = None;
        self.disputers.insert(p.name.clone());
        let mut out = Vec::new();
        if let Some(gone) = self.checkpoints.dispute(tick) {
            let uploader = gone.uploader;
            let disputed = ServerMsg::CheckpointDisputed {
                tick,
                uploader,
                reporter,
            };
            out.push(Out::Send(To::All, disputed));
        }
        if !self.can_catch_up() {
            out.extend(self.send_away(reporter, CloseReason::Unavailable));
            return out;
        }
        let checkpoint = self.checkpoint();
        out.push(send(reporter, ServerMsg::Fallback { checkpoint }));
        out.extend(self.catch_up(reporter));
        out
    }

    /// Refuses a connected player and closes its connection; it departs as if its connection
    /// were lost (a player's slot waits for its rejoin).
    pub(crate) fn send_away(&mut self, player: PlayerId, refusal: CloseReason) -> Vec<Out> {
        let mut out = vec![
            send(player, ServerMsg::Closing(refusal)),
            Out::Close(player),
        ];
        out.extend(self.drop_player(player));
        out
    }

    /// A match that has not started ends once no player has been connected to it for the
    /// rejoin grace (at least a second): otherwise players who left before it started, a
    /// join that was refused, or a spectator alone would leave it waiting, and held, for ever.
    fn wait(&mut self) -> Vec<Out> {
        let anyone = self
            .players
            .values()
            .any(|p| p.plays() && p.presence == Presence::Connected);
        if anyone {
            self.empty_since = None;
            return Vec::new();
        }
        let since = *self.empty_since.get_or_insert(self.now);
        let rate = f64::from(self.config.tick_rate.max(1));
        let grace = Duration::from_secs_f64(self.config.rejoin_grace as f64 / rate);
        if self.now.saturating_sub(since) >= grace.max(Duration::from_secs(1)) {
            return self.end(EndReason::EveryoneLeft);
        }
        Vec::new()
    }

    fn end(&mut self, reason: EndReason) -> Vec<Out> {
        self.phase = Phase::Ended;
        let mut out = vec![Out::Send(To::All, ServerMsg::MatchEnded(reason))];
        out.extend(self.players.keys().map(|&p| Out::Close(p)));
        out
    }
}

impl Player {
    fn new(name: &str, role: Role, config: &MatchConfig) -> Self {
        Self {
            name: name.to_owned(),
            presence: Presence::Connected,
            from: Tick(0),
            checkpoint_sent: None,
            heard: Tick(0),
            silent: false,
            desynced: false,
            resync_wanted: false,
            rtt: Rtt::default(),
            delay: InputDelay::new(config.input_delay, config.tick_rate),
            role,
        }
    }

    /// Whether it plays (rather than watches).
    fn plays(&self) -> bool {
        self.role == Role::Player
    }

    /// Whether its hashes are waited for: a connected player, neither silent for too long
    /// nor in a minority since it joined.
    fn counted(&self) -> bool {
        self.plays() && self.presence == Presence::Connected && !self.silent && !self.desynced
    }
}

/// A dump of `from`'s, in parts (views of it), for `to`.
fn dump_parts(to: To, from: PlayerId, tick: Tick, bytes: &Bytes) -> Vec<Out> {
    let parts = split(bytes.clone()).into_iter();
    let dump = |part| ServerMsg::Dump {
        player: from,
        tick,
        part,
    };
    parts
        .map(|part| Out::Send(to.clone(), dump(part)))
        .collect()
}

/// A message for one player.
fn send(player: PlayerId, msg: ServerMsg) -> Out {
    Out::Send(To::One(player), msg)
}

/// Tells `player` that its message was rejected.
fn reject(player: PlayerId, rejection: Rejection) -> Out {
    send(player, ServerMsg::Rejected(rejection))
}
