//! The fixed-point scalar: exact roots, total (never panicking) arithmetic, and conversions.

use proptest::prelude::*;
use springlock_sim::exact::{hypot3_bits, isqrt_u128, recip_bits};
use springlock_sim::{Fixed, Scalar};

/// The length's bits the slow way: the integer root of the exact sum of squares, saturated.
fn exact_length(x: i64, y: i64, z: i64) -> i64 {
    let sq = |v: i64| u128::from(v.unsigned_abs()).pow(2);
    i64::try_from((sq(x) + sq(y) + sq(z)).isqrt()).unwrap_or(i64::MAX)
}

/// The reciprocal's bits the slow way: `floor(2^64 / d)`, saturated.
fn exact_recip(d: u64) -> i64 {
    i64::try_from((1u128 << 64) / u128::from(d)).unwrap_or(i64::MAX)
}

fn fx(bits: i64) -> Fixed {
    Fixed::from_bits(bits)
}

/// The edges of the float-guided paths, where the guess is at its least exact or the path
/// changes: sums of squares just below, at and above 2^104, the zero vector, lengths about a
/// spring's, reciprocals about 2^12 and 2^63.
#[test]
fn roots_and_reciprocals_are_exact_at_the_edges_of_their_fast_paths() {
    // x² + y² + z² from just below 2^104 to above it: 2^52 - k with a small y lands there.
    let top = 1i64 << 52;
    for (x, y, z) in [
        (top - 1, 0, 0),
        (top - 1, 1 << 26, 0),
        (top - 1, 1 << 27, 1 << 27),
        (top - 2, 3 << 26, 0),
        (top, 0, 0),
        (top, 1, 1),
        (top - (1 << 20), 1 << 40, 1 << 40),
        (0, 0, 0),
        (1, 0, 0),
        (-1, -1, -1),
        (1 << 32, 0, 0),
        (3 << 31, -(5 << 30), 7 << 29),
        (i64::MIN, i64::MIN, i64::MIN),
        (i64::MAX, i64::MIN, 0),
    ] {
        assert_eq!(
            hypot3_bits(x, y, z),
            exact_length(x, y, z),
            "({x}, {y}, {z})"
        );
        let (fx3, fy3, fz3) = (fx(x), fx(y), fx(z));
        let len = Fixed::hypot3(fx3, fy3, fz3);
        assert_eq!(
            Fixed::hypot3_recip(fx3, fy3, fz3),
            (len, len.recip()),
            "({x}, {y}, {z})"
        );
    }
    for n in [
        (1u128 << 104) - 1,
        1 << 104,
        (1 << 104) + 1,
        (1 << 104) - (1 << 53),
    ] {
        assert_eq!(isqrt_u128(n), n.isqrt(), "{n}");
    }
    let edges = [0u64, 1, 2, 3, 4095, 4096, 4097, 1 << 32, (1 << 52) + 1];
    let high = [
        i64::MAX as u64 - 1,
        i64::MAX as u64,
        1 << 63,
        (1 << 63) + 1,
        u64::MAX,
    ];
    for d in edges.into_iter().chain(high) {
        let want = if d == 0 { 0 } else { exact_recip(d) };
        assert_eq!(recip_bits(d), want, "{d}");
    }
}

proptest! {
    #[test]
    fn isqrt_is_the_exact_floor_root(n in any::<u128>()) {
        prop_assert_eq!(isqrt_u128(n), n.isqrt());
    }

    #[test]
    fn isqrt_is_exact_on_the_float_guided_range(n in 0u128..(1 << 104)) {
        prop_assert_eq!(isqrt_u128(n), n.isqrt());
    }

    #[test]
    fn isqrt_is_exact_near_perfect_squares(r in 0u64.., delta in -2i64..=2) {
        let n = (u128::from(r) * u128::from(r)).saturating_add_signed(i128::from(delta));
        prop_assert_eq!(isqrt_u128(n), n.isqrt());
    }

    #[test]
    fn hypot3_bits_is_the_exact_floor_root(x in any::<i64>(), y in any::<i64>(), z in any::<i64>()) {
        prop_assert_eq!(hypot3_bits(x, y, z), exact_length(x, y, z));
    }

    #[test]
    fn hypot3_bits_is_exact_on_the_float_guided_range(
        x in -(1i64 << 51)..(1 << 51),
        y in -(1i64 << 51)..(1 << 51),
        z in -(1i64 << 51)..(1 << 51),
    ) {
        prop_assert_eq!(hypot3_bits(x, y, z), exact_length(x, y, z));
    }

    #[test]
    fn hypot3_bits_is_exact_for_lengths_near_a_unit(
        x in -(3i64 << 32)..(3 << 32),
        y in -(3i64 << 32)..(3 << 32),
        z in -(3i64 << 32)..(3 << 32),
    ) {
        prop_assert_eq!(hypot3_bits(x, y, z), exact_length(x, y, z));
    }

    #[test]
    fn hypot3_bits_is_exact_just_below_the_float_guided_limit(
        x in ((1i64 << 52) - (1 << 44))..(1 << 52),
        y in -(1i64 << 20)..(1 << 20),
        z in -(1i64 << 20)..(1 << 20),
    ) {
        prop_assert_eq!(hypot3_bits(x, y, z), exact_length(x, y, z));
    }

    #[test]
    fn hypot3_recip_is_the_length_and_its_reciprocal(
        x in prop_oneof![any::<i64>(), -(4i64 << 32)..(4 << 32), -4i64..4],
        y in prop_oneof![any::<i64>(), -(4i64 << 32)..(4 << 32), -4i64..4],
        z in prop_oneof![any::<i64>(), -(4i64 << 32)..(4 << 32), -4i64..4],
    ) {
        let (x, y, z) = (fx(x), fx(y), fx(z));
        let len = Fixed::hypot3(x, y, z);
        prop_assert_eq!(Fixed::hypot3_recip(x, y, z), (len, len.recip()));
    }

    #[test]
    fn recip_is_the_exact_floor_quotient(d in 1u64..) {
        prop_assert_eq!(recip_bits(d), exact_recip(d));
    }

    #[test]
    fn recip_is_exact_around_the_float_guided_range_s_ends(
        d in prop_oneof![1u64..(1 << 14), (i64::MAX as u64 - (1 << 14))..=(i64::MAX as u64 + (1 << 14))],
    ) {
        prop_assert_eq!(recip_bits(d), exact_recip(d));
    }

    #[test]
    fn recip_is_exact_for_short_and_typical_lengths(d in 1u64..(1 << 40)) {
        prop_assert_eq!(recip_bits(d), exact_recip(d));
    }

    #[test]
    fn hypot3_is_the_exact_floor_length(x in any::<i64>(), y in any::<i64>(), z in any::<i32>()) {
        let sq = |v: i64| u128::from(v.unsigned_abs()).pow(2);
        let want = (sq(x) + sq(y) + sq(i64::from(z))).isqrt().min(i64::MAX as u128) as i64;
        prop_assert_eq!(Fixed::hypot3(fx(x), fx(y), fx(i64::from(z))).to_bits(), want);
    }

    #[test]
    fn distance_comparison_is_exact(x in any::<i64>(), y in any::<i64>(), z in any::<i32>(), limit in any::<i64>()) {
        let sq = |v: i64| u128::from(v.unsigned_abs()).pow(2);
        let n = sq(x) + sq(y) + sq(i64::from(z));
        let want = if limit < 0 { std::cmp::Ordering::Greater } else { n.cmp(&sq(limit)) };
        prop_assert_eq!(Fixed::cmp_hypot3(fx(x), fx(y), fx(i64::from(z)), fx(limit)), want);
        // And agrees with the exact length wherever the limit is a whole number of ulps.
        let len = Fixed::hypot3(fx(x), fx(y), fx(i64::from(z)));
        if limit >= 0 && len < Fixed::MAX {
            prop_assert_eq!(len < fx(limit), want.is_lt());
        }
    }

    #[test]
    fn grid_cells_are_exact_floors(bits in any::<i64>(), e in -31i32..40) {
        let want = i128::from(bits).div_euclid(1i128 << (e + 32)) as i64;
        prop_assert_eq!(fx(bits).floor_div_pow2(e), want);
    }

    #[test]
    fn cell_sizes_are_the_next_power_of_two(bits in 1i64..) {
        let e = fx(bits).ceil_log2();
        prop_assert!(i128::from(bits) <= 1i128 << (e + 32));
        prop_assert!(e == -32 || i128::from(bits) > 1i128 << (e + 31));
    }

    #[test]
    fn arithmetic_wraps_instead_of_panicking(a in any::<i64>(), b in any::<i64>()) {
        let (x, y) = (fx(a), fx(b));
        prop_assert_eq!((x + y).to_bits(), a.wrapping_add(b));
        prop_assert_eq!((x - y).to_bits(), a.wrapping_sub(b));
        prop_assert_eq!((-x).to_bits(), a.wrapping_neg());
        let product = (i128::from(a) * i128::from(b)) >> 32;
        prop_assert_eq!((x * y).to_bits(), product as i64);
        // Division, reciprocal and roots are total too.
        let _ = (x.div(y), x.recip(), x.sqrt(), x.sin_cos());
    }

    #[test]
    fn multiplication_is_the_fixed_crates_wrapping_mul(a in any::<i64>(), b in any::<i64>()) {
        let want = fixed::types::I32F32::from_bits(a).wrapping_mul(fixed::types::I32F32::from_bits(b));
        prop_assert_eq!((fx(a) * fx(b)).to_fixed(), want);
    }

    #[test]
    fn addition_is_associative_so_force_sums_ignore_order(a in any::<i64>(), b in any::<i64>(), c in any::<i64>()) {
        prop_assert_eq!((fx(a) + fx(b)) + fx(c), fx(a) + (fx(b) + fx(c)));
    }
}

#[test]
fn roots_and_reciprocals_of_simple_values() {
    assert_eq!(Fixed::from_int(9).sqrt(), Fixed::from_int(3));
    assert_eq!(Fixed::from_int(4).recip(), Fixed::from_ratio(1, 4));
    assert_eq!(Fixed::from_int(-4).recip(), Fixed::from_ratio(-1, 4));
    assert_eq!(
        Fixed::hypot3(Fixed::from_int(2), Fixed::from_int(3), Fixed::from_int(6)),
        Fixed::from_int(7)
    );
    assert_eq!(Fixed::ZERO.recip(), Fixed::ZERO);
    assert_eq!(Fixed::from_int(-1).sqrt(), Fixed::ZERO);
    assert_eq!(Fixed::ULP.recip(), Fixed::MAX, "1/ulp saturates");
    assert_eq!(Fixed::ONE.div(Fixed::ZERO), Fixed::ZERO);
}

#[test]
fn ratios_round_toward_zero() {
    assert_eq!(Fixed::from_ratio(1, 3).to_bits(), (1i64 << 32) / 3);
    assert_eq!(Fixed::from_ratio(-1, 3).to_bits(), -((1i64 << 32) / 3));
    assert_eq!(Fixed::from_ratio(5, 0), Fixed::ZERO);
    assert_eq!(Fixed::from_ratio(i64::MAX, 1), Fixed::MAX, "saturates");
}

#[test]
fn multiplication_rounds_toward_negative_infinity() {
    // 1.5 ulp is not representable: -(a*b) and (-a)*b differ by one ulp.
    let (a, b) = (Fixed::from_bits(3), Fixed::from_ratio(1, 2));
    assert_eq!((a * b).to_bits(), 1);
    assert_eq!(((-a) * b).to_bits(), -2);
}

#[test]
fn float_conversions_are_exact_where_representable() {
    assert_eq!(Fixed::from_f64(0.25), Fixed::from_ratio(1, 4));
    assert_eq!(Fixed::from_f64(-3.5).to_f64(), -3.5);
    assert_eq!(Fixed::from_f64(f64::NAN), Fixed::ZERO);
    assert_eq!(Fixed::from_f64(1e300), Fixed::MAX);
}

#[test]
fn serialises_as_raw_bits() {
    let x = Fixed::from_bits(-123_456_789_012);
    let config = bincode::config::standard()
        .with_fixed_int_encoding()
        .with_little_endian();
    let bytes = bincode::serde::encode_to_vec(x, config).unwrap();
    assert_eq!(bytes, (-123_456_789_012i64).to_le_bytes());
    let (back, _): (Fixed, usize) = bincode::serde::decode_from_slice(&bytes, config).unwrap();
    assert_eq!(back, x);
}

#[test]
fn distance_comparison_is_exact_at_the_ends_of_i64() {
    use std::cmp::Ordering::{Equal, Greater, Less};
    let (min, max, zero) = (fx(i64::MIN), fx(i64::MAX), Fixed::ZERO);
    // (2^63)^2 against (2^63 - 1)^2: the largest square, just past the largest limit.
    assert_eq!(Fixed::cmp_hypot3(min, zero, zero, max), Greater);
    assert_eq!(Fixed::cmp_hypot3(min, min, min, max), Greater);
    assert_eq!(Fixed::cmp_hypot3(max, zero, zero, max), Equal);
    assert_eq!(Fixed::cmp_hypot3(zero, -max, zero, max), Equal);
    assert_eq!(
        Fixed::cmp_hypot3(fx(-1), fx(-1), fx(i64::MIN + 1), max),
        Greater
    );
    assert_eq!(Fixed::cmp_hypot3(zero, zero, fx(i64::MIN + 1), max), Equal);
    assert_eq!(Fixed::cmp_hypot3(fx(-3), fx(-4), zero, fx(6)), Less);
}
