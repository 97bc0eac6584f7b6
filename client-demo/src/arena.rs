//! The arena: lattice ships in zero gravity among heavy rocks, built from the match settings.
//!
//! Every peer builds the same world from the same settings blob (the seed and the number of
//! ships), so the settings are all the server has to carry.

use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};
use springlock_net::{Owners, PlayerId};
use springlock_sim::{
    Bracing, Collisions, Destruction, Fixed, Lattice, NodeId, Pipeline, Scalar, Simulation,
    SpringParams, StructureId, Vec3, World,
};

/// What a match is played on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Settings {
    /// Places the rocks.
    pub seed: u64,
    /// Ships, one per player slot.
    pub ships: u8,
}

impl Settings {
    /// The default demo's arena: four ships, the rocks of seed 7.
    pub const DEMO: Self = Self { seed: 7, ships: 4 };

    /// The settings blob that crosses the wire.
    pub fn to_bytes(&self) -> Vec<u8> {
        bincode::serde::encode_to_vec(self, bincode::config::standard()).unwrap_or_default()
    }
    /// Reads a settings blob.
    pub fn from_bytes(bytes: &[u8]) -> anyhow::Result<Self> {
        let (s, _): (Self, usize) =
            bincode::serde::decode_from_slice(bytes, bincode::config::standard())?;
        anyhow::ensure!(s.ships > 0 && s.ships <= 16, "settings out of range: {s:?}");
        Ok(s)
    }
}

/// One player's ship.
#[derive(Clone, Debug)]
pub struct Ship {
    /// The hull's structure id (the part that keeps it, should the ship break); its player
    /// owns it, and every piece it breaks into.
    pub structure: StructureId,
    /// Every node it was built with.
    pub nodes: Vec<NodeId>,
    /// The nodes its thrusters push on: the hull's rear face.
    pub thrusters: Vec<NodeId>,
}

/// The built arena.
pub struct Arena {
    /// The simulation, at tick 0.
    pub sim: Simulation<Fixed>,
    /// The ships, by player slot.
    pub ships: Vec<Ship>,
}

/// A number in `lo..hi` from a specified generator (SplitMix64) and a specified reduction,
/// so that every peer, on every platform, draws the same arena.
pub fn draw(rng: &mut SplitMix64, lo: i32, hi: i32) -> i32 {
    lo + (rng.next_u64() % (hi - lo) as u64) as i32
}

fn fx(n: i32) -> Fixed {
    Fixed::from_int(n)
}

/// Builds the arena of `settings` (whose commands [`crate::brace::command`] carries out), stepping `1 / tick_rate` seconds per tick: the relay's
/// tick rate, so that the world keeps time with the clock.
pub fn build(settings: &Settings, tick_rate: u16) -> anyhow::Result<Arena> {
    anyhow::ensure!(tick_rate > 0, "a tick rate of 0");
    let mut world = World::new(Fixed::from_ratio(1, i64::from(tick_rate)))?;
    let half = Fixed::from_ratio(1, 2);
    let quarter = Fixed::from_ratio(1, 4);
    let hull_springs = SpringParams::new(fx(60), fx(1)).breaking_at(Fixed::from_ratio(7, 5));
    // Ship i is player i's: the only structure that player's forces may move.
    let owners = Owners::attach(&mut world)?;
    crate::brace::attach(&mut world)?;
    let mut ships = Vec::new();
    for i in 0..i32::from(settings.ships) {
        // Ships start on a ring of places around the centre, noses inward.
        let (x, z) = [
            (-12, 0),
            (12, 0),
            (0, -12),
            (0, 12),
            (-9, -9),
            (9, 9),
            (-9, 9),
            (9, -9),
        ][(i % 8) as usize];
        let lift = fx(3 * (i / 8));
        let at = Vec3::new(fx(x), lift, fx(z));
        let hull = world.add_lattice(
            &Lattice::new([4, 2, 2], half, Fixed::ONE, hull_springs)
                .at(at)
                .radius(quarter)
                .braced(Bracing::FaceDiagonals),
        )?;
        let wing_at = at + Vec3::new(half, Fixed::ONE, Fixed::ZERO - Fixed::ONE);
        let wing = world.add_lattice(
            &Lattice::new([2, 1, 5], half, Fixed::ONE, hull_springs)
                .at(wing_at)
                .radius(quarter),
        )?;
        world.join(
            hull.structure,
            wing.structure,
            Fixed::from_ratio(3, 4),
            hull_springs,
        )?;
        let thrusters: Vec<NodeId> = (0..2)
            .flat_map(|y| (0..2).map(move |z| (y, z)))
            .filter_map(|(y, z)| hull.at(0, y, z))
            .collect();
        owners.set(&mut world, hull.structure, Some(PlayerId(i as u8)))?;
        let nodes = world.nodes_of(hull.structure)?;
        ships.push(Ship {
            structure: hull.structure,
            nodes,
            thrusters,
        });
    }
    let mut rng = SplitMix64::seed_from_u64(settings.seed);
    let rock_springs = SpringParams::new(fx(400), fx(4));
    for _ in 0..5 {
        let at = Vec3::new(
            fx(draw(&mut rng, -5, 5)),
            fx(draw(&mut rng, -2, 2)),
            fx(draw(&mut rng, -5, 5)),
        );
        world.add_lattice(
            &Lattice::new([2, 2, 2], Fixed::ONE, fx(20), rock_springs)
                .at(at)
                .radius(half),
        )?;
    }
    let mut pipeline = Pipeline::standard(Vec3::ZERO);
    pipeline.insert_before(
        "external-forces",
        Box::new(Collisions::stiffer_than(hull_springs)),
    )?;
    pipeline.insert_before("external-forces", Box::new(crate::brace::Bracing))?;
    pipeline.push(Box::new(Destruction))?;
    Ok(Arena {
        sim: Simulation::new(world, pipeline)?,
        ships,
    })
}

/// What is left of each ship: the sizes of the pieces its surviving nodes are in, largest
/// first (`[26]` for a whole ship, `[20, 4, 2]` for one that lost two parts).
pub fn pieces(world: &World<Fixed>, ships: &[Ship]) -> Vec<Vec<usize>> {
    ships
        .iter()
        .map(|s| {
            let mut sizes = std::collections::BTreeMap::<StructureId, usize>::new();
            for &n in &s.nodes {
                if let Ok(structure) = world.structure_of(n) {
                    *sizes.entry(structure).or_default() += 1;
                }
            }
            let mut sizes: Vec<usize> = sizes.into_values().collect();
            sizes.sort_unstable_by(|a, b| b.cmp(a));
            sizes
        })
        .collect()
}
