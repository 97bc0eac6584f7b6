//! A long match does not grow the clients: over two hours of virtual time, with input-delay
//! changes, checkpoints and a desync whose dumps are fetched and reported, the live heap of
//! the process (three peers and the relay's match, the harness keeping no log) is no higher
//! in the second hour than in the first. Counted by a global allocator, not estimated.

mod common;

use springlock::harness::{Harness, InputFn, Link, Options};
use springlock::net::{Event, Force, Tick};
use springlock::sim::{NodeId, Vec3};
use stats_alloc::{INSTRUMENTED_SYSTEM, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Bytes and allocations live on the heap now (a reallocation counts its difference in
/// one of the two byte counts).
fn live() -> (isize, isize) {
    let s = GLOBAL.stats();
    let bytes = s.bytes_allocated as isize - s.bytes_deallocated as isize;
    (bytes, s.allocations as isize - s.deallocations as isize)
}

/// A push on every tick, so that every frame carries inputs.
fn pusher() -> InputFn {
    Box::new(|_, player, tick| {
        let sign = if tick % 2 == 0 { 1 } else { -1 };
        let node = NodeId(u32::from(player.0));
        vec![Force::new(node, Vec3::from_int(sign, 0, 0))]
    })
}

#[test]
fn a_two_hour_match_leaves_the_clients_heap_flat() {
    const RATE: u64 = 30;
    const MINUTE: u64 = 60 * RATE;
    let options = Options {
        seed: 3,
        tick_rate: RATE as u16,
        players: 3,
        checkpoint_every: 300,
        keep_log: false,
        ..Options::default()
    };
    let mut h = Harness::new(options, vec![], common::small_body);
    for _ in 0..3 {
        h.add_peer(pusher());
    }
    // A desync early on: its dumps are fetched, reported, and must not stay.
    h.perturb(2, 1000, NodeId(5));
    let mut samples = Vec::new();
    let minutes = 120;
    for minute in 1..=minutes {
        // The round trips change every five minutes, and with them the input delay.
        if minute % 5 == 0 {
            let latency_ms = if minute % 10 == 0 { 15 } else { 60 };
            for peer in 0..3 {
                let link = Link {
                    latency_ms,
                    jitter_ms: 5,
                    bytes_per_ms: None,
                    loss_percent: 0,
                };
                h.set_link(peer, link);
            }
        }
        h.run_until_tick(minute * MINUTE);
        if minute % 10 == 0 {
            samples.push(live());
        }
    }
    assert!(h.tick_of(0) >= minutes * MINUTE - RATE, "{}", h.tick_of(0));
    let delays = h.input_delay(0, Tick(h.tick_of(0)));
    assert!(delays > 0, "the auto delay is in play");
    let reported = h
        .events(0)
        .iter()
        .any(|e| matches!(e, Event::DesyncReport(_)));
    assert!(reported, "the desync was reported");
    let frames = h.events(0).iter().filter(|e| matches!(e, Event::Frame(..)));
    assert_eq!(frames.count(), 0, "the harness kept no frames");
    println!("live heap and allocations every ten minutes: {samples:?}");
    // The samples alternate with the phase of the checkpoint cycle, so each hour's highest
    // is compared: a byte a second would be 3.6 KiB, a byte a tick 105 KiB.
    let highest = |hour: &[(isize, isize)]| hour.iter().map(|s| s.0).max().unwrap();
    let (first, second) = samples.split_at(samples.len() / 2);
    let grew = highest(second) - highest(first);
    assert!(
        grew < 2 << 10,
        "the heap grew {grew} bytes from the first hour to the second: {samples:?}"
    );
    let held = |hour: &[(isize, isize)]| hour.iter().map(|s| s.1).max().unwrap();
    assert!(
        held(second) - held(first) < 16,
        "allocations live: {samples:?}"
    );
}
