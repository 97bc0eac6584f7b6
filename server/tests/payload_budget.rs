//! The relay's budget for checkpoints and dumps holds across its matches: hostile pairs, each
//! in a match of their own, cannot together hold more than it, and what a match held is
//! given back when it ends.

mod support;

use bytes::Bytes;
use futures_util::SinkExt;
use springlock_net::{ClientMsg, Rejection, ServerMsg, Tick, split};
use std::time::Duration;
use support::*;

/// The size of every dump uploaded here: two parts.
const DUMP: usize = 300 << 10;

/// Two players of match `id` who report different hashes of tick 0, each asked for its dump.
async fn desynced_pair(addr: std::net::SocketAddr, id: &str) -> [Wire; 2] {
    let (mut a, _) = join(addr, id, "a").await;
    let (mut b, _) = join(addr, id, "b").await;
    frame_at_least(&mut a, 0).await;
    for (wire, hash) in [(&mut a, 1), (&mut b, 2)] {
        let hashes = ClientMsg::Hashes {
            first: Tick(0),
            hashes: vec![hash],
        };
        wire.send(hashes).await.unwrap();
    }
    for wire in [&mut a, &mut b] {
        let asked = |m: &ServerMsg| matches!(m, ServerMsg::DumpRequest { tick: Tick(0) });
        until(wire, "a dump request", asked).await;
    }
    [a, b]
}

/// Uploads a dump of tick 0 from `wire`.
async fn upload(wire: &mut Wire) {
    for part in split(Bytes::from(vec![3u8; DUMP])) {
        let tick = Tick(0);
        wire.feed(ClientMsg::Dump { tick, part }).await.unwrap();
    }
    wire.flush().await.unwrap();
}

/// Fetches the dumps of tick 0 with `wire`: how many arrive whole (of two) within a second.
async fn fetched(wire: &mut Wire) -> usize {
    wire.send(ClientMsg::FetchDumps { tick: Tick(0) })
        .await
        .unwrap();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(1);
    let mut whole = 0;
    while whole < 2 {
        let Ok(msg) = tokio::time::timeout_at(deadline, next(wire)).await else {
            break;
        };
        if let Some(ServerMsg::Dump { part, .. }) = msg
            && part.offset as usize + part.bytes.len() == part.total as usize
        {
            whole += 1;
        }
    }
    whole
}

/// Waits until the relay's metrics say it holds `bytes` in payloads.
async fn holds(admin: std::net::SocketAddr, bytes: usize) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        let (_, metrics) = get(admin, "/metrics").await;
        let held = sample(&metrics, "springlock_payloads_bytes");
        if held == Some(bytes as f64) {
            return;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "held {held:?}, not {bytes}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn uploads_beyond_the_relays_budget_are_refused_until_a_match_lets_go() {
    let mut config = config();
    // Room for two dumps: dumps may fill half the budget.
    config.payload_budget = 4 * DUMP;
    let admin = with_admin(&mut config);
    let server = start(config).await;
    let mut bystander = Bystander::new(server.addr).await;

    let [mut a1, mut b1] = desynced_pair(server.addr, "first").await;
    upload(&mut a1).await;
    upload(&mut b1).await;
    assert_eq!(fetched(&mut a1).await, 2, "the first match's dumps fit");
    holds(admin, 2 * DUMP).await;

    let [mut a2, mut b2] = desynced_pair(server.addr, "second").await;
    for wire in [&mut a2, &mut b2] {
        upload(wire).await;
        let refused = until(wire, "a refusal", |m| matches!(m, ServerMsg::Rejected(_))).await;
        let no_room = Rejection::NoRoom {
            tick: Tick(0),
            total: DUMP as u32,
        };
        assert_eq!(refused, ServerMsg::Rejected(no_room));
    }
    assert_eq!(fetched(&mut a2).await, 0, "no room: no dump");
    bystander.still_ticking().await;

    // The first match ends; what it held is given back, and a third match's dumps fit.
    drop((a1, b1));
    holds(admin, 0).await;
    let [mut a3, mut b3] = desynced_pair(server.addr, "third").await;
    upload(&mut a3).await;
    upload(&mut b3).await;
    assert_eq!(fetched(&mut a3).await, 2);
    bystander.still_ticking().await;

    let stats = server.shutdown().await;
    assert_eq!(stats.uploads_rejected.get(), 2);
    assert_eq!(stats.payload_bytes.get(), 0, "every match let go");
}
