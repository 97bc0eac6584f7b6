//! The client session over an in-memory transport: handshake outcomes, events, and hashes
//! riding along with inputs.

use springlock_net::{
    ClientMsg, CloseReason, Desync, Disconnect, EndReason, Event, JoinRequest, MemoryTransport,
    PlayerId, Rejection, Role, ServerMsg, Session, Tick, Token, Traffic, Transfer, Transport,
    Welcome,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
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
        role: Role::Player,
        tick_rate: 30,
        input_delay: 3,
        settings: vec![9],
        limits: springlock_net::InputLimits {
            max_forces_per_tick: 64,
            max_force_bits: i64::MAX,
            max_command_bytes: 64,
        },
        roster: vec![(PlayerId(2), "n".into())],
        next_tick: Tick(0),
        checkpoint: None,
    })
}

fn joined() -> (Session, springlock_net::MemoryRelay) {
    let (t, relay) = MemoryTransport::pair();
    relay.to_client.send(welcome()).unwrap();
    let mut s = Session::join(Box::new(t), request(), Duration::from_secs(1));
    assert!(matches!(&s.poll()[..], [Event::Welcome(_)]));
    assert!(matches!(
        relay.drain().front(),
        Some(ClientMsg::Hello { .. })
    ));
    (s, relay)
}

/// A transport whose relay answers only after `silent` polls, counting them.
struct Slow {
    polls: Arc<AtomicUsize>,
    silent: usize,
    answer: Option<ServerMsg>,
    sent: Vec<ClientMsg>,
}

impl Transport for Slow {
    fn send(&mut self, msg: ClientMsg) -> Result<(), springlock_net::Error> {
        self.sent.push(msg);
        Ok(())
    }
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, springlock_net::Error> {
        let polls = self.polls.fetch_add(1, Ordering::Relaxed) + 1;
        Ok(if polls > self.silent {
            self.answer.take()
        } else {
            None
        })
    }
    fn traffic(&self) -> Traffic {
        Traffic::default()
    }
}

/// Joins over a [`Slow`] transport; the session and the poll counter.
fn slow_join(silent: usize, answer: ServerMsg, timeout: Duration) -> (Session, Arc<AtomicUsize>) {
    let polls = Arc::new(AtomicUsize::new(0));
    let transport = Slow {
        polls: polls.clone(),
        silent,
        answer: Some(answer),
        sent: Vec::new(),
    };
    let session = Session::join(Box::new(transport), request(), timeout);
    (session, polls)
}

#[test]
fn joining_never_blocks_the_welcome_comes_as_an_event_after_many_polls() {
    let started = std::time::Instant::now();
    let (mut s, polls) = slow_join(500, welcome(), Duration::from_secs(60));
    assert_eq!(
        polls.load(Ordering::Relaxed),
        0,
        "join returns before reading anything"
    );
    assert_eq!(s.welcome(), None);
    assert_eq!(s.player(), None);
    for i in 1..=500 {
        assert_eq!(s.poll(), [], "poll {i}");
        assert_eq!(
            polls.load(Ordering::Relaxed),
            i,
            "one read per poll while nothing came"
        );
    }
    let events = s.poll();
    assert!(matches!(&events[..], [Event::Welcome(w)] if w.player == PlayerId(2)));
    assert_eq!(s.player(), Some(PlayerId(2)));
    assert_eq!(s.input_delay(Tick(0)), 3);
    assert!(!s.is_closed());
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "nothing waited on a clock"
    );
}

#[test]
fn a_refusal_a_silence_and_a_stray_message_end_the_join_as_events() {
    let (mut s, _) = slow_join(
        3,
        ServerMsg::Closing(CloseReason::BadToken),
        Duration::from_secs(60),
    );
    let events: Vec<Event> = (0..5).flat_map(|_| s.poll()).collect();
    assert_eq!(
        events,
        [Event::Disconnected(Disconnect::Closed(
            CloseReason::BadToken
        ))]
    );
    assert!(s.is_closed() && s.welcome().is_none());

    let (t, _relay) = MemoryTransport::pair();
    let mut s = Session::join(Box::new(t), request(), Duration::from_millis(20));
    assert_eq!(s.poll(), [], "not yet");
    std::thread::sleep(Duration::from_millis(30));
    let timeout = Event::Disconnected(Disconnect::NoWelcome(Duration::from_millis(20)));
    assert_eq!(s.poll(), [timeout]);
    assert!(s.is_closed());

    let (t, _relay) = MemoryTransport::pair();
    let mut s = Session::join(Box::new(t), request(), Duration::MAX);
    std::thread::sleep(Duration::from_millis(30));
    assert_eq!(
        s.poll(),
        [],
        "a timeout past the clock's reach waits for ever"
    );

    let (t, relay) = MemoryTransport::pair();
    let frame = ServerMsg::Frame {
        tick: Tick(0),
        inputs: vec![],
    };
    relay.to_client.send(frame).unwrap();
    let mut s = Session::join(Box::new(t), request(), Duration::from_secs(1));
    assert_eq!(s.poll(), [Event::Disconnected(Disconnect::Unexpected)]);

    let (t, relay) = MemoryTransport::pair();
    drop(relay);
    let mut s = Session::join(Box::new(t), request(), Duration::from_secs(1));
    assert!(matches!(
        &s.poll()[..],
        [Event::Disconnected(Disconnect::Lost(_))]
    ));
    assert!(s.poll().is_empty(), "reported once");
}

#[test]
fn the_welcome_ends_its_poll_so_the_world_is_built_before_the_first_frame() {
    let (t, relay) = MemoryTransport::pair();
    relay.to_client.send(welcome()).unwrap();
    relay
        .to_client
        .send(ServerMsg::Frame {
            tick: Tick(0),
            inputs: vec![],
        })
        .unwrap();
    let mut s = Session::join(Box::new(t), request(), Duration::from_secs(1));
    assert!(matches!(&s.poll()[..], [Event::Welcome(_)]));
    assert_eq!(s.poll(), [Event::Frame(Tick(0), vec![])]);
}

#[test]
fn pings_are_answered_at_once_and_delay_changes_apply_from_their_tick() {
    let (mut s, relay) = joined();
    assert_eq!(s.rtt(), None);
    relay
        .to_client
        .send(ServerMsg::Ping {
            nonce: 5,
            rtt_us: Some(42_000),
        })
        .unwrap();
    let change = ServerMsg::InputDelay {
        from: Tick(10),
        delay: 7,
    };
    relay.to_client.send(change).unwrap();
    assert_eq!(
        s.poll(),
        [Event::InputDelay {
            from: Tick(10),
            delay: 7
        }]
    );
    assert_eq!(relay.drain(), [ClientMsg::Pong { nonce: 5 }]);
    assert_eq!(s.rtt(), Some(Duration::from_millis(42)));
    assert_eq!(s.input_delay(Tick(9)), 3);
    assert_eq!(s.input_delay(Tick(10)), 7);
    assert_eq!(s.input_delay(Tick(1000)), 7);
    // A later announcement for an earlier tick replaces the ones after it.
    let change = ServerMsg::InputDelay {
        from: Tick(8),
        delay: 2,
    };
    relay.to_client.send(change).unwrap();
    s.poll();
    assert_eq!(s.input_delay(Tick(7)), 3);
    assert_eq!(s.input_delay(Tick(10)), 2);
}

#[test]
fn relay_messages_become_events_and_the_end_closes_the_session() {
    let (mut s, relay) = joined();
    assert_eq!(s.player(), Some(PlayerId(2)));
    for m in [
        ServerMsg::Frame {
            tick: Tick(0),
            inputs: vec![],
        },
        ServerMsg::PlayerJoined(PlayerId(3), "x".into()),
        ServerMsg::Desync(desync()),
        ServerMsg::DumpRequest { tick: Tick(7) },
        ServerMsg::Ping {
            nonce: 1,
            rtt_us: None,
        },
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
            Event::Transfer(Transfer::DumpRequested(Tick(7))),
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
            command: Vec::new(),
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
    for t in 0..1200u64 {
        s.report_hash(Tick(t), t * 3);
    }
    s.poll();
    let sent = relay.drain();
    assert_eq!(sent.len(), 3, "512 + 512 + 176");
    let mut next = 0u64;
    for msg in sent {
        let ClientMsg::Hashes { first, hashes } = msg else {
            panic!("{msg:?}");
        };
        assert_eq!(first, Tick(next));
        for (i, h) in hashes.iter().enumerate() {
            assert_eq!(*h, (next + i as u64) * 3);
        }
        next += hashes.len() as u64;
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
        command: Vec::new(),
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

#[test]
fn a_failed_send_is_reported_after_what_had_already_arrived() {
    let (mut s, relay) = joined();
    let springlock_net::MemoryRelay {
        from_client,
        to_client,
    } = relay;
    let frame = ServerMsg::Frame {
        tick: Tick(0),
        inputs: vec![],
    };
    to_client.send(frame).unwrap();
    drop(from_client);
    s.send_input(Tick(3), vec![]);
    s.send_input(Tick(4), vec![]);
    assert!(!s.is_closed(), "closed at the next poll");
    let events = s.poll();
    assert_eq!(events.len(), 2, "{events:?}");
    assert_eq!(events[0], Event::Frame(Tick(0), vec![]));
    assert!(
        matches!(&events[1], Event::Disconnected(Disconnect::Lost(why)) if why.contains("pipe")),
        "{events:?}"
    );
    assert!(s.is_closed());
    assert!(s.poll().is_empty());
}

/// After the welcome, a relay silent for the silence timeout (it pings twice a second) means
/// a dead link: the session says so once and closes; anything heard restarts the count, and
/// a session without the timer waits for ever.
#[test]
fn a_silent_relay_after_the_welcome_is_a_dead_link() {
    let timeout = Duration::from_millis(500);
    let (t, relay) = MemoryTransport::pair();
    relay.to_client.send(welcome()).unwrap();
    let mut s = Session::join(Box::new(t), request(), Duration::from_secs(1))
        .with_silence_timeout(Some(timeout));
    assert!(matches!(&s.poll()[..], [Event::Welcome(_)]));
    for nonce in 0..4 {
        std::thread::sleep(timeout / 5);
        relay
            .to_client
            .send(ServerMsg::Ping {
                nonce,
                rtt_us: None,
            })
            .unwrap();
        assert!(s.poll().is_empty(), "heard from in time");
    }
    std::thread::sleep(timeout + Duration::from_millis(50));
    assert_eq!(s.poll(), [Event::Disconnected(Disconnect::Silent(timeout))]);
    assert!(s.is_closed());
    assert!(s.poll().is_empty(), "said once");

    let (t, relay) = MemoryTransport::pair();
    relay.to_client.send(welcome()).unwrap();
    let mut patient =
        Session::join(Box::new(t), request(), Duration::from_secs(1)).with_silence_timeout(None);
    assert!(matches!(&patient.poll()[..], [Event::Welcome(_)]));
    std::thread::sleep(timeout + Duration::from_millis(50));
    assert!(patient.poll().is_empty());
    assert!(!patient.is_closed());
}

/// Unfinished payloads do not pile up: a checkpoint that starts drops the one still
/// arriving (the relay sends one at a time), so the rest of that one completes nothing.
#[test]
fn a_new_checkpoint_drops_the_unfinished_one() {
    let (mut s, relay) = joined();
    let old = springlock_net::split(vec![1u8; 300_000].into());
    assert_eq!(old.len(), 2);
    let new = springlock_net::split(vec![2u8; 10].into());
    let part = |tick, hash, part| ServerMsg::Checkpoint {
        tick: Tick(tick),
        hash,
        part,
    };
    relay.to_client.send(part(10, 1, old[0].clone())).unwrap();
    relay.to_client.send(part(20, 2, new[0].clone())).unwrap();
    relay.to_client.send(part(10, 1, old[1].clone())).unwrap();
    let checkpoints: Vec<Tick> = s
        .poll()
        .into_iter()
        .filter_map(|e| match e {
            Event::Transfer(Transfer::Checkpoint { tick, .. }) => Some(tick),
            _ => None,
        })
        .collect();
    assert_eq!(checkpoints, [Tick(20)]);
}

/// The delay changes no tick ahead needs are forgotten; the rest still answer.
#[test]
fn delay_changes_behind_the_present_are_forgotten() {
    let (mut s, relay) = joined();
    for (from, delay) in [(10, 4), (20, 5), (30, 6)] {
        let change = ServerMsg::InputDelay {
            from: Tick(from),
            delay,
        };
        relay.to_client.send(change).unwrap();
    }
    s.poll();
    s.forget_delays_before(Tick(25));
    assert_eq!(s.input_delay(Tick(25)), 5);
    assert_eq!(s.input_delay(Tick(29)), 5);
    assert_eq!(s.input_delay(Tick(30)), 6);
    s.forget_delays_before(Tick(1000));
    assert_eq!(s.input_delay(Tick(1000)), 6);
}

#[test]
fn a_rejoin_is_worth_trying_unless_the_relay_said_it_cannot_help() {
    let closed = |why| Disconnect::Closed(why);
    for hopeless in [
        closed(CloseReason::MatchOver),
        closed(CloseReason::Version {
            client: 1,
            server: 2,
        }),
        closed(CloseReason::SettingsMismatch),
        closed(CloseReason::MatchFull),
    ] {
        assert!(!hopeless.may_rejoin(), "{hopeless}");
    }
    for worth_it in [
        Disconnect::Lost("reset".into()),
        Disconnect::Silent(Duration::from_secs(5)),
        Disconnect::NoWelcome(Duration::from_secs(5)),
        closed(CloseReason::Idle { seconds: 10 }),
        closed(CloseReason::Unavailable),
        closed(CloseReason::TokenExpired),
    ] {
        assert!(worth_it.may_rejoin(), "{worth_it}");
    }
}
