//! The number type a world is built on.
//!
//! The engine is written once, generic over [`Scalar`], as the thesis's engine was templated over
//! `float` and `double`. Only [`Fixed`] is deterministic: its arithmetic is integer arithmetic
//! with one defined result on every platform. `f32` and `f64` exist to reproduce the thesis's
//! measurements and to price determinism.

mod fixed;
mod float;
mod trig;

pub use self::fixed::Fixed;
#[cfg(feature = "fixtures")]
pub use self::fixed::{hypot3_bits, isqrt_u128, recip_bits};

use core::fmt::{Debug, Display};
use core::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A real-number type the simulation can run on.
///
/// The operators are total: they never panic. For [`Fixed`] they wrap (two's complement), in
/// debug and release alike; wrapping addition is associative, which is what makes force sums
/// independent of node and spring order.
pub trait Scalar:
    Copy
    + PartialEq
    + PartialOrd
    + Debug
    + Display
    + Default
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + Serialize
    + DeserializeOwned
{
    /// Zero.
    const ZERO: Self;
    /// One.
    const ONE: Self;
    /// A short name for reports: `"fixed"`, `"f64"`, `"f32"`.
    const NAME: &'static str;

    /// The integer `n`.
    fn from_int(n: i32) -> Self;
    /// `num / den`, rounded toward zero for [`Fixed`]; zero when `den` is zero.
    fn from_ratio(num: i64, den: i64) -> Self;
    /// The nearest value to `x` (saturating for [`Fixed`], NaN giving zero). Meant for setting scenes up and for
    /// tests: the conversion is exact and platform independent, but keep it out of the step.
    fn from_f64(x: f64) -> Self;
    /// The value as an `f64`, for rendering and reports; never fed back into the simulation.
    fn to_f64(self) -> f64;
    /// The exact bits, widened to 64, for hashing.
    fn to_hash_bits(self) -> u64;

    /// `self / rhs`; zero when `rhs` is zero, so the step can never trap.
    fn div(self, rhs: Self) -> Self;
    /// `1 / self`; zero for zero.
    fn recip(self) -> Self;
    /// The square root; zero for zero and negative input.
    fn sqrt(self) -> Self;
    /// `sqrt(x² + y² + z²)` without intermediate overflow or precision loss, the length of a
    /// spring or vector.
    fn hypot3(x: Self, y: Self, z: Self) -> Self;
    /// `hypot3(x, y, z)` and its reciprocal, the same values as computed apart: what every
    /// spring needs. [`Fixed`] skips the sign work: a length is never negative.
    #[inline(always)]
    fn hypot3_recip(x: Self, y: Self, z: Self) -> (Self, Self) {
        let len = Self::hypot3(x, y, z);
        (len, len.recip())
    }
    /// How `sqrt(x² + y² + z²)` compares with `limit`, exactly for [`Fixed`] (no root taken):
    /// the contact and breaking tests.
    fn cmp_hypot3(x: Self, y: Self, z: Self, limit: Self) -> core::cmp::Ordering;
    /// The smallest `e` with `2^e >= self`, for a positive value: sizes grid cells.
    fn ceil_log2(self) -> i32;
    /// `floor(self / 2^e)`, saturating: the index of the grid cell of size `2^e` holding `self`.
    fn floor_div_pow2(self, e: i32) -> i64;
    /// Sine and cosine of an angle in radians.
    fn sin_cos(self) -> (Self, Self);
    /// The absolute value.
    fn abs(self) -> Self {
        if self < Self::ZERO { -self } else { self }
    }
    /// `self`, raised to `floor` if below it (named apart from `Ord::max`, which [`Fixed`] has).
    fn at_least(self, floor: Self) -> Self {
        if floor > self { floor } else { self }
    }
    /// `self`, lowered to `ceiling` if above it.
    fn at_most(self, ceiling: Self) -> Self {
        if ceiling < self { ceiling } else { self }
    }
}
