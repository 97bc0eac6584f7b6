//! The plugin: its resources, its message, and where its systems run.

use crate::{MatchEvent, MatchStatus, SpringLines, TickInput, advance, input, mirror};
use bevy::app::{App, FixedUpdate, Plugin, Update};
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::{IntoScheduleConfigs, SystemSet};
use springlock_net::Smoothing;

/// Drives the app's [`crate::Springlock`] match from the fixed timestep (set to the match's
/// tick rate once welcomed) and mirrors its world into entities. It stays in the app as a
/// resource: `max_steps` and `smoothing` (from the next match on) may be changed there;
/// `mirror` is read once, when the plugin is added.
#[derive(Resource, Clone, Debug)]
pub struct SpringlockPlugin {
    /// The most frames one fixed step applies: a peer far behind (a late join re-simulating)
    /// catches up over several steps, and each frame of the game stays short.
    pub max_steps: usize,
    /// Whether to mirror the world into [`crate::MirroredNode`] entities and
    /// [`SpringLines`]: off for a bot or server that draws nothing.
    pub mirror: bool,
    /// How the mirror draws between ticks and eases out a rollback's jumps.
    pub smoothing: Smoothing,
}

impl Default for SpringlockPlugin {
    fn default() -> Self {
        Self {
            max_steps: 64,
            mirror: true,
            smoothing: Smoothing::default(),
        }
    }
}

/// The plugin's systems in order, each fixed step; the game's input systems go in
/// [`SpringlockSet::Input`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SpringlockSet {
    /// The relay's messages taken in, ready frames confirmed, predicted ticks stepped, and
    /// [`MatchEvent`]s written (`FixedUpdate`).
    Advance,
    /// The game fills [`TickInput`] from the world as it now stands (`FixedUpdate`).
    Input,
    /// The input sent for each tick owed (`FixedUpdate`).
    Push,
    /// The world mirrored into entities, once per redraw (`Update`).
    Mirror,
}

impl Plugin for SpringlockPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.clone())
            .init_resource::<TickInput>()
            .init_resource::<MatchStatus>()
            .add_message::<MatchEvent>()
            .configure_sets(
                FixedUpdate,
                (
                    SpringlockSet::Advance,
                    SpringlockSet::Input,
                    SpringlockSet::Push,
                )
                    .chain(),
            )
            .add_systems(
                FixedUpdate,
                (
                    advance::advance.in_set(SpringlockSet::Advance),
                    input::push.in_set(SpringlockSet::Push),
                ),
            );
        if self.mirror {
            app.init_resource::<SpringLines>()
                .init_resource::<mirror::Mirror>()
                .add_systems(Update, mirror::mirror.in_set(SpringlockSet::Mirror));
        }
    }
}
