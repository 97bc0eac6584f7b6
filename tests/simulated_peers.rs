//! Many peers over a simulated network: they agree through jitter, partitions, crashes and
//! late joins, and a perturbed or differently built peer is caught at once. The scenarios of
//! partition, crash and rejoin, late join and perturbed peer run twice: against the match
//! state machine, and through the real server (listener, handshakes, rate limits, outboxes,
//! match tasks) on a paused clock.

mod common;

use common::{build, pipeline, random_input, world};
use springlock::harness::{BuildFn, Harness, Link, Options, Stack};
use springlock::net::{Event, PlayerId, Tick, Transfer};
use springlock::sim::{ExplicitEuler, Fixed, NodeId, Pipeline, Simulation, Vec3};

fn build_explicit_euler(_: &[u8]) -> Simulation<Fixed> {
    let mut p = pipeline(Pipeline::standard(Vec3::ZERO));
    p.replace("symplectic-euler", Box::new(ExplicitEuler))
        .unwrap();
    Simulation::new(world(), p).unwrap()
}

fn harness(peers: usize, seed: u64) -> Harness {
    harness_on(Stack::Match, peers, seed)
}

fn harness_on(stack: Stack, peers: usize, seed: u64) -> Harness {
    let mut h = Harness::new(
        Options {
            seed,
            players: peers as u8,
            stack,
            ..Options::default()
        },
        vec![],
        build as BuildFn,
    );
    for i in 0..peers {
        h.add_peer(random_input(seed * 100 + i as u64));
        h.set_link(
            i,
            Link {
                latency_ms: 10 + 7 * i as u32,
                jitter_ms: 30,
                bytes_per_ms: None,
                loss_percent: 0,
            },
        );
    }
    h
}

#[test]
fn two_four_and_sixteen_peers_agree_for_thousands_of_ticks_on_jittery_links() {
    for (peers, ticks) in [(2, 3000), (4, 2000), (16, 1000)] {
        let mut h = harness(peers, peers as u64);
        h.run_until_tick(ticks);
        assert!(h.desyncs().is_empty(), "{peers} peers: {:?}", h.desyncs());
        assert!(h.all_agree(), "{peers} peers");
        assert!(
            (0..peers).all(|p| h.tick_of(p) >= ticks),
            "{peers} peers all reached {ticks}"
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let run = || {
        let mut h = harness(4, 9);
        h.run_until_tick(300);
        (
            h.now_ms(),
            (0..4).map(|p| h.tick_of(p)).collect::<Vec<_>>(),
            h.events(2).len(),
        )
    };
    assert_eq!(run(), run());
}

const BOTH: [Stack; 2] = [Stack::Match, Stack::Server];

#[test]
fn a_partitioned_peer_catches_up_after_the_heal_and_agrees() {
    for stack in BOTH {
        partitioned(stack);
    }
}

fn partitioned(stack: Stack) {
    let mut h = harness_on(stack, 4, 3);
    h.run_until_tick(200);
    h.partition(2, 4000);
    h.run_ms(2000);
    let behind = h.tick_of(2);
    assert!(
        h.tick_of(0) > behind + 50,
        "cut off: {} vs {behind}",
        h.tick_of(0)
    );
    h.run_ms(3000);
    h.run_until_tick(h.tick_of(0) + 50);
    assert!(h.tick_of(2) + 10 >= h.tick_of(0), "{stack:?}: caught up");
    assert!(h.desyncs().is_empty() && h.all_agree(), "{stack:?}");
}

#[test]
fn a_crashed_peer_rejoins_and_agrees() {
    for stack in BOTH {
        crashed(stack);
    }
}

fn crashed(stack: Stack) {
    let mut h = harness_on(stack, 4, 4);
    h.run_until_tick(300);
    h.crash(1);
    h.run_ms(1500);
    h.rejoin(1);
    h.run_until_tick(h.tick_of(0) + 100);
    assert!(h.tick_of(1) >= 300, "{stack:?}: {}", h.tick_of(1));
    assert!(h.desyncs().is_empty() && h.all_agree(), "{stack:?}");
}

#[test]
fn a_late_joiner_catches_up_and_agrees() {
    for stack in BOTH {
        let mut h = harness_on(stack, 3, 5);
        h.run_until_tick(400);
        let late = h.add_peer(random_input(77));
        h.run_until_tick(h.tick_of(0) + 100);
        assert!(h.tick_of(late) >= 400, "{stack:?}: {}", h.tick_of(late));
        assert!(h.desyncs().is_empty() && h.all_agree(), "{stack:?}");
    }
}

/// What a desync report names: the tick, the minority side, the node, the field, the effect.
type Named = (Tick, Vec<PlayerId>, Option<NodeId>, String, String);

/// A peer's desync reports, as what they name.
fn reports(h: &Harness, peer: usize) -> Vec<Named> {
    let events = h.events(peer).iter();
    let reports = events.filter_map(|e| match e {
        Event::DesyncReport(r) => Some(r),
        _ => None,
    });
    reports
        .map(|r| {
            let c = r.comparison.as_ref().expect("both dumps are readable");
            let state = c.state.as_ref().expect("the states differ");
            let effect = c.effect.as_ref().expect("the steps differ").to_string();
            let side = r.desync.groups[1].clone();
            (
                r.desync.tick,
                side,
                state.node,
                state.field.to_owned(),
                effect,
            )
        })
        .collect()
}

#[test]
fn a_perturbed_peer_is_reported_to_every_peer_with_the_node_the_field_and_the_effect() {
    for stack in BOTH {
        perturbed(stack);
    }
}

fn perturbed(stack: Stack) {
    let mut h = harness_on(stack, 4, 6);
    h.run_until_tick(100);
    let victim = NodeId(13);
    h.perturb(3, 250, victim);
    h.run_until_tick(300);
    let desyncs = h.desyncs();
    assert_eq!(desyncs, vec![(Tick(250), vec![h.player(3)])], "{stack:?}");
    let expected = (
        Tick(250),
        vec![h.player(3)],
        Some(victim),
        "vel.x".to_owned(),
        "effect 6 `perturb` diverged".to_owned(),
    );
    for peer in 0..4 {
        assert_eq!(
            reports(&h, peer),
            vec![expected.clone()],
            "{stack:?}: peer {peer}"
        );
    }
    if stack == Stack::Match {
        let diff = h.dump_diff(Tick(250)).expect("both dumps arrived");
        assert_eq!(diff.state.and_then(|d| d.node), Some(victim));
    }
}

#[test]
fn a_desync_found_200_ticks_late_is_still_reported_from_the_leaders_history() {
    let mut h = harness(4, 12);
    h.run_until_tick(240);
    h.perturb(3, 250, NodeId(7));
    // Peer 2 goes silent for 5 s (250 ticks): tick 250's verdict waits for its hash.
    h.partition(2, 5000);
    h.run_ms(5000);
    let lead = h.tick_of(0);
    assert!(lead >= 450, "the others ran on: {lead}");
    h.run_until_tick(lead + 100);
    assert_eq!(h.desyncs(), vec![(Tick(250), vec![h.player(3)])]);
    for peer in 0..4 {
        let got = reports(&h, peer);
        assert_eq!(got.len(), 1, "peer {peer}: {got:?}");
        assert_eq!(got[0].2, Some(NodeId(7)), "peer {peer}");
    }
}

#[test]
fn a_peer_built_with_explicit_euler_is_caught_at_once() {
    let mut h = Harness::new(
        Options {
            seed: 8,
            players: 3,
            ..Options::default()
        },
        vec![],
        build as BuildFn,
    );
    h.add_peer(random_input(1));
    h.add_peer(random_input(2));
    let odd = h.add_peer_with(random_input(3), Some(build_explicit_euler as BuildFn));
    h.run_until_tick(60);
    let desyncs = h.desyncs();
    assert_eq!(desyncs.len(), 1, "{desyncs:?}");
    assert!(desyncs[0].0 <= Tick(5), "caught at tick {:?}", desyncs[0].0);
    assert_eq!(desyncs[0].1, vec![h.player(odd)]);
}

#[test]
fn a_peer_on_a_narrow_link_lags_but_agrees() {
    let mut h = harness(3, 10);
    // 1 byte per millisecond each way: about 20 bytes a tick at 50 Hz, less than a busy frame.
    h.set_link(
        2,
        Link {
            latency_ms: 20,
            jitter_ms: 10,
            bytes_per_ms: Some(1),
            loss_percent: 0,
        },
    );
    h.run_ms(6000);
    assert!(
        h.tick_of(2) + 5 < h.tick_of(0),
        "the narrow link holds it back: {} vs {}",
        h.tick_of(2),
        h.tick_of(0)
    );
    assert!(h.desyncs().is_empty() && h.all_agree());
}

/// A peer perturbed at tick 250 is told it is in the minority; it resyncs from the
/// majority's newest checkpoint, and from that checkpoint on its every hash is the others',
/// its reports counted again (no second desync). A second resync is refused.
#[test]
fn a_perturbed_peer_resyncs_from_the_majoritys_checkpoint_and_agrees_from_there_on() {
    for stack in [Stack::Match, Stack::Server] {
        let mut h = harness_on(stack, 3, 9);
        h.run_until_tick(100);
        h.perturb(2, 250, NodeId(13));
        h.run_until_tick(700);
        assert_eq!(
            h.desyncs(),
            vec![(Tick(250), vec![h.player(2)])],
            "{stack:?}"
        );
        h.resync(2);
        h.run_until_tick(1500);
        let resyncs: Vec<Tick> = h
            .events(2)
            .iter()
            .filter_map(|e| match e {
                Event::Transfer(Transfer::Resync(tick)) => Some(*tick),
                _ => None,
            })
            .collect();
        let [from] = resyncs[..] else {
            panic!("{stack:?}: resyncs {resyncs:?}");
        };
        assert!(from.0 >= 299, "{stack:?}: from the checkpoint of {from:?}");
        assert_ne!(
            h.hash_of(2, 250),
            h.hash_of(0, 250),
            "{stack:?}: diverged at 250"
        );
        // (The harness records the last hash of each update: of a catch-up, its last.)
        let mut compared = 0;
        for tick in from.0 + 1..1490 {
            if let (Some(mine), Some(theirs)) = (h.hash_of(2, tick), h.hash_of(0, tick)) {
                assert_eq!(mine, theirs, "{stack:?}: tick {tick}");
                compared += 1;
            }
        }
        assert!(compared > 600, "{stack:?}: {compared} ticks compared");
        assert_eq!(
            h.desyncs().len(),
            1,
            "{stack:?}: counted again, and agreeing"
        );
        h.resync(2);
        h.run_until_tick(1600);
        let refused = Event::Rejected(springlock::net::Rejection::CannotResync);
        assert!(h.events(2).contains(&refused), "{stack:?}: once per match");
    }
}
