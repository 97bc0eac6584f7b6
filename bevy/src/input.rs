//! The game's input for the tick, pushed whenever one is owed.

use crate::{MatchEvent, Springlock};
use bevy::ecs::message::MessageWriter;
use bevy::ecs::resource::Resource;
use bevy::ecs::system::ResMut;
use springlock_net::Input;

/// What this player does now: the game's input systems fill it in `FixedUpdate`, in
/// [`crate::SpringlockSet::Input`]. It is sent for every tick an input is owed for: its
/// forces are held, sent again each tick until the game changes them, while its command is
/// sent once, with the first tick's input, and then cleared.
#[derive(Resource, Clone, Debug, Default, PartialEq, Eq)]
pub struct TickInput(pub Input);

impl std::ops::Deref for TickInput {
    type Target = Input;
    fn deref(&self) -> &Input {
        &self.0
    }
}

impl std::ops::DerefMut for TickInput {
    fn deref_mut(&mut self) -> &mut Input {
        &mut self.0
    }
}

/// Sends the input for each tick owed (with prediction, each is stepped at once).
pub(crate) fn push(
    mut springlock: Option<ResMut<Springlock>>,
    mut input: ResMut<TickInput>,
    mut events: MessageWriter<MatchEvent>,
) {
    let Some(lockstep) = springlock.as_mut().and_then(|s| s.lockstep()) else {
        return;
    };
    while lockstep.wanted_input().is_some() {
        match lockstep.push_input(input.0.clone()) {
            Ok(_) => input.command.clear(),
            Err(why) => {
                events.write(MatchEvent::InputNotSent(why));
                break;
            }
        }
    }
}
