//! A long run of the demo arena, offline, with a scripted input schedule: its hash is pinned,
//! and CI checks it on every platform it runs the cross-target tests on. The frames go
//! through the ownership rule, each player also pushing the next player's ship (dropped), and
//! every player braces now and then.

use client_demo::arena::{self, Settings, draw};
use client_demo::brace::{self, BRACE};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::SeedableRng;
use springlock_net::{Force, Input, InputStats, PlayerId, apply_frame};
use springlock_sim::{Fixed, Scalar, Vec3};

/// Steps the arena `ticks` times, pushing thruster nodes as a seeded schedule says.
fn run(ticks: u64) -> (u64, usize, InputStats) {
    let settings = Settings { seed: 7, ships: 4 };
    let mut a = arena::build(&settings, 60).unwrap();
    let mut rng = SplitMix64::seed_from_u64(99);
    let mut stats = InputStats::default();
    for tick in 0..ticks {
        // Every ship flies at the centre (they start on a ring at x or z = ±12), jittered.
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
            let own = a.ships[i].thrusters.iter().map(|&n| Force::new(n, push));
            let next = a.ships[(i + 1) % 4].thrusters[0];
            let forces = own.chain([Force::new(next, push)]).collect();
            let braces = (tick + 50 * i as u64).is_multiple_of(200);
            let command = if braces { BRACE.to_vec() } else { Vec::new() };
            frame.push((PlayerId(i as u8), Input { forces, command }));
        }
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
