//! A check of saves, as rollback uses them: every tick, go back `depth` ticks, load the save
//! made there and step to the present again, comparing each tick's hash with the first
//! time's. State that a save misses (an effect's field without its hook) shows up as the
//! first tick whose hash differs, long before a rollback in a match diverges a peer.

use crate::{Error, Save, Scalar, Simulation, Tick, World};
use std::collections::VecDeque;

/// Rollback depth by default: the prediction window rollback clients use.
pub const DEFAULT_SYNC_TEST_DEPTH: u64 = 8;

/// What a sync test found.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SyncTestError {
    /// A tick hashed differently when stepped again from a save: the save missed some state.
    #[error("stepped again from {from}, {tick} hashed {again:016x} instead of {first:016x}")]
    Diverged {
        /// The first tick stepped again: the save loaded was the world before its frame.
        from: Tick,
        /// The tick whose step hashed differently.
        tick: Tick,
        /// Its hash the first time.
        first: u64,
        /// Its hash after the load.
        again: u64,
    },
    /// A save did not load (the inputs attached a column).
    #[error("the save before {0}'s frame does not load: {1}")]
    Unloadable(Tick, Error),
}

/// Steps `sim` `ticks` times, `inputs` giving each tick its inputs (it must depend only on
/// the world and the tick, as a frame does), and after every tick loads the save of `depth`
/// ticks before (at least 1) and steps to the present again, checking every hash on the
/// way. Costs about `depth + 1` steps a tick. On success `sim` is where plain stepping
/// would have left it.
pub fn sync_test<S: Scalar>(
    sim: &mut Simulation<S>,
    ticks: u64,
    depth: u64,
    mut inputs: impl FnMut(&mut World<S>, Tick),
) -> Result<(), SyncTestError> {
    let depth = depth.max(1) as usize;
    // The save before each recent tick's inputs, and the hash after its step.
    let mut recent: VecDeque<(Save<S>, u64)> = VecDeque::with_capacity(depth + 1);
    for _ in 0..ticks {
        let before = sim.save();
        let tick = sim.world().tick();
        inputs(sim.world_mut(), tick);
        sim.step();
        recent.push_back((before, sim.state_hash()));
        if recent.len() > depth {
            recent.pop_front();
        }
        let (oldest, _) = &recent[0];
        let from = oldest.world().tick();
        sim.load(oldest)
            .map_err(|e| SyncTestError::Unloadable(from, e))?;
        for (_, first) in &recent {
            let tick = sim.world().tick();
            inputs(sim.world_mut(), tick);
            sim.step();
            let again = sim.state_hash();
            if again != *first {
                let first = *first;
                return Err(SyncTestError::Diverged {
                    from,
                    tick,
                    first,
                    again,
                });
            }
        }
    }
    Ok(())
}
