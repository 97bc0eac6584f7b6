//! Each player's input delay chosen from its measured round trip: on a steady link no input
//! arrives late, a slow peer holds back no other, a delay raised mid-match keeps every hash
//! equal, and the replay's records replay it.

use springlock::harness::{BuildFn, Harness, InputFn, Link, Options, Record};
use springlock::net::{Event, Force, Tick, apply_frame, ignore_commands};
use springlock::sim::{Fixed, NodeId, Simulation, Vec3};
use std::collections::BTreeMap;

const TICK_RATE: u16 = 50;

mod common;

fn build(_: &[u8]) -> Simulation<Fixed> {
    common::cube(TICK_RATE)
}

/// A push on a node every tick, from each player: every frame carries every input.
fn pusher() -> InputFn {
    Box::new(|_world, player, tick| {
        let node = NodeId(u32::from(player.0) % 27);
        let x = (tick % 5) as i32 - 2;
        vec![Force::new(node, Vec3::from_int(x, 1, 0))]
    })
}

fn steady(one_way_ms: u32) -> Link {
    Link {
        latency_ms: one_way_ms,
        jitter_ms: 0,
        bytes_per_ms: None,
        loss_percent: 0,
    }
}

/// The harness: one peer per one-way latency, on the relay's default (auto) delay.
fn harness(one_way_ms: &[u32]) -> Harness {
    let options = Options {
        seed: 3,
        tick_rate: TICK_RATE,
        players: one_way_ms.len() as u8,
        ..Options::default()
    };
    let mut h = Harness::new(options, vec![], build as BuildFn);
    for (i, &ms) in one_way_ms.iter().enumerate() {
        h.add_peer(pusher());
        h.set_link(i, steady(ms));
    }
    h
}

/// How many of `peer`'s inputs the relay had to move to a later tick, so far.
fn late(h: &Harness, peer: usize) -> usize {
    let events = h.events(peer).iter();
    events
        .filter(|e| matches!(e, Event::InputMoved { .. }))
        .count()
}

/// Re-simulates the relay's records from tick 0 and checks every recorded hash.
fn replay_checks(h: &Harness) -> usize {
    let mut sim = build(&[]);
    let mut hashes: BTreeMap<Tick, Vec<u64>> = BTreeMap::new();
    for r in h.records() {
        if let Record::Hash(tick, _, hash) = r {
            hashes.entry(*tick).or_default().push(*hash);
        }
    }
    let mut checked = 0;
    for r in h.records() {
        let Record::Frame(tick, inputs) = r else {
            continue;
        };
        assert_eq!(sim.world().tick(), *tick, "frames in order, none missing");
        let applied = apply_frame(sim.world_mut(), inputs, ignore_commands);
        assert_eq!(applied.void_forces, 0, "{tick}");
        sim.step();
        for &hash in hashes.get(tick).into_iter().flatten() {
            assert_eq!(hash, sim.state_hash(), "{tick}");
            checked += 1;
        }
    }
    checked
}

#[test]
fn peers_at_20_and_200_ms_get_a_delay_under_which_no_input_is_late() {
    // Round trips of 20 ms and 200 ms: 200 ms is 10 ticks at 50 Hz.
    let mut h = harness(&[10, 100, 10]);
    // The first round trips' deviation is wide (RFC 6298 starts it at half the first sample),
    // so the delay starts high and comes down as the link proves steady.
    h.run_ms(10_000);
    let settled: Vec<usize> = (0..3).map(|p| late(&h, p)).collect();
    let now = Tick(h.tick_of(0));
    let delay = h.input_delay(1, now);
    assert!((10..=12).contains(&delay), "the slow peer's delay {delay}");
    for fast in [0, 2] {
        let own = h.input_delay(fast, now);
        assert!(
            own <= 3,
            "peer {fast} is not held back by the slow one: {own}"
        );
    }
    h.run_ms(20_000);
    for (peer, &before) in settled.iter().enumerate() {
        assert_eq!(late(&h, peer), before, "peer {peer}: an input arrived late");
    }
    let last = h.input_delay(1, Tick(h.tick_of(0)));
    assert!(
        (10..=delay).contains(&last),
        "lowered at most to the need: {last}"
    );
    assert!(h.all_agree() && h.desyncs().is_empty());
}

#[test]
fn a_delay_raised_mid_match_keeps_every_hash_equal_and_the_replay_replays_it() {
    let mut h = harness(&[25, 25, 25]);
    h.run_ms(4000);
    let before = h.input_delay(1, Tick(h.tick_of(0)));
    assert!(
        before <= 4,
        "50 ms round trips need about 3 ticks: {before}"
    );
    // Peer 1's link slows to a 400 ms round trip.
    h.set_link(1, steady(200));
    h.run_ms(6000);
    let now = Tick(h.tick_of(0));
    let after = h.input_delay(1, now);
    assert!(after >= 20, "raised for 400 ms: {after}");
    let others = [0, 2].map(|peer| h.input_delay(peer, now));
    assert!(others.iter().all(|&d| d <= 4), "only peer 1's: {others:?}");
    let settled = late(&h, 1);
    h.run_ms(10_000);
    assert_eq!(late(&h, 1), settled, "no input late once raised");
    assert!(h.all_agree() && h.desyncs().is_empty());
    let changes = h
        .records()
        .iter()
        .filter(|r| matches!(r, Record::InputDelay(..)));
    assert!(
        changes.count() >= 2,
        "the start's change and the raise are recorded"
    );
    let checked = replay_checks(&h);
    assert!(checked > 3 * 900, "{checked} recorded hashes re-simulated");
    // Every peer's inputs landed in the frames, one per tick, whatever the delay did.
    let frames = h.records().iter().filter_map(|r| match r {
        Record::Frame(t, inputs) if t.0 > 300 && t.0 < 900 => Some(inputs.len()),
        _ => None,
    });
    assert!(frames.clone().count() > 500);
    assert!(frames.clone().all(|n| n <= 3));
}

#[test]
fn input_latency_follows_the_round_trip() {
    let mut h = harness(&[25, 25]);
    h.run_ms(10_000);
    let mut ms = h.input_latencies_ms(0).to_vec();
    ms.sort_unstable();
    let p50 = ms[ms.len() / 2];
    // A 50 ms round trip at 20 ms a tick: 3 ticks of delay, then the frame's trip back.
    assert!((40..=120).contains(&p50), "p50 {p50} ms");
}
