//! The match as a resource: a session joining, then the lockstep built from its welcome.

use bevy::ecs::resource::Resource;
use bevy::platform::cell::SyncCell;
use springlock_net::{Lockstep, Session, Welcome};
use std::sync::atomic::{AtomicU64, Ordering};

/// How the game makes its lockstep once welcomed: the world built from the welcome's
/// settings, with the game's options (prediction, commands, history). An error ends the
/// match for this peer ([`MatchEvent::Disconnected`](crate::MatchEvent) is not sent: the
/// [`MatchEvent::BuildFailed`](crate::MatchEvent::BuildFailed) says why).
pub type Build = Box<dyn FnOnce(Session, &Welcome) -> anyhow::Result<Lockstep> + Send>;

/// The match this app plays. Insert one ([`Springlock::join`]) and the plugin drives it; a
/// new one replaces the match (a rejoin, say): the status, the input and the mirrored
/// entities start again with it.
///
/// A `Lockstep` is used from one system at a time, so it is held in a [`SyncCell`]:
/// systems reach it through `ResMut<Springlock>`.
#[derive(Resource)]
pub struct Springlock {
    phase: SyncCell<Phase>,
    /// Which match this is: a resource replaced in place is not `Added`, so the plugin tells
    /// a new match (a rejoin) from the last by this.
    generation: u64,
}

/// The next [`Springlock::generation`].
static GENERATIONS: AtomicU64 = AtomicU64::new(0);

pub(crate) enum Phase {
    /// Waiting for the welcome.
    Joining(Box<Session>, Build),
    /// Welcomed, the world built.
    Playing(Box<Lockstep>),
    /// The build failed, and took the session with it (or is running: it owns the session).
    Failed,
}

impl Springlock {
    /// A match joined by `session` (as [`Session::join`] returns it, still joining); once
    /// welcomed, `build` makes the lockstep from the session and the welcome.
    pub fn join(
        session: Session,
        build: impl FnOnce(Session, &Welcome) -> anyhow::Result<Lockstep> + Send + 'static,
    ) -> Self {
        Self::new(Phase::Joining(Box::new(session), Box::new(build)))
    }

    /// A match already welcomed, its lockstep made.
    pub fn playing(lockstep: Lockstep) -> Self {
        Self::new(Phase::Playing(Box::new(lockstep)))
    }

    fn new(phase: Phase) -> Self {
        Self {
            phase: SyncCell::new(phase),
            generation: GENERATIONS.fetch_add(1, Ordering::Relaxed),
        }
    }

    /// The lockstep, once welcomed: its world to read (`sim().world()`), its session.
    pub fn lockstep(&mut self) -> Option<&mut Lockstep> {
        match self.phase.get() {
            Phase::Playing(lockstep) => Some(lockstep),
            _ => None,
        }
    }

    pub(crate) fn phase(&mut self) -> &mut Phase {
        self.phase.get()
    }

    /// Which match this is: every `Springlock` made has its own.
    pub(crate) fn generation(&self) -> u64 {
        self.generation
    }
}
