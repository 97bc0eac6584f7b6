//! What a player feels: milliseconds (and ticks) from pushing an input to the world it draws
//! having stepped that input's tick, in lockstep (the frame must come back from the relay)
//! and predicting (at once), with the relay's automatic input delay, over links of 20, 50 and
//! 150 ms round trips with up to 20 ms of jitter each way, without loss and with 2 % of
//! messages lost (each resent a retransmission later, holding up those behind it, as TCP
//! does), at 30 and 60 Hz; and, predicting, how deep the rollbacks go, with the delay as the
//! relay sets it and capped below the window. Virtual time: the simulated-peer harness runs the relay's real
//! match logic and four real peers, each holding a push for half a second, then another.
//!
//! `cargo bench -p springlock --bench input_latency`

use springlock::harness::{DelayPolicy, Harness, Link, Options};
use springlock::net::{Event, Force, Prediction, Tick};
use springlock::sim::{Fixed, NodeId, Simulation, Vec3};

#[path = "../tests/common/mod.rs"]
mod common;

/// How the peers play: in lockstep, or predicting, with the relay's automatic delay as it
/// is by default or capped below the prediction window (`--max-input-delay 7`).
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    Lockstep,
    Predicting,
    PredictingCapped,
}

fn run(tick_rate: u16, round_trip_ms: u32, loss_percent: u8, mode: Mode) {
    let input_delay = match mode {
        Mode::PredictingCapped => DelayPolicy::Auto { min: 1, max: 7 },
        _ => DelayPolicy::default(),
    };
    let options = Options {
        seed: 1,
        tick_rate,
        players: 4,
        input_delay,
        ..Options::default()
    };
    let predict = mode != Mode::Lockstep;
    let build = match tick_rate {
        30 => (|_: &[u8]| common::cube(30)) as fn(&[u8]) -> Simulation<Fixed>,
        _ => |_: &[u8]| common::cube(60),
    };
    let mut h = Harness::new(options, vec![], build);
    let hold = u64::from(tick_rate / 2);
    for i in 0..4 {
        let input = Box::new(move |_: &_, player: springlock::net::PlayerId, tick: u64| {
            let node = NodeId(u32::from(player.0));
            let way = ((tick / hold + u64::from(player.0)) % 3) as i32 - 1;
            vec![Force::new(node, Vec3::from_int(way, 0, 0))]
        });
        match predict {
            true => h.add_predicting_peer(input, Prediction::default()),
            false => h.add_peer(input),
        };
        let link = Link {
            latency_ms: round_trip_ms / 2,
            jitter_ms: 20,
            bytes_per_ms: None,
            loss_percent,
        };
        h.set_link(i, link);
    }
    // Ten seconds for the delay to settle, then half a minute measured.
    h.run_ms(10_000);
    let skip: Vec<usize> = (0..4).map(|p| h.input_latencies_ms(p).len()).collect();
    let skip_depths: Vec<usize> = (0..4).map(|p| h.rollback_depths(p).len()).collect();
    let late_before: usize = (0..4).map(|p| late(&h, p)).sum();
    const SECONDS: u64 = 30;
    h.run_ms(SECONDS * 1000);
    let ms = sorted((0..4).flat_map(|p| h.input_latencies_ms(p)[skip[p]..].to_vec()));
    let depths = sorted((0..4).flat_map(|p| h.rollback_depths(p)[skip_depths[p]..].to_vec()));
    let tick_ms = 1000.0 / f64::from(tick_rate);
    let late = (0..4).map(|p| late(&h, p)).sum::<usize>() - late_before;
    let mode = match mode {
        Mode::Lockstep => "lockstep",
        Mode::Predicting => "predicting",
        Mode::PredictingCapped => "predicting, delay <= 7",
    };
    let rollbacks = match predict {
        true => format!(
            "; rollbacks {:.1}/s per peer, depth p50 {} p99 {} max {}",
            depths.len() as f64 / 4.0 / SECONDS as f64,
            at(&depths, 0.5),
            at(&depths, 0.99),
            depths.last().copied().unwrap_or(0),
        ),
        false => String::new(),
    };
    println!(
        "{tick_rate} Hz, round trip {round_trip_ms} ms (+ up to 20 ms jitter each way, {loss_percent} % lost), {mode}: delay {} ticks; input shown p50 {} ms ({:.1} ticks), p99 {} ms ({:.1} ticks){rollbacks}; {} inputs, {late} late; hashes agree: {}",
        h.input_delay(0, Tick(h.tick_of(0))),
        at(&ms, 0.5),
        at(&ms, 0.5) as f64 / tick_ms,
        at(&ms, 0.99),
        at(&ms, 0.99) as f64 / tick_ms,
        ms.len(),
        h.all_agree() && h.desyncs().is_empty(),
    );
}

fn sorted(values: impl Iterator<Item = u64>) -> Vec<u64> {
    let mut v: Vec<u64> = values.collect();
    v.sort_unstable();
    v
}

/// The `q` quantile of sorted `v` (0 if empty).
fn at(v: &[u64], q: f64) -> u64 {
    v.get(((v.len().max(1) - 1) as f64 * q) as usize)
        .copied()
        .unwrap_or(0)
}

/// Inputs of `peer` the relay moved to a later tick.
fn late(h: &Harness, peer: usize) -> usize {
    let events = h.events(peer).iter();
    events
        .filter(|e| matches!(e, Event::InputMoved { .. }))
        .count()
}

fn main() {
    for loss_percent in [0, 2] {
        for tick_rate in [30, 60] {
            for round_trip_ms in [20, 50, 150] {
                for mode in [Mode::Lockstep, Mode::Predicting, Mode::PredictingCapped] {
                    run(tick_rate, round_trip_ms, loss_percent, mode);
                }
            }
        }
    }
}
