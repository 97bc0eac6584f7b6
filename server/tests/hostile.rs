//! Hostile clients against a running server: each gets an error or a closed connection, and
//! a well-behaved match on the same server keeps ticking.

mod support;

use futures_util::SinkExt;
use springlock_net::{
    ClientMsg, CloseReason, EndReason, Force, MAX_SETTINGS_LEN, NodeId, Rejection, ServerMsg, Tick,
};
use std::time::{Duration, Instant};
use support::*;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// Reads until the server closes the connection; fails after two seconds.
async fn closed(wire: &mut Wire) {
    loop {
        match tokio::time::timeout(Duration::from_secs(2), futures_util::StreamExt::next(wire))
            .await
        {
            Ok(None) | Ok(Some(Err(_))) => return,
            Ok(Some(Ok(_))) => {}
            Err(_) => panic!("the connection stayed open"),
        }
    }
}

/// The first rejection, skipping frames.
async fn rejection(wire: &mut Wire) -> Rejection {
    match until(wire, "a rejection", |m| matches!(m, ServerMsg::Rejected(_))).await {
        ServerMsg::Rejected(r) => r,
        _ => unreachable!("until returns what it picked"),
    }
}

/// The refusal that closes the connection, skipping frames.
async fn refusal(wire: &mut Wire) -> CloseReason {
    match until(wire, "a refusal", |m| matches!(m, ServerMsg::Closing(_))).await {
        ServerMsg::Closing(r) => r,
        _ => unreachable!("until returns what it picked"),
    }
}

#[tokio::test]
async fn an_oversized_message_closes_only_that_connection() {
    let server = start(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    let (mut wire, _) = join(server.addr, "big", "a").await;
    // A length prefix claiming 128 MiB.
    wire.get_mut()
        .write_all(&[0x80, 0x80, 0x80, 0x40])
        .await
        .unwrap();
    assert!(
        matches!(refusal(&mut wire).await, CloseReason::Unreadable { reason } if reason.contains("exceeds"))
    );
    closed(&mut wire).await;
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn garbled_bytes_close_only_that_connection() {
    let server = start(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    let (mut wire, _) = join(server.addr, "garbled", "a").await;
    wire.get_mut()
        .write_all(&[4, 0xee, 0xee, 0xee, 0xee])
        .await
        .unwrap();
    assert!(matches!(
        refusal(&mut wire).await,
        CloseReason::Unreadable { .. }
    ));
    closed(&mut wire).await;
    // Raw garbage instead of a hello.
    let mut raw = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    raw.write_all(&[0x13; 64]).await.unwrap();
    let mut sink = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(2), raw.read_to_end(&mut sink))
        .await
        .expect("closed");
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_handshake_that_never_finishes_is_cut_off() {
    let server = start(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    let started = Instant::now();
    let mut silent = connect(server.addr).await;
    assert_eq!(
        next(&mut silent).await,
        Some(ServerMsg::Closing(CloseReason::HelloTimeout))
    );
    assert!(
        started.elapsed() >= Duration::from_millis(250),
        "after the handshake timeout"
    );
    closed(&mut silent).await;
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_first_message_that_is_not_a_hello_is_refused() {
    let server = start(config()).await;
    let mut wire = connect(server.addr).await;
    wire.send(ClientMsg::Start).await.unwrap();
    assert_eq!(
        next(&mut wire).await,
        Some(ServerMsg::Closing(CloseReason::NotHello))
    );
    let mut wire = connect(server.addr).await;
    wire.send(hello(&"x".repeat(65), "long", None))
        .await
        .unwrap();
    assert_eq!(
        next(&mut wire).await,
        Some(ServerMsg::Closing(CloseReason::BadName { max_len: 64 }))
    );
    server.shutdown().await;
}

/// A hello with `settings` for `match_id`.
fn hello_with(match_id: &str, name: &str, settings: Vec<u8>) -> ClientMsg {
    match hello(match_id, name, None) {
        ClientMsg::Hello {
            protocol,
            match_id,
            token,
            rejoin,
            ..
        } => ClientMsg::Hello {
            protocol,
            match_id,
            token,
            settings,
            rejoin,
        },
        _ => unreachable!("hello builds a hello"),
    }
}

/// Settings past the bound are refused; at the bound, every joiner's welcome (which repeats
/// them) is still a message a client reads with the default limit, as `connect`'s does.
#[tokio::test]
async fn settings_past_their_bound_are_refused_and_at_it_every_welcome_is_readable() {
    let server = start(config()).await;
    let mut wire = connect(server.addr).await;
    let too_long = vec![7; MAX_SETTINGS_LEN + 1];
    wire.send(hello_with("settings", "a", too_long))
        .await
        .unwrap();
    assert_eq!(
        next(&mut wire).await,
        Some(ServerMsg::Closing(CloseReason::SettingsTooLarge {
            max_len: MAX_SETTINGS_LEN
        }))
    );
    let longest = vec![7; MAX_SETTINGS_LEN];
    for (name, settings) in [("a", longest.clone()), ("b", Vec::new())] {
        let mut wire = connect(server.addr).await;
        wire.send(hello_with("settings", name, settings))
            .await
            .unwrap();
        match next(&mut wire).await {
            Some(ServerMsg::Welcome(w)) => assert_eq!(w.settings, longest, "{name}"),
            other => panic!("expected a welcome for {name}, got {other:?}"),
        }
    }
    server.shutdown().await;
}

#[tokio::test]
async fn bad_inputs_get_errors_and_the_match_goes_on() {
    let server = start(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    let (mut a, wa) = join(server.addr, "inputs", "a").await;
    let (_b, _) = join(server.addr, "inputs", "b").await;
    let huge = Force {
        node: NodeId(1),
        bits: [i64::MAX, 0, 0],
    };
    a.send(ClientMsg::Input {
        tick: Tick(40),
        forces: vec![huge],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    assert!(matches!(
        rejection(&mut a).await,
        Rejection::ForceTooLarge {
            node: NodeId(1),
            ..
        }
    ));
    let many = vec![
        Force {
            node: NodeId(1),
            bits: [1, 0, 0]
        };
        65
    ];
    a.send(ClientMsg::Input {
        tick: Tick(40),
        forces: many,
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    assert_eq!(
        rejection(&mut a).await,
        Rejection::TooManyForces {
            tick: Tick(40),
            max: 64
        }
    );
    let fine = Force {
        node: NodeId(2),
        bits: [5, 0, 0],
    };
    a.send(ClientMsg::Input {
        tick: Tick(4_000_000),
        forces: vec![fine],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    assert!(matches!(
        rejection(&mut a).await,
        Rejection::BeyondWindow {
            tick: Tick(4_000_000),
            window: 300,
            ..
        }
    ));
    a.send(ClientMsg::Input {
        tick: Tick(40),
        forces: vec![fine],
        command: Vec::new(),
        hash: None,
    })
    .await
    .unwrap();
    assert_eq!(
        frame_at_least(&mut a, 40).await,
        (Tick(40), vec![(wa.player, vec![fine].into())]),
        "only the valid input"
    );
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_flood_beyond_the_rate_closes_the_flooder() {
    let cfg = rate_limited();
    let server = start(cfg).await;
    let mut bystander = Bystander::new(server.addr).await;
    let (mut a, _) = join(server.addr, "flood", "a").await;
    for nonce in 0..200 {
        if a.send(ClientMsg::Pong { nonce }).await.is_err() {
            break;
        }
    }
    assert_eq!(
        refusal(&mut a).await,
        CloseReason::MessageRate { max_per_second: 50 }
    );
    closed(&mut a).await;
    bystander.still_ticking().await;
    server.shutdown().await;
}

/// Found by the soak: a client still sending when the relay closed it (a flooder, or any
/// player whose input crossed the match's end) was reset, and a reset makes its kernel drop
/// the refusal or goodbye it had received but not yet read. The relay now shuts its side
/// and drains the client's input before closing, so the last message always arrives.
#[tokio::test]
async fn a_client_still_sending_when_closed_reads_why() {
    let cfg = rate_limited();
    let server = start(cfg).await;
    for round in 0..5 {
        let (a, _) = join(server.addr, &format!("flood-on-{round}"), "a").await;
        let (mut sink, mut stream) = futures_util::StreamExt::split(a);
        // Batches of a thousand, so that the relay has input unread when it closes.
        let flood = async {
            for nonce in 0.. {
                if sink.feed(ClientMsg::Pong { nonce }).await.is_err() {
                    break;
                }
                if nonce % 1000 == 999 && sink.flush().await.is_err() {
                    break;
                }
            }
        };
        let read = async {
            loop {
                match futures_util::StreamExt::next(&mut stream).await {
                    Some(Ok(ServerMsg::Closing(r))) => return Some(r),
                    Some(Ok(_)) => {}
                    _ => return None,
                }
            }
        };
        // The flood may fail first (the relay closed); what arrived before is still read.
        tokio::pin!(read);
        let refused = tokio::select! {
            r = &mut read => r,
            () = flood => read.await,
        };
        assert_eq!(
            refused,
            Some(CloseReason::MessageRate { max_per_second: 50 }),
            "round {round}"
        );
    }
    server.shutdown().await;
}

/// A client with a tiny receive buffer that never reads after its welcome, joined to
/// `match_id`, while `a` pushes heavy frames ([`push_until_dropped`]). Returns the stalled
/// connection (to keep it open), whether the relay dropped it before tick 3000, and the
/// last tick `a` sent an input for.
async fn stall_while_pushing(
    addr: std::net::SocketAddr,
    match_id: &str,
    a: &mut Wire,
) -> (Wire, bool, u64) {
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let stream = socket.connect(addr).await.unwrap();
    let mut stalled =
        tokio_util::codec::Framed::new(stream, springlock_net::ClientCodec::default());
    stalled.send(hello(match_id, "s", None)).await.unwrap();
    let Some(ServerMsg::Welcome(ws)) = next(&mut stalled).await else {
        panic!("no welcome")
    };
    let (dropped, tick) = push_until_dropped(a, ws.player).await;
    (stalled, dropped, tick)
}

#[tokio::test]
async fn a_client_that_stops_reading_is_dropped_and_the_others_go_on() {
    let mut cfg = config();
    cfg.outbox = 16;
    let server = start(cfg).await;
    let (mut a, wa) = join(server.addr, "stalled", "a").await;
    let (stalled, dropped, _) = stall_while_pushing(server.addr, "stalled", &mut a).await;
    assert!(dropped, "the stalled client was never dropped");
    goes_on_with_only(&mut a, wa.player).await;
    drop(stalled);
    server.shutdown().await;
}

#[tokio::test]
async fn connections_beyond_the_limit_are_refused() {
    let mut cfg = config();
    cfg.max_connections = 2;
    let server = start(cfg).await;
    let _one = connect(server.addr).await;
    let _two = connect(server.addr).await;
    tokio::time::sleep(Duration::from_millis(50)).await;
    let mut three = connect(server.addr).await;
    assert_eq!(
        next(&mut three).await,
        Some(ServerMsg::Closing(CloseReason::Unavailable))
    );
    server.shutdown().await;
}

#[tokio::test]
async fn shutdown_ends_matches_with_a_message() {
    let server = start(config()).await;
    let (mut a, _) = join(server.addr, "bye", "a").await;
    let (_b, _) = join(server.addr, "bye", "b").await;
    frame_at_least(&mut a, 2).await;
    let stats = server.shutdown().await;
    let ended = until(&mut a, "the match ended", |m| {
        matches!(m, ServerMsg::MatchEnded(_))
    })
    .await;
    assert_eq!(ended, ServerMsg::MatchEnded(EndReason::ServerShutdown));
    assert!(stats.frames.get() >= 2);
}

#[tokio::test]
async fn a_stalled_reader_with_room_in_its_outbox_is_dropped_by_the_write_timeout() {
    let mut cfg = config();
    cfg.outbox = 1_000_000;
    let timeout = cfg.write_timeout;
    let server = start(cfg).await;
    let (mut a, _) = join(server.addr, "stalled-late", "a").await;
    let started = std::time::Instant::now();
    let (stalled, dropped, tick) = stall_while_pushing(server.addr, "stalled-late", &mut a).await;
    assert!(dropped, "never dropped");
    // The outbox never filled (a million messages): a write that waited out the timeout,
    // once the kernel's buffers were full, dropped it.
    assert!(started.elapsed() >= timeout);
    frame_at_least(&mut a, tick + 5).await;
    drop(stalled);
    server.shutdown().await;
}

#[tokio::test]
async fn a_slow_reader_gets_a_thousand_queued_frames_in_order_without_loss() {
    let mut cfg = config();
    cfg.matches.tick_rate = 500;
    cfg.messages_per_tick = 8;
    let server = start(cfg).await;
    let (mut slow, _) = join(server.addr, "burst", "slow").await;
    let (_other, _) = join(server.addr, "burst", "other").await;
    // Not a byte read for 2.2 s at 500 Hz: about 1100 frames pile up behind the socket.
    tokio::time::sleep(Duration::from_millis(2200)).await;
    let mut expected = None;
    let mut frames = 0;
    while frames < 1200 {
        match next(&mut slow).await {
            Some(ServerMsg::Frame { tick, .. }) => {
                if let Some(e) = expected {
                    assert_eq!(tick, e, "frames in order, none lost");
                }
                expected = Some(tick.plus(1));
                frames += 1;
            }
            Some(ServerMsg::PlayerLeft(_) | ServerMsg::Closing(_)) | None => {
                panic!("the slow reader was dropped after {frames} frames")
            }
            Some(_) => {}
        }
    }
    server.shutdown().await;
}

/// A hello with `token` (and the given settings) for `match_id`.
fn hello_holding(match_id: &str, token: springlock_net::Token, settings: &[u8]) -> ClientMsg {
    ClientMsg::Hello {
        protocol: springlock_net::PROTOCOL_VERSION,
        match_id: match_id.into(),
        token,
        settings: settings.to_vec(),
        rejoin: None,
    }
}

/// The first message a hello is answered with.
async fn answer(server: &TestServer, hello: ClientMsg) -> Option<ServerMsg> {
    let mut wire = connect(server.addr).await;
    wire.send(hello).await.unwrap();
    next(&mut wire).await
}

/// Found by review: whoever joined first chose the match's settings, a spectator's token
/// included; a token may now bind them, and a spectator starts no match.
#[tokio::test]
async fn tokens_bind_the_settings_and_a_spectator_starts_no_match() {
    let server = start(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    let hour = Duration::from_secs(3600);
    let spectator = springlock_net::Token::spectator_for(SECRET, "bound", "watcher", hour);
    let refused = answer(&server, hello_holding("bound", spectator.clone(), b"")).await;
    assert_eq!(refused, Some(ServerMsg::Closing(CloseReason::NoSuchMatch)));
    let chosen = b"the backend's settings";
    let bound = |name: &str| token("bound", name).with_settings(SECRET, chosen);
    let other = answer(&server, hello_holding("bound", bound("a"), b"mine instead")).await;
    assert_eq!(
        other,
        Some(ServerMsg::Closing(CloseReason::SettingsMismatch))
    );
    // An unbound token starts the match with settings of its choosing ...
    let (_first, welcome) = {
        let mut wire = connect(server.addr).await;
        wire.send(hello_holding("bound", token("bound", "b"), b"forged"))
            .await
            .unwrap();
        match next(&mut wire).await {
            Some(ServerMsg::Welcome(w)) => (wire, w),
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(welcome.settings, b"forged");
    // ... which no token bound to the backend's settings then joins.
    let late = answer(&server, hello_holding("bound", bound("c"), chosen)).await;
    assert_eq!(
        late,
        Some(ServerMsg::Closing(CloseReason::SettingsMismatch))
    );
    // A bound token with the backend's settings starts its own match; a spectator may
    // then watch it.
    let (_a, welcome) = {
        let mut wire = connect(server.addr).await;
        wire.send(hello_holding(
            "bound-2",
            token("bound-2", "a").with_settings(SECRET, chosen),
            chosen,
        ))
        .await
        .unwrap();
        match next(&mut wire).await {
            Some(ServerMsg::Welcome(w)) => (wire, w),
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(welcome.settings, chosen);
    let watcher = springlock_net::Token::spectator_for(SECRET, "bound-2", "watcher", hour);
    let watching = answer(&server, hello_holding("bound-2", watcher, b"")).await;
    assert!(
        matches!(watching, Some(ServerMsg::Welcome(_))),
        "{watching:?}"
    );
    bystander.still_ticking().await;
    server.shutdown().await;
}

/// Found by review: any number of connections from one address could sit in their
/// handshake, up to the server's whole connection limit.
#[tokio::test]
async fn one_address_holds_only_so_many_connections_in_their_handshake() {
    let mut cfg = config();
    cfg.handshakes_per_address = 2;
    let server = start(cfg).await;
    let mut bystander = Bystander::new(server.addr).await;
    let silent = [
        tokio::net::TcpStream::connect(server.addr).await.unwrap(),
        tokio::net::TcpStream::connect(server.addr).await.unwrap(),
    ];
    // Both are accepted before the third (the listener takes them in order).
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut third = connect(server.addr).await;
    assert_eq!(
        next(&mut third).await,
        Some(ServerMsg::Closing(CloseReason::Unavailable))
    );
    drop(silent);
    tokio::time::sleep(Duration::from_millis(100)).await;
    join(server.addr, "after-the-silent", "a").await;
    bystander.still_ticking().await;
    let stats = server.shutdown().await;
    assert_eq!(stats.closed_for("handshakes_per_address"), 1);
}

/// A joined connection that reads but never says anything (a half-open link, or a client
/// hung) is dropped once the idle timeout passes, told why if it still listens; the match
/// goes on, and the slot waits for a rejoin.
#[tokio::test]
async fn a_connection_that_sends_nothing_is_dropped_as_idle_and_its_slot_kept() {
    let mut cfg = config();
    cfg.idle_timeout = Duration::from_secs(1);
    let server = start(cfg).await;
    let (mut talker, _) = join(server.addr, "idle", "talker").await;
    let (mut mute, wm) = join(server.addr, "idle", "mute").await;
    let started = Instant::now();
    // The talker answers pings, as any client does; the mute one reads and never writes.
    let answering = tokio::spawn(async move {
        loop {
            match futures_util::StreamExt::next(&mut talker).await {
                Some(Ok(ServerMsg::Ping { nonce, .. })) => {
                    talker.send(ClientMsg::Pong { nonce }).await.unwrap();
                }
                Some(Ok(ServerMsg::PlayerLeft(p))) => return (talker, p),
                Some(Ok(_)) => {}
                other => panic!("the talker's connection ended: {other:?}"),
            }
        }
    });
    assert_eq!(refusal(&mut mute).await, CloseReason::Idle { seconds: 1 });
    let idle_for = started.elapsed();
    assert!(
        idle_for >= Duration::from_secs(1) && idle_for < Duration::from_millis(2500),
        "dropped after {idle_for:?}"
    );
    closed(&mut mute).await;
    let (mut talker, left) = answering.await.unwrap();
    assert_eq!(left, wm.player);
    // The slot waits: the mute player takes it back.
    let mut back = connect(server.addr).await;
    back.send(hello("idle", "mute", Some(wm.player)))
        .await
        .unwrap();
    match next(&mut back).await {
        Some(ServerMsg::Welcome(w)) => assert_eq!(w.player, wm.player),
        other => panic!("expected a welcome, got {other:?}"),
    }
    until(&mut talker, "the rejoin", |m| {
        *m == ServerMsg::PlayerRejoined(wm.player)
    })
    .await;
    let stats = server.shutdown().await;
    assert_eq!(stats.closed_for("idle"), 1);
}
