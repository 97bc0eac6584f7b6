//! The client session over an in-memory transport: handshake outcomes, events, and hashes
//! riding along with inputs.

use springlock_net::{
    ClientMsg, Desync, EndReason, Event, JoinRequest, MemoryTransport, PlayerId, Refusal,
    Rejection, ServerMsg, Session, SessionError, Tick, Token, Welcome,
};
use std::time::Duration;

fn request() -> JoinRequest {
    JoinRequest {
        match_id: "m".into(),
        token: Token::mint_for(b"secret", "m", "n", std::time::Duration::from_secs(60)),
        settings: vec![9],
        rejoin: None,
    }
}

fn desync() -> Desync {
    Desync {
        tick: Tick(7),
        groups: vec![vec![PlayerId(1), PlayerId(2)], vec![PlayerId(3)]],
    }
}

fn welcome() -> ServerMsg {
    ServerMsg::Welcome(Welcome {
        player: PlayerId(2),
        tick_rate: 30,
        input_delay: 3,
        settings: vec![9],
        roster: vec![(PlayerId(2), "n".into())],
        next_tick: Tick(0),
        checkpoint: None,
    })
}

fn joined() -> (Session, springlock_net::MemoryRelay) {
    let (t, relay) = MemoryTransport::pair();
    relay.to_client.send(welcome()).unwrap();
    let s = Session::join(Box::new(t), request(), Duration::from_secs(1)).unwrap();
    assert!(matches!(
        relay.drain().front(),
        Some(ClientMsg::Hello { .. })
    ));
    (s, relay)
}

#[test]
fn a_refusal_a_silence_and_a_stray_message_end_the_handshake() {
    let (t, relay) = MemoryTransport::pair();
    relay
        .to_client
        .send(ServerMsg::Refused(Refusal::BadToken))
        .unwrap();
    assert!(matches!(
        Session::join(Box::new(t), request(), Duration::from_secs(1)),
        Err(SessionError::Refused(Refusal::BadToken))
    ));
    let (t, _relay) = MemoryTransport::pair();
    assert!(matches!(
        Session::join(Box::new(t), request(), Duration::from_millis(20)),
        Err(SessionError::Timeout(_))
    ));
    let (t, relay) = MemoryTransport::pair();
    relay
        .to_client
        .send(ServerMsg::Frame {
            tick: Tick(0),
            inputs: vec![],
        })
        .unwrap();
    assert!(matches!(
        Session::join(Box::new(t), request(), Duration::from_secs(1)),
        Err(SessionError::Unexpected(_))
    ));
    let (t, relay) = MemoryTransport::pair();
    drop(relay);
    assert!(matches!(
        Session::join(Box::new(t), request(), Duration::from_secs(1)),
        Err(SessionError::Transport(_))
    ));
}

#[test]
fn relay_messages_become_events_and_the_end_closes_the_session() {
    let (mut s, relay) = joined();
    assert_eq!(s.player(), PlayerId(2));
    for m in [
        ServerMsg::Frame {
            tick: Tick(0),
            inputs: vec![],
        },
        ServerMsg::PlayerJoined(PlayerId(3), "x".into()),
        ServerMsg::Desync(desync()),
        ServerMsg::DumpRequest { tick: Tick(7) },
        ServerMsg::Pong { nonce: 1 },
        ServerMsg::Rejected(Rejection::AlreadyJoined),
        ServerMsg::MatchEnded(EndReason::TickLimit),
        ServerMsg::Frame {
            tick: Tick(1),
            inputs: vec![],
        },
    ] {
        relay.to_client.send(m).unwrap();
    }
    assert_eq!(
        s.poll(),
        [
            Event::Frame(Tick(0), vec![]),
            Event::PlayerJoined(PlayerId(3), "x".into()),
            Event::Desync(desync()),
            Event::DumpRequested(Tick(7)),
            Event::Rejected(Rejection::AlreadyJoined),
            Event::Ended(EndReason::TickLimit),
        ],
        "nothing after the end"
    );
    assert!(s.is_closed());
}

#[test]
fn a_hash_rides_with_the_next_input_or_goes_alone_at_the_next_poll() {
    let (mut s, relay) = joined();
    s.report_hash(Tick(4), 44);
    s.send_input(Tick(8), vec![]);
    assert_eq!(
        relay.drain(),
        [ClientMsg::Input {
            tick: Tick(8),
            forces: vec![],
            hash: Some((Tick(4), 44))
        }]
    );
    s.poll();
    s.report_hash(Tick(5), 55);
    s.poll();
    let alone = ClientMsg::Hashes {
        first: Tick(5),
        hashes: vec![55],
    };
    assert_eq!(relay.drain(), [alone]);
}

#[test]
fn a_run_of_hashes_travels_in_few_messages() {
    let (mut s, relay) = joined();
    // A peer catching up applies 1200 frames in one update.
    for t in 0..1200u32 {
        s.report_hash(Tick(t), u64::from(t) * 3);
    }
    s.poll();
    let sent = relay.drain();
    assert_eq!(sent.len(), 3, "512 + 512 + 176");
    let mut next = 0u32;
    for msg in sent {
        let ClientMsg::Hashes { first, hashes } = msg else {
            panic!("{msg:?}");
        };
        assert_eq!(first, Tick(next));
        for (i, h) in hashes.iter().enumerate() {
            assert_eq!(*h, u64::from(next + i as u32) * 3);
        }
        next += hashes.len() as u32;
    }
    assert_eq!(next, 1200);
    // A gap starts a new run; the input carries only the last hash.
    s.report_hash(Tick(2000), 1);
    s.report_hash(Tick(2001), 2);
    s.report_hash(Tick(2005), 5);
    s.send_input(Tick(2010), vec![]);
    let run = ClientMsg::Hashes {
        first: Tick(2000),
        hashes: vec![1, 2],
    };
    let input = ClientMsg::Input {
        tick: Tick(2010),
        forces: vec![],
        hash: Some((Tick(2005), 5)),
    };
    assert_eq!(relay.drain(), [run, input]);
}

#[test]
fn a_vanished_relay_is_reported_once() {
    let (mut s, relay) = joined();
    drop(relay);
    assert!(matches!(&s.poll()[..], [Event::Disconnected(_)]));
    assert!(s.is_closed());
    assert!(s.poll().is_empty());
}
