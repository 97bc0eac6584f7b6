//! Q32.32 fixed point on the `fixed` crate, with exact integer square root and reciprocal.

use super::{Scalar, trig};
use ::fixed::types::I32F32;
use core::fmt;
use core::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A Q32.32 fixed-point number: 32 integer bits, 32 fraction bits, in an `i64`.
///
/// Resolution 2⁻³² ≈ 2.3e-10 (a quarter of a nanometre, if the unit is the metre), range
/// ±2.1e9. Every operation has one result, bit for bit, on every platform:
/// - `+`, `-`, unary `-` and `*` wrap on overflow, in debug and release alike;
/// - `*` rounds toward negative infinity (as `fixed` does), so `-(a * b)` and `(-a) * b` may
///   differ by one ulp: compute a pair force once and apply it as `+f` and `-f`;
/// - [`Scalar::sqrt`], [`Scalar::hypot3`] and [`Scalar::recip`] return the floor of the exact
///   real result, computed in integers (by `isqrt_u128` and `recip_bits`, exposed for tests in
///   `exact` with the `fixtures` feature).
///
/// It serialises as its raw `i64` bits, so a snapshot restores it exactly.
#[derive(Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(transparent)]
pub struct Fixed(I32F32);

impl Fixed {
    /// The smallest positive value, 2⁻³².
    pub const ULP: Self = Self::from_bits(1);
    /// The largest value.
    pub const MAX: Self = Self::from_bits(i64::MAX);
    /// The smallest (most negative) value.
    pub const MIN: Self = Self::from_bits(i64::MIN);

    /// The number whose raw Q32.32 representation is `bits`.
    pub const fn from_bits(bits: i64) -> Self {
        Self(I32F32::from_bits(bits))
    }

    /// The raw Q32.32 representation: what crosses the wire and enters the hash.
    pub const fn to_bits(self) -> i64 {
        self.0.to_bits()
    }

    /// The underlying `fixed` value.
    pub const fn to_fixed(self) -> I32F32 {
        self.0
    }

    /// Wraps a `fixed` value.
    pub const fn from_fixed(value: I32F32) -> Self {
        Self(value)
    }
}

impl fmt::Debug for Fixed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl fmt::Display for Fixed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.0, f)
    }
}

impl Serialize for Fixed {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_i64(self.to_bits())
    }
}

impl<'de> Deserialize<'de> for Fixed {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        i64::deserialize(deserializer).map(Self::from_bits)
    }
}

impl Add for Fixed {
    type Output = Self;
    #[inline(always)]
    fn add(self, rhs: Self) -> Self {
        Self(self.0.wrapping_add(rhs.0))
    }
}

impl Sub for Fixed {
    type Output = Self;
    #[inline(always)]
    fn sub(self, rhs: Self) -> Self {
        Self(self.0.wrapping_sub(rhs.0))
    }
}

impl Mul for Fixed {
    type Output = Self;
    /// Bit for bit `I32F32::wrapping_mul`, as one 64×64→128 multiply and a shift (the `fixed`
    /// crate widens one operand first and pays for a 128×128 multiply).
    #[inline(always)]
    fn mul(self, rhs: Self) -> Self {
        Self::from_bits(((i128::from(self.to_bits()) * i128::from(rhs.to_bits())) >> 32) as i64)
    }
}

impl Neg for Fixed {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(self.0.wrapping_neg())
    }
}

impl AddAssign for Fixed {
    #[inline(always)]
    fn add_assign(&mut self, rhs: Self) {
        *self = *self + rhs;
    }
}

impl SubAssign for Fixed {
    #[inline(always)]
    fn sub_assign(&mut self, rhs: Self) {
        *self = *self - rhs;
    }
}

/// Saturates a non-negative integer result into the positive `i64` range.
fn saturate(bits: u128) -> i64 {
    i64::try_from(bits).unwrap_or(i64::MAX)
}

impl Scalar for Fixed {
    const ZERO: Self = Self::from_bits(0);
    const ONE: Self = Self::from_bits(1 << 32);
    const NAME: &'static str = "fixed";

    fn from_int(n: i32) -> Self {
        Self::from_bits(i64::from(n) << 32)
    }

    fn from_ratio(num: i64, den: i64) -> Self {
        if den == 0 {
            return Self::ZERO;
        }
        let q = (i128::from(num) << 32) / i128::from(den);
        Self::from_bits(q.clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64)
    }

    fn from_f64(x: f64) -> Self {
        if x.is_nan() {
            Self::ZERO
        } else {
            Self(I32F32::saturating_from_num(x))
        }
    }

    fn to_f64(self) -> f64 {
        self.0.to_num::<f64>()
    }

    fn to_hash_bits(self) -> u64 {
        self.to_bits() as u64
    }

    fn div(self, rhs: Self) -> Self {
        Self::from_ratio(self.to_bits(), rhs.to_bits())
    }

    #[inline]
    fn recip(self) -> Self {
        let bits = self.to_bits();
        let magnitude = recip_bits(bits.unsigned_abs());
        Self::from_bits(if bits < 0 { -magnitude } else { magnitude })
    }

    fn sqrt(self) -> Self {
        let bits = self.to_bits();
        if bits <= 0 {
            return Self::ZERO;
        }
        // sqrt(b / 2^32) * 2^32 = sqrt(b * 2^32).
        Self::from_bits(saturate(isqrt_u128((bits as u128) << 32)))
    }

    #[inline]
    fn hypot3(x: Self, y: Self, z: Self) -> Self {
        // The root of the squares' sum in Q64.64 is the length in Q32.32.
        Self::from_bits(hypot3_bits(x.to_bits(), y.to_bits(), z.to_bits()))
    }

    #[inline(always)]
    fn hypot3_recip(x: Self, y: Self, z: Self) -> (Self, Self) {
        // A length is never negative: its reciprocal needs no sign.
        let len = hypot3_bits(x.to_bits(), y.to_bits(), z.to_bits());
        (
            Self::from_bits(len),
            Self::from_bits(recip_bits(len as u64)),
        )
    }

    #[inline]
    fn cmp_hypot3(x: Self, y: Self, z: Self, limit: Self) -> core::cmp::Ordering {
        if limit < Self::ZERO {
            return core::cmp::Ordering::Greater;
        }
        // A signed 64 x 64 -> 128 multiply: no absolute value first, which compilers were
        // seen to route through vector registers. Every square fits (at most 2^126), and so
        // does the sum of three.
        let square = |v: i64| (i128::from(v) * i128::from(v)) as u128;
        let n = square(x.to_bits()) + square(y.to_bits()) + square(z.to_bits());
        n.cmp(&square(limit.to_bits()))
    }

    fn ceil_log2(self) -> i32 {
        let bits = self.to_bits().max(1) as u64;
        64 - (bits - 1).leading_zeros() as i32 - 32
    }

    #[inline]
    fn floor_div_pow2(self, e: i32) -> i64 {
        let shift = e + 32;
        if shift <= 0 {
            self.to_bits()
                .checked_shl((-shift) as u32)
                .unwrap_or(i64::MAX)
        } else {
            self.to_bits() >> shift.min(63)
        }
    }

    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = trig::sin_cos_q32(self.to_bits());
        (Self::from_bits(s), Self::from_bits(c))
    }
}

/// `floor(sqrt(n))`, exact for every `n`.
///
/// Fast path: an `f64` first guess, corrected with exact integer comparisons. The loops stop
/// only at the unique `g` with `g² <= n < (g+1)²`, so the result is the integer square root
/// whatever the guess was: the float only decides how many correction steps run (zero to two
/// on IEEE-754 hardware, whose `sqrt` is correctly rounded). Above 2^104 the guess may be far
/// off in ulps, so those roots are found digit by digit instead.
#[inline]
pub fn isqrt_u128(n: u128) -> u128 {
    if n >= 1 << 104 {
        return n.isqrt();
    }
    // The guess comes from the top 61-62 bits, scaled back by an exact power of two. Signed
    // i64 <-> f64 conversions are single instructions; unsigned and 128-bit ones are not.
    // The guess is within a relative 2^-52 of the root, which is below 2^52: off by two at most.
    let shift = ((128 - n.leading_zeros()).saturating_sub(62) + 1) & !1;
    let top = (n >> shift) as i64;
    let scale = f64::from_bits(u64::from(1023 + shift / 2) << 52);
    u128::from(corrected_root(n, floor_guess((top as f64).sqrt() * scale)))
}

/// `floor(sqrt(x² + y² + z²))`, exact for every `x`, `y`, `z`: the Q32.32 bits of the length
/// of the vector whose components have these bits.
///
/// As [`isqrt_u128`], an `f64` first guess corrected with exact integer comparisons, but the
/// guess comes from the components themselves (three conversions, three products, a root),
/// which costs fewer instructions than scaling the 128-bit sum down and back, and does not
/// wait for that sum. Below 2^104 the guess is within a relative 2^-50 of a root below 2^52:
/// off by four at most; above it, the sum's own root, saturated at `i64::MAX`.
#[inline]
pub fn hypot3_bits(x: i64, y: i64, z: i64) -> i64 {
    // A signed 64 x 64 -> 128 multiply (one instruction, where an absolute value first takes
    // three). Each square is at most 2^126, so the sum of three cannot overflow a u128.
    let square = |v: i64| (i128::from(v) * i128::from(v)) as u128;
    let n = square(x) + square(y) + square(z);
    if n >= 1 << 104 {
        return saturate(isqrt_u128(n));
    }
    // Below 2^104 every component is below 2^52: each converts to `f64` exactly, and the
    // root is below 2^52: no saturation.
    let (fx, fy, fz) = (x as f64, y as f64, z as f64);
    corrected_root(n, floor_guess((fx * fx + fy * fy + fz * fz).sqrt())) as i64
}

/// `floor(sqrt(n))` for `n < 2^104`, from a guess `g` near it. One product, then each step
/// moves `g` by one and its square by the difference of two squares, so the loops compare
/// with `n` but never multiply again.
#[inline(always)]
fn corrected_root(n: u128, mut g: u64) -> u64 {
    let mut square = u128::from(g) * u128::from(g);
    // (g - 1)² = g² - (2g - 1); g > 0 here, as 0² > n is false.
    while square > n {
        square -= (u128::from(g) << 1) - 1;
        g -= 1;
    }
    // (g + 1)² <= n  <=>  n - g² >= 2g + 1  <=>  n - g² > 2g.
    while n - square > u128::from(g) << 1 {
        square += (u128::from(g) << 1) + 1;
        g += 1;
    }
    g
}

/// About `floor(v)`, for `0 <= v <= 2^52`: a guess for the exact corrections, in four
/// instructions where `as` also pays for saturating NaN and overflow.
///
/// Adding `2^52 - 1/2` leaves a float whose unit in the last place is 1, so its bits less
/// those of 2^52 are `v - 1/2` rounded: `floor(v)`, unless `v` is within rounding error of an
/// integer. A rounded guess would be one too high half the time, and the correction's branch
/// on that mispredicted as often (about once a spring).
#[inline(always)]
fn floor_guess(v: f64) -> u64 {
    const TWO_TO_52: f64 = 4_503_599_627_370_496.0;
    let g = (v + (TWO_TO_52 - 0.5)).to_bits() as i64 - TWO_TO_52.to_bits() as i64;
    // Below 1/2 the sum stays under 2^52, and g is 0 or -1.
    g.max(0) as u64
}

/// `floor(2^64 / d)`, saturated at `i64::MAX`: the Q32.32 bits of `1 / x` where `d` are the
/// bits of `|x|`; 0 for `d = 0`.
///
/// Same method as [`isqrt_u128`]: an `f64` quotient as first guess, then exact integer
/// correction, so the result does not depend on the guess. Below 2^12 the quotient exceeds
/// 2^52, where `floor_guess` no longer applies, and above 2^63 the signed conversion does
/// not: those few are divided exactly (and only they can saturate).
#[inline]
pub fn recip_bits(d: u64) -> i64 {
    const ONE: u128 = 1 << 64;
    if !(1 << 12..=i64::MAX as u64).contains(&d) {
        return ONE.checked_div(u128::from(d)).map_or(0, saturate);
    }
    let mut g = floor_guess(18_446_744_073_709_551_616.0_f64 / d as i64 as f64);
    // One product; each step then moves it by `d`.
    let (d, mut product) = (u128::from(d), u128::from(g) * u128::from(d));
    while product > ONE {
        product -= d;
        g -= 1;
    }
    while ONE - product >= d {
        product += d;
        g += 1;
    }
    g as i64
}
