//! Integrators: the thesis's explicit Euler, and symplectic Euler, the stable default.

use super::{Effect, Stage};
use crate::{Mobility, Scalar, Vec3, World, parallel};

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
        return euler_part(k.pos, k.vel, (k.force, k.inv_mass, k.mobility), dt, order);
    }
    let chunk = parallel::part_len(len);
    let parts = k.pos.chunks_mut(chunk).zip(k.vel.chunks_mut(chunk));
    let inputs = k.force.chunks(chunk).zip(k.inv_mass.chunks(chunk));
    let parts = parts.zip(inputs).zip(k.mobility.chunks(chunk));
    parallel::each(parts.collect(), |(((x, v), (f, w)), m)| {
        euler_part(x, v, (f, w, m), dt, order)
    });
}

/// One part of the nodes: each node on its own, so any split gives the same bits. Static
/// nodes stay put; kinematic ones have an inverse mass of zero, so forces leave their
/// velocity as it is.
fn euler_part<S: Scalar>(
    pos: &mut [Vec3<S>],
    vel: &mut [Vec3<S>],
    (force, inv_mass, mobility): (&[Vec3<S>], &[S], &[Mobility]),
    dt: S,
    order: Order,
) {
    let nodes = pos.iter_mut().zip(vel.iter_mut());
    let inputs = force.iter().zip(inv_mass).zip(mobility);
    for ((x, v), ((&f, &w), &m)) in nodes.zip(inputs) {
        if m == Mobility::Static {
            continue;
        }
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
