//! The frames a match still holds for joiners: those after the oldest checkpoint it keeps
//! (all of them before its first checkpoint). The replay file keeps every frame; memory keeps
//! only what a joiner can need.

use springlock_net::{ServerMsg, Tick, encoded_len};
use std::collections::VecDeque;

/// Frames in tick order.
#[derive(Debug, Default)]
pub(crate) struct FrameLog {
    /// The tick of the first frame held.
    first: Tick,
    frames: VecDeque<ServerMsg>,
}

impl FrameLog {
    /// Keeps the frame of the next tick.
    pub(crate) fn push(&mut self, frame: ServerMsg) {
        self.frames.push_back(frame);
    }

    /// The tick of the first frame held: 0 until frames are forgotten.
    pub(crate) fn first(&self) -> Tick {
        self.first
    }

    /// Frames held.
    pub(crate) fn len(&self) -> usize {
        self.frames.len()
    }

    /// Their encoded size, in bytes: measured when asked (a report, not the tick's work).
    pub(crate) fn bytes(&self) -> usize {
        self.frames.iter().map(encoded_len).sum()
    }

    /// The frames after `tick` (every frame held, if `None`).
    pub(crate) fn after(&self, tick: Option<Tick>) -> impl Iterator<Item = &ServerMsg> {
        let from = tick.map_or(0, |t| (t.0 + 1).saturating_sub(self.first.0) as usize);
        self.frames.iter().skip(from)
    }

    /// Forgets the frames up to and including `tick`.
    pub(crate) fn forget_through(&mut self, tick: Tick) {
        while self.first <= tick && self.frames.pop_front().is_some() {
            self.first = self.first.plus(1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t: u64) -> ServerMsg {
        ServerMsg::Frame {
            tick: Tick(t),
            inputs: vec![],
        }
    }

    fn ticks<'a>(frames: impl Iterator<Item = &'a ServerMsg>) -> Vec<u64> {
        let tick = |f: &ServerMsg| match f {
            ServerMsg::Frame { tick, .. } => tick.0,
            _ => unreachable!("frames only"),
        };
        frames.map(tick).collect()
    }

    #[test]
    fn frames_after_a_tick_and_forgetting_the_old_ones() {
        let mut log = FrameLog::default();
        for t in 0..10 {
            log.push(frame(t));
        }
        assert_eq!(ticks(log.after(None)), (0..10).collect::<Vec<_>>());
        assert_eq!(ticks(log.after(Some(Tick(6)))), [7, 8, 9]);
        let one = log.bytes() / 10;
        log.forget_through(Tick(4));
        assert_eq!((log.first(), log.len(), log.bytes()), (Tick(5), 5, 5 * one));
        assert_eq!(ticks(log.after(Some(Tick(6)))), [7, 8, 9]);
        assert_eq!(
            ticks(log.after(Some(Tick(2)))),
            [5, 6, 7, 8, 9],
            "older: all held"
        );
        log.forget_through(Tick(100));
        assert_eq!((log.len(), log.bytes()), (0, 0));
    }
}
