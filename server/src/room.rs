//! One match, as a plain state machine: fed joins, inputs, hashes and clock ticks, it returns
//! the messages to send and the records to keep. No sockets, no clocks, no tasks: the tokio
//! layer wraps it, and tests drive it directly.

use springlock_net::{Force, PlayerId, Refusal, ServerMsg, Tick, Welcome};
use std::collections::BTreeMap;

/// How a match runs; the same for every match of a server.
#[derive(Clone, Debug)]
pub struct RoomConfig {
    /// Ticks per second.
    pub tick_rate: u16,
    /// Ticks between the current tick and the one new inputs are meant for.
    pub input_delay: u16,
    /// Slots in a match.
    pub max_players: u8,
    /// Players that start the match by joining (at most `max_players`).
    pub start_players: u8,
    /// The largest force component accepted, in Q32.32 bits.
    pub max_force_bits: i64,
    /// The most forces one player may send for one tick.
    pub max_forces_per_tick: usize,
    /// How far ahead of the next frame an input may be, in ticks.
    pub input_window: u32,
    /// How long a dropped player's slot is kept for a rejoin, in ticks.
    pub rejoin_grace: u32,
    /// The match ends at this tick, if set.
    pub tick_limit: Option<u32>,
}

impl Default for RoomConfig {
    fn default() -> Self {
        Self {
            tick_rate: 30,
            input_delay: 3,
            max_players: 8,
            start_players: 2,
            max_force_bits: 1_000_000 << 32,
            max_forces_per_tick: 64,
            input_window: 300,
            rejoin_grace: 30 * 30,
            tick_limit: None,
        }
    }
}

/// Who a message is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum To {
    /// One player.
    One(PlayerId),
    /// Every connected player.
    All,
    /// Every connected player but one.
    AllBut(PlayerId),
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
}

/// What a replay keeps: everything needed to re-simulate the match and check its hashes.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Record {
    /// A player took a slot (or took it back).
    Joined(PlayerId, String),
    /// A player left or dropped.
    Left(PlayerId),
    /// The frame of a tick, as sent.
    Frame(Tick, Vec<(PlayerId, Vec<Force>)>),
    /// A player's state hash of a tick.
    Hash(Tick, PlayerId, u64),
    /// Hashes of this tick disagreed.
    Desync(Tick, Vec<PlayerId>),
}

#[derive(Clone, Debug)]
struct Player {
    name: String,
    /// `None` while connected; the tick it dropped at otherwise.
    dropped_at: Option<Tick>,
    left: bool,
}

/// One match's state.
#[derive(Debug)]
pub struct Room {
    config: RoomConfig,
    settings: Vec<u8>,
    players: BTreeMap<PlayerId, Player>,
    started: bool,
    ended: bool,
    next_tick: Tick,
    pending: BTreeMap<Tick, BTreeMap<PlayerId, Vec<Force>>>,
    frames: Vec<ServerMsg>,
    hashes: BTreeMap<Tick, BTreeMap<PlayerId, u64>>,
    desync: Option<Tick>,
    dumps: BTreeMap<Tick, BTreeMap<PlayerId, Vec<u8>>>,
}

impl Room {
    /// A match with the settings of its first join.
    pub fn new(config: RoomConfig, settings: Vec<u8>) -> Self {
        Self {
            config,
            settings,
            players: BTreeMap::new(),
            started: false,
            ended: false,
            next_tick: Tick(0),
            pending: BTreeMap::new(),
            frames: Vec::new(),
            hashes: BTreeMap::new(),
            desync: None,
            dumps: BTreeMap::new(),
        }
    }

    /// The match's settings blob.
    pub fn settings(&self) -> &[u8] {
        &self.settings
    }
    /// The tick of the next frame.
    pub fn next_tick(&self) -> Tick {
        self.next_tick
    }
    /// Whether frames are being produced.
    pub fn started(&self) -> bool {
        self.started
    }
    /// Whether the match is over (every player left, or the tick limit was reached).
    pub fn ended(&self) -> bool {
        self.ended
    }
    /// Players currently connected.
    pub fn connected(&self) -> usize {
        self.players
            .values()
            .filter(|p| p.dropped_at.is_none() && !p.left)
            .count()
    }
    /// The first tick whose hashes disagreed, if any.
    pub fn desync(&self) -> Option<Tick> {
        self.desync
    }

    /// Admits a player (or takes one back into its slot) and catches it up.
    pub fn join(
        &mut self,
        name: String,
        rejoin: Option<PlayerId>,
    ) -> Result<(PlayerId, Vec<Out>), Refusal> {
        if self.ended {
            return Err(Refusal::MatchOver);
        }
        let mut out = Vec::new();
        let player = match rejoin {
            Some(id) => {
                let grace = self.config.rejoin_grace;
                let p = self.players.get_mut(&id).ok_or(Refusal::NoSuchSlot)?;
                let within = p
                    .dropped_at
                    .is_some_and(|t| self.next_tick.0 - t.0 <= grace);
                if p.left || !within {
                    return Err(Refusal::NoSuchSlot);
                }
                p.dropped_at = None;
                out.push(Out::Send(To::AllBut(id), ServerMsg::PlayerRejoined(id)));
                id
            }
            None => {
                let id = (0..self.config.max_players)
                    .map(PlayerId)
                    .find(|id| !self.players.contains_key(id))
                    .ok_or(Refusal::MatchFull)?;
                self.players.insert(
                    id,
                    Player {
                        name: name.clone(),
                        dropped_at: None,
                        left: false,
                    },
                );
                out.push(Out::Send(
                    To::AllBut(id),
                    ServerMsg::PlayerJoined(id, name.clone()),
                ));
                id
            }
        };
        out.push(Out::Record(Record::Joined(
            player,
            self.players[&player].name.clone(),
        )));
        let welcome = Welcome {
            player,
            tick_rate: self.config.tick_rate,
            input_delay: self.config.input_delay,
            settings: self.settings.clone(),
            roster: self
                .players
                .iter()
                .map(|(&id, p)| (id, p.name.clone()))
                .collect(),
            next_tick: self.next_tick,
        };
        out.push(Out::Send(To::One(player), ServerMsg::Welcome(welcome)));
        out.extend(
            self.frames
                .iter()
                .map(|f| Out::Send(To::One(player), f.clone())),
        );
        if !self.started && self.connected() >= usize::from(self.config.start_players) {
            self.started = true;
        }
        Ok((player, out))
    }

    /// Starts the match with whoever is present.
    pub fn start(&mut self) {
        self.started = !self.ended;
    }

    /// A player's connection is gone: `left` for good, or dropped (it may rejoin).
    pub fn disconnect(&mut self, player: PlayerId, left: bool) -> Vec<Out> {
        let Some(p) = self.players.get_mut(&player) else {
            return Vec::new();
        };
        let was_connected = p.dropped_at.is_none() && !p.left;
        p.left |= left;
        p.dropped_at.get_or_insert(self.next_tick);
        if !was_connected {
            return Vec::new();
        }
        let mut out = vec![
            Out::Send(To::AllBut(player), ServerMsg::PlayerLeft(player)),
            Out::Record(Record::Left(player)),
        ];
        if self
            .players
            .values()
            .all(|p| p.left || p.dropped_at.is_some())
            && self.started
        {
            out.extend(self.end("every player left"));
        }
        out
    }

    /// A player's input for `tick` and its hash of an earlier tick.
    pub fn input(
        &mut self,
        player: PlayerId,
        tick: Tick,
        forces: Vec<Force>,
        hash: Option<(Tick, u64)>,
    ) -> Vec<Out> {
        let mut out = Vec::new();
        if let Some((t, h)) = hash {
            out.extend(self.hash(player, t, h));
        }
        if forces.is_empty() {
            return out;
        }
        let refuse = |why: String| Out::Send(To::One(player), ServerMsg::Error(why));
        if let Some(f) = forces.iter().find(|f| {
            f.bits
                .iter()
                .any(|b| b.unsigned_abs() > self.config.max_force_bits as u64)
        }) {
            out.push(refuse(format!(
                "force on {} exceeds the bound of {} bits",
                f.node, self.config.max_force_bits
            )));
            return out;
        }
        if tick.0 > self.next_tick.0.saturating_add(self.config.input_window) {
            out.push(refuse(format!(
                "input for tick {} is beyond the window (next tick {})",
                tick.0, self.next_tick.0
            )));
            return out;
        }
        let scheduled = tick.max(self.next_tick);
        let slot = self
            .pending
            .entry(scheduled)
            .or_default()
            .entry(player)
            .or_default();
        if slot.len() + forces.len() > self.config.max_forces_per_tick {
            out.push(refuse(format!(
                "more than {} forces for tick {}",
                self.config.max_forces_per_tick, scheduled.0
            )));
            return out;
        }
        slot.extend(forces);
        if scheduled != tick {
            out.push(Out::Send(
                To::One(player),
                ServerMsg::InputMoved {
                    requested: tick,
                    scheduled,
                },
            ));
        }
        out
    }

    /// A player's state hash of `tick`. Once every connected player has reported it, the
    /// hashes are compared; the first disagreement is announced with the players who differ
    /// from the majority, and one player from each side is asked for a state dump.
    fn hash(&mut self, player: PlayerId, tick: Tick, hash: u64) -> Vec<Out> {
        if tick >= self.next_tick || self.desync.is_some_and(|d| d < tick) {
            return Vec::new();
        }
        let mut out = vec![Out::Record(Record::Hash(tick, player, hash))];
        let reports = self.hashes.entry(tick).or_default();
        reports.insert(player, hash);
        let connected: Vec<PlayerId> = self
            .players
            .iter()
            .filter(|(_, p)| p.dropped_at.is_none() && !p.left)
            .map(|(&id, _)| id)
            .collect();
        if !connected.iter().all(|id| reports.contains_key(id)) {
            return out;
        }
        let reports = self.hashes.remove(&tick).unwrap_or_default();
        // Older ticks that never completed will not: forget them.
        self.hashes.retain(|&t, _| t > tick);
        let mut votes: BTreeMap<u64, Vec<PlayerId>> = BTreeMap::new();
        for (&p, &h) in &reports {
            votes.entry(h).or_default().push(p);
        }
        if votes.len() < 2 || self.desync.is_some() {
            return out;
        }
        // The majority: most votes, ties to the side holding the smallest player id.
        let majority = votes
            .values()
            .max_by(|a, b| a.len().cmp(&b.len()).then(b[0].cmp(&a[0])))
            .cloned()
            .unwrap_or_default();
        let disagreeing: Vec<PlayerId> = reports
            .keys()
            .copied()
            .filter(|p| !majority.contains(p))
            .collect();
        self.desync = Some(tick);
        out.push(Out::Record(Record::Desync(tick, disagreeing.clone())));
        out.push(Out::Send(
            To::All,
            ServerMsg::Desync {
                tick,
                disagreeing: disagreeing.clone(),
            },
        ));
        for p in [majority[0], disagreeing[0]] {
            out.push(Out::Send(To::One(p), ServerMsg::DumpRequest { tick }));
        }
        out
    }

    /// A state dump uploaded by `player`; kept only for the desynced tick.
    pub fn dump(&mut self, player: PlayerId, tick: Tick, bytes: Vec<u8>) -> Vec<Out> {
        if self.desync != Some(tick) {
            return vec![Out::Send(
                To::One(player),
                ServerMsg::Error(format!("no dump was asked for tick {}", tick.0)),
            )];
        }
        self.dumps.entry(tick).or_default().insert(player, bytes);
        Vec::new()
    }

    /// Sends `player` the dumps held for `tick`.
    pub fn fetch_dumps(&self, player: PlayerId, tick: Tick) -> Vec<Out> {
        let dumps = self.dumps.get(&tick).into_iter().flatten();
        dumps
            .map(|(&from, bytes)| {
                Out::Send(
                    To::One(player),
                    ServerMsg::Dump {
                        player: from,
                        tick,
                        bytes: bytes.clone(),
                    },
                )
            })
            .collect()
    }

    /// The clock: emits the next frame if the match is running, and ends it at the limit.
    pub fn tick(&mut self) -> Vec<Out> {
        if !self.started || self.ended {
            return Vec::new();
        }
        let tick = self.next_tick;
        let inputs: Vec<(PlayerId, Vec<Force>)> = self
            .pending
            .remove(&tick)
            .unwrap_or_default()
            .into_iter()
            .collect();
        let frame = ServerMsg::Frame {
            tick,
            inputs: inputs.clone(),
        };
        self.frames.push(frame.clone());
        self.next_tick = tick.plus(1);
        let grace = self.config.rejoin_grace;
        for p in self.players.values_mut() {
            if p.dropped_at.is_some_and(|t| self.next_tick.0 - t.0 > grace) {
                p.left = true;
            }
        }
        let mut out = vec![
            Out::Record(Record::Frame(tick, inputs)),
            Out::Send(To::All, frame),
        ];
        if self
            .config
            .tick_limit
            .is_some_and(|limit| self.next_tick.0 >= limit)
        {
            out.extend(self.end("tick limit reached"));
        }
        out
    }

    fn end(&mut self, why: &str) -> Vec<Out> {
        self.ended = true;
        let mut out = vec![Out::Send(To::All, ServerMsg::MatchEnded(why.to_owned()))];
        out.extend(self.players.keys().map(|&p| Out::Close(p)));
        out
    }

    /// Whether `player` is connected now.
    pub fn is_connected(&self, player: PlayerId) -> bool {
        self.players
            .get(&player)
            .is_some_and(|p| p.dropped_at.is_none() && !p.left)
    }
}
