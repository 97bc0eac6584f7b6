//! A three-component vector over any [`Scalar`].

use crate::Scalar;
use core::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};
use serde::{Deserialize, Serialize};

/// A 3-D vector of scalars: positions, velocities and forces.
///
/// The simulation never touches `glam`; [`Vec3::to_glam`] is the boundary to the renderer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(bound = "S: Scalar")]
pub struct Vec3<S> {
    /// x component.
    pub x: S,
    /// y component.
    pub y: S,
    /// z component.
    pub z: S,
}

impl<S: Scalar> Vec3<S> {
    /// The zero vector.
    pub const ZERO: Self = Self {
        x: S::ZERO,
        y: S::ZERO,
        z: S::ZERO,
    };

    /// A vector from components.
    pub const fn new(x: S, y: S, z: S) -> Self {
        Self { x, y, z }
    }

    /// A vector from `f64` components, for building scenes (see [`Scalar::from_f64`]).
    pub fn from_f64(x: f64, y: f64, z: f64) -> Self {
        Self::new(S::from_f64(x), S::from_f64(y), S::from_f64(z))
    }

    /// A vector of integers.
    pub fn from_int(x: i32, y: i32, z: i32) -> Self {
        Self::new(S::from_int(x), S::from_int(y), S::from_int(z))
    }

    /// The dot product.
    #[inline(always)]
    pub fn dot(self, o: Self) -> S {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// The cross product.
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    /// The length, via [`Scalar::hypot3`].
    #[inline(always)]
    pub fn length(self) -> S {
        S::hypot3(self.x, self.y, self.z)
    }

    /// The length and its reciprocal (zero for the zero vector), via [`Scalar::hypot3_recip`].
    #[inline(always)]
    pub fn length_recip(self) -> (S, S) {
        S::hypot3_recip(self.x, self.y, self.z)
    }

    /// The unit vector in this direction, or zero for the zero vector.
    pub fn normalized(self) -> Self {
        let len = self.length();
        Self::new(self.x.div(len), self.y.div(len), self.z.div(len))
    }

    /// The vector as `f32`s for rendering.
    pub fn to_glam(self) -> glam::Vec3 {
        glam::Vec3::new(
            self.x.to_f64() as f32,
            self.y.to_f64() as f32,
            self.z.to_f64() as f32,
        )
    }

    /// The vector as `f64`s for reports.
    pub fn to_f64(self) -> [f64; 3] {
        [self.x.to_f64(), self.y.to_f64(), self.z.to_f64()]
    }
}

impl<S: Scalar> Add for Vec3<S> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl<S: Scalar> Sub for Vec3<S> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl<S: Scalar> Neg for Vec3<S> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}

impl<S: Scalar> Mul<S> for Vec3<S> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, k: S) -> Self {
        Self::new(self.x * k, self.y * k, self.z * k)
    }
}

impl<S: Scalar> AddAssign for Vec3<S> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<S: Scalar> SubAssign for Vec3<S> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
