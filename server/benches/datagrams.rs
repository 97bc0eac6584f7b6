//! What QUIC datagrams' repeats cost and buy: four QUIC peers through the tests' lossy link
//! (40 ± 15 ms each way, 2 % duplicated) at 0, 5 and 20 % loss, 200 ticks a second, with
//! everything on the stream, and with datagrams repeating K = 0, 1, 3 and 5 earlier
//! unacknowledged entries (both ways): UDP payload bytes per player per tick each way (QUIC's
//! headers, encryption and acknowledgements included), and how late frames were applied
//! (against each peer's earliest). Each run also checks that every peer applied every tick
//! with every hash equal.
//!
//! `cargo bench -p springlock-server --bench datagrams [-- TICKS]` (default 3000 ticks).

#[path = "../tests/support/mod.rs"]
mod support;

use springlock_net::QuicOptions;
use support::quic::four_through;

fn main() {
    let ticks = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(3000);
    let ways: [(&str, Option<u8>); 5] = [
        ("stream", None),
        ("K = 0", Some(0)),
        ("K = 1", Some(1)),
        ("K = 3", Some(3)),
        ("K = 5", Some(5)),
    ];
    println!("{ticks} ticks at 200 Hz, 4 peers; bytes per player per tick; lateness in ms");
    println!("| loss | way | up B/tick | down B/tick | p50 | p99 | max | frames resent |");
    println!("|---|---|---|---|---|---|---|---|");
    for (loss, seed) in [(0.0, 0), (0.05, 5), (0.20, 20)] {
        for (way, k) in ways {
            let options = QuicOptions {
                datagrams: k.is_some(),
                redundancy: k.unwrap_or(0),
                route: None,
            };
            let through = four_through(loss, seed, ticks, k, options);
            let ms = |q: f64| through.late_at(q).as_secs_f64() * 1e3;
            println!(
                "| {:.0} % | {way} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {} |",
                loss * 100.0,
                through.up_per_tick,
                through.down_per_tick,
                ms(0.5),
                ms(0.99),
                ms(1.0),
                through.stats.frames_resent.get(),
            );
        }
    }
}
