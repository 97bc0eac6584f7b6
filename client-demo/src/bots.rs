//! Bots: they look at the world as a player would and fire their ship's thrusters.
//!
//! What a bot decides may use floats: decisions are inputs, and inputs cross the wire, so
//! every peer applies the same pushes whatever each bot computed. A bot is seeded, so a run
//! sends the same inputs every time.

use crate::arena::{Ship, draw};
use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::SeedableRng;
use springlock_net::{Force, Input};
use springlock_sim::{Fixed, Vec3, World};

/// Newtons on each live thruster node (a ship has four, and 26 kg): a chaser rams at 3 to 4
/// m/s after a few seconds, hard enough to break hull springs (they break at 40 % stretch).
/// At a third of this, ships only bump.
pub const THRUST: f64 = 6.0;

/// Metres between ship centres at which a chaser braces.
const BRACE_RANGE: f64 = 5.0;

/// How a bot flies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "native", derive(clap::ValueEnum))]
pub enum BotKind {
    /// Rams the nearest other ship, bracing as it closes in.
    Chaser,
    /// Wanders between random points.
    Drifter,
    /// A cheat: drags the nearest other ship towards itself by pushing that ship's thrusters.
    /// The ship is not its player's, so every peer drops those pushes (see `arena`'s owners).
    Pirate,
}

/// One bot flying one ship.
pub struct Bot {
    kind: BotKind,
    rng: SplitMix64,
    goal: [f64; 3],
}

impl Bot {
    /// A bot of `kind` for player slot `player`, seeded by the match seed.
    pub fn new(kind: BotKind, seed: u64, player: u8) -> Self {
        Self {
            kind,
            rng: SplitMix64::seed_from_u64(seed ^ (u64::from(player) << 32) ^ 0x5eed),
            goal: [0.0; 3],
        }
    }

    /// This tick's input for `me`, from the world as it stands.
    pub fn decide(&mut self, world: &World<Fixed>, me: usize, ships: &[Ship]) -> Input {
        let Some(here) = centre(world, &ships[me].nodes) else {
            return Input::default();
        };
        let nearest = ships
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != me)
            .filter_map(|(i, s)| Some((i, centre(world, &s.nodes)?)))
            .min_by(|a, b| dist(a.1, here).total_cmp(&dist(b.1, here)));
        if self.kind == BotKind::Pirate {
            let Some((victim, there)) = nearest else {
                return Input::default();
            };
            let d = [0, 1, 2].map(|k| here[k] - there[k]);
            let len = dist(here, there).max(1e-6);
            return thrust(world, &ships[victim], d.map(|c| THRUST * c / len)).into();
        }
        if world.tick().0.is_multiple_of(30) || self.goal == [0.0; 3] {
            self.goal = match self.kind {
                BotKind::Chaser => nearest.map_or([0.0; 3], |(_, c)| c),
                BotKind::Drifter | BotKind::Pirate => {
                    [0; 3].map(|_| f64::from(draw(&mut self.rng, -10, 10)))
                }
            };
        }
        let d = [
            self.goal[0] - here[0],
            self.goal[1] - here[1],
            self.goal[2] - here[2],
        ];
        let len = dist(self.goal, here).max(1e-6);
        let wobble = f64::from(draw(&mut self.rng, -10, 10)) / 40.0;
        let push = [
            THRUST * d[0] / len + wobble,
            THRUST * d[1] / len,
            THRUST * d[2] / len - wobble,
        ];
        let forces = thrust(world, &ships[me], push);
        // A chaser braces for the impact once its target is this close.
        let closing = nearest.is_some_and(|(_, there)| dist(there, here) < BRACE_RANGE);
        let brace = self.kind == BotKind::Chaser
            && closing
            && !crate::brace::braced(world, ships[me].structure);
        let command = if brace {
            crate::brace::BRACE.to_vec()
        } else {
            Vec::new()
        };
        Input { forces, command }
    }
}

/// The pushes that fire `ship`'s live thrusters with `newtons` each: a bot's or a person's
/// input.
pub fn thrust(world: &World<Fixed>, ship: &Ship, newtons: [f64; 3]) -> Vec<Force> {
    let push = Vec3::<Fixed>::from_f64(newtons[0], newtons[1], newtons[2]);
    ship.thrusters
        .iter()
        .filter(|&&n| world.contains_node(n))
        .map(|&n| Force::new(n, push))
        .collect()
}

fn centre(world: &World<Fixed>, nodes: &[springlock_sim::NodeId]) -> Option<[f64; 3]> {
    let live: Vec<_> = nodes
        .iter()
        .filter_map(|&n| world.position(n).ok())
        .collect();
    if live.is_empty() {
        return None;
    }
    let sum = live.iter().fold([0.0; 3], |s, p| {
        let p = p.to_f64();
        [s[0] + p[0], s[1] + p[1], s[2] + p[2]]
    });
    Some(sum.map(|c| c / live.len() as f64))
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}
