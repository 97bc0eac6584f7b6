//! A check mode for the game's own pipeline, as GGRS's SyncTest is: after every confirmed
//! tick, go back `depth` ticks and step the same frames again, comparing each hash with the
//! one the tick had. A difference is state a save does not carry (an effect that keeps a
//! field without [`springlock_sim::Effect::save_state`]), which a predicting peer's rollback
//! would turn into a desync. It costs `depth` steps a tick, and re-simulating may itself
//! change such state: a mode for development and tests, not for play.

use crate::apply::apply_frame;
use crate::{CommandRule, Input, PlayerId, Tick};
use springlock_sim::{Fixed, Save, Simulation};
use std::collections::VecDeque;

/// A tick the sync check stepped again to another hash.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncFailure {
    /// The tick.
    pub tick: Tick,
    /// Its hash when it was confirmed.
    pub confirmed: u64,
    /// Its hash when stepped again from the save `depth` ticks before.
    pub again: u64,
}

/// A confirmed tick, as the check needs it again.
struct Confirmed {
    /// The world before it.
    before: Save<Fixed>,
    frame: Vec<(PlayerId, Input)>,
    hash: u64,
}

/// The last `depth` confirmed ticks.
pub(crate) struct SyncCheck {
    depth: usize,
    ticks: VecDeque<Confirmed>,
}

impl SyncCheck {
    pub(crate) fn new(depth: u16) -> Self {
        Self {
            depth: usize::from(depth.max(1)),
            ticks: VecDeque::new(),
        }
    }

    /// Tick `tick` was confirmed with `frame`, from the world `before`, hashing to `hash`;
    /// once `depth` ticks are kept, the oldest is the start of a re-simulation to the newest.
    /// The live world (`sim`, at any tick) is left as it was.
    pub(crate) fn confirmed(
        &mut self,
        sim: &mut Simulation<Fixed>,
        commands: CommandRule,
        before: Save<Fixed>,
        frame: &[(PlayerId, Input)],
        hash: u64,
    ) -> Option<SyncFailure> {
        self.ticks.push_back(Confirmed {
            before,
            frame: frame.to_vec(),
            hash,
        });
        if self.ticks.len() < self.depth {
            return None;
        }
        let present = sim.save();
        let start = self.ticks.pop_front().expect("depth ticks are kept");
        sim.load(&start.before)
            .expect("a save of this simulation loads into it");
        let mut failure = None;
        for tick in std::iter::once(&start).chain(&self.ticks) {
            apply_frame(sim.world_mut(), &tick.frame, commands);
            let at = sim.world().tick();
            sim.step();
            let again = sim.state_hash();
            if again != tick.hash {
                failure = Some(SyncFailure {
                    tick: at,
                    confirmed: tick.hash,
                    again,
                });
                break;
            }
        }
        sim.load(&present)
            .expect("a save of this simulation loads into it");
        failure
    }

    /// The world was replaced (a checkpoint, a resync): what was kept does not lead to it.
    pub(crate) fn clear(&mut self) {
        self.ticks.clear();
    }
}
