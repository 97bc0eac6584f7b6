//! Draining on SIGTERM: running matches finish (and their replays are whole), no new match
//! starts, readiness turns false; the drain timeout or a second signal ends the rest.

mod support;

use futures_util::SinkExt;
use springlock_net::{CloseReason, EndReason, ServerMsg};
use springlock_server::{Record, Replay, replay_file_name};
use std::time::{Duration, Instant};
use support::*;

/// Waits for the match's end on `wire`, skipping frames; returns why it ended.
async fn ended(wire: &mut Wire) -> EndReason {
    match until(wire, "the end", |m| matches!(m, ServerMsg::MatchEnded(_))).await {
        ServerMsg::MatchEnded(reason) => reason,
        _ => unreachable!("until returns what it picked"),
    }
}

/// The refusal a hello for `match_id` gets.
async fn refused(addr: std::net::SocketAddr, match_id: &str, name: &str) -> ServerMsg {
    let mut wire = connect(addr).await;
    wire.send(hello(match_id, name, None)).await.unwrap();
    next(&mut wire).await.expect("an answer")
}

#[tokio::test]
async fn a_running_match_finishes_during_the_drain_and_its_replay_is_whole() {
    let dir = std::env::temp_dir().join(format!("springlock-drain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut config = config();
    config.matches.tick_limit = Some(150);
    config.drain_timeout = Duration::from_secs(30);
    config.replay_dir = Some(dir.clone());
    let admin = with_admin(&mut config);
    let server = start(config).await;
    let (mut a, _) = join(server.addr, "finishing", "a").await;
    let (mut b, _) = join(server.addr, "finishing", "b").await;
    frame_at_least(&mut a, 20).await;
    assert_eq!(get(admin, "/readyz").await.0, 200);

    server.signal();
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(get(admin, "/readyz").await, (503, "draining\n".into()));
    assert_eq!(get(admin, "/healthz").await.0, 200);
    assert_eq!(
        refused(server.addr, "new-match", "c").await,
        ServerMsg::Closing(CloseReason::Draining)
    );
    // A late joiner of the running match is still let in.
    let (mut late, _) = join(server.addr, "finishing", "late").await;

    let started = Instant::now();
    for wire in [&mut a, &mut b, &mut late] {
        assert_eq!(ended(wire).await, EndReason::TickLimit);
    }
    // With no match left the drain is over: the server stops by itself, long before 30 s.
    let stats = server.stopped(Duration::from_secs(5)).await.unwrap();
    assert!(started.elapsed() < Duration::from_secs(5));
    assert_eq!(stats.closed_for("draining"), 1);

    let replay = Replay::read(&dir.join(replay_file_name("finishing"))).unwrap();
    assert!(!replay.truncated);
    let ticks: Vec<u64> = replay
        .records
        .iter()
        .filter_map(|r| match r {
            Record::Frame(tick, _) => Some(tick.0),
            _ => None,
        })
        .collect();
    assert_eq!(ticks, (0..150).collect::<Vec<_>>(), "every frame, in order");
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test]
async fn the_drain_timeout_ends_matches_that_go_on() {
    let mut config = config();
    config.drain_timeout = Duration::from_millis(300);
    let server = start(config).await;
    let (mut a, _) = join(server.addr, "endless", "a").await;
    let (_b, _) = join(server.addr, "endless", "b").await;
    frame_at_least(&mut a, 5).await;
    let started = Instant::now();
    server.signal();
    assert_eq!(ended(&mut a).await, EndReason::ServerShutdown);
    let waited = started.elapsed();
    assert!(
        waited >= Duration::from_millis(250),
        "ended after {waited:?}, before the timeout"
    );
    server.stopped(Duration::from_secs(5)).await.unwrap();
}

#[tokio::test]
async fn a_second_signal_ends_the_drain_at_once() {
    let mut config = config();
    config.drain_timeout = Duration::from_secs(600);
    let server = start(config).await;
    let (mut a, _) = join(server.addr, "interrupted", "a").await;
    let (_b, _) = join(server.addr, "interrupted", "b").await;
    frame_at_least(&mut a, 5).await;
    server.signal();
    // Still playing while it drains.
    frame_at_least(&mut a, 30).await;
    server.signal();
    assert_eq!(ended(&mut a).await, EndReason::ServerShutdown);
    server.stopped(Duration::from_secs(5)).await.unwrap();
}
