//! QUIC scaffolding: a relay with a QUIC endpoint, players over QUIC on threads, and four
//! of them through a lossy link, measured.

use super::lossy;
use super::players::{Played, agree, play};
use super::{TestServer, config, start};
use springlock_net::{Fingerprint, QuicOptions, QuicTransport, TlsClient};
use springlock_server::{Quic, ServerConfig, Stats, Tls};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// A relay with a QUIC endpoint (its own self-signed certificate, datagrams repeating
/// `redundancy` frames or none) and the pin for it, on a runtime of its own.
pub fn relay_with(
    cfg: ServerConfig,
    datagrams: Option<u8>,
) -> (tokio::runtime::Runtime, TestServer, SocketAddr, TlsClient) {
    let (runtime, server, quic, fingerprint) = relay_pinned(cfg, datagrams);
    (runtime, server, quic, TlsClient::pinned(fingerprint))
}

/// [`relay_with`], giving the certificate's fingerprint.
pub fn relay_pinned(
    mut cfg: ServerConfig,
    datagrams: Option<u8>,
) -> (tokio::runtime::Runtime, TestServer, SocketAddr, Fingerprint) {
    let tls = Tls::self_signed(vec!["localhost".into()]).unwrap();
    let fingerprint = tls.fingerprint();
    let socket = Quic::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let quic = socket.local_addr().unwrap();
    cfg.quic = Some(Quic {
        socket,
        tls,
        datagrams,
    });
    // A QUIC handshake in a debug build on a loaded machine takes more than TCP's 300 ms.
    cfg.handshake_timeout = cfg.handshake_timeout.max(Duration::from_secs(2));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let server = runtime.block_on(start(cfg));
    (runtime, server, quic, fingerprint)
}

/// A player of `match_id` over QUIC, on a thread, until tick `ticks`.
pub fn over_quic_with(
    addr: SocketAddr,
    pin: &TlsClient,
    match_id: &'static str,
    name: &'static str,
    ticks: u64,
    options: QuicOptions,
) -> std::thread::JoinHandle<Result<Played, String>> {
    let pin = pin.clone();
    std::thread::spawn(move || {
        let transport =
            QuicTransport::connect_with(addr, &pin, options).map_err(|e| e.to_string())?;
        play(
            Box::new(transport),
            match_id,
            name,
            ticks,
            Duration::from_secs(60),
        )
    })
}

/// What four peers through a lossy link saw.
pub struct Through {
    /// How late each peer applied each frame, against its earliest, sorted.
    pub late: Vec<Duration>,
    /// UDP payload bytes per player per tick, each way.
    pub up_per_tick: f64,
    pub down_per_tick: f64,
    pub lost: u64,
    pub forwarded: u64,
    pub stats: Arc<Stats>,
}

impl Through {
    /// The `q` quantile of lateness.
    pub fn late_at(&self, q: f64) -> Duration {
        self.late[((self.late.len() - 1) as f64 * q) as usize]
    }
}

/// Four QUIC peers through a link losing `loss` of its datagrams each way (40 ± 15 ms each
/// way, 2 % duplicated) for `ticks` ticks at 200 Hz, the relay repeating `datagrams` frames
/// and the clients as `options` say; asserts that every peer applied every tick, every
/// hash equal.
pub fn four_through(
    loss: f64,
    seed: u64,
    ticks: u64,
    datagrams: Option<u8>,
    options: QuicOptions,
) -> Through {
    let mut cfg = config();
    cfg.matches.tick_rate = 200;
    cfg.matches.start_players = 4;
    // The handshake crosses the lossy link too.
    // A QUIC handshake through a lossy link may wait out several retransmission timeouts
    // (they double from a second): a 10 s bound failed one CI run at 20 % loss.
    cfg.handshake_timeout = Duration::from_secs(30);
    cfg.write_timeout = Duration::from_secs(10);
    let (runtime, server, quic, pin) = relay_with(cfg, datagrams);
    let link = lossy::Link {
        loss,
        delay: Duration::from_millis(40),
        jitter: Duration::from_millis(15),
        duplicate: 0.02,
        seed,
    };
    let proxy = runtime.block_on(lossy::start(quic, link));
    let peers = ["ada", "bob", "cyd", "dee"]
        .map(|name| over_quic_with(proxy.addr, &pin, "lossy", name, ticks, options));
    let played = peers.map(|p| p.join().unwrap().expect("plays through the lossy link"));
    agree(&played, ticks);
    let mut late: Vec<Duration> = played.iter().flat_map(|p| p.lateness(200)).collect();
    late.sort();
    let stats = runtime.block_on(server.shutdown());
    let counts = &proxy.counts;
    let per_tick = |bytes: u64| bytes as f64 / (4 * ticks) as f64;
    Through {
        late,
        up_per_tick: per_tick(counts.bytes_up.load(Ordering::Relaxed)),
        down_per_tick: per_tick(counts.bytes_down.load(Ordering::Relaxed)),
        lost: counts.lost.load(Ordering::Relaxed),
        forwarded: counts.forwarded.load(Ordering::Relaxed),
        stats,
    }
}
