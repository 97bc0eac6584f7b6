//! Where the match stands, for a HUD: refreshed every fixed step.

use bevy::ecs::resource::Resource;
use springlock_net::{Lockstep, PlayerId, Role, Tick};
use std::collections::BTreeSet;
use std::time::Duration;

/// Where the match stands, as of the last fixed step.
#[derive(Resource, Clone, Debug, Default, PartialEq, Eq)]
pub struct MatchStatus {
    /// Our slot, once welcomed.
    pub player: Option<PlayerId>,
    /// Playing or watching, once welcomed.
    pub role: Option<Role>,
    /// Ticks per second, once welcomed (the fixed timestep runs at it).
    pub tick_rate: Option<u16>,
    /// The newest tick confirmed (its frame applied and its hash reported).
    pub confirmed: Option<Tick>,
    /// The tick the world drawn has stepped to: the next tick to confirm, or past it by the
    /// ticks predicted.
    pub predicted: Tick,
    /// Our round trip to the relay, as the relay last measured it.
    pub round_trip: Option<Duration>,
    /// Ticks between an applied frame and the tick of the input it calls for.
    pub input_delay: u16,
    /// Still joining, restoring a checkpoint or re-simulating: no input is owed yet.
    pub catching_up: bool,
    /// The players in the match (spectators are not listed).
    pub players: BTreeSet<PlayerId>,
    /// The tick of the match's desync, if the relay announced one.
    pub desync: Option<Tick>,
    /// The match is over for this peer (ended, closed, lost or never built).
    pub over: bool,
}

impl MatchStatus {
    /// Refreshes what the lockstep knows.
    pub(crate) fn refresh(&mut self, lockstep: &Lockstep) {
        let session = lockstep.session();
        self.confirmed = lockstep.last_hash().map(|(tick, _)| tick);
        self.predicted = lockstep.predicted_tick();
        self.round_trip = session.rtt();
        self.input_delay = session.input_delay(lockstep.next_tick());
        self.catching_up = lockstep.catching_up();
    }
}
