//! springlock in Bevy: a match's [`Lockstep`](springlock_net::Lockstep) driven from the fixed
//! timestep, the game's input pushed when owed, and the world mirrored into entities to draw.
//!
//! The simulation lives in springlock, not in components: it is bit-exact by construction,
//! saved and rolled back by the lockstep, so nothing in the ECS needs a snapshot, and a
//! rollback changes no component of the game's own. The ECS sees what is drawn (a
//! [`MirroredNode`] entity per node, its `Transform` written every redraw, and the
//! [`SpringLines`]), the match's [`MatchEvent`]s and its [`MatchStatus`].
//!
//! ```no_run
//! use bevy::prelude::*;
//! use springlock_bevy::prelude::*;
//! use springlock_sim::{Fixed, Scalar, Vec3};
//!
//! fn main() {
//!     # let session: springlock_net::Session = unimplemented!();
//!     App::new()
//!         .add_plugins((MinimalPlugins, SpringlockPlugin::default()))
//!         // The match: a joining session, and how to build the world from its settings.
//!         .insert_resource(Springlock::join(session, |session, welcome| {
//!             let sim = my_world(&welcome.settings)?;
//!             Ok(Lockstep::new(session, sim).with_prediction(Prediction::default()))
//!         }))
//!         .add_systems(FixedUpdate, steer.in_set(SpringlockSet::Input))
//!         .add_systems(Update, log)
//!         .run();
//! }
//!
//! /// This tick's input: node 0 pushed up while the player is in the match's first half
//! /// minute. A game reads its keys or its AI here.
//! fn steer(status: Res<MatchStatus>, mut input: ResMut<TickInput>) {
//!     let up = Vec3::new(Fixed::ZERO, Fixed::from_int(5), Fixed::ZERO);
//!     input.forces = match status.predicted.0 < 30 * 60 {
//!         true => vec![Force::new(NodeId(0), up)],
//!         false => Vec::new(),
//!     };
//! }
//!
//! fn log(mut events: MessageReader<MatchEvent>) {
//!     for event in events.read() {
//!         println!("{event:?}");
//!     }
//! }
//! # fn my_world(_: &[u8]) -> anyhow::Result<springlock_sim::Simulation<springlock_sim::Fixed>> { todo!() }
//! ```
//!
//! One fixed step, in [`SpringlockSet`] order: **Advance** takes in what the relay sent,
//! confirms the frames that are ready and steps the predicted ticks, then writes the
//! [`MatchEvent`]s; **Input** is the game's (it fills [`TickInput`]); **Push** sends that
//! input for every tick one is owed. **Mirror** runs in `Update`, once per redraw.
#![forbid(unsafe_code)]

mod advance;
mod event;
mod input;
mod mirror;
mod plugin;
mod springlock;
mod status;

pub use event::MatchEvent;
pub use input::TickInput;
pub use mirror::{MirroredNode, SpringLines};
pub use plugin::{SpringlockPlugin, SpringlockSet};
pub use springlock::{Build, Springlock};
pub use status::MatchStatus;

/// What a game using the plugin names most.
pub mod prelude {
    pub use crate::{
        MatchEvent, MatchStatus, MirroredNode, SpringLines, Springlock, SpringlockPlugin,
        SpringlockSet, TickInput,
    };
    pub use springlock_net::{Force, Input, Lockstep, NodeId, PlayerId, Prediction, Tick};
}

/// The README's minimal app, compiled (with the `render` feature, which brings the window and
/// the keyboard) so that it stays true.
#[cfg(all(doctest, feature = "render"))]
#[doc = include_str!("../README.md")]
struct ReadmeApp;
