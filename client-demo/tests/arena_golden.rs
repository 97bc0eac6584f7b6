//! A long run of the demo arena, offline, with a scripted input schedule: its hash is pinned,
//! and CI checks it on every platform it runs the cross-target tests on.

use client_demo::arena::{self, Settings, draw};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::SeedableRng;
use springlock_sim::{Fixed, Scalar, Vec3};

/// Steps the arena `ticks` times, pushing thruster nodes as a seeded schedule says.
fn run(ticks: u64) -> (u64, usize) {
    let settings = Settings { seed: 7, ships: 4 };
    let mut a = arena::build(&settings, 60).unwrap();
    let mut rng = SplitMix64::seed_from_u64(99);
    for _ in 0..ticks {
        // Every ship flies at the centre (they start on a ring at x or z = ±12), jittered.
        for (ship, (cx, cz)) in a.ships.iter().zip([(-12, 0), (12, 0), (0, -12), (0, 12)]) {
            let (x, z) = (
                -cx / 2 + draw(&mut rng, -4, 5),
                -cz / 2 + draw(&mut rng, -4, 5),
            );
            for &n in &ship.thrusters {
                let _ = a.sim.world_mut().apply_force(
                    n,
                    Vec3::new(Fixed::from_int(x), Fixed::ZERO, Fixed::from_int(z)),
                );
            }
        }
        a.sim.step();
    }
    (a.sim.state_hash(), a.sim.world().structures().len())
}

#[test]
fn the_demo_arena_hashes_alike_everywhere_after_3000_ticks() {
    assert_eq!(
        run(3000),
        (9_410_831_932_415_866_644, 17),
        "hash and number of structures"
    );
}
