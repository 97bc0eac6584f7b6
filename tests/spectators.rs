//! Spectators: they join a running match at any time from its newest checkpoint, agree with
//! the players, are never counted, and one that desyncs is told alone.

use springlock::harness::{BuildFn, Harness, InputFn, Link, Options};
use springlock::net::{Event, Force, Tick};
use springlock::sim::{Fixed, NodeId, Simulation, Vec3};

mod common;

fn build(_: &[u8]) -> Simulation<Fixed> {
    common::cube(50)
}

fn pusher() -> InputFn {
    Box::new(|_world, player, tick| {
        if (tick + u64::from(player.0)) % 4 != 0 {
            return Vec::new();
        }
        let node = NodeId(u32::from(player.0) % 27);
        vec![Force::new(
            node,
            Vec3::from_int(1, (tick % 3) as i32 - 1, 0),
        )]
    })
}

fn players(n: u8) -> Harness {
    let options = Options {
        seed: 4,
        players: n,
        checkpoint_every: 100,
        ..Options::default()
    };
    let mut h = Harness::new(options, vec![], build as BuildFn);
    for i in 0..usize::from(n) {
        h.add_peer(pusher());
        let link = Link {
            latency_ms: 10 + 5 * i as u32,
            jitter_ms: 10,
            bytes_per_ms: None,
            loss_percent: 0,
        };
        h.set_link(i, link);
    }
    h
}

/// The desyncs a peer was told of: their ticks.
fn told(h: &Harness, peer: usize) -> Vec<Tick> {
    let events = h.events(peer).iter();
    let desyncs = events.filter_map(|e| match e {
        Event::Desync(d) => Some(d.tick),
        _ => None,
    });
    desyncs.collect()
}

#[test]
fn eight_spectators_join_at_different_times_agree_and_are_never_counted() {
    let mut h = players(3);
    let mut spectators = Vec::new();
    for at in [1, 60, 130, 210, 290, 370, 450, 530] {
        while h.tick_of(0) < at {
            h.run_ms(20);
        }
        spectators.push(h.add_spectator());
    }
    // A spectator that falls silent for good holds nothing up: no verdict waits for it.
    let silent = spectators.remove(1);
    h.partition(silent, 1_000_000);
    while h.tick_of(0) < 800 {
        h.run_ms(100);
    }
    assert!(
        h.all_agree(),
        "spectators and players agree on every tick both computed"
    );
    assert!(h.desyncs().is_empty());
    for &s in &spectators {
        assert!(!h.catching_up(s), "spectator {s} caught up");
        assert!(h.tick_of(s) >= 700, "spectator {s} at {}", h.tick_of(s));
        assert!(
            h.player(s).0 >= 8,
            "spectators' ids follow the player slots"
        );
        assert!(told(&h, s).is_empty());
    }
    let late = spectators[6];
    assert!(h.checkpoint().is_some());
    let sent_inputs = h
        .events(late)
        .iter()
        .any(|e| matches!(e, Event::InputMoved { .. }));
    assert!(!sent_inputs, "spectators send no inputs");
    // Checkpoints kept coming while a spectator was silent: it is not asked to confirm them.
    assert!(h.checkpoint() >= Some(Tick(699)), "{:?}", h.checkpoint());
    assert!(h.tick_of(silent) < 600, "the silent one is far behind");
}

#[test]
fn a_tampered_spectator_is_told_alone_and_the_players_play_on() {
    let mut h = players(3);
    h.run_until_tick(120);
    let honest = h.add_spectator();
    let tampered = h.add_spectator();
    h.run_until_tick(200);
    h.perturb(tampered, 250, NodeId(5));
    h.run_until_tick(400);
    assert_eq!(
        told(&h, tampered),
        vec![Tick(250)],
        "told at the tick it went wrong"
    );
    for peer in [0, 1, 2, honest] {
        assert!(told(&h, peer).is_empty(), "peer {peer} was not told");
    }
    assert!(h.desyncs().is_empty(), "the relay saw no players' desync");
    assert!(h.tick_of(0) >= 400);
}

#[test]
fn spectators_alone_neither_start_a_match_nor_keep_one_going() {
    let options = Options {
        seed: 1,
        players: 2,
        ..Options::default()
    };
    let mut h = Harness::new(options, vec![], build as BuildFn);
    h.add_peer(pusher());
    let s = h.add_spectator();
    h.run_ms(2000);
    assert_eq!(
        h.tick_of(0),
        0,
        "one player and a spectator do not start a 2-player match"
    );
    h.add_peer(pusher());
    h.run_until_tick(100);
    assert!(h.tick_of(s) >= 90);
    h.crash(0);
    h.crash(2);
    h.run_ms(1000);
    let ended = h.events(s).iter().any(|e| matches!(e, Event::Ended(_)));
    assert!(
        ended,
        "with no player connected the match ends, watched or not"
    );
}
