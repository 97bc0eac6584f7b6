//! Broad phases at 1k, 10k, 100k and 1M nodes, spread out and clustered: pairs found and time
//! per step for brute force (where bearable), the octree (to 100k), the grid, and a plain
//! reference grid written here (cell keys sorted, neighbours found by binary search), so the
//! grid's figure is a ratio measured in the same run; then full steps of a collision-heavy
//! scene (50 small cubes raining onto a plate).
//!
//! `cargo bench -p springlock-sim --bench broad_phase` (add `-- --quick` for a shorter run).

mod common;

use common::{median, quick};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use springlock_sim::broad_phase::{BroadPhase, BruteForce, Octree, UniformGrid, overlapping_pairs};
use springlock_sim::scenarios::cube_rain;
use springlock_sim::{Fixed, Pipeline, Scalar, Vec3};

/// `n` nodes of radius ¼ at about one per unit volume, or packed into 10 clusters at about
/// eight per unit volume.
fn cloud(n: usize, clustered: bool) -> (Vec<Vec3<Fixed>>, Vec<Fixed>) {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let side = if clustered {
        (n as f64 / 80.0).cbrt()
    } else {
        (n as f64).cbrt()
    };
    let centres: Vec<[f64; 3]> = (0..10)
        .map(|_| [0; 3].map(|_| rng.random_range(0.0..side * 20.0)))
        .collect();
    let pos = (0..n)
        .map(|i| {
            let c = if clustered { centres[i % 10] } else { [0.0; 3] };
            let p = [0; 3].map(|_| rng.random_range(0.0..side));
            Vec3::from_f64(c[0] + p[0], c[1] + p[1], c[2] + p[2])
        })
        .collect();
    (pos, vec![Fixed::from_ratio(1, 4); n])
}

/// The plain reference: each node's cell key (cells twice the largest radius), sorted; each
/// node looks up its 27 neighbouring cells by binary search.
struct PlainGrid;

impl BroadPhase<Fixed> for PlainGrid {
    fn name(&self) -> &str {
        "plain grid"
    }
    fn candidates(&mut self, pos: &[Vec3<Fixed>], radius: &[Fixed], out: &mut Vec<(u32, u32)>) {
        let largest = radius.iter().map(|r| r.to_f64()).fold(0.0, f64::max);
        let cell = (2.0 * largest).max(1e-9);
        let key = |p: &Vec3<Fixed>| p.to_f64().map(|c| (c / cell).floor() as i64);
        let mut keyed: Vec<([i64; 3], u32)> = pos
            .iter()
            .enumerate()
            .map(|(i, p)| (key(p), i as u32))
            .collect();
        keyed.sort_unstable();
        for &(k, i) in &keyed {
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let near = [k[0] + dx, k[1] + dy, k[2] + dz];
                        let start = keyed.partition_point(|(c, _)| *c < near);
                        for &(_, j) in keyed[start..].iter().take_while(|(c, _)| *c == near) {
                            if i < j {
                                out.push((i, j));
                            }
                        }
                    }
                }
            }
        }
    }
}

fn main() {
    let batches = if quick() { 3 } else { 7 };
    println!("nodes    cloud      broad phase   pairs      ms per step");
    for clustered in [false, true] {
        let mut per_step = std::collections::BTreeMap::new();
        for n in [1_000, 10_000, 100_000, 1_000_000] {
            let (pos, radius) = cloud(n, clustered);
            let mut phases: Vec<Box<dyn BroadPhase<Fixed>>> =
                vec![Box::new(UniformGrid::default()), Box::new(PlainGrid)];
            if n <= 100_000 {
                phases.insert(0, Box::new(Octree::default()));
            }
            if n <= 10_000 {
                phases.insert(0, Box::new(BruteForce));
            }
            for bp in &mut phases {
                let mut out = Vec::new();
                let reps = match n {
                    ..=1_000 => 20,
                    1_001..=100_000 => 2,
                    _ => 1,
                };
                let t = median(batches, reps, || {
                    overlapping_pairs(bp.as_mut(), &pos, &radius, &mut out)
                });
                let kind = if clustered { "clustered" } else { "spread" };
                let name = bp.name().to_owned();
                println!(
                    "{n:>7}  {kind:<10} {name:<13} {:>7} {:>14.3}",
                    out.len(),
                    t.as_secs_f64() * 1e3
                );
                per_step.insert((name, n), t.as_secs_f64());
            }
        }
        for name in ["octree", "grid"] {
            let growth =
                per_step[&(name.to_owned(), 100_000)] / per_step[&(name.to_owned(), 10_000)];
            println!("{name}: 10k -> 100k nodes takes {growth:.1}x the time (10x is linear)");
        }
        for n in [100_000, 1_000_000] {
            let ratio = per_step[&("grid".to_owned(), n)] / per_step[&("plain grid".to_owned(), n)];
            println!("grid / plain grid at {n} nodes: {ratio:.2}");
        }
    }

    let mut rain = cube_rain::<Fixed>(Pipeline::standard, 50).unwrap();
    let nodes = rain.sim.world().nodes().len();
    let t = median(batches, 120, || rain.step());
    let contacts = rain.sim.world().events().contacts.len();
    println!(
        "50 cubes raining on a plate ({nodes} nodes), full step with collisions and destruction: \
         {:.3} ms per step over {} ({contacts} contacts at the last)",
        t.as_secs_f64() * 1e3,
        rain.sim.world().tick(),
    );
}
