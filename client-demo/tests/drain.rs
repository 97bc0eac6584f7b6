//! A relay that drains while a match of real peers plays: the match plays to its end, no new
//! match starts, the relay stops by itself, and its replay re-simulates with every hash.

use client_demo::arena::Settings;
use client_demo::bots::BotKind;
use client_demo::peer::{self, PeerOptions, Status};
use springlock_net::Token;
use springlock_server::{MatchConfig, ServerConfig};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

const SECRET: &[u8] = b"drain secret";
const TICKS: u64 = 600;

#[test]
fn a_match_playing_through_a_drain_finishes_and_its_replay_verifies() {
    let dir = std::env::temp_dir().join(format!("client-demo-drain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut config = ServerConfig::new(SECRET);
    config.matches = MatchConfig {
        tick_rate: 200,
        start_players: 2,
        tick_limit: Some(TICKS),
        ..MatchConfig::default()
    };
    config.replay_dir = Some(dir.clone());
    config.drain_timeout = Duration::from_secs(60);
    config.stats_every = None;
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    // One signal, as SIGTERM: with a drain timeout it drains.
    let (signal, signalled) = tokio::sync::oneshot::channel::<()>();
    let server = runtime.spawn(springlock_server::run(listener, config, async {
        let _ = signalled.await;
    }));

    let status = Arc::new(Mutex::new(Status::default()));
    let peers: Vec<_> = (0..2u8)
        .map(|i| {
            let options = PeerOptions {
                server: addr.clone(),
                match_id: "draining".into(),
                token: Token::mint_for(
                    SECRET,
                    "draining",
                    &format!("bot-{i}"),
                    Duration::from_secs(600),
                ),
                bot: if i == 0 {
                    BotKind::Chaser
                } else {
                    BotKind::Drifter
                },
                ticks: TICKS + 100,
                settings: Settings { seed: 5, ships: 2 },
                link: Default::default(),
                predict: i == 0,
                corrupt_at: None,
                drop_at: None,
                render: None,
                dump_dir: None,
            };
            let status = Some(status.clone());
            std::thread::spawn(move || peer::run(options, status, Arc::new(AtomicBool::new(false))))
        })
        .collect();
    // Mid-match (600 ticks at 200 Hz are 3 s), once both peers play, the host asks the
    // relay to stop.
    let playing = || {
        let status = status.lock().unwrap();
        status.peers.len() == 2 && status.peers.values().all(|p| p.next_tick.0 > 50)
    };
    while !playing() {
        std::thread::sleep(Duration::from_millis(5));
    }
    signal.send(()).unwrap();

    let reports: Vec<_> = peers
        .into_iter()
        .map(|p| p.join().unwrap().unwrap())
        .collect();
    for r in &reports {
        assert_eq!(
            r.final_tick, TICKS,
            "player {} played to the tick limit",
            r.player
        );
        assert_eq!(r.final_hash, reports[0].final_hash);
        assert!(r.desyncs.is_empty());
    }
    // Its one match over, the relay has drained and stops without a second signal.
    runtime
        .block_on(async { tokio::time::timeout(Duration::from_secs(10), server).await })
        .expect("the relay stops once its match has ended")
        .unwrap()
        .unwrap();

    let file = std::fs::read_dir(&dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let v = client_demo::replay::verify(&file).unwrap();
    assert!(v.frames >= TICKS, "{v:?}");
    // Every tick's hashes but the last few: a hash rides on a later input, which the end of
    // the match cuts off (by the input delay, which follows the round trip).
    assert!(v.hashes_checked >= 2 * (TICKS - 50), "{v:?}");
    assert!(!v.truncated && v.first_mismatch.is_none(), "{v:?}");
    let _ = std::fs::remove_dir_all(dir);
}
