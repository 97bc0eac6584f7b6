//! Destruction: springs stretched too far break (the thesis's `EffectDestruction`).

use super::{Effect, Stage};
use crate::events::Break;
use crate::{Scalar, World};

/// Breaks every spring stretched past `break_ratio` times its rest length, then splits the
/// structures that fall apart, in the same step. Breaks are reported in id order in
/// [`crate::StepEvents::breaks`], splits in [`crate::StepEvents::splits`].
#[derive(Clone, Copy, Debug, Default)]
pub struct Destruction;

impl<S: Scalar> Effect<S> for Destruction {
    fn name(&self) -> &str {
        "destruction"
    }
    fn stage(&self) -> Stage {
        Stage::PostStep
    }
    fn apply(&mut self, world: &mut World<S>) {
        let (n, s) = (&world.nodes, &world.springs);
        let mut doomed = vec![false; s.len()];
        let mut breaks = Vec::new();
        for (row, (&[a, b], p)) in s.ends.iter().zip(&s.params).enumerate() {
            let Some(ratio) = p.break_ratio else { continue };
            let d = n.pos[b as usize] - n.pos[a as usize];
            if S::cmp_hypot3(d.x, d.y, d.z, ratio * s.rest[row]).is_gt() {
                doomed[row] = true;
                breaks.push(Break {
                    spring: s.id[row],
                    nodes: [n.id[a as usize], n.id[b as usize]],
                });
            }
        }
        if breaks.is_empty() {
            return;
        }
        breaks.sort_unstable();
        world.events.breaks.extend(breaks);
        world.remove_spring_rows(&doomed);
    }
}
