//! The lockstep loop done for the game: apply each frame's forces, step, hash, report.
//!
//! The game pushes its inputs and reads positions; [`Lockstep`] owns the
//! [`springlock_sim::Simulation`], applies frames strictly in tick order (catching up at full
//! speed after a late join or a rejoin), restores the match's checkpoint when it joins from
//! one (and checks its hash first), keeps recent snapshots so it can answer the relay's dump
//! and checkpoint requests, and passes every other event on.

use crate::{Event, Force, PlayerId, Session, Tick};
use springlock_sim::{Difference, Fixed, Simulation, Snapshot};
use std::collections::{BTreeMap, VecDeque};

/// How many past ticks' snapshots are kept for dump requests.
pub const DEFAULT_HISTORY: usize = 64;

/// A session and the simulation it keeps in step.
pub struct Lockstep {
    session: Session,
    sim: Simulation<Fixed>,
    /// Frames received but not yet applied, by tick.
    queued: BTreeMap<Tick, Vec<(PlayerId, Vec<Force>)>>,
    /// `(tick, hash, snapshot after that tick's frame)`, newest last.
    history: VecDeque<(Tick, u64, Snapshot<Fixed>)>,
    history_len: usize,
    last_hash: Option<(Tick, u64)>,
    /// The checkpoint to restore before any frame is applied.
    awaiting: Option<Tick>,
    /// The world as built, while a checkpoint may still have to be undone.
    built: Option<Snapshot<Fixed>>,
    /// A checkpoint asked of us for a tick we have not reached yet.
    checkpoint_asked: Option<Tick>,
    /// The tick our next input is for; set once we are caught up.
    next_input: Option<Tick>,
}

/// Why [`Lockstep::push_input`] sent nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum InputError {
    /// Still restoring a checkpoint or re-simulating: the match's present has not been reached,
    /// so there is no tick to play yet.
    #[error("catching up: no input is wanted yet")]
    CatchingUp,
    /// This tick's input has been sent; the next is wanted once the next frame is applied.
    #[error("the input for {0} was sent already")]
    AlreadySent(Tick),
}

impl Lockstep {
    /// Keeps `sim` (built from the match settings, at tick 0) in step with the session's
    /// frames, from the session's checkpoint if the welcome names one.
    pub fn new(session: Session, sim: Simulation<Fixed>) -> Self {
        let mut lockstep = Self {
            session,
            sim,
            queued: BTreeMap::new(),
            history: VecDeque::new(),
            history_len: DEFAULT_HISTORY,
            last_hash: None,
            awaiting: None,
            built: None,
            checkpoint_asked: None,
            next_input: None,
        };
        lockstep.await_checkpoint(lockstep.session.welcome().checkpoint);
        lockstep
    }

    /// Keeps snapshots of the last `ticks` ticks (at least 1) for dump and checkpoint
    /// requests, instead of [`DEFAULT_HISTORY`]: fewer for very large worlds, more for peers
    /// that run far behind the relay.
    #[must_use]
    pub fn with_history(mut self, ticks: usize) -> Self {
        self.history_len = ticks.max(1);
        self
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }
    /// The session, to fetch dumps or leave.
    pub fn session_mut(&mut self) -> &mut Session {
        &mut self.session
    }
    /// Swaps in a new session after a reconnect; frames already applied are skipped, and the
    /// new welcome's checkpoint is restored if it is ahead of us.
    pub fn replace_session(&mut self, session: Session) {
        self.session = session;
        self.await_checkpoint(self.session.welcome().checkpoint);
    }
    /// The simulation.
    pub fn sim(&self) -> &Simulation<Fixed> {
        &self.sim
    }
    /// The simulation, writable: for tests that perturb a peer. Changing the world outside a
    /// frame makes this peer desync from the others; a game changes it only through inputs.
    pub fn sim_mut(&mut self) -> &mut Simulation<Fixed> {
        &mut self.sim
    }
    /// The tick whose frame is applied next.
    pub fn next_tick(&self) -> Tick {
        Tick(self.sim.world().tick() as u32)
    }
    /// Whether this peer is still getting to the match's present: restoring a checkpoint or
    /// re-simulating frames older than the welcome.
    pub fn catching_up(&self) -> bool {
        self.awaiting.is_some() || self.next_tick() < self.session.welcome().next_tick
    }
    /// The hash after the last applied frame.
    pub fn last_hash(&self) -> Option<(Tick, u64)> {
        self.last_hash
    }

    /// The tick whose input this peer owes now, if any: one per applied frame, for the tick
    /// `input_delay` after it, once caught up. A game loop that runs faster than the tick rate
    /// sees `None` between frames; one that runs slower owes several, oldest first:
    /// `while let Some(tick) = lockstep.wanted_input() { lockstep.push_input(decide(tick))?; }`
    /// Inputs for ticks before the next frame are no longer owed (the relay would only move
    /// them later), and none is ever owed twice, across a rejoin too.
    pub fn wanted_input(&self) -> Option<Tick> {
        let last = self.last_wanted()?;
        let next = self.next_input.map_or(last, |n| n.max(self.next_tick()));
        (next <= last).then_some(next)
    }

    /// Sends our input for [`Lockstep::wanted_input`]'s tick and returns that tick. Pushing
    /// when no input is wanted sends nothing: while catching up, or a second time for a tick
    /// (the relay would add both to the frame).
    pub fn push_input(&mut self, forces: Vec<Force>) -> Result<Tick, InputError> {
        let Some(tick) = self.wanted_input() else {
            return Err(match self.next_input {
                Some(next) if !self.catching_up() => InputError::AlreadySent(Tick(next.0 - 1)),
                _ => InputError::CatchingUp,
            });
        };
        self.session.send_input(tick, forces);
        self.next_input = Some(tick.plus(1));
        Ok(tick)
    }

    /// The latest tick an input is owed for: `input_delay` after the next frame.
    fn last_wanted(&self) -> Option<Tick> {
        if self.catching_up() {
            return None;
        }
        let delay = u32::from(self.session.welcome().input_delay);
        Some(self.next_tick().plus(delay))
    }

    /// Polls the session and applies up to `max_steps` ready frames; returns every event
    /// (frames included, after they were applied).
    pub fn update(&mut self, max_steps: usize) -> Vec<Event> {
        let events = self.session.poll();
        for e in &events {
            match e {
                Event::Frame(tick, inputs) if *tick >= self.next_tick() => {
                    self.queued.insert(*tick, inputs.clone());
                }
                Event::DumpRequested(tick) => {
                    if let Some((_, _, snap)) = self.history.iter().find(|(t, ..)| t == tick) {
                        let bytes = snap.to_bytes();
                        self.session.upload_dump(*tick, &bytes);
                    }
                }
                Event::CheckpointRequested(tick) => self.answer_checkpoint_request(*tick),
                Event::Checkpoint { tick, hash, bytes } if self.awaiting == Some(*tick) => {
                    self.restore(*tick, *hash, bytes);
                }
                Event::Fallback(checkpoint) => self.fall_back(*checkpoint),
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
            self.apply(next, &inputs);
        }
        events
    }

    /// Waits for the checkpoint of `tick` if restoring it takes us forward.
    fn await_checkpoint(&mut self, tick: Option<Tick>) {
        let Some(tick) = tick.filter(|t| t.plus(1) > self.next_tick()) else {
            return;
        };
        self.awaiting = Some(tick);
        self.built.get_or_insert_with(|| self.sim.snapshot());
    }

    /// Restores the checkpoint of `tick` if it has the confirmed hash; otherwise goes back to
    /// the world as built and tells the relay, which falls back to an older checkpoint.
    fn restore(&mut self, tick: Tick, hash: u64, bytes: &[u8]) {
        let restored = Snapshot::<Fixed>::from_bytes(bytes)
            .and_then(|snap| self.sim.restore(&snap))
            .is_ok()
            && self.next_tick() == tick.plus(1)
            && self.sim.state_hash() == hash;
        self.awaiting = None;
        if restored {
            self.last_hash = Some((tick, hash));
            self.queued.retain(|&t, _| t > tick);
            return;
        }
        self.back_to_built();
        self.session.report_bad_checkpoint(tick);
        // Apply nothing until the relay says where to start instead.
        self.awaiting = Some(tick);
    }

    /// The relay discarded the checkpoint we disputed: wait for another, or start from 0.
    fn fall_back(&mut self, checkpoint: Option<Tick>) {
        self.awaiting = None;
        match checkpoint {
            Some(tick) => self.await_checkpoint(Some(tick)),
            None => self.back_to_built(),
        }
    }

    /// Undoes a checkpoint: the world as built from the settings, before any frame.
    fn back_to_built(&mut self) {
        if let Some(built) = &self.built {
            self.sim
                .restore(built)
                .expect("the world's own snapshot restores");
        }
    }

    /// Uploads our snapshot of `tick` now, or once we have applied its frame.
    fn answer_checkpoint_request(&mut self, tick: Tick) {
        if tick >= self.next_tick() {
            self.checkpoint_asked = Some(tick);
            return;
        }
        if let Some((_, hash, snap)) = self.history.iter().find(|(t, ..)| *t == tick) {
            let (hash, bytes) = (*hash, snap.to_bytes());
            self.session.upload_checkpoint(tick, hash, &bytes);
        }
    }

    fn apply(&mut self, tick: Tick, inputs: &[(PlayerId, Vec<Force>)]) {
        let world = self.sim.world_mut();
        for (_, forces) in inputs {
            for f in forces {
                // A push on a node that broke off and was removed is void on every peer alike.
                let _ = world.apply_force(f.node, f.vector());
            }
        }
        self.sim.step();
        self.built = None;
        let hash = self.sim.state_hash();
        self.last_hash = Some((tick, hash));
        self.session.report_hash(tick, hash);
        let snapshot = self.sim.snapshot();
        if self.checkpoint_asked == Some(tick) {
            self.checkpoint_asked = None;
            self.session
                .upload_checkpoint(tick, hash, &snapshot.to_bytes());
        }
        self.history.push_back((tick, hash, snapshot));
        while self.history.len() > self.history_len {
            self.history.pop_front();
        }
    }
}

/// The first difference between two uploaded dumps: which node, which field, both values.
pub fn diff_dumps(a: &[u8], b: &[u8]) -> Result<Option<Difference>, springlock_sim::Error> {
    Ok(Snapshot::<Fixed>::from_bytes(a)?.first_difference(&Snapshot::from_bytes(b)?))
}
