//! What happened in the match, as one Bevy message type in the order it happened.

use bevy::ecs::message::Message;
use springlock_net::{
    Desync, DesyncReport, Disconnect, EndReason, Event, InputError, Rejection, Tick, Welcome,
};

/// One thing that happened in the match, written in `FixedUpdate` (read them with a
/// `MessageReader<MatchEvent>` in `Update` or `FixedUpdate`).
///
/// Their order, which one reader sees as written: [`MatchEvent::Welcomed`] first, once (the
/// world is built by then); then, each fixed step, what the relay said (players coming and
/// going, input delays, desyncs, rejections), then one [`MatchEvent::TickConfirmed`] for
/// every tick its frame confirmed, in tick order with none skipped (a late joiner starts
/// after the checkpoint it joined from; after a resync, the ticks from the checkpoint on come
/// again with the match's hashes); [`MatchEvent::Ended`] or [`MatchEvent::Disconnected`]
/// come last, once every frame received is confirmed: nothing is confirmed after them.
#[derive(Message, Clone, Debug)]
#[non_exhaustive]
pub enum MatchEvent {
    /// Admitted: the slot, tick rate and settings; the world is built from them.
    Welcomed(Welcome),
    /// The world could not be built from the welcome ([`crate::Build`]'s error): this peer
    /// plays no more.
    BuildFailed(String),
    /// The frame of `tick` is applied and stepped, its state hashing to `hash`: the hash
    /// every peer of the match reports for that tick.
    TickConfirmed {
        /// The tick.
        tick: Tick,
        /// Its state hash.
        hash: u64,
    },
    /// The relay found the players' hashes differ at a tick.
    Desync(Desync),
    /// The desync traced to its first differing node and effect, from both sides' dumps.
    DesyncReport(Box<DesyncReport>),
    /// The relay rejected a message of ours; the match goes on.
    Rejected(Rejection),
    /// Our input for a tick was not sent (over the relay's limits, say); the match goes on.
    InputNotSent(InputError),
    /// Anything else the lockstep reported (players joining and leaving, the input delay
    /// changing, prediction capped): the net crate's own event.
    Other(Event),
    /// The match is over.
    Ended(EndReason),
    /// The connection is gone: the relay closed it, or it was lost. A rejoin is a new
    /// [`crate::Springlock`].
    Disconnected(Disconnect),
}

impl MatchEvent {
    /// The lockstep's event as the plugin reports it; frames are not reported here (the
    /// plugin reports each confirmed tick once it is stepped).
    pub(crate) fn from_lockstep(event: Event) -> Option<Self> {
        Some(match event {
            Event::Frame(..) | Event::Welcome(_) => return None,
            Event::Desync(desync) => Self::Desync(desync),
            Event::DesyncReport(report) => Self::DesyncReport(report),
            Event::Rejected(why) => Self::Rejected(why),
            Event::Ended(why) => Self::Ended(why),
            Event::Disconnected(why) => Self::Disconnected(why),
            other => Self::Other(other),
        })
    }

    /// Whether it ends the match for this peer: it comes after every tick confirmed.
    pub fn is_final(&self) -> bool {
        matches!(
            self,
            Self::Ended(_) | Self::Disconnected(_) | Self::BuildFailed(_)
        )
    }
}
