//! Playing ahead of the relay: the ticks a predicting [`crate::Lockstep`] has stepped past its
//! confirmed frames, and how the other players' inputs for them are guessed.
//!
//! Each predicted tick keeps the frame it was stepped with and a save of the world before it.
//! When the relay's frame for the oldest one comes, it is either the frame predicted (then the
//! world after it is already the confirmed one, and nothing is stepped again) or not: then the
//! world goes back to that save, the true frame is applied, and the ticks after it are
//! predicted again (a rollback). Only confirmed ticks are hashed, voted on, checkpointed and
//! dumped, so a wrong guess is never mistaken for a desync.

use crate::apply::{InputStats, apply_frame};
use crate::correction::{Correction, Shown};
use crate::{CommandRule, Input, MaybeSend, PlayerId, Tick};
use serde::Serialize;
use springlock_sim::{Fixed, Save, Simulation, World};
use std::collections::VecDeque;

/// How far a predicting peer plays ahead of its confirmed frames (GGRS's
/// `max_prediction_window` is 8 too): past it the peer waits, as a lockstep peer does.
pub const DEFAULT_PREDICTION_WINDOW: u16 = 8;

/// Ticks an input of ours is kept after the frame of its tick came without it, for the relay
/// to say where it moved it.
const UNPLACED_KEPT: u64 = 64;

/// How a [`crate::Lockstep`] predicts ([`crate::Lockstep::with_prediction`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Prediction {
    /// The most ticks the rendered world may be ahead of the confirmed frames.
    pub window: u16,
    /// The most ticks the predicted world is stepped from one [`crate::Lockstep::update`] to
    /// the next (re-simulation after a rollback, mostly, and the ticks of the inputs pushed;
    /// at least 1): past it the world is left behind where it should be and catches up in
    /// the next updates, so a slow machine falls behind instead of spiralling, each frame's
    /// work bounded ([`crate::Event::PredictionCapped`]). Below the window, a peer whose
    /// every frame undoes the whole window never catches up: it draws an older tick.
    pub max_steps_per_update: u16,
}

impl Default for Prediction {
    fn default() -> Self {
        Self {
            window: DEFAULT_PREDICTION_WINDOW,
            max_steps_per_update: DEFAULT_PREDICTION_WINDOW,
        }
    }
}

/// What prediction did, since the [`crate::Lockstep`] was made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct PredictionStats {
    /// Ticks stepped ahead of the confirmed frames for the first time.
    pub predicted_ticks: u64,
    /// Confirmed frames that were as predicted: their ticks were not stepped again.
    pub predicted_right: u64,
    /// Confirmed frames that were not, each undoing the ticks predicted from it on.
    pub rollbacks: u64,
    /// Ticks stepped again after rollbacks.
    pub resimulated_ticks: u64,
    /// How many predicted ticks the last rollback undid.
    pub last_rollback_depth: u64,
    /// The most any rollback undid.
    pub max_rollback_depth: u64,
    /// Updates that stopped stepping at [`Prediction::max_steps_per_update`].
    pub capped_updates: u64,
}

/// Guesses the other players' inputs for a tick whose frame has not come.
///
/// A guess only decides what is drawn until the frame comes: a wrong one costs a rollback,
/// never a desync. It may keep state (it is never rolled back).
pub trait Predictor: MaybeSend {
    /// The inputs of the players other than us for `tick`, from `last`, the newest confirmed
    /// frame. Our own input and empty inputs are left out of what it returns; a player named
    /// twice counts once.
    fn predict(&mut self, tick: Tick, last: &[(PlayerId, Input)]) -> Vec<(PlayerId, Input)>;
}

/// The default guess: everyone keeps pushing as in the newest confirmed frame (a held key
/// stays held), and sends no command (a command is an act, like firing: repeating it would
/// draw shots that were never fired).
#[derive(Clone, Copy, Debug, Default)]
pub struct RepeatForces;

impl Predictor for RepeatForces {
    fn predict(&mut self, _: Tick, last: &[(PlayerId, Input)]) -> Vec<(PlayerId, Input)> {
        let forces = |(p, i): &(PlayerId, Input)| (*p, Input::from(i.forces.clone()));
        last.iter().map(forces).collect()
    }
}

/// An input of ours not yet confirmed.
struct Own {
    /// The tick it was sent for.
    sent_for: Tick,
    /// The tick the relay applies it at: the same, unless it said it moved it.
    at: Tick,
    input: Input,
}

/// A tick stepped ahead of the confirmed frames.
pub(crate) struct Predicted {
    pub(crate) tick: Tick,
    /// The frame it was stepped with, as the relay would seal it.
    frame: Vec<(PlayerId, Input)>,
    /// The world before it.
    pub(crate) before: Save<Fixed>,
    /// What became of the frame's inputs.
    pub(crate) inputs: InputStats,
}

/// The predicted ticks, our own inputs for them, and the guess for the others'.
pub(crate) struct Ahead {
    options: Prediction,
    predictor: Box<dyn Predictor>,
    /// Oldest first; the first is the tick whose frame is confirmed next.
    ticks: VecDeque<Predicted>,
    /// Our inputs in the order sent, until the frame of the tick they apply at has them (or,
    /// if it came without them, [`UNPLACED_KEPT`] ticks later: the relay moved them, which
    /// [`crate::Event::InputMoved`] says, or rejected them).
    own: VecDeque<Own>,
    /// The newest confirmed frame.
    last_frame: Vec<(PlayerId, Input)>,
    /// Saves no longer needed, whose buffers the next saves reuse.
    spare: Vec<Save<Fixed>>,
    /// Where the world was before the last rollback: steps short of it are re-simulation.
    redo_until: Tick,
    /// Steps left until the next update.
    budget: usize,
    stats: PredictionStats,
    /// The world drawn before a rollback, until re-simulation reaches its tick again.
    shown: Option<Shown>,
    /// What the last rollback moved, until the game takes it.
    correction: Option<Correction>,
}

impl Ahead {
    pub(crate) fn new(options: Prediction, predictor: Box<dyn Predictor>) -> Self {
        Self {
            options: Prediction {
                window: options.window.max(1),
                max_steps_per_update: options.max_steps_per_update.max(1),
            },
            predictor,
            ticks: VecDeque::new(),
            own: VecDeque::new(),
            last_frame: Vec::new(),
            spare: Vec::new(),
            redo_until: Tick(0),
            budget: usize::from(options.max_steps_per_update.max(1)),
            stats: PredictionStats::default(),
            shown: None,
            correction: None,
        }
    }

    /// An update begins: the steps until the next one are counted from here.
    pub(crate) fn refill(&mut self) {
        self.budget = usize::from(self.options.max_steps_per_update);
    }

    pub(crate) fn options(&self) -> Prediction {
        self.options
    }

    pub(crate) fn set_predictor(&mut self, predictor: Box<dyn Predictor>) {
        self.predictor = predictor;
    }

    pub(crate) fn stats(&self) -> PredictionStats {
        self.stats
    }

    /// The oldest predicted tick: the one whose frame is confirmed next.
    pub(crate) fn first(&self) -> Option<&Predicted> {
        self.ticks.front()
    }

    /// Our input for `tick`, as sent.
    pub(crate) fn own_input(&mut self, tick: Tick, input: &Input) {
        if !input.is_empty() {
            self.own.push_back(Own {
                sent_for: tick,
                at: tick,
                input: input.clone(),
            });
        }
    }

    /// The relay moved our input for `requested` to `scheduled`.
    pub(crate) fn moved(&mut self, requested: Tick, scheduled: Tick) {
        if let Some(own) = self.own.iter_mut().find(|o| o.sent_for == requested) {
            own.at = scheduled;
        }
    }

    /// What the relay makes of our inputs at `tick`, as it files them (on TCP they arrive
    /// in the order sent): their forces one after another, and of those with a command only
    /// the first, the relay rejecting each later one whole.
    fn own_at(&self, tick: Tick) -> Option<Input> {
        let mut merged: Option<Input> = None;
        for own in self.own.iter().filter(|o| o.at == tick) {
            let Some(m) = &mut merged else {
                merged = Some(own.input.clone());
                continue;
            };
            if !own.input.command.is_empty() {
                if !m.command.is_empty() {
                    continue;
                }
                m.command = own.input.command.clone();
            }
            m.forces.extend_from_slice(&own.input.forces);
        }
        merged
    }

    /// The frame of `tick` came: if it is the frame the oldest predicted tick was stepped
    /// with, that tick is confirmed as it is and handed back; otherwise `None`, and every
    /// predicted tick is undone by [`Ahead::roll_back`].
    pub(crate) fn confirm(
        &mut self,
        tick: Tick,
        frame: &[(PlayerId, Input)],
        me: Option<PlayerId>,
    ) -> Option<Predicted> {
        self.last_frame.clear();
        self.last_frame.extend_from_slice(frame);
        // The frame has ours (all of it, as far as we can tell) or none: those it lacks wait
        // a while for the relay to say where it moved them.
        let placed = frame.iter().any(|(p, _)| Some(*p) == me);
        self.own.retain(|o| {
            let applied = o.at == tick && placed;
            o.at > tick || (!applied && tick.since(o.sent_for) <= UNPLACED_KEPT)
        });
        let first = self.ticks.front()?;
        if first.tick != tick || first.frame != frame {
            return None;
        }
        self.stats.predicted_right += 1;
        self.ticks.pop_front()
    }

    /// Puts the world back where the oldest predicted tick began, forgetting every predicted
    /// tick (nothing if there are none).
    pub(crate) fn roll_back(&mut self, sim: &mut Simulation<Fixed>) {
        if self.ticks.is_empty() {
            return;
        }
        self.redo_until = self.redo_until.max(sim.world().tick());
        let depth = self.ticks.len() as u64;
        self.stats.rollbacks += 1;
        self.stats.last_rollback_depth = depth;
        self.stats.max_rollback_depth = self.stats.max_rollback_depth.max(depth);
        // The first world undone is the one on screen; a second rollback before re-simulation
        // reaches it again undoes a world nobody drew.
        self.shown.get_or_insert_with(|| Shown::of(sim.world()));
        self.undo(sim);
    }

    /// Re-simulation stepped `world` one tick: at the tick drawn before the rollback, what
    /// moved is the correction.
    pub(crate) fn stepped(&mut self, world: &World<Fixed>) {
        if let Some(correction) = self.shown.as_ref().and_then(|s| s.compare(world)) {
            self.correction = Some(correction);
            self.shown = None;
        }
    }

    /// What the last rollback moved in the world drawn, once.
    pub(crate) fn take_correction(&mut self) -> Option<Correction> {
        self.correction.take()
    }

    /// Forgets the predicted ticks as the world is replaced (a checkpoint, a resync): back to
    /// the confirmed world, not counted as a rollback.
    pub(crate) fn discard(&mut self, sim: &mut Simulation<Fixed>) {
        self.undo(sim);
        self.redo_until = Tick(0);
        // The world jumps as a whole: nothing to ease.
        self.shown = None;
        self.correction = None;
    }

    /// Back to where the oldest predicted tick began, its saves kept for their buffers.
    fn undo(&mut self, sim: &mut Simulation<Fixed>) {
        if let Some(first) = self.ticks.front() {
            sim.load(&first.before)
                .expect("a save of this simulation loads into it");
        }
        self.spare.extend(self.ticks.drain(..).map(|p| p.before));
    }

    /// A save no longer needed: its buffers serve the next.
    pub(crate) fn recycle(&mut self, save: Save<Fixed>) {
        if self.spare.len() < usize::from(self.options.window) {
            self.spare.push(save);
        }
    }

    /// Steps the world ahead towards `until` (the tick after our newest input), at most the
    /// window past `confirmed` (the tick whose frame is confirmed next) and as many steps as
    /// are left until the next update; returns how many ticks short of its goal it stopped.
    pub(crate) fn predict(
        &mut self,
        sim: &mut Simulation<Fixed>,
        me: Option<PlayerId>,
        commands: CommandRule,
        confirmed: Tick,
        until: Tick,
    ) -> u64 {
        let goal = until.min(confirmed.plus(u64::from(self.options.window)));
        while sim.world().tick() < goal {
            if self.budget == 0 {
                return goal.since(sim.world().tick());
            }
            self.step(sim, me, commands);
            self.budget -= 1;
        }
        0
    }

    /// An update stopped short of its goal.
    pub(crate) fn capped(&mut self) {
        self.stats.capped_updates += 1;
    }

    /// Steps one predicted tick: our input, and the guess for everyone else's.
    fn step(&mut self, sim: &mut Simulation<Fixed>, me: Option<PlayerId>, commands: CommandRule) {
        let tick = sim.world().tick();
        let frame = self.frame(tick, me);
        let before = match self.spare.pop() {
            Some(mut save) => {
                sim.save_into(&mut save);
                save
            }
            None => sim.save(),
        };
        let inputs = apply_frame(sim.world_mut(), &frame, commands);
        sim.step();
        self.stepped(sim.world());
        if tick < self.redo_until {
            self.stats.resimulated_ticks += 1;
        } else {
            self.stats.predicted_ticks += 1;
        }
        self.ticks.push_back(Predicted {
            tick,
            frame,
            before,
            inputs,
        });
    }

    /// The frame `tick` is predicted to have, in the relay's form: one input per player, in
    /// player order, none empty.
    fn frame(&mut self, tick: Tick, me: Option<PlayerId>) -> Vec<(PlayerId, Input)> {
        let mut frame = self.predictor.predict(tick, &self.last_frame);
        frame.retain(|(p, input)| Some(*p) != me && !input.is_empty());
        if let (Some(me), Some(own)) = (me, self.own_at(tick)) {
            frame.push((me, own));
        }
        // Stable: of a player named twice, the first stays.
        frame.sort_by_key(|(p, _)| *p);
        frame.dedup_by_key(|(p, _)| *p);
        frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Force, NodeId};
    use springlock_sim::Vec3;

    const ME: PlayerId = PlayerId(0);

    fn push(x: i32) -> Input {
        vec![Force::new(NodeId(0), Vec3::from_int(x, 0, 0))].into()
    }

    fn ahead() -> Ahead {
        Ahead::new(Prediction::default(), Box::new(RepeatForces))
    }

    /// Found by review: every input late by one tick, its move told in the same poll as the
    /// frame it missed, made each input carry all the earlier ones along.
    #[test]
    fn inputs_the_relay_moves_every_tick_do_not_pile_up() {
        let mut a = ahead();
        a.own_input(Tick(0), &push(1));
        for k in 1..200u64 {
            a.own_input(Tick(k), &push(k as i32));
            // The frame of tick k - 1 came without our input for it, which went to k.
            a.moved(Tick(k - 1), Tick(k));
            let sealed: Vec<(PlayerId, Input)> = match k {
                1 => vec![],
                _ => vec![(ME, push(k as i32 - 2))],
            };
            a.confirm(Tick(k - 1), &sealed, Some(ME));
            assert!(a.own.len() <= 2, "tick {k}: {} inputs kept", a.own.len());
        }
        // Tick 199 holds the input sent for 198 (moved) and the one sent for 199, in order.
        let expected = Input::from(vec![push(198).forces[0], push(199).forces[0]]);
        assert_eq!(a.own_at(Tick(199)), Some(expected));
    }

    #[test]
    fn inputs_merge_at_a_tick_as_the_relay_files_them() {
        let mut a = ahead();
        let fire = |x| Input {
            command: vec![x as u8],
            ..push(x)
        };
        a.own_input(Tick(3), &fire(3));
        a.own_input(Tick(4), &push(4));
        a.own_input(Tick(5), &fire(5));
        a.moved(Tick(3), Tick(5));
        a.moved(Tick(4), Tick(5));
        // Sent first, filed first; the later command is rejected with its forces.
        let forces = vec![push(3).forces[0], push(4).forces[0]];
        let command = vec![3];
        assert_eq!(a.own_at(Tick(5)), Some(Input { forces, command }));
        assert_eq!(a.own_at(Tick(3)), None);
    }

    #[test]
    fn an_input_never_placed_is_forgotten_after_a_while() {
        let mut a = ahead();
        a.own_input(Tick(10), &push(1));
        a.confirm(Tick(10), &[], Some(ME));
        assert_eq!(a.own.len(), 1, "kept for the relay to say where it went");
        a.confirm(Tick(10 + UNPLACED_KEPT), &[], Some(ME));
        assert_eq!(a.own.len(), 1);
        a.confirm(Tick(11 + UNPLACED_KEPT), &[], Some(ME));
        assert!(a.own.is_empty(), "rejected: forgotten");
        // One the frame has goes at once.
        a.own_input(Tick(100), &push(2));
        a.confirm(Tick(100), &[(ME, push(2))], Some(ME));
        assert!(a.own.is_empty());
    }
}
