//! What the tests keep of an app's match: every event it saw, in order.

use bevy::prelude::*;
use springlock_bevy::MatchEvent;
use springlock_net::Tick;

/// Every event the app saw, in order.
#[derive(Resource, Default)]
pub struct Seen(pub Vec<MatchEvent>);

/// Records the app's events into [`Seen`] (in `Update`).
pub fn record(mut events: MessageReader<MatchEvent>, mut seen: ResMut<Seen>) {
    seen.0.extend(events.read().cloned());
}

/// The ticks confirmed, with their hashes, in the order they were.
pub fn confirmed(seen: &[MatchEvent]) -> Vec<(Tick, u64)> {
    let ticks = seen.iter().filter_map(|e| match e {
        MatchEvent::TickConfirmed { tick, hash } => Some((*tick, *hash)),
        _ => None,
    });
    ticks.collect()
}
