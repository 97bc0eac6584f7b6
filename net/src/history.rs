//! What a peer keeps of its past, to answer dump and checkpoint requests for ticks it has
//! already passed: every applied frame and its hash, and a save of the world now and then.
//!
//! A save every tick would cost more than the hash (the node columns are copied); frames are
//! a few bytes, so any kept tick is re-simulated on request from the keyframe before it,
//! which lockstep makes exact. Keyframes share what did not change between them (springs
//! that did not break, columns not written), and are bounded in bytes as well as in ticks.

use crate::{Input, PlayerId, Tick};
use springlock_sim::{Fixed, Save};
use std::collections::VecDeque;

/// Ticks between keyframes: a request re-simulates at most this many steps.
pub const KEYFRAME_EVERY: u64 = 32;

/// The most bytes a peer's keyframes hold together by default (shared parts counted once):
/// past it the oldest go, and requests for the ticks they covered go unanswered.
pub const DEFAULT_HISTORY_BYTES: usize = 256 << 20;

/// One applied frame: its tick, its inputs, and the state hash after it.
#[derive(Clone, Debug)]
pub(crate) struct Applied {
    pub(crate) tick: Tick,
    pub(crate) inputs: Vec<(PlayerId, Input)>,
    pub(crate) hash: u64,
}

/// The frames of the last `len` ticks and the keyframes they start from, the keyframes
/// within `max_bytes` (the newest is always kept).
#[derive(Debug)]
pub(crate) struct History {
    len: usize,
    max_bytes: usize,
    frames: VecDeque<Applied>,
    /// Saved worlds, oldest first: each is the world after a tick, labelled by that tick as
    /// every saved state is, and re-simulation from it starts at the next frame.
    keyframes: VecDeque<Save<Fixed>>,
    /// What the keyframes hold together.
    bytes: usize,
}

/// What re-simulating a tick starts from: a keyframe and the frames from it through the tick.
pub(crate) struct Replay<'a> {
    pub(crate) keyframe: &'a Save<Fixed>,
    pub(crate) frames: Vec<&'a Applied>,
}

impl History {
    /// Keeps the last `len` ticks (at least 1), in keyframes of at most `max_bytes`.
    pub(crate) fn new(len: usize, max_bytes: usize) -> Self {
        Self {
            len: len.max(1),
            max_bytes,
            frames: VecDeque::new(),
            keyframes: VecDeque::new(),
            bytes: 0,
        }
    }

    /// The bytes the keyframes hold together.
    pub(crate) fn bytes(&self) -> usize {
        self.bytes
    }

    /// The ticks kept.
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// The bytes the keyframes may hold.
    pub(crate) fn max_bytes(&self) -> usize {
        self.max_bytes
    }

    /// Forgets everything: the world jumped (a checkpoint restored or undone).
    pub(crate) fn clear(&mut self) {
        self.frames.clear();
        self.keyframes.clear();
        self.bytes = 0;
    }

    /// Whether the world about to apply frame `tick` should be kept as a keyframe.
    pub(crate) fn wants_keyframe(&self, tick: Tick) -> bool {
        self.keyframes.is_empty() || tick.0.is_multiple_of(KEYFRAME_EVERY)
    }

    /// Keeps the world as it is before its next frame, letting the oldest keyframes go while
    /// they hold more than `max_bytes`.
    pub(crate) fn keyframe(&mut self, world: Save<Fixed>) {
        self.keyframes.push_back(world);
        self.bytes = Save::bytes_together(&self.keyframes);
        while self.bytes > self.max_bytes && self.keyframes.len() > 1 {
            self.keyframes.pop_front();
            self.bytes = Save::bytes_together(&self.keyframes);
        }
        self.forget_frames_before_the_first_keyframe();
    }

    /// Records an applied frame, and lets go of what no kept tick needs: the last `len`
    /// ticks are kept, with the keyframe before them and the frames from it.
    pub(crate) fn push(&mut self, applied: Applied) {
        let oldest = applied.tick.minus(self.len as u64 - 1);
        self.frames.push_back(applied);
        if self
            .keyframes
            .get(1)
            .is_some_and(|k| first_frame(k) <= oldest)
        {
            while self
                .keyframes
                .get(1)
                .is_some_and(|k| first_frame(k) <= oldest)
            {
                self.keyframes.pop_front();
            }
            self.bytes = Save::bytes_together(&self.keyframes);
        }
        self.forget_frames_before_the_first_keyframe();
    }

    fn forget_frames_before_the_first_keyframe(&mut self) {
        if let Some(first) = self.keyframes.front().map(first_frame) {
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
        let keyframe = self
            .keyframes
            .iter()
            .rev()
            .find(|k| first_frame(k) <= tick)?;
        let frames: Vec<&Applied> = self
            .frames
            .iter()
            .filter(|f| f.tick >= first_frame(keyframe) && f.tick <= tick)
            .collect();
        // Every frame from the keyframe on must be here, or the replay would skip one.
        let complete = frames.len() as u64 == tick.since(first_frame(keyframe)) + 1;
        complete.then_some(Replay { keyframe, frames })
    }

    fn frame(&self, tick: Tick) -> Option<&Applied> {
        let first = self.frames.front()?.tick;
        let i = usize::try_from(tick.0.checked_sub(first.0)?).ok()?;
        self.frames.get(i).filter(|f| f.tick == tick)
    }
}

/// The first frame re-simulated from a keyframe: the one after the tick it is the world after.
fn first_frame(keyframe: &Save<Fixed>) -> Tick {
    keyframe.world().tick()
}

#[cfg(test)]
mod tests {
    use super::*;
    use springlock_sim::{Lattice, Scalar, Simulation, SpringParams, Vec3, World};

    fn sim() -> Simulation<Fixed> {
        let world = World::new(Fixed::from_ratio(1, 60)).unwrap();
        Simulation::standard(world, Vec3::ZERO).unwrap()
    }

    fn run(history: &mut History, sim: &mut Simulation<Fixed>, ticks: u64) {
        for _ in 0..ticks {
            let tick = sim.world().tick();
            if history.wants_keyframe(tick) {
                history.keyframe(sim.save());
            }
            sim.step();
            let hash = sim.state_hash();
            let inputs = Vec::new();
            history.push(Applied { tick, inputs, hash });
        }
    }

    #[test]
    fn every_kept_tick_has_a_keyframe_and_every_frame_after_it() {
        let (mut history, mut sim) = (History::new(100, DEFAULT_HISTORY_BYTES), sim());
        run(&mut history, &mut sim, 1000);
        let kept = history.frames.len() as u64;
        assert!((100..100 + KEYFRAME_EVERY).contains(&kept), "{kept}");
        for t in 900..1000 {
            let replay = history.replay(Tick(t)).expect("kept");
            let first = first_frame(replay.keyframe);
            assert!(first <= Tick(t));
            assert!(Tick(t).since(first) < KEYFRAME_EVERY);
            assert_eq!(replay.frames.first().unwrap().tick, first);
            assert_eq!(replay.frames.last().unwrap().tick, Tick(t));
        }
        assert!(history.replay(Tick(1000 - kept - 1)).is_none());
        assert!(history.replay(Tick(1000)).is_none());
        assert!(history.hash(Tick(1000 - kept - 1)).is_none());
        assert_eq!(history.hash(Tick(999)), Some(sim.state_hash()));
        // 100 ticks need at most 100 / 32 + 2 keyframes, however long the match.
        assert!(history.keyframes.len() <= 5, "{}", history.keyframes.len());
    }

    fn lattice() -> Simulation<Fixed> {
        let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
        let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
        let lattice = Lattice::new([6, 6, 6], Fixed::ONE, Fixed::ONE, springs);
        world.add_lattice(&lattice).unwrap();
        Simulation::standard(world, Vec3::ZERO).unwrap()
    }

    #[test]
    fn keyframes_share_their_springs_and_stay_within_their_bytes() {
        let (mut unbounded, mut sim) = (History::new(1000, usize::MAX), lattice());
        run(&mut unbounded, &mut sim, 320);
        let one = unbounded.keyframes[0].bytes();
        let count = unbounded.keyframes.len();
        assert_eq!(count, 10);
        assert!(
            unbounded.bytes() < count * one / 2,
            "{} of {}",
            unbounded.bytes(),
            count * one
        );
        let max = one + one / 2;
        let (mut bounded, mut sim) = (History::new(1000, max), lattice());
        run(&mut bounded, &mut sim, 320);
        assert!(bounded.bytes() <= max, "{} > {max}", bounded.bytes());
        assert!(bounded.keyframes.len() < count);
        assert!(
            bounded.replay(Tick(319)).is_some(),
            "the newest ticks are kept"
        );
        assert!(
            bounded.replay(Tick(5)).is_none(),
            "the oldest went with their keyframe"
        );
    }

    #[test]
    fn a_history_starting_mid_match_keyframes_its_first_frame() {
        let (mut history, mut sim) = (History::new(10, DEFAULT_HISTORY_BYTES), sim());
        sim.run(45);
        run(&mut history, &mut sim, 5);
        let replay = history.replay(Tick(47)).expect("kept");
        assert_eq!(replay.keyframe.after(), Some(Tick(44)));
        assert_eq!(replay.frames.len(), 3);
        history.clear();
        assert!(history.replay(Tick(47)).is_none());
    }
}
