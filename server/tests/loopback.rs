//! A real server on loopback: matches, authentication, late inputs, desyncs, rejoins,
//! replays, isolation.

mod support;

use futures_util::SinkExt;
use springlock_net::{
    ClientMsg, CloseReason, Force, NodeId, PROTOCOL_VERSION, Rejection, Role, ServerMsg, Tick,
    Token,
};
use springlock_server::{Record, Replay};
use std::time::Duration;
use support::*;

fn push(node: u32) -> Force {
    Force {
        node: NodeId(node),
        bits: [1 << 32, 0, 0],
    }
}

#[tokio::test]
async fn two_players_get_every_frame_with_their_inputs() {
    let server = start(config()).await;
    let (mut a, wa) = join(server.addr, "m1", "alice").await;
    let (mut b, wb) = join(server.addr, "m1", "bob").await;
    assert_ne!(wa.player, wb.player);
    assert_eq!(wb.roster.len(), 2);
    assert_eq!(wb.settings, b"settings");
    a.send(ClientMsg::Input {
        tick: Tick(20),
        forces: vec![push(1)],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    b.send(ClientMsg::Input {
        tick: Tick(20),
        forces: vec![push(2)],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    for wire in [&mut a, &mut b] {
        let (tick, inputs) = frame_at_least(wire, 20).await;
        assert_eq!(tick, Tick(20));
        assert_eq!(
            inputs,
            vec![
                (wa.player, vec![push(1)].into()),
                (wb.player, vec![push(2)].into())
            ]
        );
    }
    server.shutdown().await;
}

/// The refusal a hello gets.
async fn refusal_of(addr: std::net::SocketAddr, hello: ClientMsg) -> Option<ServerMsg> {
    let mut wire = connect(addr).await;
    wire.send(hello).await.unwrap();
    let answer = next(&mut wire).await;
    assert_eq!(next(&mut wire).await, None, "closed after the refusal");
    answer
}

fn with_token(mut hello: ClientMsg, t: Token) -> ClientMsg {
    if let ClientMsg::Hello { token, .. } = &mut hello {
        *token = t;
    }
    hello
}

#[tokio::test]
async fn each_bad_token_and_a_wrong_version_is_refused_with_its_reason() {
    let server = start(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    let hour = Duration::from_secs(3600);
    let refused = |r| Some(ServerMsg::Closing(r));
    let forged = Token::mint_for(b"another secret", "m2", "eve", hour);
    let answer = refusal_of(server.addr, with_token(hello("m2", "eve", None), forged)).await;
    assert_eq!(answer, refused(CloseReason::BadToken));
    let other_match = token("m3", "mallory");
    let answer = refusal_of(server.addr, with_token(hello("m2", "x", None), other_match)).await;
    assert_eq!(answer, refused(CloseReason::TokenForOtherMatch));
    let past = std::time::SystemTime::now() - hour;
    let expired = Token::mint(SECRET, "m2", "late", past);
    let answer = refusal_of(server.addr, with_token(hello("m2", "x", None), expired)).await;
    assert_eq!(answer, refused(CloseReason::TokenExpired));

    let mut old = hello("m2", "old", None);
    if let ClientMsg::Hello { protocol, .. } = &mut old {
        *protocol = 0;
    }
    let want = CloseReason::Version {
        client: 0,
        server: PROTOCOL_VERSION,
    };
    assert_eq!(refusal_of(server.addr, old).await, refused(want));
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_slot_is_taken_back_only_with_its_players_token_and_a_slot_left_is_free() {
    let server = start(config()).await;
    let (mut ada, wa) = join(server.addr, "slots", "ada").await;
    let (bob, wb) = join(server.addr, "slots", "bob").await;
    frame_at_least(&mut ada, 3).await;
    drop(bob);
    until(&mut ada, "bob dropped", |m| {
        *m == ServerMsg::PlayerLeft(wb.player)
    })
    .await;
    // Ada's token cannot take Bob's slot, nor can a second connection as Ada.
    let answer = refusal_of(server.addr, hello("slots", "ada", Some(wb.player))).await;
    assert_eq!(answer, Some(ServerMsg::Closing(CloseReason::NameTaken)));
    let answer = refusal_of(server.addr, hello("slots", "carol", Some(wb.player))).await;
    assert_eq!(answer, Some(ServerMsg::Closing(CloseReason::NotYourSlot)));
    // Bob's own token does.
    let mut back = connect(server.addr).await;
    back.send(hello("slots", "bob", Some(wb.player)))
        .await
        .unwrap();
    match next(&mut back).await {
        Some(ServerMsg::Welcome(w)) => assert_eq!(w.player, wb.player),
        other => panic!("expected a welcome, got {other:?}"),
    }
    // Bob leaves for good: a newcomer gets his slot.
    back.send(ClientMsg::Leave).await.unwrap();
    until(&mut ada, "bob left", |m| {
        *m == ServerMsg::PlayerLeft(wb.player)
    })
    .await;
    let (_dan, wd) = join(server.addr, "slots", "dan").await;
    assert_eq!(wd.player, wb.player, "the freed slot");
    assert!(wd.roster.iter().all(|(_, name)| name != "bob"));
    assert_ne!(wd.player, wa.player);
    server.shutdown().await;
}

#[tokio::test]
async fn a_late_input_is_moved_to_the_next_open_tick() {
    let server = start(config()).await;
    let (mut a, wa) = join(server.addr, "late", "a").await;
    let (_b, _) = join(server.addr, "late", "b").await;
    frame_at_least(&mut a, 10).await;
    a.send(ClientMsg::Input {
        tick: Tick(2),
        forces: vec![push(9)],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    let moved = until(&mut a, "the input moved", |m| {
        matches!(m, ServerMsg::InputMoved { .. })
    })
    .await;
    let ServerMsg::InputMoved {
        requested,
        scheduled,
    } = moved
    else {
        unreachable!()
    };
    assert_eq!(requested, Tick(2));
    assert!(scheduled.0 > 10);
    let (tick, inputs) = frame_at_least(&mut a, scheduled.0).await;
    assert_eq!(
        (tick, inputs),
        (scheduled, vec![(wa.player, vec![push(9)].into())])
    );
    server.shutdown().await;
}

#[tokio::test]
async fn three_players_and_one_disagrees_names_it() {
    let server = start(config()).await;
    let mut wires = Vec::new();
    let mut ids = Vec::new();
    for name in ["a", "b", "c"] {
        let (w, welcome) = join(server.addr, "desync", name).await;
        wires.push(w);
        ids.push(welcome.player);
    }
    for w in &mut wires {
        frame_at_least(w, 5).await;
    }
    for (i, w) in wires.iter_mut().enumerate() {
        let hash = if i == 2 { 13 } else { 42 };
        w.send(ClientMsg::Input {
            tick: Tick(30),
            forces: vec![],
            command: Vec::new(),
            hash: Some((Tick(3), hash)),
        })
        .await
        .unwrap();
    }
    for w in &mut wires {
        let desync = until(w, "the desync", |m| matches!(m, ServerMsg::Desync(_))).await;
        let ServerMsg::Desync(desync) = desync else {
            unreachable!("until returns what it picked")
        };
        assert_eq!(desync.tick, Tick(3));
        assert!(desync.has_majority());
        assert_eq!(desync.disagreeing(), [ids[2]]);
    }
    server.shutdown().await;
}

#[tokio::test]
async fn a_dropped_player_rejoins_and_catches_up() {
    let server = start(config()).await;
    let (mut a, _) = join(server.addr, "rejoin", "a").await;
    let (b, wb) = join(server.addr, "rejoin", "b").await;
    frame_at_least(&mut a, 3).await;
    drop(b);
    let left = ServerMsg::PlayerLeft(wb.player);
    until(&mut a, "b left", |m| *m == left).await;
    let (now, _) = frame_at_least(&mut a, 10).await;
    let mut b = connect(server.addr).await;
    b.send(hello("rejoin", "b", Some(wb.player))).await.unwrap();
    let Some(ServerMsg::Welcome(w)) = next(&mut b).await else {
        panic!("no welcome")
    };
    assert_eq!(w.player, wb.player);
    assert!(w.next_tick.0 >= now.0);
    let (first, _) = frame_at_least(&mut b, 0).await;
    assert_eq!(
        first,
        Tick(0),
        "every frame since tick 0 follows the welcome"
    );
    let back = ServerMsg::PlayerRejoined(wb.player);
    until(&mut a, "b rejoined", |m| *m == back).await;
    server.shutdown().await;
}

/// Found by the soak: a player rejoining a match that had ended started a new, empty match
/// under the old id (waiting forever for players who had moved on, and overwriting the
/// replay). The id of an ended match is now refused as over, until it is forgotten.
#[tokio::test]
async fn a_match_that_ended_refuses_joins_until_its_id_is_forgotten() {
    let mut c = config();
    c.matches.tick_limit = Some(20);
    c.ended_kept = Duration::from_millis(600);
    let server = start(c).await;
    let (mut a, wa) = join(server.addr, "ends", "a").await;
    let (_b, _) = join(server.addr, "ends", "b").await;
    until(&mut a, "the end", |m| matches!(m, ServerMsg::MatchEnded(_))).await;
    for (name, rejoin) in [("a", Some(wa.player)), ("c", None)] {
        assert_eq!(
            refusal_of(server.addr, hello("ends", name, rejoin)).await,
            Some(ServerMsg::Closing(CloseReason::MatchOver)),
            "{name}"
        );
    }
    tokio::time::sleep(Duration::from_millis(700)).await;
    let (_a, again) = join(server.addr, "ends", "a").await;
    assert_eq!(
        again.next_tick,
        Tick(0),
        "a new match, once the old id is forgotten"
    );
    server.shutdown().await;
}

/// A joiner's catch-up (its welcome, the checkpoint, every frame after it) is one piece in
/// its outbox, so a catch-up far longer than the outbox does not get it dropped as too slow.
#[tokio::test]
async fn a_catch_up_longer_than_the_outbox_reaches_the_joiner() {
    let mut c = config();
    c.outbox = 16;
    c.matches.checkpoint_every = 0;
    let server = start(c).await;
    let (mut a, _) = join(server.addr, "long", "a").await;
    let (_b, _) = join(server.addr, "long", "b").await;
    frame_at_least(&mut a, 100).await;
    let (mut late, _) = join(server.addr, "long", "c").await;
    for t in 0..=100 {
        let (tick, _) = frame_at_least(&mut late, 0).await;
        assert_eq!(tick, Tick(t), "every frame since tick 0, in order");
    }
    server.shutdown().await;
}

/// Found by the soak: a player whose message reached its connection just as the match
/// ended was closed without the match's goodbye (the connection saw the match gone and
/// returned before writing what was queued), so its client could not tell an end from a
/// crash. Every player of a match that ends gets `MatchEnded`.
#[tokio::test]
async fn a_player_talking_as_the_match_ends_still_gets_its_end() {
    let mut c = config();
    c.matches.tick_limit = Some(10);
    c.messages_per_second = 1_000_000;
    let server = start(c).await;
    for m in 0..10 {
        let id = format!("busy-end-{m}");
        let (mut a, _) = join(server.addr, &id, "a").await;
        let (mut b, _) = join(server.addr, &id, "b").await;
        let ended = |msg: &ServerMsg| matches!(msg, ServerMsg::MatchEnded(_));
        let talk = async {
            for nonce in 0.. {
                if a.feed(ClientMsg::Pong { nonce }).await.is_err() {
                    return;
                }
                if nonce % 100 == 99 && a.flush().await.is_err() {
                    return;
                }
            }
        };
        tokio::select! {
            () = talk => {}
            _ = until(&mut b, "the end", ended) => {}
        }
        until(&mut a, "the end, for the busy player too", ended).await;
    }
    server.shutdown().await;
}

#[tokio::test]
async fn two_matches_do_not_see_each_other() {
    let server = start(config()).await;
    let (mut a1, w1) = join(server.addr, "iso-1", "a").await;
    let (_a2, _) = join(server.addr, "iso-1", "b").await;
    let (mut b1, _) = join(server.addr, "iso-2", "c").await;
    let (_b2, _) = join(server.addr, "iso-2", "d").await;
    a1.send(ClientMsg::Input {
        tick: Tick(15),
        forces: vec![push(5)],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    assert_eq!(
        frame_at_least(&mut a1, 15).await,
        (Tick(15), vec![(w1.player, vec![push(5)].into())])
    );
    assert_eq!(
        frame_at_least(&mut b1, 15).await,
        (Tick(15), vec![]),
        "match 2 saw nothing"
    );
    server.shutdown().await;
}

#[tokio::test]
async fn the_replay_holds_frames_and_hashes_and_reads_while_being_written() {
    let dir = std::env::temp_dir().join(format!("springlock-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = config();
    cfg.replay_dir = Some(dir.clone());
    let server = start(cfg).await;
    let (mut a, wa) = join(server.addr, "recorded", "a").await;
    let (_b, _) = join(server.addr, "recorded", "b").await;
    a.send(ClientMsg::Input {
        tick: Tick(8),
        forces: vec![push(3)],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    frame_at_least(&mut a, 12).await;
    a.send(ClientMsg::Input {
        tick: Tick(30),
        forces: vec![],
        command: Vec::new(),
        hash: Some((Tick(5), 77)),
    })
    .await
    .unwrap();
    frame_at_least(&mut a, 20).await;
    // Read the file while the match is still writing it: what was flushed is readable.
    let path = dir.join(springlock_server::replay_file_name("recorded"));
    let replay = Replay::read(&path).unwrap();
    assert_eq!(replay.header.match_id, "recorded");
    assert_eq!(replay.header.settings, b"settings");
    let frames: Vec<&Record> = replay
        .records
        .iter()
        .filter(|r| matches!(r, Record::Frame(..)))
        .collect();
    assert!(frames.len() >= 20, "{} frames", frames.len());
    assert!(replay.records.contains(&Record::Frame(
        Tick(8),
        vec![(wa.player, vec![push(3)].into())]
    )));
    assert!(
        replay
            .records
            .contains(&Record::Hash(Tick(5), wa.player, 77))
    );
    server.shutdown().await;
    let after = Replay::read(&path).unwrap();
    assert!(!after.truncated && after.records.len() >= replay.records.len());
    let _ = std::fs::remove_dir_all(dir);
}

/// The server's runtime is dropped mid-match: no shutdown, no final flush. The replay must
/// still read back up to the last flushed tick.
#[test]
fn the_replay_survives_the_server_being_killed_mid_match() {
    let dir = std::env::temp_dir().join(format!("springlock-crash-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = config();
    cfg.replay_dir = Some(dir.clone());
    let server_rt = tokio::runtime::Runtime::new().unwrap();
    let server = server_rt.block_on(start(cfg));
    let client_rt = tokio::runtime::Runtime::new().unwrap();
    let (seen, player) = client_rt.block_on(async {
        let (mut a, wa) = join(server.addr, "crash", "a").await;
        let (_b, _) = join(server.addr, "crash", "b").await;
        a.send(ClientMsg::Input {
            tick: Tick(6),
            forces: vec![push(1)],
            command: Vec::new(),
            hash: None,
        })
        .await
        .unwrap();
        let (seen, _) = frame_at_least(&mut a, 25).await;
        (seen, wa.player)
    });
    drop(server_rt);
    let replay = Replay::read(&dir.join(springlock_server::replay_file_name("crash"))).unwrap();
    let ticks: Vec<Tick> = replay
        .records
        .iter()
        .filter_map(|r| {
            if let Record::Frame(t, _) = r {
                Some(*t)
            } else {
                None
            }
        })
        .collect();
    assert!(
        ticks.len() > seen.0 as usize,
        "every frame a client saw was flushed first"
    );
    assert!(
        ticks.iter().enumerate().all(|(i, t)| t.0 == i as u64),
        "no gaps"
    );
    assert!(replay.records.contains(&Record::Frame(
        Tick(6),
        vec![(player, vec![push(1)].into())]
    )));
    drop(client_rt);
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test]
async fn a_spectator_token_watches_over_tcp_and_its_forces_are_refused() {
    let server = start(config()).await;
    let (mut a, wa) = join(server.addr, "watched", "alice").await;
    let (_b, _) = join(server.addr, "watched", "bob").await;
    let mut s = connect(server.addr).await;
    let token = Token::spectator_for(SECRET, "watched", "eve", Duration::from_secs(60));
    let mut hello = hello("watched", "eve", None);
    if let ClientMsg::Hello { token: t, .. } = &mut hello {
        *t = token;
    }
    s.send(hello).await.unwrap();
    let welcome = match next(&mut s).await {
        Some(ServerMsg::Welcome(w)) => w,
        other => panic!("expected a welcome, got {other:?}"),
    };
    assert_eq!(welcome.role, Role::Spectator);
    assert_eq!(welcome.roster.len(), 2, "the players, not the spectator");
    s.send(ClientMsg::Input {
        tick: Tick(30),
        forces: vec![push(9)],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    let rejected = until(&mut s, "a rejection", |m| {
        matches!(m, ServerMsg::Rejected(_))
    })
    .await;
    assert_eq!(rejected, ServerMsg::Rejected(Rejection::Spectating));
    a.send(ClientMsg::Input {
        tick: Tick(30),
        forces: vec![push(1)],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    // Alice's push lands in a frame (at 30, or later if late); the spectator gets it too.
    let with_push =
        |m: &ServerMsg| matches!(m, ServerMsg::Frame { inputs, .. } if !inputs.is_empty());
    let seen_by_alice = until(&mut a, "alice's frame", with_push).await;
    let seen_by_eve = until(&mut s, "alice's frame", with_push).await;
    assert_eq!(seen_by_eve, seen_by_alice);
    let ServerMsg::Frame { inputs, .. } = seen_by_eve else {
        unreachable!("picked a frame")
    };
    assert_eq!(
        inputs,
        vec![(wa.player, vec![push(1)].into())],
        "nothing of the spectator's"
    );
    server.shutdown().await;
}

/// A long match outlives its tokens: a token that expired during the match still takes its
/// player's own slot back within the grace; an expired token admits nobody else (a new join,
/// another's slot) and one that had expired before the match began nothing at all.
#[tokio::test]
async fn an_expired_token_rejoins_its_own_slot_if_it_expired_during_the_match() {
    let server = start(config()).await;
    let (mut ada, wa) = join(server.addr, "long", "ada").await;
    let (bob, wb) = join(server.addr, "long", "bob").await;
    frame_at_least(&mut ada, 3).await;
    // Minted after the match began, expiring a second later.
    let soon = std::time::SystemTime::now() + Duration::from_secs(1);
    let bobs_short = Token::mint(SECRET, "long", "bob", soon);
    let adas_short = Token::mint(SECRET, "long", "ada", soon);
    drop(bob);
    until(&mut ada, "bob dropped", |m| {
        *m == ServerMsg::PlayerLeft(wb.player)
    })
    .await;
    tokio::time::sleep(Duration::from_millis(1100)).await;

    let expired = CloseReason::TokenExpired;
    let new_join = with_token(
        hello("long", "carol", None),
        Token::mint(SECRET, "long", "carol", soon),
    );
    assert_eq!(
        refusal_of(server.addr, new_join).await,
        Some(ServerMsg::Closing(expired.clone()))
    );
    let others_slot = with_token(hello("long", "ada", Some(wb.player)), adas_short);
    assert_eq!(
        refusal_of(server.addr, others_slot).await,
        Some(ServerMsg::Closing(expired.clone()))
    );
    let before = std::time::SystemTime::now() - Duration::from_secs(3600);
    let stale = with_token(
        hello("long", "bob", Some(wb.player)),
        Token::mint(SECRET, "long", "bob", before),
    );
    assert_eq!(
        refusal_of(server.addr, stale).await,
        Some(ServerMsg::Closing(expired))
    );

    let mut back = connect(server.addr).await;
    back.send(with_token(
        hello("long", "bob", Some(wb.player)),
        bobs_short,
    ))
    .await
    .unwrap();
    match next(&mut back).await {
        Some(ServerMsg::Welcome(w)) => assert_eq!(w.player, wb.player),
        other => panic!("expected a welcome, got {other:?}"),
    }
    until(&mut ada, "bob's rejoin", |m| {
        *m == ServerMsg::PlayerRejoined(wb.player)
    })
    .await;
    assert_ne!(wa.player, wb.player);
    server.shutdown().await;
}
