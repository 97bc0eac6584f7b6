//! The thesis's measurements (section 3.2): deformation, energy, momentum, angular momentum.
//!
//! They are computed in the world's own scalar, as the thesis computed them in float and
//! double, and read the state without changing it. Float sums follow storage order.

use crate::{Scalar, Vec3, World};

impl<S: Scalar> World<S> {
    /// The thesis's deformation `d`: the mean over springs of `(|x_a - x_b| - l) / l`, signed, so
    /// stretched and compressed springs can cancel. Zero for no springs.
    pub fn deformation(&self) -> S {
        self.mean_strain(|strain| strain)
    }

    /// The mean over springs of `|(|x_a - x_b| - l) / l|`: like [`World::deformation`], but
    /// compression and stretch cannot cancel.
    pub fn mean_abs_strain(&self) -> S {
        self.mean_strain(S::abs)
    }

    fn mean_strain(&self, f: impl Fn(S) -> S) -> S {
        let (n, s) = (&self.nodes, &self.springs);
        let total = s
            .ends
            .iter()
            .zip(&s.rest)
            .fold(S::ZERO, |sum, (&[a, b], &rest)| {
                let len = (n.pos[b as usize] - n.pos[a as usize]).length();
                sum + f((len - rest).div(rest))
            });
        total.div(S::from_ratio(s.len() as i64, 1))
    }

    /// Total kinetic energy `Σ ½ m v²`.
    pub fn kinetic_energy(&self) -> S {
        let n = &self.nodes;
        let twice = n
            .vel
            .iter()
            .zip(&n.mass)
            .fold(S::ZERO, |e, (&v, &m)| e + m * v.dot(v));
        twice * S::from_ratio(1, 2)
    }

    /// Total momentum `Σ m v`.
    pub fn momentum(&self) -> Vec3<S> {
        let n = &self.nodes;
        n.vel
            .iter()
            .zip(&n.mass)
            .fold(Vec3::ZERO, |p, (&v, &m)| p + v * m)
    }

    /// Total angular momentum about `point`: `Σ (x - point) × m v`.
    pub fn angular_momentum(&self, point: Vec3<S>) -> Vec3<S> {
        let n = &self.nodes;
        (0..n.len()).fold(Vec3::ZERO, |l, i| {
            l + (n.pos[i] - point).cross(n.vel[i] * n.mass[i])
        })
    }

    /// The sum of the force accumulator over all nodes: exactly zero after internal forces
    /// alone, for [`crate::Fixed`].
    pub fn total_force(&self) -> Vec3<S> {
        self.nodes.force.iter().fold(Vec3::ZERO, |t, &f| t + f)
    }
}
