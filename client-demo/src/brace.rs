//! The demo's one command: brace. For a while after its player braces, a ship's nodes are
//! pulled towards the ship's mean velocity, so a ram bends it less and breaks fewer springs.
//!
//! The command crosses the wire as one byte; [`command`] is the match's
//! [`springlock_net::CommandRule`], so every peer (and every replay) braces the same ships on
//! the same tick. When a ship is braced until is a structure column, so it is hashed and
//! saved like the rest of the world, and inherited by the pieces of a broken ship.

use springlock_net::{Owners, PlayerId};
use springlock_sim::{Column, Effect, Error, Fixed, Scalar, Stage, Vec3, World};

/// The brace command's bytes.
pub const BRACE: [u8; 1] = [1];
/// Ticks a brace lasts.
pub const BRACE_TICKS: u64 = 90;
/// The column: the tick each structure is braced until (0: never).
const COLUMN: &str = "demo.braced-until";

/// Attaches the column a world being built needs for braces.
pub fn attach(world: &mut World<Fixed>) -> Result<(), Error> {
    world.attach_structure_column(COLUMN, 0u64).map(|_| ())
}

/// The match's command rule: [`BRACE`] braces every structure `player` owns for
/// [`BRACE_TICKS`]; any other bytes (a modified client's) change nothing.
pub fn command(world: &mut World<Fixed>, player: PlayerId, bytes: &[u8]) {
    let (Some(owners), Some(column)) = (Owners::find(world), column(world)) else {
        return;
    };
    if bytes != BRACE {
        return;
    }
    let until = world.tick().0.saturating_add(BRACE_TICKS);
    let mine: Vec<bool> = world
        .structures()
        .ids()
        .iter()
        .map(|&s| owners.of(world, s) == Some(player))
        .collect();
    if let Ok((values, _, _)) = world.structure_column_mut(column) {
        for (value, _) in values.iter_mut().zip(mine).filter(|(_, m)| *m) {
            *value = until;
        }
    }
}

/// Whether `structure` is braced now.
pub fn braced(world: &World<Fixed>, structure: springlock_sim::StructureId) -> bool {
    column(world)
        .and_then(|c| world.structure_value(c, structure).ok())
        .is_some_and(|&until| until > world.tick().0)
}

fn column(world: &World<Fixed>) -> Option<Column<u64>> {
    world.find_structure_column(COLUMN)
}

/// The effect of a brace: each braced node is pushed by `RATE · m · (v̄ − v)`, `v̄` its
/// structure's mean velocity (a force stage, before the integrator).
pub struct Bracing;

/// How fast a braced ship's nodes come to move as one, per second (`RATE · dt` well below 1).
const RATE: i32 = 8;

impl Effect<Fixed> for Bracing {
    fn name(&self) -> &str {
        "bracing"
    }
    fn stage(&self) -> Stage {
        Stage::Forces
    }
    fn apply(&mut self, world: &mut World<Fixed>) {
        let Some(column) = column(world) else {
            return;
        };
        let tick = world.tick().0;
        let Ok(until) = world.structure_column(column) else {
            return;
        };
        if until.iter().all(|&u| u <= tick) {
            return;
        }
        // Every node's structure row, and each braced structure's velocity sum and count.
        let braced: Vec<bool> = until.iter().map(|&u| u > tick).collect();
        let rows: Vec<Option<usize>> = world
            .nodes()
            .structures()
            .iter()
            .map(|&s| world.structures().row_of(s).filter(|&row| braced[row]))
            .collect();
        let mut sums = vec![(Vec3::<Fixed>::ZERO, 0i32); braced.len()];
        for (row, &v) in rows.iter().zip(world.nodes().velocities()) {
            if let Some(row) = *row {
                sums[row].0 += v;
                sums[row].1 += 1;
            }
        }
        let means: Vec<Vec3<Fixed>> = sums
            .iter()
            .map(|&(sum, n)| sum * Fixed::from_int(n.max(1)).recip())
            .collect();
        let rate = Fixed::from_int(RATE);
        let pulls: Vec<Option<Vec3<Fixed>>> = rows
            .iter()
            .zip(
                world
                    .nodes()
                    .velocities()
                    .iter()
                    .zip(world.nodes().masses()),
            )
            .map(|(row, (&v, &m))| row.map(|s| (means[s] - v) * (rate * m)))
            .collect();
        for (f, pull) in world.nodes_mut().forces_mut().iter_mut().zip(pulls) {
            if let Some(pull) = pull {
                *f += pull;
            }
        }
    }
}
