//! QUIC on every shard (four worker threads here): players whose clients route by their
//! match's key are taken on their match's shard and never moved; clients that do not route
//! are moved and play all the same; one shard's match ending leaves another shard's QUIC
//! players playing; shutdown ends every shard's QUIC players with their goodbye.

mod support;

use springlock_net::{QuicOptions, TlsClient, route_key};
use springlock_server::ServerConfig;
use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::time::Duration;
use support::players::{Played, agree};
use support::quic::{over_quic_with, relay_with};
use support::*;

const SHARDS: usize = 4;

/// Eight matches, at least one on each of the four shards (checked).
const MATCHES: [&str; 8] = ["north", "south", "east", "west", "up", "down", "in", "out"];

fn relay(cfg: ServerConfig) -> (tokio::runtime::Runtime, TestServer, SocketAddr, TlsClient) {
    relay_with(cfg, Some(springlock_net::datagram::DEFAULT_REDUNDANCY))
}

fn sharded() -> ServerConfig {
    let mut cfg = config();
    cfg.threads = SHARDS;
    cfg
}

fn options(match_id: &str, routed: bool) -> QuicOptions {
    QuicOptions {
        route: routed.then(|| route_key(match_id)),
        ..QuicOptions::default()
    }
}

/// Two QUIC players in each of `matches` for `ticks`: each match's players agree.
fn two_each(quic: SocketAddr, pin: &TlsClient, matches: &[&'static str], ticks: u64, routed: bool) {
    let players: Vec<_> = matches
        .iter()
        .map(|&id| {
            ["ada", "bob"]
                .map(|name| over_quic_with(quic, pin, id, name, ticks, options(id, routed)))
        })
        .collect();
    for (id, pair) in matches.iter().zip(players) {
        let played: Vec<Played> = pair
            .into_iter()
            .map(|p| p.join().unwrap().unwrap_or_else(|e| panic!("{id}: {e}")))
            .collect();
        agree(&played, ticks);
    }
}

#[cfg(target_os = "linux")]
#[test]
fn routed_quic_players_are_taken_on_their_matchs_shard() {
    let shards: BTreeSet<_> = MATCHES.iter().map(|id| route_key(id) % 4).collect();
    assert_eq!(shards.len(), SHARDS, "the matches cover every shard");
    let (runtime, server, quic, pin) = relay(sharded());
    runtime.block_on(serving(quic, &pin));
    two_each(quic, &pin, &MATCHES, 200, true);
    let stats = runtime.block_on(server.shutdown());
    assert_eq!(stats.connections_moved.get(), 0);
    // Only the one that waited for the relay, which opened no stream.
    assert_eq!(stats.closed.get(), 1);
}

/// Returns once a QUIC handshake with the relay completes: then every shard's socket is
/// bound and routed. (What arrives while the relay starts waits in the first shard's
/// socket, whatever it names, and is served there: a moved connection.)
async fn serving(quic: SocketAddr, pin: &TlsClient) {
    let endpoint = quinn::Endpoint::client("127.0.0.1:0".parse().unwrap()).unwrap();
    let config = springlock_net::quic_client_config(pin, None).unwrap();
    let connecting = endpoint.connect_with(config, quic, "localhost").unwrap();
    let conn = tokio::time::timeout(Duration::from_secs(10), connecting)
        .await
        .expect("the relay serves QUIC")
        .expect("a QUIC handshake");
    conn.close(0u32.into(), b"");
    endpoint.wait_idle().await;
}

#[test]
fn unrouted_quic_players_are_moved_to_their_match_and_play() {
    let (runtime, server, quic, pin) = relay(sharded());
    two_each(quic, &pin, &MATCHES, 200, false);
    let stats = runtime.block_on(server.shutdown());
    // Sixteen connections land by their random ids: about three in four on another shard.
    assert!(stats.connections_moved.get() > 0);
    assert_eq!(stats.closed.get(), 0);
}

#[test]
fn a_shards_quic_players_play_on_while_another_shards_match_ends() {
    let (short, long) = ("north", "south");
    assert_ne!(route_key(short) % 4, route_key(long) % 4);
    let mut cfg = sharded();
    cfg.matches.rejoin_grace = 20;
    let admin = with_admin(&mut cfg);
    let (runtime, server, quic, pin) = relay(cfg);
    let long_pin = pin.clone();
    let longer = std::thread::spawn(move || two_each(quic, &long_pin, &[long], 800, true));
    two_each(quic, &pin, &[short], 100, true);
    // The short match's players are gone; its match ends after the rejoin grace.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        let (_, metrics) = runtime.block_on(get(admin, "/metrics"));
        if sample(&metrics, "springlock_matches") == Some(1.0) {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the short match ends");
        std::thread::sleep(Duration::from_millis(50));
    }
    longer
        .join()
        .expect("the long match's players agree to the end");
    runtime.block_on(server.shutdown());
}

#[test]
fn a_drain_refuses_new_quic_matches_and_shutdown_ends_every_shards_players() {
    use springlock_net::{CloseReason, Disconnect, EndReason, Event, QuicTransport, Session};
    let mut cfg = sharded();
    cfg.drain_timeout = Duration::from_secs(60);
    let (runtime, server, quic, pin) = relay(cfg);
    let join = |id: &str| {
        let transport = QuicTransport::connect_with(quic, &pin, options(id, true)).unwrap();
        Session::join(
            Box::new(transport),
            request(id, "ada"),
            Duration::from_secs(10),
        )
    };
    // The first match of each shard.
    let mut seen = BTreeSet::new();
    let ids = MATCHES.iter().filter(|id| seen.insert(route_key(id) % 4));
    let mut sessions: Vec<Session> = ids.map(|id| join(id)).collect();
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let until = |session: &mut Session, wanted: &dyn Fn(&Event) -> bool| loop {
        let events = session.poll();
        if let Some(event) = events.into_iter().find(|e| wanted(e)) {
            return event;
        }
        assert!(std::time::Instant::now() < deadline, "in time");
        std::thread::sleep(Duration::from_millis(5));
    };
    for session in &mut sessions {
        until(session, &|e| matches!(e, Event::Welcome(_)));
    }
    server.signal();
    // Draining: a new match is refused, over QUIC too, while the others go on.
    let mut late = join("late");
    let refused = until(&mut late, &|e| matches!(e, Event::Disconnected(_)));
    let draining = Event::Disconnected(Disconnect::Closed(CloseReason::Draining));
    assert_eq!(refused, draining);
    let stopping = runtime.spawn(server.shutdown());
    for session in &mut sessions {
        let ended = until(session, &|e| matches!(e, Event::Ended(_)));
        assert_eq!(ended, Event::Ended(EndReason::ServerShutdown));
    }
    runtime.block_on(stopping).unwrap();
}
