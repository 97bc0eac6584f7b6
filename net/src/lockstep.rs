//! The lockstep loop done for the game: apply each frame's forces, step, hash, report.
//!
//! The game pushes its inputs and reads positions; [`Lockstep`] owns the
//! [`springlock_sim::Simulation`], applies frames strictly in tick order (catching up at full
//! speed after a late join or a rejoin), keeps recent snapshots so it can answer the relay's
//! dump requests, and passes every other event on.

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
    /// `(tick, snapshot after that tick's frame)`, newest last.
    history: VecDeque<(Tick, Snapshot<Fixed>)>,
    history_len: usize,
    last_hash: Option<(Tick, u64)>,
}

impl Lockstep {
    /// Keeps `sim` (built from the match settings, at tick 0) in step with the session's frames.
    pub fn new(session: Session, sim: Simulation<Fixed>) -> Self {
        Self {
            session,
            sim,
            queued: BTreeMap::new(),
            history: VecDeque::new(),
            history_len: DEFAULT_HISTORY,
            last_hash: None,
        }
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }
    /// The session, to fetch dumps or leave.
    pub fn session_mut(&mut self) -> &mut Session {
        &mut self.session
    }
    /// Swaps in a new session after a reconnect; frames already applied are skipped.
    pub fn replace_session(&mut self, session: Session) {
        self.session = session;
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
    /// Whether frames older than the match's present are still being re-simulated.
    pub fn catching_up(&self) -> bool {
        self.next_tick() < self.session.welcome().next_tick
    }
    /// The hash after the last applied frame.
    pub fn last_hash(&self) -> Option<(Tick, u64)> {
        self.last_hash
    }

    /// Sends our input: it applies `input_delay` ticks after the next frame.
    pub fn push_input(&mut self, forces: Vec<Force>) {
        let tick = self
            .next_tick()
            .plus(u32::from(self.session.welcome().input_delay));
        self.session.send_input(tick, forces);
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
                    if let Some((_, snap)) = self.history.iter().find(|(t, _)| t == tick) {
                        let bytes = snap.to_bytes();
                        self.session.upload_dump(*tick, bytes);
                    }
                }
                _ => {}
            }
        }
        for _ in 0..max_steps {
            let next = self.next_tick();
            let Some(inputs) = self.queued.remove(&next) else {
                break;
            };
            self.apply(next, &inputs);
        }
        events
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
        let hash = self.sim.state_hash();
        self.last_hash = Some((tick, hash));
        self.session.report_hash(tick, hash);
        self.history.push_back((tick, self.sim.snapshot()));
        while self.history.len() > self.history_len {
            self.history.pop_front();
        }
    }
}

/// The first difference between two uploaded dumps: which node, which field, both values.
pub fn diff_dumps(a: &[u8], b: &[u8]) -> Result<Option<Difference>, springlock_sim::Error> {
    Ok(Snapshot::<Fixed>::from_bytes(a)?.first_difference(&Snapshot::from_bytes(b)?))
}
