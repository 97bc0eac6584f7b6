//! `f32` and `f64` as scalars: the thesis's own number types, not deterministic across orders.

use super::Scalar;

macro_rules! float_scalar {
    ($t:ty, $name:literal) => {
        impl Scalar for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NAME: &'static str = $name;

            fn from_int(n: i32) -> Self {
                n as $t
            }
            fn from_ratio(num: i64, den: i64) -> Self {
                if den == 0 {
                    0.0
                } else {
                    (num as f64 / den as f64) as $t
                }
            }
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            fn to_f64(self) -> f64 {
                f64::from(self)
            }
            fn to_hash_bits(self) -> u64 {
                u64::from(self.to_bits())
            }
            fn div(self, rhs: Self) -> Self {
                if rhs == 0.0 { 0.0 } else { self / rhs }
            }
            fn recip(self) -> Self {
                if self == 0.0 { 0.0 } else { 1.0 / self }
            }
            fn sqrt(self) -> Self {
                if self > 0.0 { <$t>::sqrt(self) } else { 0.0 }
            }
            fn hypot3(x: Self, y: Self, z: Self) -> Self {
                (x * x + y * y + z * z).sqrt()
            }
            fn cmp_hypot3(x: Self, y: Self, z: Self, limit: Self) -> core::cmp::Ordering {
                let n = x * x + y * y + z * z;
                if limit < 0.0 {
                    core::cmp::Ordering::Greater
                } else {
                    n.partial_cmp(&(limit * limit))
                        .unwrap_or(core::cmp::Ordering::Greater)
                }
            }
            fn ceil_log2(self) -> i32 {
                let mut e = self.log2().ceil() as i32;
                while (2.0 as $t).powi(e) < self {
                    e += 1;
                }
                e
            }
            fn floor_div_pow2(self, e: i32) -> i64 {
                (self / (2.0 as $t).powi(e)).floor() as i64
            }
            fn sin_cos(self) -> (Self, Self) {
                <$t>::sin_cos(self)
            }
        }
    };
}

float_scalar!(f32, "f32");
float_scalar!(f64, "f64");
