//! The octree and the grid find exactly the pairs brute force finds, on every kind of cloud.

use proptest::prelude::*;
use springlock_sim::broad_phase::{BroadPhase, BruteForce, Octree, UniformGrid, overlapping_pairs};
use springlock_sim::{Fixed, Scalar, Vec3};

type Cloud = (Vec<Vec3<Fixed>>, Vec<Fixed>);

fn pairs(bp: &mut dyn BroadPhase<Fixed>, (pos, radius): &Cloud) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    overlapping_pairs(bp, pos, radius, &mut out);
    out
}

fn agree(cloud: &Cloud) -> Result<(), TestCaseError> {
    let want = pairs(&mut BruteForce, cloud);
    prop_assert_eq!(&pairs(&mut UniformGrid::default(), cloud), &want, "grid");
    prop_assert_eq!(&pairs(&mut Octree::default(), cloud), &want, "octree");
    prop_assert_eq!(
        &pairs(&mut Octree::new(1), cloud),
        &want,
        "octree, one node per leaf"
    );
    Ok(())
}

/// Positions with coordinates in `[-span, span]` bits and radii in `[0, r]` bits, some zero.
fn cloud(span: i64, r: i64, max: usize) -> impl Strategy<Value = Cloud> {
    let node = (
        [-span..=span, -span..=span, -span..=span],
        prop_oneof![1 => Just(0i64), 4 => 0..=r],
    );
    prop::collection::vec(node, 0..max).prop_map(|nodes| {
        nodes
            .into_iter()
            .map(|(p, r)| (Vec3::new(fx(p[0]), fx(p[1]), fx(p[2])), fx(r)))
            .unzip()
    })
}

fn fx(bits: i64) -> Fixed {
    Fixed::from_bits(bits)
}

const ONE: i64 = 1 << 32;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn uniform(c in cloud(10 * ONE, ONE / 2, 200)) {
        agree(&c)?;
    }

    #[test]
    fn clustered(centres in prop::collection::vec([-50i64..50, -50i64..50, -50i64..50], 1..5),
                 c in cloud(ONE / 2, ONE / 3, 150)) {
        let (mut pos, radius) = c;
        for (i, p) in pos.iter_mut().enumerate() {
            let centre = centres[i % centres.len()];
            *p += Vec3::from_int(centre[0] as i32, centre[1] as i32, centre[2] as i32);
        }
        agree(&(pos, radius))?;
    }

    #[test]
    fn all_coincident(n in 0usize..60, at in [any::<i32>(), any::<i32>(), any::<i32>()], r in 0..ONE) {
        let pos = vec![Vec3::new(fx(i64::from(at[0]) << 8), fx(i64::from(at[1]) << 8), fx(i64::from(at[2]) << 8)); n];
        let radius = vec![fx(r); n];
        let c = (pos, radius);
        agree(&c)?;
        let expected = if r > 0 { n * n.saturating_sub(1) / 2 } else { 0 };
        prop_assert_eq!(pairs(&mut UniformGrid::default(), &c).len(), expected);
    }

    #[test]
    fn on_cell_boundaries(cells in prop::collection::vec(([-4i64..4, -4i64..4, -4i64..4], -1i64..=1), 0..150)) {
        // Radius ½ makes cells of size 1: every node sits on a cell boundary or one ulp off it.
        let pos = cells.iter().map(|&(c, nudge)| {
            Vec3::new(fx(c[0] * ONE + nudge), fx(c[1] * ONE), fx(c[2] * ONE - nudge))
        }).collect();
        agree(&(pos, vec![fx(ONE / 2); cells.len()]))?;
    }

    #[test]
    fn huge_coordinates(c in cloud(1 << 61, 1 << 59, 120)) {
        agree(&c)?;
    }

    #[test]
    fn tiny_coordinates(c in cloud(64, 16, 150)) {
        agree(&c)?;
    }
}

#[test]
fn touching_is_not_overlapping() {
    let pos = vec![Vec3::ZERO, Vec3::from_int(1, 0, 0)];
    let radius = vec![Fixed::from_ratio(1, 2); 2];
    assert!(pairs(&mut BruteForce, &(pos.clone(), radius.clone())).is_empty());
    let closer = vec![
        Vec3::ZERO,
        Vec3::new(Fixed::ONE - Fixed::ULP, Fixed::ZERO, Fixed::ZERO),
    ];
    assert_eq!(
        pairs(&mut UniformGrid::default(), &(closer, radius)),
        [(0, 1)]
    );
}
