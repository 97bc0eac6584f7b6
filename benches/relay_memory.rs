//! What the relay holds per match, and how long a late joiner takes to be playing, after
//! 10 minutes and after an hour of demo-like play (8 players, each pushing its ship's four
//! thrusters every tick, 30 Hz), with checkpoints every 300 ticks and without. Virtual time:
//! the simulated-peer harness runs the relay's real match logic and real peers.
//!
//! `cargo bench -p springlock --bench relay_memory`

use client_demo::arena::{self, Settings};
use springlock::harness::{Harness, InputFn, Options};
use springlock::net::Force;
use springlock::sim::{Fixed, Simulation, Vec3};
use std::time::Instant;

const SETTINGS: Settings = Settings { seed: 5, ships: 8 };
const TICK_RATE: u16 = 30;

fn build(settings: &[u8]) -> Simulation<Fixed> {
    let settings = Settings::from_bytes(settings).expect("the bench's settings");
    arena::build(&settings, TICK_RATE)
        .expect("the demo arena")
        .sim
}

/// Every tick, a push on each of this player's ship's thrusters, turning slowly.
fn thrust() -> InputFn {
    let ships = arena::build(&SETTINGS, TICK_RATE)
        .expect("the demo arena")
        .ships;
    Box::new(move |_world, player, tick| {
        let ship = &ships[usize::from(player.0) % ships.len()];
        let phase = (tick / 60 % 4) as i32;
        let push = Vec3::from_int(
            [1, 0, -1, 0][phase as usize],
            0,
            [0, 1, 0, -1][phase as usize],
        );
        ship.thrusters
            .iter()
            .map(|&n| Force::new(n, push))
            .collect()
    })
}

fn run(minutes: u64, checkpoint_every: u64) {
    let options = Options {
        seed: 1,
        tick_rate: TICK_RATE,
        // Seven start the match; the eighth joins late.
        players: SETTINGS.ships - 1,
        checkpoint_every,
        ..Options::default()
    };
    let mut h = Harness::new(options, SETTINGS.to_bytes(), build);
    for _ in 0..SETTINGS.ships - 1 {
        h.add_peer(thrust());
    }
    let ticks = minutes * 60 * u64::from(TICK_RATE);
    let started = Instant::now();
    h.run_until_tick(ticks);
    let held = h.relay_held();
    let played = started.elapsed().as_secs_f64();
    // The eighth player joins now.
    let (wall, virtual_ms) = (Instant::now(), h.now_ms());
    let late = h.add_peer(thrust());
    while h.catching_up(late) {
        h.run_ms(1);
    }
    let cpu = wall.elapsed().as_secs_f64();
    let waited = h.now_ms() - virtual_ms;
    assert!(h.all_agree(), "every peer agrees");
    println!(
        "{minutes:>3} min, checkpoints every {checkpoint_every:>3}: relay holds {:>6} frames, \
         {:>9.3} MB; late joiner playing after {waited:>4} ms of virtual time and {:>7.3} s of \
         work ({played:.0} s to simulate the match)",
        held.frames,
        held.bytes as f64 / 1e6,
        cpu,
    );
}

fn main() {
    for minutes in [10, 60] {
        for every in [300, 0] {
            run(minutes, every);
        }
    }
}
