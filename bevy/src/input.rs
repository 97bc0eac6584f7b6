//! The game's input for the tick, pushed whenever one is owed.

use crate::{MatchEvent, Springlock};
use bevy::ecs::message::MessageWriter;
use bevy::ecs::resource::Resource;
use bevy::ecs::system::ResMut;
use springlock_net::{Input, InputError};

/// What this player does now: the game's input systems fill it in `FixedUpdate`, in
/// [`crate::SpringlockSet::Input`]. It is sent for every tick an input is owed for: its
/// forces are held, sent again each tick until the game changes them, while its command is
/// sent once, with the first tick's input, and then cleared. An input past the relay's limits
/// ([`springlock_net::Welcome::limits`]) is not sent: the tick goes empty, its command
/// dropped, and a [`MatchEvent::InputNotSent`] says why.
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

/// Sends the input for each tick owed (with prediction, each is stepped at once). Past the
/// relay's limits, the tick is sent empty instead and the command dropped: the player stays
/// in time, and the game hears of it.
pub(crate) fn push(
    mut springlock: Option<ResMut<Springlock>>,
    mut input: ResMut<TickInput>,
    mut events: MessageWriter<MatchEvent>,
) {
    let Some(lockstep) = springlock.as_mut().and_then(|s| s.lockstep()) else {
        return;
    };
    while lockstep.wanted_input().is_some() {
        let pushed = match lockstep.push_input(input.0.clone()) {
            Err(InputError::OverLimit(why)) => {
                events.write(MatchEvent::InputNotSent(InputError::OverLimit(why)));
                lockstep.push_input(Input::default())
            }
            pushed => pushed,
        };
        input.command.clear();
        if let Err(why) = pushed {
            events.write(MatchEvent::InputNotSent(why));
            break;
        }
    }
}
