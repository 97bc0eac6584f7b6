//! What a player feels: milliseconds (and ticks) from pushing an input to applying the frame
//! that carries it, with the relay's automatic input delay, over links of a 50 ms round trip
//! (25 ms each way, up to 5 ms of jitter) and of 20 ms, at 30 and 60 Hz. Virtual time: the
//! simulated-peer harness runs the relay's real match logic and four real peers.
//!
//! `cargo bench -p springlock --bench input_latency`

use springlock::harness::{Harness, Link, Options};
use springlock::net::{Event, Force, Tick};
use springlock::sim::{Fixed, NodeId, Simulation, Vec3};

#[path = "../tests/common/mod.rs"]
mod common;

fn run(tick_rate: u16, one_way_ms: u32, jitter_ms: u32) {
    let options = Options {
        seed: 1,
        tick_rate,
        players: 4,
        ..Options::default()
    };
    let build = match tick_rate {
        30 => (|_: &[u8]| common::cube(30)) as fn(&[u8]) -> Simulation<Fixed>,
        _ => |_: &[u8]| common::cube(60),
    };
    let mut h = Harness::new(options, vec![], build);
    for i in 0..4 {
        h.add_peer(Box::new(|_, player, tick| {
            let node = NodeId(u32::from(player.0));
            vec![Force::new(
                node,
                Vec3::from_int((tick % 3) as i32 - 1, 0, 0),
            )]
        }));
        let link = Link {
            latency_ms: one_way_ms,
            jitter_ms,
            bytes_per_ms: None,
        };
        h.set_link(i, link);
    }
    // Ten seconds for the delay to settle, then a minute measured.
    h.run_ms(10_000);
    let skip: Vec<usize> = (0..4).map(|p| h.input_latencies_ms(p).len()).collect();
    let late_before: usize = (0..4).map(|p| late(&h, p)).sum();
    h.run_ms(60_000);
    let mut ms: Vec<u64> = (0..4)
        .flat_map(|p| h.input_latencies_ms(p)[skip[p]..].to_vec())
        .collect();
    ms.sort_unstable();
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q) as usize];
    let tick_ms = 1000.0 / f64::from(tick_rate);
    let late = (0..4).map(|p| late(&h, p)).sum::<usize>() - late_before;
    println!(
        "{tick_rate} Hz, round trip {} ms (+ up to {} ms jitter each way): delay {} ticks; input to frame p50 {} ms ({:.1} ticks), p99 {} ms ({:.1} ticks); {} inputs, {late} late; hashes agree: {}",
        2 * one_way_ms,
        jitter_ms,
        h.input_delay(0, Tick(h.tick_of(0))),
        at(0.5),
        at(0.5) as f64 / tick_ms,
        at(0.99),
        at(0.99) as f64 / tick_ms,
        ms.len(),
        h.all_agree() && h.desyncs().is_empty(),
    );
}

/// Inputs of `peer` the relay moved to a later tick.
fn late(h: &Harness, peer: usize) -> usize {
    let events = h.events(peer).iter();
    events
        .filter(|e| matches!(e, Event::InputMoved { .. }))
        .count()
}

fn main() {
    for tick_rate in [30, 60] {
        run(tick_rate, 25, 5);
        run(tick_rate, 10, 0);
    }
}
