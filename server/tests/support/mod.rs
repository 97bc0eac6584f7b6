//! A server on a loopback port, and clients that talk to it.
#![allow(dead_code)]

pub mod lossy;
pub mod players;
pub mod quic;

use futures_util::{SinkExt, StreamExt};
use springlock_net::{
    ClientCodec, ClientMsg, Force, NodeId, PROTOCOL_VERSION, PlayerId, ServerMsg, Tick, Token,
    Welcome,
};
use springlock_server::{MatchConfig, ServerConfig, Stats};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio_util::codec::Framed;

pub const SECRET: &[u8] = b"test secret";

/// A running server; each `signal` is a SIGTERM (the first drains, if the configuration
/// says so). Dropped, it runs on until the test's runtime ends.
pub struct TestServer {
    pub addr: SocketAddr,
    pub signals: mpsc::UnboundedSender<()>,
    pub task: JoinHandle<std::io::Result<Arc<Stats>>>,
}

impl TestServer {
    /// Signals once, as SIGTERM would.
    pub fn signal(&self) {
        let _ = self.signals.send(());
    }

    /// Waits for the server to stop by itself (after a drain), failing the test after
    /// `within`; returns what `run` returned.
    pub async fn stopped(self, within: Duration) -> std::io::Result<Arc<Stats>> {
        tokio::time::timeout(within, self.task)
            .await
            .expect("the server stops in time")
            .unwrap()
    }

    /// Signals twice (ending any drain at once), and waits for the server to stop.
    pub async fn shutdown(self) -> Arc<Stats> {
        self.signal();
        self.signal();
        self.task.await.unwrap().unwrap()
    }
}

/// A fast-ticking configuration (100 Hz) for tests.
pub fn config() -> ServerConfig {
    let mut c = ServerConfig::new(SECRET);
    c.matches = MatchConfig {
        tick_rate: 100,
        start_players: 2,
        rejoin_grace: 300,
        ..MatchConfig::default()
    };
    c.handshake_timeout = Duration::from_millis(300);
    c.write_timeout = Duration::from_millis(500);
    // The raw clients of these tests answer no pings; the idle test sets its own.
    c.idle_timeout = Duration::from_secs(60);
    c.stats_every = None;
    c
}

/// [`config`] with only a per-second message rate (50, one second of burst), for flood tests.
pub fn rate_limited() -> ServerConfig {
    let mut cfg = config();
    cfg.messages_per_tick = 0;
    cfg.messages_per_second = 50;
    cfg.message_burst_seconds = 1;
    cfg
}

pub async fn start(config: ServerConfig) -> TestServer {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (signals, received) = mpsc::unbounded_channel::<()>();
    let received =
        futures_util::stream::unfold(
            received,
            |mut r| async move { r.recv().await.map(|()| ((), r)) },
        );
    let task = tokio::spawn(springlock_server::run_signalled(listener, config, received));
    TestServer {
        addr,
        signals,
        task,
    }
}

/// Gives `config` an admin endpoint on a free loopback port; returns its address.
pub fn with_admin(config: &mut ServerConfig) -> SocketAddr {
    let admin = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = admin.local_addr().unwrap();
    config.admin = Some(Arc::new(admin));
    addr
}

/// An HTTP GET of `path` from the admin endpoint: the status and the body.
pub async fn get(admin: SocketAddr, path: &str) -> (u16, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut stream = TcpStream::connect(admin).await.unwrap();
    let request = format!("GET {path} HTTP/1.1\r\nHost: admin\r\nConnection: close\r\n\r\n");
    stream.write_all(request.as_bytes()).await.unwrap();
    let mut response = String::new();
    let read = stream.read_to_string(&mut response);
    tokio::time::timeout(Duration::from_secs(5), read)
        .await
        .expect("an answer within 5 s")
        .unwrap();
    let status = response
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("not an HTTP response: {response:?}"));
    let body = response.split_once("\r\n\r\n").map_or("", |(_, b)| b);
    (status, body.to_owned())
}

/// The value of the sample `name` (with its labels, as written) in `/metrics` text.
pub fn sample(metrics: &str, name: &str) -> Option<f64> {
    metrics.lines().find_map(|line| {
        let (key, value) = line.rsplit_once(' ')?;
        (key == name).then(|| value.parse().ok())?
    })
}

pub type Wire = Framed<TcpStream, ClientCodec>;

pub fn hello(match_id: &str, name: &str, rejoin: Option<PlayerId>) -> ClientMsg {
    ClientMsg::Hello {
        protocol: PROTOCOL_VERSION,
        match_id: match_id.into(),
        token: token(match_id, name),
        settings: b"settings".to_vec(),
        rejoin,
    }
}

/// A real session's join of `match_id` as `name` (no settings, not a rejoin).
pub fn request(match_id: &str, name: &str) -> springlock_net::JoinRequest {
    springlock_net::JoinRequest {
        match_id: match_id.into(),
        token: token(match_id, name),
        settings: vec![],
        rejoin: None,
    }
}

/// A token for `name` in `match_id`, valid for an hour.
pub fn token(match_id: &str, name: &str) -> Token {
    Token::mint_for(SECRET, match_id, name, Duration::from_secs(3600))
}

pub async fn connect(addr: SocketAddr) -> Wire {
    Framed::new(
        TcpStream::connect(addr).await.unwrap(),
        ClientCodec::default(),
    )
}

/// The next message, failing the test after two seconds.
pub async fn next(wire: &mut Wire) -> Option<ServerMsg> {
    tokio::time::timeout(Duration::from_secs(2), wire.next())
        .await
        .expect("no message within 2 s")
        .map(|r| r.expect("a readable stream"))
}

/// Joins and returns the welcome.
pub async fn join(addr: SocketAddr, match_id: &str, name: &str) -> (Wire, Welcome) {
    let mut wire = connect(addr).await;
    wire.send(hello(match_id, name, None)).await.unwrap();
    match next(&mut wire).await {
        Some(ServerMsg::Welcome(w)) => (wire, w),
        other => panic!("expected a welcome, got {other:?}"),
    }
}

/// Reads until a message `pick` accepts arrives, skipping others; fails if the server closes
/// the connection first (or nothing arrives for two seconds).
pub async fn until(wire: &mut Wire, what: &str, pick: impl Fn(&ServerMsg) -> bool) -> ServerMsg {
    loop {
        match next(wire).await {
            Some(m) if pick(&m) => return m,
            Some(_) => {}
            None => panic!("closed before {what}"),
        }
    }
}

/// Reads until a frame of tick `tick` or later arrives; returns it.
pub async fn frame_at_least(
    wire: &mut Wire,
    tick: u64,
) -> (Tick, Vec<(PlayerId, springlock_net::Input)>) {
    match until(
        wire,
        &format!("tick {tick}"),
        |m| matches!(m, ServerMsg::Frame { tick: t, .. } if t.0 >= tick),
    )
    .await
    {
        ServerMsg::Frame { tick, inputs } => (tick, inputs),
        _ => unreachable!("until returns what it picked"),
    }
}

/// A one-player match, started explicitly, that keeps ticking: proof the server goes on.
pub struct Bystander {
    wire: Wire,
}

impl Bystander {
    pub async fn new(addr: SocketAddr) -> Self {
        let (mut wire, _) = join(addr, "bystanders", "watcher").await;
        wire.send(ClientMsg::Start).await.unwrap();
        frame_at_least(&mut wire, 0).await;
        Self { wire }
    }

    /// Asserts that frames still arrive: at least 5 more ticks.
    pub async fn still_ticking(&mut self) {
        let (now, _) = frame_at_least(&mut self.wire, 0).await;
        frame_at_least(&mut self.wire, now.0 + 5).await;
    }
}

/// Has `a` push 64 nodes every tick (heavy frames) until the relay tells it that `player`
/// left (`true`) or tick 3000 passes (`false`); also returns the last tick `a` sent an input
/// for.
pub async fn push_until_dropped(a: &mut Wire, player: PlayerId) -> (bool, u64) {
    let forces: Vec<Force> = (0..64)
        .map(|n| Force {
            node: NodeId(n),
            bits: [i64::MAX >> 20; 3],
        })
        .collect();
    let mut tick = 0;
    let dropped = loop {
        match next(a).await {
            Some(ServerMsg::PlayerLeft(p)) if p == player => break true,
            Some(ServerMsg::Frame { tick: t, .. }) if t.0 > 3000 => break false,
            Some(ServerMsg::Frame { tick: t, .. }) => {
                while tick <= t.0 + 2 {
                    tick += 1;
                    let input = ClientMsg::Input {
                        tick: Tick(tick),
                        forces: forces.clone(),
                        command: Vec::new(),
                        hash: None,
                    };
                    a.send(input).await.unwrap();
                }
            }
            Some(_) => {}
            None => panic!("the healthy player was closed"),
        }
    };
    (dropped, tick)
}

/// After a player was dropped: the match goes on, with frames of `survivor`'s inputs only,
/// for five more ticks.
pub async fn goes_on_with_only(wire: &mut Wire, survivor: PlayerId) {
    let (t, inputs) = frame_at_least(wire, 0).await;
    assert!(inputs.iter().all(|(p, _)| *p == survivor));
    frame_at_least(wire, t.0 + 5).await;
}
