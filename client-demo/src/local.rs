//! The local match: an embedded relay on a loopback port and several bot peers, each a
//! separate session on its own thread, as separate machines would be.

use crate::arena::Settings;
use crate::bots::BotKind;
use crate::peer::{self, Link, PeerOptions, PeerReport, Status};
use springlock_net::TlsClient;
use springlock_net::{DEFAULT_PREDICTION_WINDOW, Role, Tick, Token};
use springlock_server::{DelayPolicy, MatchConfig, ServerConfig, Tls};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How the bots of the local match reach its relay.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Over {
    /// Plain TCP.
    #[default]
    Tcp,
    /// TLS over TCP.
    Tls,
    /// QUIC.
    Quic,
}

/// Where peer `i` connects, given the relay's address: a test's proxy, say.
#[derive(Clone)]
pub struct Route(pub Arc<dyn Fn(u8, SocketAddr) -> SocketAddr + Send + Sync>);

impl std::fmt::Debug for Route {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Route")
    }
}

/// How the local match runs.
#[derive(Clone, Debug)]
pub struct LocalOptions {
    /// Bot peers.
    pub peers: u8,
    /// Ticks to play.
    pub ticks: u64,
    /// Ticks per second.
    pub tick_rate: u16,
    /// The arena's seed.
    pub seed: u64,
    /// Where the relay writes the match's replay.
    pub replay_dir: Option<PathBuf>,
    /// Peer (slot order of start) to corrupt at a tick, for the desync demonstration.
    pub corrupt: Option<(u8, u64)>,
    /// Peer that drops and rejoins at a tick.
    pub drop: Option<(u8, u64)>,
    /// Peer that joins only once the match has reached this tick.
    pub late: Option<(u8, u64)>,
    /// Where the first peer writes PNG images, and how many ticks apart.
    pub render: Option<(PathBuf, u64)>,
    /// Where the first peer writes both sides' dumps of a desync.
    pub dump_dir: Option<PathBuf>,
    /// Spectators watching the match (each joins once the match has run a second).
    pub spectators: u8,
    /// Players that join from elsewhere (a browser, [`token`]): each has a ship, and the
    /// match starts once they are in.
    pub guests: u8,
    /// Where the relay also takes WebSocket connections (a browser's).
    pub websocket: Option<Arc<std::net::TcpListener>>,
    /// Where the relay takes TCP connections, bound by the caller so that a guest knows the
    /// address (a game of its own joining, say); by default a new loopback port. The relay
    /// makes the socket non-blocking (the caller's handle shares it).
    pub listener: Option<Arc<std::net::TcpListener>>,
    /// How the bots reach the relay.
    pub over: Over,
    /// How every bot flies (by default chasers and drifters in turn).
    pub bot: Option<BotKind>,
    /// Where each peer connects instead of the relay's address (a proxy in between, for
    /// fault tests).
    pub route: Option<Route>,
    /// Whether the bots predict ([`PeerOptions::predict`]); on by default.
    pub predict: bool,
    /// Set to make every peer leave (Ctrl-C).
    pub stop: Arc<AtomicBool>,
}

impl LocalOptions {
    /// The default match ([`DEMO`]), with no faults, guests, spectators or pictures.
    pub fn new() -> Self {
        Self {
            peers: DEMO.peers,
            ticks: DEMO.ticks,
            tick_rate: DEMO.tick_rate,
            seed: DEMO.seed,
            replay_dir: None,
            corrupt: None,
            drop: None,
            late: None,
            render: None,
            dump_dir: None,
            spectators: 0,
            guests: 0,
            websocket: None,
            listener: None,
            over: Over::Tcp,
            bot: None,
            route: None,
            predict: true,
            stop: Arc::new(AtomicBool::new(false)),
        }
    }
}

impl Default for LocalOptions {
    fn default() -> Self {
        Self::new()
    }
}

/// The default local match, as `client-demo` with no arguments plays it.
pub struct Demo {
    /// Bot peers.
    pub peers: u8,
    /// Ticks to play.
    pub ticks: u64,
    /// Ticks per second.
    pub tick_rate: u16,
    /// The arena's seed.
    pub seed: u64,
}

/// The default local match: long enough for ships to ram and break each other.
pub const DEMO: Demo = Demo {
    peers: Settings::DEMO.ships,
    ticks: 2000,
    tick_rate: 60,
    seed: Settings::DEMO.seed,
};

/// How long the local match's tokens admit.
const TOKEN_TTL: Duration = Duration::from_secs(24 * 3600);

/// The match id of the local match.
pub const MATCH_ID: &str = "local";

/// The local relay's secret: the local match is for one machine's loopback only.
const SECRET: &[u8] = b"local demo secret";

/// A token for the local match: a bot's, a spectator's, or a guest's from elsewhere.
pub fn token(role: Role, name: &str) -> Token {
    Token::mint_as(
        role,
        SECRET,
        MATCH_ID,
        name,
        std::time::SystemTime::now() + TOKEN_TTL,
    )
}

/// Runs the match; `progress` is called about once a second with the live status.
pub fn run(o: &LocalOptions, mut progress: impl FnMut(&Status)) -> anyhow::Result<Vec<PeerReport>> {
    let mut config = ServerConfig::new(SECRET.to_vec());
    let starters = o.peers - u8::from(o.late.is_some()) + o.guests;
    config.matches = MatchConfig {
        tick_rate: o.tick_rate,
        start_players: starters.max(1),
        tick_limit: Some(o.ticks + 5 * u64::from(o.tick_rate)),
        rejoin_grace: 10 * u64::from(o.tick_rate),
        // Predicting bots: the automatic delay, kept below their window (as docs/hosting.md
        // advises), so that a loaded machine's jitter never leaves a world waiting at its
        // window's edge.
        input_delay: match o.predict {
            true => DelayPolicy::Auto {
                min: 1,
                max: DEFAULT_PREDICTION_WINDOW - 1,
            },
            false => DelayPolicy::default(),
        },
        ..MatchConfig::default()
    };
    config.replay_dir = o.replay_dir.clone();
    config.stats_every = None;
    config.websocket = o.websocket.clone();
    // TLS and QUIC: a certificate made for the match, which the bots pin.
    let made = match o.over {
        Over::Tcp => None,
        Over::Tls | Over::Quic => Some(Tls::self_signed(vec!["localhost".into()])?),
    };
    let pin = made.as_ref().map(|t| TlsClient::pinned(t.fingerprint()));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("relay")
        .enable_all()
        .build()?;
    let listener = match &o.listener {
        Some(listener) => {
            let listener = listener.try_clone()?;
            listener.set_nonblocking(true)?;
            let _runtime = runtime.enter();
            tokio::net::TcpListener::from_std(listener)?
        }
        None => runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))?,
    };
    let mut addr = listener.local_addr()?;
    let link = match (o.over, made, pin) {
        (Over::Tls, Some(tls), Some(pin)) => {
            config.tls = Some(tls);
            Link::Tls(pin)
        }
        (Over::Quic, Some(tls), Some(pin)) => {
            let socket = springlock_server::Quic::bind(([127, 0, 0, 1], 0).into())?;
            addr = socket.local_addr()?;
            let datagrams = Some(springlock_net::datagram::DEFAULT_REDUNDANCY);
            config.quic = Some(springlock_server::Quic {
                socket,
                tls,
                datagrams,
            });
            Link::Quic(pin)
        }
        _ => Link::Tcp,
    };
    let (stop_server, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = runtime.spawn(springlock_server::run(listener, config, async {
        let _ = stopped.await;
    }));

    let settings = Settings {
        seed: o.seed,
        ships: o.peers + o.guests,
    };
    let status = Arc::new(Mutex::new(Status::default()));
    let stop = o.stop.clone();
    let mut peers = Vec::new();
    for i in 0..o.peers + o.spectators {
        let watching = i >= o.peers;
        let token = match watching {
            false => token(Role::Player, &format!("bot-{i}")),
            true => token(Role::Spectator, &format!("watcher-{i}")),
        };
        let server = o.route.as_ref().map_or(addr, |route| (route.0)(i, addr));
        let options = PeerOptions {
            server: server.to_string(),
            match_id: MATCH_ID.into(),
            token,
            bot: o.bot.unwrap_or(if i % 2 == 0 {
                BotKind::Chaser
            } else {
                BotKind::Drifter
            }),
            ticks: o.ticks,
            settings,
            corrupt_at: o.corrupt.filter(|c| c.0 == i).map(|c| c.1),
            drop_at: o.drop.filter(|d| d.0 == i).map(|d| d.1),
            render: o.render.clone().filter(|_| i == 0),
            dump_dir: o.dump_dir.clone().filter(|_| i == 0),
            link: link.clone(),
            predict: o.predict && !watching,
        };
        let late = match watching {
            false => o.late.filter(|l| l.0 == i).map(|l| l.1),
            true => Some(u64::from(o.tick_rate) * u64::from(i - o.peers + 1)),
        };
        let (status, stop) = (status.clone(), stop.clone());
        let probe = status.clone();
        peers.push(std::thread::spawn(move || {
            if let Some(tick) = late {
                wait_for_tick(&probe, tick)?;
            }
            let _stopped = Stopped(probe);
            peer::run(options, Some(status), stop)
        }));
    }
    let mut reports = Vec::new();
    while peers.iter().any(|p| !p.is_finished()) {
        std::thread::sleep(Duration::from_millis(100));
        if let Ok(s) = status.lock() {
            progress(&s);
        }
    }
    for p in peers {
        reports.push(p.join().map_err(|_| anyhow::anyhow!("a peer panicked"))??);
    }
    let _ = stop_server.send(());
    runtime.block_on(server)??;
    reports.sort_by_key(|r| r.player);
    Ok(reports)
}

/// Counts its peer as stopped when dropped: when the peer returns, fails or panics.
struct Stopped(Arc<Mutex<Status>>);

impl Drop for Stopped {
    fn drop(&mut self) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).stopped += 1;
    }
}

/// Waits until some peer has reached `tick`; an error if the peers stop before it.
fn wait_for_tick(status: &Mutex<Status>, tick: u64) -> anyhow::Result<()> {
    loop {
        {
            let s = status.lock().unwrap_or_else(|e| e.into_inner());
            let reached = s.peers.values().map(|p| p.next_tick.0).max().unwrap_or(0);
            if reached >= tick {
                return Ok(());
            }
            anyhow::ensure!(
                s.stopped == 0,
                "the peers stopped at tick {reached}, before a late joiner's tick {tick}"
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Whether every peer's hash agrees at the latest tick that all of them have recorded.
pub fn agreement(status: &Status) -> Option<(Tick, bool)> {
    let mut peers = status.peers.values();
    let first = &peers.next()?.hashes;
    let rest: Vec<_> = peers.map(|p| &p.hashes).collect();
    let (&tick, &hash) = first
        .iter()
        .rev()
        .find(|(t, _)| rest.iter().all(|r| r.contains_key(t)))?;
    Some((tick, rest.iter().all(|r| r[&tick] == hash)))
}
