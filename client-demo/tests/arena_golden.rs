//! A long run of the demo arena, offline, with a scripted input schedule: its hash is pinned,
//! and CI checks it on every platform it runs the cross-target tests on. The frames go
//! through the ownership rule, each player also pushing the next player's ship (dropped), and
//! every player braces now and then.

use client_demo::arena::{self, Settings, Ship, draw};
use client_demo::brace::{self, BRACE};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::SeedableRng;
use springlock_net::{Force, Input, InputStats, PlayerId, apply_frame};
use springlock_sim::{DEFAULT_SYNC_TEST_DEPTH, Fixed, Scalar, Tick, Vec3, World, sync_test};

/// The frames of `ticks` ticks: every ship flies at the centre (they start on a ring at x or
/// z = ±12), jittered by a seeded schedule, each player also pushing the next player's ship
/// and bracing now and then.
fn schedule(ships: &[Ship], ticks: u64) -> Vec<Vec<(PlayerId, Input)>> {
    let mut rng = SplitMix64::seed_from_u64(99);
    (0..ticks)
        .map(|tick| {
            let mut frame = Vec::new();
            for (i, (cx, cz)) in [(-12, 0), (12, 0), (0, -12), (0, 12)]
                .into_iter()
                .enumerate()
            {
                let (x, z) = (
                    -cx / 2 + draw(&mut rng, -4, 5),
                    -cz / 2 + draw(&mut rng, -4, 5),
                );
                let push = Vec3::new(Fixed::from_int(x), Fixed::ZERO, Fixed::from_int(z));
                let own = ships[i].thrusters.iter().map(|&n| Force::new(n, push));
                let next = ships[(i + 1) % 4].thrusters[0];
                let forces = own.chain([Force::new(next, push)]).collect();
                let braces = (tick + 50 * i as u64).is_multiple_of(200);
                let command = if braces { BRACE.to_vec() } else { Vec::new() };
                frame.push((PlayerId(i as u8), Input { forces, command }));
            }
            frame
        })
        .collect()
}

const SETTINGS: Settings = Settings { seed: 7, ships: 4 };

/// Steps the arena `ticks` times through the schedule's frames.
fn run(ticks: u64) -> (u64, usize, InputStats) {
    let mut a = arena::build(&SETTINGS, 60).unwrap();
    let mut stats = InputStats::default();
    for frame in schedule(&a.ships, ticks) {
        let s = apply_frame(a.sim.world_mut(), &frame, brace::command);
        stats.commands += s.commands;
        stats.forces_applied += s.forces_applied;
        stats.foreign_forces_dropped += s.foreign_forces_dropped;
        a.sim.step();
    }
    (a.sim.state_hash(), a.sim.world().structures().len(), stats)
}

#[test]
fn the_demo_arena_hashes_alike_everywhere_after_3000_ticks() {
    let (hash, structures, stats) = run(3000);
    assert_eq!(
        (hash, structures),
        (9_152_893_695_661_418_123, 9),
        "hash and number of structures"
    );
    assert_eq!(stats.foreign_forces_dropped, 4 * 3000, "every foreign push");
    assert_eq!(stats.forces_applied, 4 * 4 * 3000, "every own push");
    assert_eq!(stats.commands, 4 * 3000 / 200, "every brace");
}

#[test]
fn the_demo_arena_steps_alike_after_rolling_back_eight_ticks_every_tick() {
    let mut a = arena::build(&SETTINGS, 60).unwrap();
    let frames = schedule(&a.ships, 400);
    let inputs = |world: &mut World<Fixed>, tick: Tick| {
        apply_frame(world, &frames[tick.0 as usize], brace::command);
    };
    sync_test(&mut a.sim, 400, DEFAULT_SYNC_TEST_DEPTH, inputs).unwrap();
    // Braces and the ownership rule included: the same world as plain stepping.
    let (hash, ..) = run(400);
    assert_eq!(a.sim.state_hash(), hash);
}
