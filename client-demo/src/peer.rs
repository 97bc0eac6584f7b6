//! One bot peer: joins a relay, builds the arena from the match settings, flies its ship, and
//! reports what it saw. Used by the local match and by `client-demo play`.

use crate::arena::{self, Settings};
use crate::bots::{Bot, BotKind};
use serde::Serialize;
use springlock_net::{
    CloseReason, DesyncReport, Disconnect, Event, Input, JoinRequest, Lockstep, PlayerId,
    Prediction, QuicOptions, QuicTransport, Session, TcpTransport, Tick, TlsClient, Token,
    Transfer, Transport,
};
use std::collections::BTreeMap;
use std::net::ToSocketAddrs;
use std::path::PathBuf;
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
    pub ticks: u64,
    /// Settings to create the match with (ignored when joining an existing match).
    pub settings: Settings,
    /// Nudge one node by one ulp at the end of this tick's step (a deliberately broken peer).
    pub corrupt_at: Option<u64>,
    /// Drop the connection once at this tick, then rejoin.
    pub drop_at: Option<u64>,
    /// Write a PNG of the arena into this folder every this many ticks.
    pub render: Option<(PathBuf, u64)>,
    /// Write both sides' dumps of a desync into this folder, for `client-demo diff`.
    pub dump_dir: Option<PathBuf>,
    /// How it reaches the relay.
    pub link: Link,
    /// Whether it predicts ([`Lockstep::with_prediction`]): its ship answers its bot at
    /// once instead of a round trip and the input delay later.
    pub predict: bool,
}

/// How a peer reaches the relay: plain TCP, TLS over TCP, or QUIC (the last two trusting
/// the relay as their `TlsClient` says).
#[derive(Clone, Debug, Default)]
pub enum Link {
    /// Plain TCP.
    #[default]
    Tcp,
    /// TLS over TCP.
    Tls(TlsClient),
    /// QUIC, to the relay's QUIC endpoint.
    Quic(TlsClient),
}

/// What a peer saw, for the summary and `--json`.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PeerReport {
    /// Its slot.
    pub player: u8,
    /// Whether it watched (a spectator's token) rather than played.
    pub spectator: bool,
    /// Ticks applied.
    pub final_tick: u64,
    /// Hash after the last applied tick, hex.
    pub final_hash: String,
    /// `(tick, players)` of each desync announced.
    pub desyncs: Vec<(u64, Vec<u8>)>,
    /// The desync's report: where the two sides' dumps first differ, if both arrived.
    pub diff: Option<String>,
    /// The node the report names.
    pub diff_node: Option<u32>,
    /// The step's first effect whose output differed, as the report names it.
    pub diff_effect: Option<String>,
    /// The dump files written, if `dump_dir` was given.
    pub dump_files: Vec<PathBuf>,
    /// Bytes sent and received.
    pub bytes: (u64, u64),
    /// The tick it was caught up at (0 if it never had to catch up), and the seconds that
    /// took from the welcome.
    pub catch_up: (u64, f64),
    /// The checkpoint it joined from, if the relay had one.
    pub checkpoint: Option<u64>,
    /// The tick this peer was deliberately corrupted at, if it was.
    pub corrupted_at: Option<u64>,
    /// The node it nudged.
    pub corrupted_node: Option<u32>,
    /// Times the connection was re-established.
    pub reconnects: u32,
    /// Why each connection ended before the match did (the session's or the relay's words).
    pub disconnects: Vec<String>,
    /// The checkpoint it resynced from, found in a desync's minority.
    pub resynced_from: Option<u64>,
    /// What is left of each ship at the end: its pieces' sizes ([`arena::pieces`]).
    pub pieces: Vec<Vec<usize>>,
    /// What became of every player's pushes in the frames it applied: a pirate's are all
    /// `foreign_forces_dropped`, on every peer alike.
    pub inputs: springlock_net::InputStats,
    /// What prediction did (zeros for a peer that does not predict).
    pub prediction: PredictionReport,
}

/// What a peer's prediction did, and how soon its own inputs showed.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PredictionReport {
    /// Confirmed frames that were not as predicted.
    pub rollbacks: u64,
    /// Ticks stepped again after them.
    pub resimulated_ticks: u64,
    /// The most predicted ticks one rollback undid.
    pub max_depth: u64,
    /// Ticks from pushing an input to the world drawn having stepped its tick, the median
    /// over the match: 0 when it shows at once, the input delay plus one in lockstep.
    pub own_input_latency_ticks: u64,
}

/// How many ticks after each push its input first showed, counted by value.
#[derive(Default)]
struct ShownAfter(BTreeMap<u64, u64>);

impl ShownAfter {
    /// The push of `tick` left the world drawn at `drawn`.
    fn pushed(&mut self, tick: Tick, drawn: Tick) {
        *self.0.entry(tick.plus(1).since(drawn)).or_default() += 1;
    }

    fn median(&self) -> u64 {
        let half = self.0.values().sum::<u64>() / 2;
        let mut seen = 0;
        for (&ticks, &count) in &self.0 {
            seen += count;
            if seen > half {
                return ticks;
            }
        }
        0
    }
}

/// What the progress display reads while peers run.
#[derive(Clone, Debug, Default)]
pub struct Status {
    /// What each player's peer has done.
    pub peers: BTreeMap<PlayerId, PeerStatus>,
    /// What is left of each ship, as the first peer sees it.
    pub pieces: Vec<Vec<usize>>,
    /// Peers that have stopped playing, for whatever reason.
    pub stopped: usize,
}

/// One peer, as the progress display sees it.
#[derive(Clone, Debug, Default)]
pub struct PeerStatus {
    /// The tick whose frame it applies next.
    pub next_tick: Tick,
    /// Its hashes of the latest ticks (a few hundred).
    pub hashes: BTreeMap<Tick, u64>,
}

/// Starts joining: returns at once, the welcome comes as an event.
fn join(o: &PeerOptions, rejoin: Option<PlayerId>) -> anyhow::Result<Session> {
    let addr = o.server.to_socket_addrs()?.next();
    let addr = addr.ok_or_else(|| anyhow::anyhow!("{} names no address", o.server))?;
    let transport: Box<dyn Transport> = match &o.link {
        Link::Tcp => Box::new(TcpTransport::connect(addr)?),
        Link::Tls(tls) => Box::new(TcpTransport::connect_tls(addr, tls)?),
        Link::Quic(tls) => {
            let route = Some(springlock_net::route_key(&o.match_id));
            let options = QuicOptions {
                route,
                ..QuicOptions::default()
            };
            Box::new(QuicTransport::connect_with(addr, tls, options)?)
        }
    };
    let request = JoinRequest {
        match_id: o.match_id.clone(),
        token: o.token.clone(),
        settings: o.settings.to_bytes(),
        rejoin,
    };
    Ok(Session::join(transport, request, Duration::from_secs(5)))
}

/// Polls a joining session until it is welcomed: the demo's loop before the world exists.
fn welcomed(mut session: Session) -> anyhow::Result<Session> {
    loop {
        for event in session.poll() {
            match event {
                Event::Welcome(_) => return Ok(session),
                Event::Disconnected(d) => anyhow::bail!("{d}"),
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Rejoining after a drop, with exponential backoff (25 ms doubling to 1.6 s) for 10 s.
struct Rejoin {
    since: Instant,
    wait: Duration,
    next_try: Instant,
}

impl Rejoin {
    const WITHIN: Duration = Duration::from_secs(10);

    fn start() -> Self {
        let now = Instant::now();
        let wait = Duration::from_millis(25);
        Self {
            since: now,
            wait,
            next_try: now,
        }
    }

    /// The attempt failed: when to try again, unless it is time to give up.
    fn failed(&mut self) -> anyhow::Result<()> {
        anyhow::ensure!(self.since.elapsed() < Self::WITHIN, "rejoin gave up");
        self.next_try = Instant::now() + self.wait;
        self.wait = (self.wait * 2).min(Duration::from_millis(1600));
        Ok(())
    }
}

/// Writes a desync's dumps into `dir`, one file per player.
fn write_dumps(dir: &std::path::Path, report: &DesyncReport) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut files = Vec::new();
    for (player, bytes) in &report.dumps {
        let tick = report.desync.tick.0;
        let path = dir.join(format!("dump-tick-{tick}-player-{}.bin", player.0));
        std::fs::write(&path, bytes)?;
        files.push(path);
    }
    Ok(files)
}

/// Plays until `o.ticks` are applied, the match ends, or `stop` is set.
pub fn run(
    o: PeerOptions,
    status: Option<Arc<Mutex<Status>>>,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<PeerReport> {
    let session = welcomed(join(&o, None)?)?;
    let welcome = session.welcome().expect("welcomed").clone();
    let player = welcome.player;
    let settings = Settings::from_bytes(&welcome.settings)?;
    let mut arena = arena::build(&settings, welcome.tick_rate)?;
    if let Some(tick) = o.corrupt_at {
        // During the step applying frame T, the world's tick is still T.
        let node = arena.ships[0].nodes[3];
        arena.sim.push_effect(Box::new(springlock_sim::Perturb {
            tick: Tick(tick),
            node,
        }))?;
    }
    let mut bot = Bot::new(o.bot, settings.seed, player.0);
    let mut lockstep = Lockstep::new(session, arena.sim).with_commands(crate::brace::command);
    if o.predict {
        lockstep = lockstep.with_prediction(Prediction::default());
    }
    let mut shown_after = ShownAfter::default();
    let mut report = PeerReport {
        player: player.0,
        spectator: welcome.role == springlock_net::Role::Spectator,
        corrupted_at: o.corrupt_at,
        checkpoint: welcome.checkpoint.map(|t| t.0),
        corrupted_node: o.corrupt_at.map(|_| arena.ships[0].nodes[3].0),
        ..PeerReport::default()
    };
    let mut dropped = false;
    let mut rejoin: Option<Rejoin> = None;
    let catch_up_start = Instant::now();
    let mut caught_up = !lockstep.catching_up();
    while !stop.load(Ordering::Relaxed) {
        if let Some(r) = &rejoin
            && lockstep.session().is_closed()
            && Instant::now() >= r.next_try
        {
            lockstep.replace_session(join(&o, Some(player))?);
        }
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
                Event::Welcome(_) => rejoin = None,
                Event::Transfer(Transfer::Resync(from)) => report.resynced_from = Some(from.0),
                Event::Desync(desync) => {
                    let players = desync.disagreeing().iter().map(|p| p.0).collect();
                    report.desyncs.push((desync.tick.0, players));
                }
                Event::DesyncReport(desync) => {
                    tracing::info!(player = player.0, "{desync}");
                    // Our world is not the match's: start again from the majority's newest
                    // checkpoint (the report is made, so our dump is uploaded).
                    if desync.desync.disagreeing().contains(&player) {
                        lockstep.resync();
                    }
                    if let Ok(c) = &desync.comparison {
                        report.diff = c.state.as_ref().map(|d| d.to_string());
                        report.diff_node = c.state.as_ref().and_then(|d| d.node).map(|n| n.0);
                        report.diff_effect = c.effect.as_ref().map(|e| e.to_string());
                    }
                    if let Some(dir) = &o.dump_dir {
                        report.dump_files = write_dumps(dir, &desync)?;
                    }
                }
                // The match ended while we were away: there is nothing to rejoin.
                Event::Ended(_)
                | Event::Disconnected(Disconnect::Closed(CloseReason::MatchOver)) => ended = true,
                Event::Disconnected(why) if !why.may_rejoin() => anyhow::bail!("{why}"),
                Event::Disconnected(why) => {
                    tracing::info!(player = player.0, %why, "disconnected; rejoining");
                    report.disconnects.push(why.to_string());
                    match &mut rejoin {
                        None => {
                            rejoin = Some(Rejoin::start());
                            report.reconnects += 1;
                        }
                        Some(r) => r.failed()?,
                    }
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
            rejoin = Some(Rejoin::start());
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
            // A player past the arena's ships owns none, and has nothing to push.
            let ship = usize::from(player.0);
            let input = match ship < arena.ships.len() {
                true => bot.decide(lockstep.sim().world(), ship, &arena.ships),
                false => Input::default(),
            };
            let tick = lockstep.push_input(input)?;
            shown_after.pushed(tick, lockstep.predicted_tick());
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
                s.pieces = arena::pieces(lockstep.confirmed_world(), &arena.ships);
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
    report.pieces = arena::pieces(lockstep.confirmed_world(), &arena.ships);
    report.inputs = lockstep.input_stats();
    let p = lockstep.prediction_stats();
    report.prediction = PredictionReport {
        rollbacks: p.rollbacks,
        resimulated_ticks: p.resimulated_ticks,
        max_depth: p.max_rollback_depth,
        own_input_latency_ticks: shown_after.median(),
    };
    Ok(report)
}
