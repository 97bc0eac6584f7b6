//! What a peer keeps of its past, to answer dump and checkpoint requests for ticks it has
//! already passed: every applied frame and its hash, and a snapshot only now and then.
//!
//! A full snapshot every tick would cost more than the hash (the world is copied whole);
//! frames are a few bytes, so any kept tick is re-simulated on request from the keyframe
//! before it, which lockstep makes exact.

use crate::{Input, PlayerId, Tick};
use springlock_sim::{Fixed, Snapshot};
use std::collections::VecDeque;

/// Ticks between keyframes: a request re-simulates at most this many steps.
pub const KEYFRAME_EVERY: u64 = 32;

/// One applied frame: its tick, its inputs, and the state hash after it.
#[derive(Clone, Debug)]
pub(crate) struct Applied {
    pub(crate) tick: Tick,
    pub(crate) inputs: Vec<(PlayerId, Input)>,
    pub(crate) hash: u64,
}

/// The frames of the last `len` ticks and the keyframes they start from.
#[derive(Debug)]
pub(crate) struct History {
    len: usize,
    frames: VecDeque<Applied>,
    /// Worlds *before* a frame (a keyframe's tick is the frame it precedes), oldest first.
    keyframes: VecDeque<Snapshot<Fixed>>,
}

/// What re-simulating a tick starts from: a keyframe and the frames from it through the tick.
pub(crate) struct Replay<'a> {
    pub(crate) keyframe: &'a Snapshot<Fixed>,
    pub(crate) frames: Vec<&'a Applied>,
}

impl History {
    /// Keeps the last `len` ticks (at least 1).
    pub(crate) fn new(len: usize) -> Self {
        Self {
            len: len.max(1),
            frames: VecDeque::new(),
            keyframes: VecDeque::new(),
        }
    }

    /// Forgets everything: the world jumped (a checkpoint restored or undone).
    pub(crate) fn clear(&mut self) {
        self.frames.clear();
        self.keyframes.clear();
    }

    /// Whether the world about to apply frame `tick` should be kept as a keyframe.
    pub(crate) fn wants_keyframe(&self, tick: Tick) -> bool {
        self.keyframes.is_empty() || tick.0.is_multiple_of(KEYFRAME_EVERY)
    }

    /// Keeps the world as it is before its next frame.
    pub(crate) fn keyframe(&mut self, world: Snapshot<Fixed>) {
        self.keyframes.push_back(world);
    }

    /// Records an applied frame, and lets go of what no kept tick needs: the last `len`
    /// ticks are kept, with the keyframe before them and the frames from it.
    pub(crate) fn push(&mut self, applied: Applied) {
        let oldest = applied.tick.minus(self.len as u64 - 1);
        self.frames.push_back(applied);
        while self.keyframes.get(1).is_some_and(|k| k.tick() <= oldest) {
            self.keyframes.pop_front();
        }
        if let Some(first) = self.keyframes.front().map(|k| k.tick()) {
            while self.frames.front().is_some_and(|f| f.tick < first) {
                self.frames.pop_front();
            }
        }
    }

    /// The hash after frame `tick`, if kept.
    pub(crate) fn hash(&self, tick: Tick) -> Option<u64> {
        self.frame(tick).map(|f| f.hash)
    }

    /// What re-simulates frame `tick`, if it is kept.
    pub(crate) fn replay(&self, tick: Tick) -> Option<Replay<'_>> {
        self.frame(tick)?;
        let keyframe = self.keyframes.iter().rev().find(|k| k.tick() <= tick)?;
        let frames: Vec<&Applied> = self
            .frames
            .iter()
            .filter(|f| f.tick >= keyframe.tick() && f.tick <= tick)
            .collect();
        // Every frame from the keyframe on must be here, or the replay would skip one.
        let complete = frames.len() as u64 == tick.since(keyframe.tick()) + 1;
        complete.then_some(Replay { keyframe, frames })
    }

    fn frame(&self, tick: Tick) -> Option<&Applied> {
        let first = self.frames.front()?.tick;
        let i = usize::try_from(tick.0.checked_sub(first.0)?).ok()?;
        self.frames.get(i).filter(|f| f.tick == tick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use springlock_sim::{Scalar, Simulation, Vec3, World};

    fn sim() -> Simulation<Fixed> {
        let world = World::new(Fixed::from_ratio(1, 60)).unwrap();
        Simulation::standard(world, Vec3::ZERO).unwrap()
    }

    fn run(history: &mut History, sim: &mut Simulation<Fixed>, ticks: u64) {
        for _ in 0..ticks {
            let tick = sim.world().tick();
            if history.wants_keyframe(tick) {
                history.keyframe(sim.snapshot());
            }
            sim.step();
            let hash = sim.state_hash();
            let inputs = Vec::new();
            history.push(Applied { tick, inputs, hash });
        }
    }

    #[test]
    fn every_kept_tick_has_a_keyframe_and_every_frame_after_it() {
        let (mut history, mut sim) = (History::new(100), sim());
        run(&mut history, &mut sim, 1000);
        let kept = history.frames.len() as u64;
        assert!((100..100 + KEYFRAME_EVERY).contains(&kept), "{kept}");
        for t in 900..1000 {
            let replay = history.replay(Tick(t)).expect("kept");
            assert!(replay.keyframe.tick() <= Tick(t));
            assert!(Tick(t).since(replay.keyframe.tick()) < KEYFRAME_EVERY);
            assert_eq!(replay.frames.first().unwrap().tick, replay.keyframe.tick());
            assert_eq!(replay.frames.last().unwrap().tick, Tick(t));
        }
        assert!(history.replay(Tick(1000 - kept - 1)).is_none());
        assert!(history.replay(Tick(1000)).is_none());
        assert!(history.hash(Tick(1000 - kept - 1)).is_none());
        assert_eq!(history.hash(Tick(999)), Some(sim.state_hash()));
        // 100 ticks need at most 100 / 32 + 2 keyframes, however long the match.
        assert!(history.keyframes.len() <= 5, "{}", history.keyframes.len());
    }

    #[test]
    fn a_history_starting_mid_match_keyframes_its_first_frame() {
        let (mut history, mut sim) = (History::new(10), sim());
        sim.run(45);
        run(&mut history, &mut sim, 5);
        let replay = history.replay(Tick(47)).expect("kept");
        assert_eq!(replay.keyframe.tick(), Tick(45));
        assert_eq!(replay.frames.len(), 3);
        history.clear();
        assert!(history.replay(Tick(47)).is_none());
    }
}
