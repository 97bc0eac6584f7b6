//! Integrators: the seed's explicit Euler, and symplectic Euler, the stable default.

use super::{Effect, Stage};
use crate::{Scalar, World};

/// The seed's explicit Euler (`EffectEulerMove`): the position moves with the *old* velocity.
///
/// `x += v dt; v += F/m dt`. It adds energy to every oscillation, so stiff springs blow up
/// at time steps that [`SymplecticEuler`] takes in its stride; kept to reproduce the seed.
#[derive(Clone, Copy, Debug, Default)]
pub struct ExplicitEuler;

/// Symplectic (semi-implicit) Euler: the velocity is updated first and moves the position.
///
/// `v += F/m dt; x += v dt`. Same cost as explicit Euler, but energy stays bounded for an
/// undamped spring as long as `dt < 2 / ω`.
#[derive(Clone, Copy, Debug, Default)]
pub struct SymplecticEuler;

impl<S: Scalar> Effect<S> for ExplicitEuler {
    fn name(&self) -> &str {
        "explicit-euler"
    }
    fn stage(&self) -> Stage {
        Stage::Integrate
    }
    fn apply(&mut self, world: &mut World<S>) {
        let dt = world.dt;
        let k = world.nodes.kinematics_mut();
        for (((x, v), &f), &w) in k
            .pos
            .iter_mut()
            .zip(k.vel.iter_mut())
            .zip(k.force)
            .zip(k.inv_mass)
        {
            *x += *v * dt;
            *v += f * w * dt;
        }
    }
}

impl<S: Scalar> Effect<S> for SymplecticEuler {
    fn name(&self) -> &str {
        "symplectic-euler"
    }
    fn stage(&self) -> Stage {
        Stage::Integrate
    }
    fn apply(&mut self, world: &mut World<S>) {
        let dt = world.dt;
        let k = world.nodes.kinematics_mut();
        for (((x, v), &f), &w) in k
            .pos
            .iter_mut()
            .zip(k.vel.iter_mut())
            .zip(k.force)
            .zip(k.inv_mass)
        {
            *v += f * w * dt;
            *x += *v * dt;
        }
    }
}
