//! The TCP transport against a real loopback socket: a relay that ends the match and closes
//! while the client is still writing (so the client's next write fails) is still heard.

use bytes::BytesMut;
use springlock_net::{
    EndReason, Event, JoinRequest, PlayerId, Role, ServerCodec, ServerMsg, Session, TcpTransport,
    Tick, Token, Welcome,
};
use std::io::Write;
use std::net::TcpListener;
use std::time::{Duration, Instant};

fn welcome() -> ServerMsg {
    ServerMsg::Welcome(Welcome {
        player: PlayerId(0),
        role: Role::Player,
        tick_rate: 30,
        input_delay: 1,
        settings: vec![],
        limits: springlock_net::InputLimits {
            max_forces_per_tick: 64,
            max_force_bits: i64::MAX,
            max_command_bytes: 64,
        },
        roster: vec![(PlayerId(0), "n".into())],
        next_tick: Tick(0),
        checkpoint: None,
    })
}

/// Polls until an event comes or `within` passes.
fn events(session: &mut Session, within: Duration) -> Vec<Event> {
    let until = Instant::now() + within;
    loop {
        let events = session.poll();
        if !events.is_empty() || Instant::now() > until {
            return events;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_match_ended_before_the_relay_closed_is_read_though_our_write_failed_first() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let transport = TcpTransport::connect(listener.local_addr().unwrap()).unwrap();
    let request = JoinRequest {
        match_id: "m".into(),
        token: Token::mint_for(b"s", "m", "n", Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let mut session = Session::join(Box::new(transport), request, Duration::from_secs(5));
    let (mut relay, _) = listener.accept().unwrap();
    let mut out = BytesMut::new();
    let mut codec = ServerCodec::default();
    codec.encode(welcome(), &mut out).unwrap();
    relay.write_all(&out).unwrap();
    assert!(matches!(
        &events(&mut session, Duration::from_secs(5))[..],
        [Event::Welcome(_)]
    ));

    // The relay's last frame and its goodbye, then it closes without reading what we sent
    // (our hello), which resets the connection.
    out.clear();
    let last = ServerMsg::Frame {
        tick: Tick(0),
        inputs: vec![],
    };
    codec.encode(last, &mut out).unwrap();
    codec
        .encode(ServerMsg::MatchEnded(EndReason::TickLimit), &mut out)
        .unwrap();
    relay.write_all(&out).unwrap();
    // Closed at once with a reset, as a relay closing on unread input would be.
    socket2::SockRef::from(&relay)
        .set_linger(Some(Duration::ZERO))
        .unwrap();
    drop(relay);
    std::thread::sleep(Duration::from_millis(100));

    // A game behind the relay sends before it polls: a write meets the reset.
    for tick in 1..100 {
        session.send_input(Tick(tick), vec![]);
    }
    assert_eq!(
        events(&mut session, Duration::from_secs(5)),
        [
            Event::Frame(Tick(0), vec![]),
            Event::Ended(EndReason::TickLimit)
        ]
    );
    assert!(session.is_closed());
    assert!(session.poll().is_empty());
}
