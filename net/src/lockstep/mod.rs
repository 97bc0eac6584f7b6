//! The lockstep loop done for the game: apply each frame's forces, step, hash, report.
//!
//! The game pushes its inputs and reads positions; [`Lockstep`] owns the
//! [`springlock_sim::Simulation`], applies frames strictly in tick order (catching up at full
//! speed after a late join or a rejoin), restores the match's checkpoint when it joins from
//! one (and checks its hash first), keeps its recent frames and a snapshot now and then so it
//! can answer the relay's dump and checkpoint requests by re-simulating, turns the match's
//! desync into one report from both sides' dumps, and passes every other event on. With
//! prediction on ([`Lockstep::with_prediction`]) the world it keeps is ahead of the frames,
//! at the tick after our newest input ([`Prediction`]).
//!
//! Each role has its file: this one the type, its options and the update loop; `confirm`
//! each frame confirmed and the ticks predicted; `checkpoints` the match's checkpoints;
//! `forensics` dumps and the desync report.

mod checkpoints;
mod confirm;
mod forensics;

use crate::apply::InputStats;
use crate::history::{DEFAULT_HISTORY_BYTES, History};
use crate::prediction::{Ahead, Prediction, PredictionStats, Predictor, RepeatForces};
use crate::sync_check::{SyncCheck, SyncFailure};
use crate::{CommandRule, Correction, Event, Input, PlayerId, Role, Session, Tick, Transfer};
use forensics::Investigation;
use springlock_sim::{Fixed, Save, Simulation, World};
use std::collections::BTreeMap;

/// How many past ticks are kept to answer dump and checkpoint requests: longer than a hash
/// comparison lags behind the fastest peer in any sane match (34 s at 30 Hz).
pub const DEFAULT_HISTORY: usize = 1024;

/// A session and the simulation it keeps in step.
pub struct Lockstep {
    session: Session,
    sim: Simulation<Fixed>,
    /// Frames received but not yet applied, by tick.
    queued: BTreeMap<Tick, Vec<(PlayerId, Input)>>,
    history: History,
    last_hash: Option<(Tick, u64)>,
    /// Whether the welcome (and so where the match stands) has been seen.
    welcomed: bool,
    /// The checkpoint to restore before any frame is applied.
    awaiting: Option<Tick>,
    /// The world as built, while a checkpoint may still have to be undone.
    built: Option<Save<Fixed>>,
    /// A checkpoint asked of us for a tick we have not reached yet.
    checkpoint_asked: Option<Tick>,
    /// The tick our next input is for; set once we are caught up.
    next_input: Option<Tick>,
    /// The match's desync, while its dumps arrive; reported once.
    investigation: Option<Investigation>,
    /// The match's end, held back until the frames the relay sent before it are applied.
    ended: Option<Event>,
    /// What became of the inputs of the frames applied.
    inputs: InputStats,
    /// The game's rule for its players' commands.
    commands: CommandRule,
    /// With prediction: the ticks stepped ahead of the frames.
    ahead: Option<Ahead>,
    /// In the sync-check mode: the last confirmed ticks, stepped again after each.
    sync_check: Option<SyncCheck>,
    /// What the sync check found since the last update's events.
    sync_failures: Vec<SyncFailure>,
    /// The ticks the current or last update confirmed, and their hashes.
    just_confirmed: Vec<(Tick, u64)>,
}

/// Why [`Lockstep::push_input`] sent nothing. New reasons may come in a minor release.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    /// The connection is closed (the match ended, or the link is gone): nothing can be sent
    /// until a rejoin.
    #[error("the connection is closed")]
    Closed,
    /// The relay would reject these forces ([`crate::Welcome::limits`]); nothing was sent, and
    /// the tick's input is still owed.
    #[error("the relay would reject this input: {0}")]
    OverLimit(crate::Rejection),
    /// Still joining, restoring a checkpoint or re-simulating: the match's present has not
    /// been reached, so there is no tick to play yet.
    #[error("catching up: no input is wanted yet")]
    CatchingUp,
    /// This tick's input has been sent; the next is wanted once the next frame is applied.
    #[error("the input for {0} was sent already")]
    AlreadySent(Tick),
    /// A spectator sends no inputs.
    #[error("a spectator sends no inputs")]
    Spectating,
}

impl Lockstep {
    /// Keeps `sim` (built from the match settings, at tick 0) in step with the session's
    /// frames, from the session's checkpoint if the welcome names one. The session may still
    /// be joining (a rejoin builds nothing new): the welcome is then handled when it comes.
    pub fn new(session: Session, sim: Simulation<Fixed>) -> Self {
        let mut lockstep = Self {
            session,
            sim,
            queued: BTreeMap::new(),
            history: History::new(DEFAULT_HISTORY, DEFAULT_HISTORY_BYTES),
            last_hash: None,
            welcomed: false,
            awaiting: None,
            built: None,
            checkpoint_asked: None,
            next_input: None,
            investigation: None,
            ended: None,
            inputs: InputStats::default(),
            commands: crate::ignore_commands,
            ahead: None,
            sync_check: None,
            sync_failures: Vec::new(),
            just_confirmed: Vec::new(),
        };
        lockstep.welcome_if_welcomed();
        lockstep
    }

    /// Keeps the last `ticks` ticks (at least 1) for dump and checkpoint requests, instead of
    /// [`DEFAULT_HISTORY`]: more for peers that may run far ahead of the slowest. The frames
    /// are kept, and a save every [`crate::KEYFRAME_EVERY`] ticks.
    #[must_use]
    pub fn with_history(mut self, ticks: usize) -> Self {
        self.history = History::new(ticks, self.history.max_bytes());
        self
    }

    /// Keeps the history's saves within `bytes` together, instead of
    /// [`crate::DEFAULT_HISTORY_BYTES`]: past it the oldest go (the newest is always kept),
    /// and requests for the ticks they covered go unanswered.
    #[must_use]
    pub fn with_history_bytes(mut self, bytes: usize) -> Self {
        self.history = History::new(self.history.len(), bytes);
        self
    }

    /// The bytes the history's saves hold together (parts shared between them counted once).
    pub fn history_bytes(&self) -> usize {
        self.history.bytes()
    }

    /// Hands every player's command to `rule` before each step (by default commands change
    /// nothing): the game's own deterministic code, the same on every peer and in every
    /// re-simulation. Set it before the first frame is applied.
    #[must_use]
    pub fn with_commands(mut self, rule: CommandRule) -> Self {
        self.commands = rule;
        self
    }

    /// Plays ahead of the frames: the world steps the tick of each input as soon as it is
    /// pushed, the other players' inputs guessed ([`RepeatForces`] unless
    /// [`Lockstep::with_predictor`] says otherwise), and goes back and steps again whenever a
    /// frame turns out otherwise. Hashes, checkpoints and dumps are of confirmed ticks only.
    /// Off by default; a spectator never predicts.
    #[must_use]
    pub fn with_prediction(mut self, options: Prediction) -> Self {
        let predictor: Box<dyn Predictor> = Box::new(RepeatForces);
        self.ahead = Some(Ahead::new(options, predictor));
        self
    }

    /// Guesses the other players' inputs with `predictor`, turning prediction on (with the
    /// default [`Prediction`]) if it is off.
    #[must_use]
    pub fn with_predictor(mut self, predictor: impl Predictor + 'static) -> Self {
        match &mut self.ahead {
            Some(ahead) => ahead.set_predictor(Box::new(predictor)),
            None => self.ahead = Some(Ahead::new(Prediction::default(), Box::new(predictor))),
        }
        self
    }

    /// A check mode for the game's pipeline (GGRS's SyncTest): after every confirmed tick,
    /// goes back `depth` ticks (at least 1; [`springlock_sim::DEFAULT_SYNC_TEST_DEPTH`] is 8)
    /// and steps the same frames again, and reports a tick whose hash differs the second time
    /// as [`Event::SyncTestFailed`]: state that a save misses, which rollback would turn into
    /// a desync. Costs `depth` steps a tick: for development and tests.
    #[must_use]
    pub fn with_sync_test(mut self, depth: u16) -> Self {
        self.sync_check = Some(SyncCheck::new(depth));
        self
    }

    /// How this peer predicts; `None` if it does not.
    pub fn prediction(&self) -> Option<Prediction> {
        self.ahead.as_ref().map(Ahead::options)
    }

    /// What prediction did so far (all zero without it).
    pub fn prediction_stats(&self) -> PredictionStats {
        self.ahead.as_ref().map(Ahead::stats).unwrap_or_default()
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }
    /// The session, to fetch dumps or leave.
    pub fn session_mut(&mut self) -> &mut Session {
        &mut self.session
    }
    /// Swaps in a new session after a reconnect (joining or joined); frames already applied
    /// are skipped, and the new welcome's checkpoint is restored if it is ahead of us.
    pub fn replace_session(&mut self, session: Session) {
        self.reset_derived();
        self.session = session;
        self.ended = None;
        self.welcomed = false;
        self.welcome_if_welcomed();
    }
    /// The simulation, as the game draws it: at [`Lockstep::predicted_tick`] with
    /// prediction, at [`Lockstep::next_tick`] without.
    pub fn sim(&self) -> &Simulation<Fixed> {
        &self.sim
    }
    /// The simulation, writable: for tests that perturb a peer. Changing the world outside a
    /// frame makes this peer desync from the others; a game changes it only through inputs.
    /// With prediction, a change to the world drawn is undone by the next rollback (or, if
    /// every guess until its tick is confirmed was right, kept). Attach no columns while
    /// predicting or in the sync-check mode: the saves kept would no longer load.
    pub fn sim_mut(&mut self) -> &mut Simulation<Fixed> {
        &mut self.sim
    }
    /// The tick whose frame is applied next: every tick before it is confirmed.
    pub fn next_tick(&self) -> Tick {
        match self.ahead.as_ref().and_then(Ahead::first) {
            Some(first) => first.tick,
            None => self.sim.world().tick(),
        }
    }
    /// The tick the world the game draws is at: [`Lockstep::next_tick`] plus the ticks
    /// predicted past it.
    pub fn predicted_tick(&self) -> Tick {
        self.sim.world().tick()
    }
    /// The world after the last confirmed tick, at [`Lockstep::next_tick`]: what every peer
    /// agrees on, the same as [`Lockstep::sim`]'s world without prediction.
    pub fn confirmed_world(&self) -> &World<Fixed> {
        let first = self.ahead.as_ref().and_then(Ahead::first);
        first.map_or(self.sim.world(), |p| p.before.world())
    }

    /// What the last rollback moved in the world the game drew, taken once: each node's move
    /// at the tick that was on screen, for a renderer to ease out ([`crate::Smoothing`]).
    /// `None` without prediction, or when nothing was rolled back since it was last taken;
    /// a checkpoint or a resync, which replace the world, leave none.
    pub fn take_correction(&mut self) -> Option<Correction> {
        self.ahead.as_mut().and_then(Ahead::take_correction)
    }
    /// Whether this peer is still getting to the match's present: restoring a checkpoint or
    /// re-simulating frames older than the welcome.
    pub fn catching_up(&self) -> bool {
        let Some(welcome) = self.session.welcome() else {
            return true;
        };
        self.awaiting.is_some() || self.next_tick() < welcome.next_tick
    }
    /// What became of the forces in the frames this peer applied (since it was made; frames
    /// before a checkpoint it joined from are not among them): applied, dropped by the
    /// ownership rule ([`crate::Owners`]), or void.
    pub fn input_stats(&self) -> InputStats {
        self.inputs
    }
    /// The hash after the last applied frame.
    pub fn last_hash(&self) -> Option<(Tick, u64)> {
        self.last_hash
    }
    /// Every tick the last [`Lockstep::update`] confirmed, in the order it confirmed them,
    /// each with its hash: all of them when it applied several frames, and, after a resync,
    /// the ticks re-simulated from the checkpoint again, with their new hashes.
    pub fn confirmed_hashes(&self) -> &[(Tick, u64)] {
        &self.just_confirmed
    }

    /// The tick whose input this peer owes now, if any: one per applied frame, for the tick
    /// `input_delay` after it, once caught up. A game loop that runs faster than the tick rate
    /// sees `None` between frames; one that runs slower owes several, oldest first:
    /// `while let Some(tick) = lockstep.wanted_input() { lockstep.push_input(decide(tick))?; }`
    /// Inputs for ticks before the next frame are no longer owed (the relay would only move
    /// them later), and none is ever owed twice, across a rejoin too. None is owed while the
    /// connection is closed.
    pub fn wanted_input(&self) -> Option<Tick> {
        let last = self.last_wanted()?;
        let next = self.next_input.map_or(last, |n| n.max(self.next_tick()));
        (next <= last).then_some(next)
    }

    /// Sends our input for [`Lockstep::wanted_input`]'s tick and returns that tick. Pushing
    /// when no input is wanted sends nothing: while catching up, or a second time for a tick
    /// (the relay would add both to the frame). Nor is anything sent while the connection is
    /// closed, or forces past the relay's limits, which it would reject.
    pub fn push_input(&mut self, input: impl Into<Input>) -> Result<Tick, InputError> {
        let input = input.into();
        if self.session.is_closed() {
            return Err(InputError::Closed);
        }
        let Some(tick) = self.wanted_input() else {
            if self.spectating() {
                return Err(InputError::Spectating);
            }
            return Err(match self.next_input {
                Some(next) if !self.catching_up() => InputError::AlreadySent(Tick(next.0 - 1)),
                _ => InputError::CatchingUp,
            });
        };
        if let Some(welcome) = self.session.welcome() {
            let checked = welcome.limits.check(tick, &input);
            checked.map_err(InputError::OverLimit)?;
        }
        if let Some(ahead) = &mut self.ahead {
            ahead.own_input(tick, &input);
        }
        self.session.send_input(tick, input);
        self.next_input = Some(tick.plus(1));
        // Our input shows at once: its tick is stepped now (within the update's steps).
        self.predict();
        Ok(tick)
    }

    /// After a desync that put this peer in the minority (its world is not the match's any
    /// more), asks the relay for the majority's newest confirmed checkpoint: the world
    /// rewinds to it when it comes ([`Transfer::Resync`]), re-simulates the frames after it, and
    /// plays on in agreement, its hashes counted again. The relay grants it once per name in
    /// a match ([`crate::Rejection::CannotResync`] otherwise). Inputs already sent stay sent.
    pub fn resync(&mut self) {
        self.session.resync();
    }

    /// Whether this peer watches: it owes no inputs.
    pub fn spectating(&self) -> bool {
        self.session
            .welcome()
            .is_some_and(|w| w.role == Role::Spectator)
    }

    /// The latest tick an input is owed for: the input delay after the next frame. None while
    /// the connection is closed: nothing could be sent.
    fn last_wanted(&self) -> Option<Tick> {
        if self.catching_up() || self.spectating() || self.session.is_closed() {
            return None;
        }
        let next = self.next_tick();
        Some(next.plus(u64::from(self.session.input_delay(next))))
    }

    /// Polls the session and applies up to `max_steps` ready frames; returns every event
    /// (frames included, after they were applied), and an [`Event::DesyncReport`] once both
    /// sides' dumps of a desync are in. [`Event::Ended`] comes from the update that applies
    /// the last frame received before it, so a peer behind the relay plays to the end: the
    /// session is closed by then, but frames are still applied until that event.
    pub fn update(&mut self, max_steps: usize) -> Vec<Event> {
        self.just_confirmed.clear();
        let mut events = self.session.poll();
        if let Some(i) = events.iter().position(|e| matches!(e, Event::Ended(_))) {
            self.ended = Some(events.remove(i));
        }
        let mut reports = Vec::new();
        for e in &events {
            match e {
                Event::Welcome(_) => self.welcome_if_welcomed(),
                Event::Frame(tick, inputs) if *tick >= self.next_tick() => {
                    self.queued.insert(*tick, inputs.clone());
                }
                Event::Desync(desync) => self.investigate(desync),
                Event::Transfer(transfer) => reports.extend(self.settle(transfer)),
                Event::InputMoved {
                    requested,
                    scheduled,
                } => {
                    if let Some(ahead) = &mut self.ahead {
                        ahead.moved(*requested, *scheduled);
                    }
                }
                _ => {}
            }
        }
        for _ in 0..max_steps {
            let next = self.next_tick();
            if self.awaiting.is_some() {
                break;
            }
            let Some(inputs) = self.queued.remove(&next) else {
                break;
            };
            self.confirm(next, inputs);
        }
        if let Some(ahead) = &mut self.ahead {
            ahead.refill();
            let behind = self.predict();
            if behind > 0
                && let Some(ahead) = &mut self.ahead
            {
                ahead.capped();
                events.push(Event::PredictionCapped { behind });
            }
        }
        events.extend(self.sync_failures.drain(..).map(Event::SyncTestFailed));
        events.extend(
            reports
                .into_iter()
                .map(|r| Event::DesyncReport(Box::new(r))),
        );
        let more = self.awaiting.is_none() && self.queued.contains_key(&self.next_tick());
        if !more && let Some(ended) = self.ended.take() {
            // The match is over at its last frame: nothing guessed past it stands.
            self.reset_derived();
            events.push(ended);
        }
        events
    }

    /// Settles one message of the saved-state exchange; a dump may complete the desync
    /// report.
    fn settle(&mut self, transfer: &Transfer) -> Option<crate::DesyncReport> {
        match transfer {
            Transfer::DumpRequested(tick) => self.answer_dump_request(*tick),
            Transfer::Dump(player, tick, bytes) => return self.evidence(*player, *tick, bytes),
            Transfer::CheckpointRequested(tick) => self.answer_checkpoint_request(*tick),
            Transfer::Checkpoint { tick, hash, bytes } if self.awaiting == Some(*tick) => {
                self.restore(*tick, *hash, bytes);
            }
            Transfer::Fallback(checkpoint) => self.fall_back(*checkpoint),
            Transfer::Resync(checkpoint) => self.rewind_to(*checkpoint),
            _ => {}
        }
        None
    }

    /// Takes in the welcome, once the session has it: where to start from.
    fn welcome_if_welcomed(&mut self) {
        if self.welcomed {
            return;
        }
        let Some(welcome) = self.session.welcome() else {
            return;
        };
        self.welcomed = true;
        let checkpoint = welcome.checkpoint;
        self.await_checkpoint(checkpoint);
    }
}
