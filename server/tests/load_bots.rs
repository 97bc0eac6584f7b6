//! springlock-load's bots against a relay in this process: over each transport they play
//! with nothing lost; over QUIC through the lossy proxy, what they count late is what the
//! link did (a frame whose datagram is lost comes a tick later, in the next one's repeats).

mod support;

use springlock_net::datagram::DEFAULT_REDUNDANCY;
use springlock_server::ServerConfig;
use std::net::SocketAddr;
use std::process::Command;
use support::lossy::{self, Link};
use support::quic::relay_pinned;
use support::*;

const RATE: u16 = 30;

fn at_30_hz() -> ServerConfig {
    let mut cfg = config();
    cfg.matches.tick_rate = RATE;
    cfg.threads = 2;
    cfg
}

/// Runs springlock-load against `addr` over `transport` (2 matches x 2 players, 4 s, in
/// matches of their own); its figures as JSON.
fn load(addr: SocketAddr, transport: &str, pin: Option<&str>) -> serde_json::Value {
    let mut load = Command::new(env!("CARGO_BIN_EXE_springlock-load"));
    let prefix = format!("{transport}-{}", addr.port());
    load.args(["--server", &addr.to_string(), "--transport", transport])
        .args(["--prefix", &prefix])
        .args([
            "--matches",
            "2",
            "--players",
            "2",
            "--rate",
            &RATE.to_string(),
        ])
        .args(["--seconds", "4", "--json"])
        .env("SPRINGLOCK_SECRET", std::str::from_utf8(SECRET).unwrap());
    if let Some(pin) = pin {
        load.args(["--pin", pin]);
    }
    let out = load.output().expect("springlock-load runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json = stdout
        .lines()
        .find_map(|line| line.strip_prefix("json: "))
        .unwrap_or_else(|| panic!("no figures in {stdout}"));
    serde_json::from_str(json).unwrap()
}

fn figure(figures: &serde_json::Value, name: &str) -> f64 {
    figures[name]
        .as_f64()
        .unwrap_or_else(|| panic!("{name} in {figures}"))
}

/// Every frame arrived, none lost, no desync, nobody dropped.
fn played_whole(figures: &serde_json::Value) {
    assert!(
        figure(figures, "frames") >= 4.0 * 4.0 * f64::from(RATE) * 0.9,
        "{figures}"
    );
    assert_eq!(figure(figures, "lost"), 0.0, "{figures}");
    assert_eq!(figure(figures, "desyncs"), 0.0, "{figures}");
    assert_eq!(figure(figures, "drops"), 0.0, "{figures}");
}

#[test]
fn bots_over_tcp_and_websocket_play_whole_matches() {
    let mut cfg = at_30_hz();
    let ws = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let ws_addr = ws.local_addr().unwrap();
    cfg.websocket = Some(std::sync::Arc::new(ws));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let server = runtime.block_on(start(cfg));
    played_whole(&load(server.addr, "tcp", None));
    played_whole(&load(ws_addr, "ws", None));
    runtime.block_on(server.shutdown());
}

#[test]
fn quic_bots_count_the_frames_a_lossy_link_makes_late() {
    let mut cfg = at_30_hz();
    // Handshakes through the link lose packets too.
    cfg.handshake_timeout = std::time::Duration::from_secs(10);
    let (runtime, server, quic, pin) = relay_pinned(cfg, Some(DEFAULT_REDUNDANCY));
    let pin = pin.to_string();
    let direct = load(quic, "quic", Some(&pin));
    played_whole(&direct);
    let link = Link {
        loss: 0.2,
        delay: std::time::Duration::ZERO,
        jitter: std::time::Duration::ZERO,
        duplicate: 0.0,
        seed: 30,
    };
    let proxy = runtime.block_on(lossy::start(quic, link));
    let lossy = load(proxy.addr, "quic", Some(&pin));
    let dropped = proxy.counts.lost.load(std::sync::atomic::Ordering::Relaxed);
    assert!(dropped > 100, "the link dropped {dropped}");
    // Every frame still came (repeated, or resent on the stream): late, not lost.
    played_whole(&lossy);
    // A lost frame comes with the next one's repeats, a period later: more than 1 % of
    // them, so the 99th percentile is about a period; without losses it is far below.
    let period_ms = 1000.0 / f64::from(RATE);
    let (clean, late) = (figure(&direct, "p99_ms"), figure(&lossy, "p99_ms"));
    println!("p99 {clean} ms direct, {late} ms through a link losing 20 % ({dropped} dropped)");
    assert!(late > 0.8 * period_ms, "p99 through the link: {late} ms");
    assert!(
        late > clean + 0.4 * period_ms,
        "p99 {clean} ms direct, {late} ms lossy"
    );
    let stats = runtime.block_on(server.shutdown());
    assert!(stats.datagram_frames.get() > 0, "frames went by datagram");
}
