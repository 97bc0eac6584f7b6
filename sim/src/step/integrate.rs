//! Integrators: the thesis's explicit Euler, and symplectic Euler, the stable default.

use super::{Effect, Stage};
use crate::{Scalar, Vec3, World, parallel};
use rayon::prelude::*;

/// The thesis's explicit Euler (`EffectEulerMove`): the position moves with the *old* velocity.
///
/// `x += v dt; v += F/m dt`. It adds energy to every oscillation, so stiff springs blow up
/// at time steps that [`SymplecticEuler`] takes in its stride; kept to reproduce the thesis.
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
        euler(world, Order::PositionFirst);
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
        euler(world, Order::VelocityFirst);
    }
}

/// Which of the two Euler updates comes first: the only difference between the variants.
#[derive(Clone, Copy, PartialEq)]
enum Order {
    PositionFirst,
    VelocityFirst,
}

fn euler<S: Scalar>(world: &mut World<S>, order: Order) {
    let dt = world.dt;
    let k = world.nodes.kinematics_mut();
    let len = k.pos.len();
    if parallel::parts(len) == 1 {
        return euler_part(k.pos, k.vel, k.force, k.inv_mass, dt, order);
    }
    let chunk = parallel::part_len(len);
    k.pos
        .par_chunks_mut(chunk)
        .zip(k.vel.par_chunks_mut(chunk))
        .zip(k.force.par_chunks(chunk))
        .zip(k.inv_mass.par_chunks(chunk))
        .for_each(|(((x, v), f), w)| euler_part(x, v, f, w, dt, order));
}

/// One part of the nodes: each node on its own, so any split gives the same bits.
fn euler_part<S: Scalar>(
    pos: &mut [Vec3<S>],
    vel: &mut [Vec3<S>],
    force: &[Vec3<S>],
    inv_mass: &[S],
    dt: S,
    order: Order,
) {
    let nodes = pos.iter_mut().zip(vel.iter_mut()).zip(force).zip(inv_mass);
    for (((x, v), &f), &w) in nodes {
        let dv = f * w * dt;
        if order == Order::PositionFirst {
            *x += *v * dt;
            *v += dv;
        } else {
            *v += dv;
            *x += *v * dt;
        }
    }
}
