//! One bot peer: joins a relay, builds the arena from the match settings, flies its ship, and
//! reports what it saw. Used by the local match and by `client-demo play`.

use crate::arena::{self, Settings};
use crate::bots::{Bot, BotKind};
use serde::Serialize;
use springlock_net::{
    Event, JoinRequest, Lockstep, PlayerId, Session, TcpTransport, Tick, Token, diff_dumps,
};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How a peer plays.
#[derive(Clone, Debug)]
pub struct PeerOptions {
    /// The relay.
    pub server: String,
    /// The match.
    pub match_id: String,
    /// The join token.
    pub token: Token,
    /// How the bot flies.
    pub bot: BotKind,
    /// Leave once this many ticks are applied.
    pub ticks: u32,
    /// Settings to create the match with (ignored when joining an existing match).
    pub settings: Settings,
    /// Nudge one node by one ulp at the end of this tick's step (a deliberately broken peer).
    pub corrupt_at: Option<u32>,
    /// Drop the connection once at this tick, then rejoin.
    pub drop_at: Option<u32>,
    /// Write a PNG of the arena into this folder every this many ticks.
    pub render: Option<(std::path::PathBuf, u32)>,
}

/// What a peer saw, for the summary and `--json`.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PeerReport {
    /// Its slot.
    pub player: u8,
    /// Ticks applied.
    pub final_tick: u32,
    /// Hash after the last applied tick, hex.
    pub final_hash: String,
    /// `(tick, players)` of each desync announced.
    pub desyncs: Vec<(u32, Vec<u8>)>,
    /// The first difference between the dumps of a desynced tick, if both arrived.
    pub diff: Option<String>,
    /// The node the diff names.
    pub diff_node: Option<u32>,
    /// Bytes sent and received.
    pub bytes: (u64, u64),
    /// The tick it was caught up at (0 if it never had to catch up), and the seconds that
    /// took from the welcome.
    pub catch_up: (u32, f64),
    /// The checkpoint it joined from, if the relay had one.
    pub checkpoint: Option<u32>,
    /// The tick this peer was deliberately corrupted at, if it was.
    pub corrupted_at: Option<u32>,
    /// The node it nudged.
    pub corrupted_node: Option<u32>,
    /// Times the connection was re-established.
    pub reconnects: u32,
    /// Ship integrity at the end (nodes still in each hull).
    pub integrity: Vec<usize>,
}

/// What the progress display reads while peers run.
#[derive(Clone, Debug, Default)]
pub struct Status {
    /// What each player's peer has done.
    pub peers: BTreeMap<PlayerId, PeerStatus>,
    /// Ship integrity as seen by the first peer.
    pub integrity: Vec<usize>,
}

/// One peer, as the progress display sees it.
#[derive(Clone, Debug, Default)]
pub struct PeerStatus {
    /// The tick whose frame it applies next.
    pub next_tick: Tick,
    /// Its hashes of the latest ticks (a few hundred).
    pub hashes: BTreeMap<Tick, u64>,
}

fn join(o: &PeerOptions, rejoin: Option<PlayerId>) -> anyhow::Result<Session> {
    let transport = Box::new(TcpTransport::connect(&o.server)?);
    let request = JoinRequest {
        match_id: o.match_id.clone(),
        token: o.token.clone(),
        settings: o.settings.to_bytes(),
        rejoin,
    };
    Ok(Session::join(transport, request, Duration::from_secs(5))?)
}

/// Rejoins with exponential backoff (25 ms doubling to 1.6 s) for up to `within`.
fn rejoin(o: &PeerOptions, player: PlayerId, within: Duration) -> anyhow::Result<Session> {
    let start = Instant::now();
    let mut wait = Duration::from_millis(25);
    loop {
        match join(o, Some(player)) {
            Ok(s) => return Ok(s),
            Err(e) if start.elapsed() + wait > within => return Err(e.context("rejoin gave up")),
            Err(_) => {
                std::thread::sleep(wait);
                wait = (wait * 2).min(Duration::from_millis(1600));
            }
        }
    }
}

/// Plays until `o.ticks` are applied, the match ends, or `stop` is set.
pub fn run(
    o: PeerOptions,
    status: Option<Arc<Mutex<Status>>>,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<PeerReport> {
    let session = join(&o, None)?;
    let player = session.player();
    let settings = Settings::from_bytes(&session.welcome().settings)?;
    let mut arena = arena::build(&settings)?;
    if let Some(tick) = o.corrupt_at {
        // During the step applying frame T, the world's tick is still T.
        let node = arena.ships[0].nodes[3];
        arena.sim.push_effect(Box::new(springlock_sim::Perturb {
            tick: u64::from(tick),
            node,
        }))?;
    }
    let mut bot = Bot::new(o.bot, settings.seed, player.0);
    let checkpoint = session.welcome().checkpoint.map(|t| t.0);
    let mut lockstep = Lockstep::new(session, arena.sim);
    let mut report = PeerReport {
        player: player.0,
        corrupted_at: o.corrupt_at,
        checkpoint,
        corrupted_node: o.corrupt_at.map(|_| arena.ships[0].nodes[3].0),
        ..PeerReport::default()
    };
    let mut dumps: BTreeMap<Tick, Vec<(PlayerId, Vec<u8>)>> = BTreeMap::new();
    let mut dropped = false;
    let catch_up_start = Instant::now();
    let mut caught_up = !lockstep.catching_up();
    while !stop.load(Ordering::Relaxed) {
        let before = lockstep.next_tick();
        // Never step past the last tick, even when several frames arrive at once.
        let budget = o.ticks.saturating_sub(before.0).min(10_000) as usize;
        let events = lockstep.update(budget);
        let now = lockstep.next_tick();
        if !caught_up && !lockstep.catching_up() {
            caught_up = true;
            report.catch_up = (now.0, catch_up_start.elapsed().as_secs_f64());
        }
        let mut ended = false;
        for event in events {
            match event {
                Event::Desync(desync) => {
                    let players = desync.disagreeing().iter().map(|p| p.0).collect();
                    report.desyncs.push((desync.tick.0, players));
                    lockstep.session_mut().fetch_dumps(desync.tick);
                }
                Event::Dump(from, tick, bytes) => {
                    let got = dumps.entry(tick).or_default();
                    got.push((from, bytes));
                    if got.len() == 2 && report.diff.is_none() {
                        if let Ok(Some(d)) = diff_dumps(&got[0].1, &got[1].1) {
                            report.diff_node = d.node.map(|n| n.0);
                            report.diff = Some(d.to_string());
                        }
                    } else if got.len() < 2 {
                        lockstep.session_mut().fetch_dumps(tick);
                    }
                }
                Event::Ended(_) => ended = true,
                Event::Disconnected(_) | Event::Refused(_) => {
                    tracing::info!(player = player.0, ?event, "disconnected; rejoining");
                    let session = rejoin(&o, player, Duration::from_secs(10))?;
                    lockstep.replace_session(session);
                    report.reconnects += 1;
                }
                _ => {}
            }
        }
        if ended || now.0 >= o.ticks {
            break;
        }
        if o.drop_at.is_some_and(|t| now.0 >= t) && !dropped {
            dropped = true;
            // A network drop: the socket goes away without a goodbye.
            lockstep.session_mut().drop_connection();
            let session = rejoin(&o, player, Duration::from_secs(10))?;
            lockstep.replace_session(session);
            report.reconnects += 1;
            continue;
        }
        if let Some((dir, every)) = &o.render
            && now > before
            && (before.0..now.0).any(|t| (t + 1) % every.max(&1) == 0)
        {
            crate::render::write_image(lockstep.sim().world(), dir)?;
        }
        while lockstep.wanted_input().is_some() {
            let ship = usize::from(player.0) % arena.ships.len();
            let forces = bot.decide(lockstep.sim().world(), ship, &arena.ships);
            lockstep.push_input(forces)?;
        }
        if let (Some(status), Some((tick, hash))) = (&status, lockstep.last_hash()) {
            let mut s = status.lock().unwrap_or_else(|e| e.into_inner());
            let entry = s.peers.entry(player).or_default();
            entry.next_tick = tick.plus(1);
            entry.hashes.insert(tick, hash);
            while entry.hashes.len() > 256 {
                entry.hashes.pop_first();
            }
            if player.0 == 0 {
                s.integrity = arena::integrity(lockstep.sim().world(), &arena.ships);
            }
        }
        if now == before {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    if !lockstep.session().is_closed() {
        lockstep.session_mut().leave();
    }
    report.final_tick = lockstep.next_tick().0;
    report.final_hash = lockstep
        .last_hash()
        .map_or(String::new(), |(_, h)| format!("{h:016x}"));
    let traffic = lockstep.session().traffic();
    report.bytes = (traffic.sent, traffic.received);
    report.integrity = arena::integrity(lockstep.sim().world(), &arena.ships);
    Ok(report)
}
