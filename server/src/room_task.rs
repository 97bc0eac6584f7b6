//! The task that owns one match: it runs the clock, feeds the [`Room`], routes what the room
//! says to the players' connections and appends records to the replay.

use crate::config::{ServerConfig, Stats};
use crate::replay::{Header, ReplayWriter};
use crate::room::{Out, Room, To};
use springlock_net::{Force, PROTOCOL_VERSION, PlayerId, Refusal, ServerMsg, Tick};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

/// What a connection tells its match.
#[derive(Debug)]
pub(crate) enum Event {
    Join {
        name: String,
        rejoin: Option<PlayerId>,
        conn: u64,
        reply: oneshot::Sender<Result<(PlayerId, mpsc::Receiver<ServerMsg>), Refusal>>,
    },
    Input {
        player: PlayerId,
        tick: Tick,
        forces: Vec<Force>,
        hash: Option<(Tick, u64)>,
    },
    Start,
    Dump {
        player: PlayerId,
        tick: Tick,
        bytes: Vec<u8>,
    },
    FetchDumps {
        player: PlayerId,
        tick: Tick,
    },
    Gone {
        player: PlayerId,
        conn: u64,
        left: bool,
    },
}

/// One connected player's outbox, and which connection it belongs to.
struct Outbox {
    conn: u64,
    tx: mpsc::Sender<ServerMsg>,
}

pub(crate) struct RoomTask {
    id: String,
    room: Room,
    outboxes: BTreeMap<PlayerId, Outbox>,
    replay: Option<ReplayWriter>,
    config: Arc<ServerConfig>,
    stats: Arc<Stats>,
}

impl RoomTask {
    pub(crate) fn new(
        id: String,
        settings: Vec<u8>,
        config: Arc<ServerConfig>,
        stats: Arc<Stats>,
    ) -> Self {
        let room = Room::new(config.room.clone(), settings.clone());
        let replay = config.replay_dir.as_ref().and_then(|dir| {
            let header = Header {
                protocol: PROTOCOL_VERSION,
                match_id: id.clone(),
                settings,
                tick_rate: config.room.tick_rate,
                input_delay: config.room.input_delay,
            };
            let path = dir.join(replay_file_name(&id));
            ReplayWriter::create(&path, header)
                .inspect_err(|e| warn!(match_id = %id, cause = %e, "cannot write replay"))
                .ok()
        });
        Self {
            id,
            room,
            outboxes: BTreeMap::new(),
            replay,
            config,
            stats,
        }
    }

    pub(crate) async fn run(
        mut self,
        mut events: mpsc::Receiver<Event>,
        shutdown: CancellationToken,
    ) {
        Stats::add(&self.stats.matches, 1);
        info!(match_id = %self.id, "match created");
        let period = Duration::from_secs_f64(1.0 / f64::from(self.config.room.tick_rate.max(1)));
        let mut clock = tokio::time::interval(period);
        clock.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
        loop {
            tokio::select! {
                _ = clock.tick() => {
                    let out = self.room.tick();
                    if !out.is_empty() {
                        Stats::add(&self.stats.frames, 1);
                    }
                    self.route(out);
                }
                event = events.recv() => match event {
                    Some(event) => self.handle(event),
                    None => break,
                },
                _ = shutdown.cancelled() => {
                    self.route(vec![Out::Send(To::All, ServerMsg::MatchEnded("server shutting down".into()))]);
                    break;
                }
            }
            if self.room.ended() {
                break;
            }
        }
        if let Some(replay) = &mut self.replay {
            let _ = replay.flush();
        }
        Stats::sub(&self.stats.matches, 1);
        info!(match_id = %self.id, ticks = self.room.next_tick().0, "match over");
    }

    fn handle(&mut self, event: Event) {
        let out = match event {
            Event::Join {
                name,
                rejoin,
                conn,
                reply,
            } => match self.room.join(name, rejoin) {
                Ok((player, out)) => {
                    let (tx, rx) =
                        mpsc::channel(self.config.outbox.max(1) + self.room.next_tick().0 as usize);
                    if reply.send(Ok((player, rx))).is_err() {
                        self.room.disconnect(player, false);
                        return;
                    }
                    self.outboxes.insert(player, Outbox { conn, tx });
                    Stats::add(&self.stats.players, 1);
                    out
                }
                Err(refusal) => {
                    let _ = reply.send(Err(refusal));
                    return;
                }
            },
            Event::Input {
                player,
                tick,
                forces,
                hash,
            } => self.room.input(player, tick, forces, hash),
            Event::Start => {
                self.room.start();
                Vec::new()
            }
            Event::Dump {
                player,
                tick,
                bytes,
            } => self.room.dump(player, tick, bytes),
            Event::FetchDumps { player, tick } => self.room.fetch_dumps(player, tick),
            Event::Gone { player, conn, left } => {
                if self.outboxes.get(&player).is_some_and(|o| o.conn == conn) {
                    self.drop_player(player, left)
                } else {
                    Vec::new()
                }
            }
        };
        self.route(out);
    }

    fn drop_player(&mut self, player: PlayerId, left: bool) -> Vec<Out> {
        if self.outboxes.remove(&player).is_some() {
            Stats::sub(&self.stats.players, 1);
        }
        self.room.disconnect(player, left)
    }

    /// Carries out what the room asked; a player whose outbox is full or gone is dropped
    /// (which the room may answer with more to carry out).
    fn route(&mut self, out: Vec<Out>) {
        let mut queue: std::collections::VecDeque<Out> = out.into();
        while let Some(o) = queue.pop_front() {
            match o {
                Out::Send(to, msg) => {
                    if matches!(msg, ServerMsg::Desync { .. }) {
                        Stats::add(&self.stats.desyncs, 1);
                    }
                    let targets: Vec<PlayerId> = match to {
                        To::One(p) => vec![p],
                        To::All => self.outboxes.keys().copied().collect(),
                        To::AllBut(x) => {
                            self.outboxes.keys().copied().filter(|&p| p != x).collect()
                        }
                    };
                    for p in targets {
                        let Some(outbox) = self.outboxes.get(&p) else {
                            continue;
                        };
                        if outbox.tx.try_send(msg.clone()).is_err() {
                            warn!(match_id = %self.id, player = p.0, "dropping a player that does not keep up");
                            Stats::add(&self.stats.rejected, 1);
                            queue.extend(self.drop_player(p, false));
                        }
                    }
                }
                Out::Record(record) => {
                    if let Some(replay) = &mut self.replay
                        && let Err(e) = replay.record(record)
                    {
                        warn!(match_id = %self.id, cause = %e, "replay write failed; replay stops");
                        self.replay = None;
                    }
                }
                Out::Close(p) => {
                    if self.outboxes.remove(&p).is_some() {
                        Stats::sub(&self.stats.players, 1);
                    }
                }
            }
        }
    }
}

/// A file name for a match's replay that any match id maps to safely.
pub fn replay_file_name(match_id: &str) -> String {
    let safe: String = match_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let digest = crate::auth::mint(b"replay-name", match_id);
    format!("{safe}-{}.replay", &crate::auth::to_hex(&digest)[..8])
}
