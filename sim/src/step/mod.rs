//! The step: a fixed, user-configured pipeline of effects (the thesis's modules).
//!
//! A step reads top to bottom: clear forces, then each effect in order (force effects, the
//! integrator, post-step effects), then the clock advances and pending external forces are
//! dropped. Every effect is a [`Effect`] behind a trait object, built-in or the user's own.

mod collide;
mod destruction;
mod external;
mod gravity;
mod integrate;
#[cfg(feature = "fixtures")]
mod perturb;
mod springs;

pub use collide::Collisions;
pub use destruction::Destruction;
pub use external::ExternalForces;
pub use gravity::Gravity;
pub use integrate::{ExplicitEuler, SymplecticEuler};
#[cfg(feature = "fixtures")]
pub use perturb::Perturb;
pub use springs::{SpringForces, pair_force};

use crate::{EffectState, Error, Scalar, Vec3, World};
use serde::{Deserialize, Serialize};

/// Where in a step an effect runs. A pipeline lists its effects in non-decreasing stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Stage {
    /// Adds to the force accumulator: springs, gravity, collision response, inputs.
    Forces,
    /// Turns forces into motion.
    Integrate,
    /// Reacts to the new state: destruction, splitting.
    PostStep,
}

/// One stage of the pipeline: the thesis's `IEffect`.
///
/// An effect may keep per-node or per-structure data in columns it attaches in
/// [`Effect::attach`]; its `apply` must be deterministic (no clocks, no hash-map iteration, no
/// unseeded randomness) for the world to stay in lockstep.
pub trait Effect<S: Scalar>: Send {
    /// A name, unique within a pipeline, for replacing and reporting.
    fn name(&self) -> &str;
    /// When it runs.
    fn stage(&self) -> Stage;
    /// Prepares the world for this effect, e.g. attaches its columns (or finds them again, as
    /// after a restore). Called once, when a [`crate::Simulation`] is made.
    fn attach(&mut self, world: &mut World<S>) -> Result<(), Error> {
        let _ = world;
        Ok(())
    }
    /// Runs the effect for one step.
    fn apply(&mut self, world: &mut World<S>);
    /// What this effect keeps in its own fields that decides the future (a counter, a
    /// timer), for [`crate::Simulation::save`]; `None`, the default, is nothing, as for every
    /// built-in effect. Such state is also outside the hash, snapshots and checkpoints (a late
    /// joiner lacks it), so a column is the better home; an effect that keeps it here must
    /// take it back in [`Effect::load_state`], or a rollback changes its future. Scratch
    /// rebuilt every step (a broad phase's buffers) needs neither.
    fn save_state(&self) -> Option<EffectState> {
        None
    }
    /// Takes back what [`Effect::save_state`] returned when the save was made.
    fn load_state(&mut self, state: Option<&EffectState>) {
        let _ = state;
    }
}

/// The ordered list of effects that makes up a step.
pub struct Pipeline<S: Scalar> {
    effects: Vec<Box<dyn Effect<S>>>,
}

impl<S: Scalar> Default for Pipeline<S> {
    fn default() -> Self {
        Self {
            effects: Vec::new(),
        }
    }
}

impl<S: Scalar> std::fmt::Debug for Pipeline<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl<S: Scalar> Pipeline<S> {
    /// An empty pipeline: a step only clears forces and advances the clock.
    pub fn new() -> Self {
        Self::default()
    }

    /// The default pipeline: springs, gravity `g` (zero for none), external forces, then
    /// symplectic Euler.
    pub fn standard(g: Vec3<S>) -> Self {
        Self::from_effects(vec![
            Box::new(SpringForces),
            Box::new(Gravity::new(g)),
            Box::new(ExternalForces),
            Box::new(SymplecticEuler),
        ])
        .expect("the standard pipeline is ordered")
    }

    /// The thesis's pipeline: as [`Pipeline::standard`] but with explicit Euler.
    pub fn thesis(g: Vec3<S>) -> Self {
        let mut p = Self::standard(g);
        p.replace("symplectic-euler", Box::new(ExplicitEuler))
            .expect("the standard pipeline has an integrator");
        p
    }

    /// A pipeline of the given effects, in order.
    pub fn from_effects(effects: Vec<Box<dyn Effect<S>>>) -> Result<Self, Error> {
        let mut p = Self::new();
        for e in effects {
            p.push(e)?;
        }
        Ok(p)
    }

    /// Appends an effect; it must not belong to an earlier stage than the last one.
    pub fn push(&mut self, effect: Box<dyn Effect<S>>) -> Result<(), Error> {
        self.insert(self.effects.len(), effect)
    }

    /// Inserts an effect at `index`, keeping stages in order and names unique.
    pub fn insert(&mut self, index: usize, effect: Box<dyn Effect<S>>) -> Result<(), Error> {
        let index = index.min(self.effects.len());
        self.check_fits(index, index, effect.as_ref())?;
        self.effects.insert(index, effect);
        Ok(())
    }

    /// Inserts an effect just before the one named `before`.
    pub fn insert_before(&mut self, before: &str, effect: Box<dyn Effect<S>>) -> Result<(), Error> {
        let index = self.index_of(before)?;
        self.insert(index, effect)
    }

    /// Replaces the effect named `name`, returning the old one.
    pub fn replace(
        &mut self,
        name: &str,
        effect: Box<dyn Effect<S>>,
    ) -> Result<Box<dyn Effect<S>>, Error> {
        let index = self.check_replace(name, effect.as_ref())?;
        Ok(std::mem::replace(&mut self.effects[index], effect))
    }

    /// Whether `effect` may be appended.
    pub(crate) fn check_push(&self, effect: &dyn Effect<S>) -> Result<(), Error> {
        self.check_fits(self.effects.len(), self.effects.len(), effect)
    }

    /// Where `effect` would replace the effect named `name`, if it may.
    pub(crate) fn check_replace(&self, name: &str, effect: &dyn Effect<S>) -> Result<usize, Error> {
        let index = self.index_of(name)?;
        self.check_fits(index, index + 1, effect)?;
        Ok(index)
    }

    /// Removes the effect named `name`.
    pub fn remove(&mut self, name: &str) -> Result<Box<dyn Effect<S>>, Error> {
        let index = self.index_of(name)?;
        Ok(self.effects.remove(index))
    }

    /// The effects' names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.effects.iter().map(|e| e.name())
    }

    pub(crate) fn effects(&self) -> &[Box<dyn Effect<S>>] {
        &self.effects
    }

    pub(crate) fn effects_mut(&mut self) -> &mut [Box<dyn Effect<S>>] {
        &mut self.effects
    }

    fn index_of(&self, name: &str) -> Result<usize, Error> {
        self.effects
            .iter()
            .position(|e| e.name() == name)
            .ok_or_else(|| Error::NoSuchEffect(name.to_owned()))
    }

    /// Whether `effect` may stand between `effects[..before]` and `effects[after..]`.
    fn check_fits(&self, before: usize, after: usize, effect: &dyn Effect<S>) -> Result<(), Error> {
        let clash = |other: &dyn Effect<S>, effect: &dyn Effect<S>| Error::EffectOrder {
            effect: effect.name().to_owned(),
            stage: effect.stage(),
            after: other.name().to_owned(),
            after_stage: other.stage(),
        };
        let others = self.effects[..before].iter().chain(&self.effects[after..]);
        if let Some(same) = others.clone().find(|e| e.name() == effect.name()) {
            return Err(Error::EffectExists {
                name: same.name().to_owned(),
            });
        }
        if let Some(prev) = before.checked_sub(1).map(|i| &self.effects[i])
            && prev.stage() > effect.stage()
        {
            return Err(clash(prev.as_ref(), effect));
        }
        if let Some(next) = self.effects.get(after)
            && effect.stage() > next.stage()
        {
            return Err(clash(effect, next.as_ref()));
        }
        Ok(())
    }
}
