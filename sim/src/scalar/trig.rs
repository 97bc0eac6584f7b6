//! Sine and cosine in integer arithmetic, for deterministic rotations of [`super::Fixed`] values.
//!
//! The angle is reduced to `[-π/4, π/4]` against a 64-fraction-bit π/2, then both functions are
//! evaluated as Taylor series (Horner form) in Q2.62. The truncation error of the series is
//! below 2⁻⁴⁴ on that interval, far under the 2⁻³² resolution of the result.

/// floor(π/2 · 2⁶⁴).
const HALF_PI_Q64: i128 = 28_976_077_832_308_491_369;
/// 1.0 in Q2.62.
const ONE_Q62: i128 = 1 << 62;

fn mul_q62(a: i128, b: i128) -> i128 {
    (a * b) >> 62
}

/// `1 - x²/(n(n+1)) · (1 - x²/((n+2)(n+3)) · (…))` for the given denominators, innermost last.
fn horner(x2: i128, denominators: &[i128]) -> i128 {
    denominators
        .iter()
        .rev()
        .fold(ONE_Q62, |acc, &den| ONE_Q62 - mul_q62(x2, acc) / den)
}

/// Q2.62 to Q32.32, rounding to nearest.
fn to_q32(v: i128) -> i64 {
    ((v + (1 << 29)) >> 30) as i64
}

/// `(sin a, cos a)` for an angle `a` in radians, all as Q32.32 bits.
pub(super) fn sin_cos_q32(angle: i64) -> (i64, i64) {
    let x = i128::from(angle) << 32;
    let quadrant = (x + HALF_PI_Q64 / 2).div_euclid(HALF_PI_Q64);
    let r = (x - quadrant * HALF_PI_Q64) >> 2;
    let r2 = mul_q62(r, r);
    let sin = mul_q62(r, horner(r2, &[6, 20, 42, 72, 110, 156]));
    let cos = horner(r2, &[2, 12, 30, 56, 90, 132, 182]);
    let (s, c) = (to_q32(sin), to_q32(cos));
    match quadrant.rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(bits: i64, want: f64) -> bool {
        let got = bits as f64 / 4_294_967_296.0;
        (got - want).abs() < 4.0 / 4_294_967_296.0
    }

    #[test]
    fn matches_float_sin_cos_over_many_turns() {
        for i in -4000..=4000 {
            let a = i as f64 * 0.0123;
            let bits = (a * 4_294_967_296.0) as i64;
            let exact = bits as f64 / 4_294_967_296.0;
            let (s, c) = sin_cos_q32(bits);
            assert!(close(s, exact.sin()), "sin({exact}) = {s}");
            assert!(close(c, exact.cos()), "cos({exact}) = {c}");
        }
    }

    #[test]
    fn exact_at_zero() {
        assert_eq!(sin_cos_q32(0), (0, 1 << 32));
    }

    #[test]
    fn extreme_angles_do_not_panic() {
        for a in [i64::MIN, i64::MIN + 1, i64::MAX, -1, 1] {
            let (s, c) = sin_cos_q32(a);
            assert!(s.abs() <= 1 << 32 && c.abs() <= 1 << 32);
        }
    }
}
