//! Drawing a predicted world smoothly: between its last two ticks, as the display redraws
//! faster than the match ticks, and with each rollback's jump eased out instead of shown.
//!
//! Only the picture is smoothed: the world stepped, hashed and compared is untouched, and
//! nothing here is deterministic or needs to be (it is `f32`, per redraw, per peer).

use crate::{Correction, Lockstep, NodeId, Tick};
use springlock_sim::{Fixed, World};
use std::collections::HashMap;
use std::time::Duration;

/// How long a correction takes to halve by default: gone to 5 % in about 150 ms.
pub const DEFAULT_HALF_LIFE: Duration = Duration::from_millis(35);

/// A correction longer than this (world units) is drawn at once by default: a piece that
/// teleported is better shown where it is than sliding across the arena.
pub const DEFAULT_SNAP: f32 = 3.0;

/// Where to draw each node, redraw after redraw.
///
/// ```no_run
/// # fn demo(lockstep: &mut springlock_net::Lockstep, now: std::time::Duration) {
/// let mut smoothing = springlock_net::Smoothing::default();
/// // Each redraw, after `lockstep.update(..)`: one position per node row of
/// // `lockstep.sim().world()`.
/// let positions = smoothing.positions(lockstep, now);
/// # let _ = positions; }
/// ```
#[derive(Clone, Debug)]
pub struct Smoothing {
    /// How long a correction takes to halve.
    pub half_life: Duration,
    /// A node a correction moves further than this is drawn where it is at once.
    pub snap: f32,
    /// Whether to draw between the last two ticks: motion as smooth as the display, drawn up
    /// to one tick later than the newest.
    pub interpolate: bool,
    /// What each corrected node is drawn off its place, decaying.
    offsets: HashMap<NodeId, glam::Vec3>,
    /// The tick drawn last, and its nodes' ids and positions by row.
    current: (Option<Tick>, Vec<NodeId>, Vec<glam::Vec3>),
    /// The positions of the tick before it, by the same rows (empty if not known).
    previous: Vec<glam::Vec3>,
    /// When the tick drawn last was first drawn, and when the last redraw was.
    advanced_at: Duration,
    redrawn_at: Option<Duration>,
    alpha: f32,
    drawn: Vec<glam::Vec3>,
    corrections: u64,
}

impl Default for Smoothing {
    fn default() -> Self {
        Self {
            half_life: DEFAULT_HALF_LIFE,
            snap: DEFAULT_SNAP,
            interpolate: true,
            offsets: HashMap::new(),
            current: (None, Vec::new(), Vec::new()),
            previous: Vec::new(),
            advanced_at: Duration::ZERO,
            redrawn_at: None,
            alpha: 1.0,
            drawn: Vec::new(),
            corrections: 0,
        }
    }
}

impl Smoothing {
    /// This redraw's position of each node of `lockstep`'s world, by row, at `now` (any
    /// monotonic clock, the same every redraw): takes the lockstep's correction.
    pub fn positions(&mut self, lockstep: &mut Lockstep, now: Duration) -> &[glam::Vec3] {
        let correction = lockstep.take_correction();
        let rate = lockstep.session().welcome().map_or(30, |w| w.tick_rate);
        self.redraw(lockstep.sim().world(), correction, rate, now)
    }

    /// [`Smoothing::positions`] for a world stepped by other means: `correction` is what a
    /// rollback moved since the last redraw, `tick_rate` the ticks a second.
    pub fn redraw(
        &mut self,
        world: &World<Fixed>,
        correction: Option<Correction>,
        tick_rate: u16,
        now: Duration,
    ) -> &[glam::Vec3] {
        self.decay(now);
        self.follow(world, now);
        if let Some(correction) = correction {
            self.correct(world, &correction);
        }
        let tick = Duration::from_secs(1) / u32::from(tick_rate.max(1));
        let between = self.interpolate && !self.previous.is_empty();
        self.alpha = if between {
            (now.saturating_sub(self.advanced_at).as_secs_f32() / tick.as_secs_f32()).min(1.0)
        } else {
            1.0
        };
        let (_, ids, current) = &self.current;
        self.drawn.clear();
        self.drawn
            .extend(ids.iter().zip(current).enumerate().map(|(row, (id, at))| {
                let from = self.previous.get(row).copied().unwrap_or(*at);
                from.lerp(*at, self.alpha) + self.offsets.get(id).copied().unwrap_or_default()
            }));
        &self.drawn
    }

    /// How far between the last two ticks the last redraw drew: 0 at the older, 1 at the
    /// newer (always 1 without interpolation, or when the older is not known).
    pub fn interpolation(&self) -> f32 {
        self.alpha
    }

    /// How many corrections that moved something have been eased out (or snapped).
    pub fn corrections(&self) -> u64 {
        self.corrections
    }

    /// How far from its place the node is drawn, the correction not yet eased out.
    pub fn offset(&self, node: NodeId) -> glam::Vec3 {
        self.offsets.get(&node).copied().unwrap_or_default()
    }

    /// Lets the offsets ease for the time since the last redraw.
    fn decay(&mut self, now: Duration) {
        let since = self
            .redrawn_at
            .map_or(Duration::ZERO, |t| now.saturating_sub(t));
        self.redrawn_at = Some(now);
        let keep = 0.5f32.powf(since.as_secs_f32() / self.half_life.as_secs_f32().max(1e-6));
        self.offsets.retain(|_, o| {
            *o *= keep;
            o.length_squared() > 1e-8
        });
    }

    /// Takes in `world`'s positions; a tick later than the last drawn makes that one the
    /// tick to draw from (if just one tick later, with the same nodes).
    fn follow(&mut self, world: &World<Fixed>, now: Duration) {
        let nodes = world.nodes();
        let (tick, ids, current) = &mut self.current;
        let advanced = *tick != Some(world.tick());
        let next = tick.is_some_and(|t| t.plus(1) == world.tick());
        let same_nodes = ids.as_slice() == nodes.ids();
        if advanced {
            self.previous.clear();
            if next && same_nodes {
                self.previous.extend_from_slice(current);
            }
            self.advanced_at = now;
            *tick = Some(world.tick());
        } else if !same_nodes {
            self.previous.clear();
        }
        ids.clear();
        ids.extend_from_slice(nodes.ids());
        current.clear();
        current.extend(nodes.positions().iter().map(|p| p.to_glam()));
    }

    /// A rollback moved these nodes: each is drawn where it was, easing to its new place, or
    /// at once past the snap distance; the tick drawn from moves with it.
    fn correct(&mut self, world: &World<Fixed>, correction: &Correction) {
        self.corrections += u64::from(!correction.moved.is_empty());
        let nodes = world.nodes();
        for &(id, moved) in &correction.moved {
            if moved.length() > self.snap {
                self.offsets.remove(&id);
                continue;
            }
            *self.offsets.entry(id).or_default() -= moved;
            if let Some(from) = nodes.row_of(id).and_then(|row| self.previous.get_mut(row)) {
                *from += moved;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use springlock_sim::{Node, Scalar, Simulation, Vec3};

    const MS: Duration = Duration::from_millis(1);

    /// Two free nodes at rest, at x = 0 and x = 10, with no gravity: stepping moves nothing.
    fn sim() -> Simulation<Fixed> {
        let mut world = World::new(Fixed::from_ratio(1, 30)).unwrap();
        let structure = world.add_structure().unwrap();
        for x in [0, 10] {
            let at = Vec3::new(Fixed::from_int(x), Fixed::ZERO, Fixed::ZERO);
            world
                .add_node(structure, Node::new(at, Fixed::ONE))
                .unwrap();
        }
        Simulation::standard(world, Vec3::ZERO).unwrap()
    }

    fn id(sim: &Simulation<Fixed>, row: usize) -> NodeId {
        sim.world().nodes().ids()[row]
    }

    fn correction(sim: &Simulation<Fixed>, row: usize, dx: f32) -> Correction {
        Correction {
            tick: sim.world().tick(),
            moved: vec![(id(sim, row), glam::Vec3::new(dx, 0.0, 0.0))],
        }
    }

    fn shift(sim: &mut Simulation<Fixed>, row: usize, dx: i32) {
        sim.world_mut().nodes_mut().positions_mut()[row].x += Fixed::from_int(dx);
    }

    fn x(s: &mut Smoothing, sim: &Simulation<Fixed>, ms: u32) -> f32 {
        s.redraw(sim.world(), None, 20, ms * MS)[0].x
    }

    #[test]
    fn a_correction_is_drawn_from_where_the_node_was_easing_to_its_place() {
        let mut s = Smoothing::default();
        let mut sim = sim();
        assert_eq!(x(&mut s, &sim, 0), 0.0);
        shift(&mut sim, 0, 1);
        let c = correction(&sim, 0, 1.0);
        let drawn = s.redraw(sim.world(), Some(c), 20, 10 * MS).to_vec();
        assert_eq!(drawn[0].x, 0.0, "no jump: drawn where it was");
        assert_eq!(
            drawn[1].x, 10.0,
            "a node not corrected is drawn where it is"
        );
        let half = x(&mut s, &sim, 45);
        assert!(
            (half - 0.5).abs() < 0.01,
            "half way after one half-life: {half}"
        );
        let late = x(&mut s, &sim, 210);
        assert!(late > 0.95 && late <= 1.0, "nearly there by 200 ms: {late}");
        x(&mut s, &sim, 2000);
        assert_eq!(
            s.offset(id(&sim, 0)),
            glam::Vec3::ZERO,
            "eased out, forgotten"
        );
    }

    #[test]
    fn a_correction_past_the_snap_distance_is_drawn_at_once() {
        let mut s = Smoothing::default();
        let mut sim = sim();
        x(&mut s, &sim, 0);
        shift(&mut sim, 1, 5);
        let drawn = s.redraw(sim.world(), Some(correction(&sim, 1, 5.0)), 20, MS);
        assert_eq!(drawn[1].x, 15.0);
    }

    #[test]
    fn between_two_ticks_the_drawing_follows_the_clock() {
        let mut s = Smoothing::default();
        let mut sim = sim();
        x(&mut s, &sim, 0);
        shift(&mut sim, 0, 2);
        sim.step();
        assert_eq!(x(&mut s, &sim, 100), 0.0, "the tick drawn from, at first");
        assert_eq!(s.interpolation(), 0.0);
        assert!(
            (x(&mut s, &sim, 125) - 1.0).abs() < 1e-4,
            "half a tick (50 ms) on"
        );
        assert_eq!(x(&mut s, &sim, 150), 2.0);
        assert_eq!(x(&mut s, &sim, 400), 2.0, "never past the newest tick");
        s.interpolate = false;
        shift(&mut sim, 0, 2);
        sim.step();
        assert_eq!(
            x(&mut s, &sim, 401),
            4.0,
            "without interpolation: the newest tick"
        );
    }

    #[test]
    fn a_correction_between_two_ticks_moves_the_tick_drawn_from_too() {
        let mut s = Smoothing::default();
        let mut sim = sim();
        x(&mut s, &sim, 0);
        shift(&mut sim, 0, 2);
        sim.step();
        let before = x(&mut s, &sim, 125);
        shift(&mut sim, 0, 1);
        let c = correction(&sim, 0, 1.0);
        let after = s.redraw(sim.world(), Some(c), 20, 125 * MS)[0].x;
        assert!(
            (after - before).abs() < 1e-4,
            "no jump: {before} then {after}"
        );
        let settled = x(&mut s, &sim, 1000);
        assert_eq!(settled, 3.0, "the newest tick, corrected");
    }

    #[test]
    fn a_jump_of_several_ticks_is_drawn_at_once() {
        let mut s = Smoothing::default();
        let mut sim = sim();
        x(&mut s, &sim, 0);
        shift(&mut sim, 0, 3);
        sim.run(3);
        assert_eq!(x(&mut s, &sim, 1), 3.0);
    }
}
