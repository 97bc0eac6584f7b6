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

    /// Small clusters of small nodes up to 2^40 ulps apart: more than 2^21 cells along an
    /// axis, too sparse for the grid's packed cell keys, so it takes its other path.
    #[test]
    fn sparse_clusters(centres in prop::collection::vec([-(1i64 << 40)..1 << 40, -(1i64 << 40)..1 << 40, -(1i64 << 40)..1 << 40], 1..6),
                       c in cloud(1 << 12, 1 << 11, 150)) {
        let (mut pos, radius) = c;
        for (i, p) in pos.iter_mut().enumerate() {
            let [x, y, z] = centres[i % centres.len()];
            *p += Vec3::new(fx(x), fx(y), fx(z));
        }
        agree(&(pos, radius))?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100))]

    /// One grid and one octree kept over a run of steps, as an effect keeps them: the grid
    /// starts each sort from the last one's order, and must find the same pairs whether the
    /// nodes moved a little (nearly sorted), were scattered anew (far from it), or changed in
    /// number.
    #[test]
    fn kept_over_steps(
        start in cloud(4 * ONE, ONE / 2, 150),
        steps in prop::collection::vec(
            (prop::collection::vec([-(ONE / 4)..ONE / 4, -(ONE / 4)..ONE / 4, -(ONE / 4)..ONE / 4], 150), 0..8u8),
            1..12,
        ),
    ) {
        let (mut grid, mut octree) = (UniformGrid::default(), Octree::default());
        let (mut pos, mut radius) = start;
        for (moves, kind) in steps {
            match kind {
                // Scattered: every node far from where it was.
                0 => pos.iter_mut().zip(&moves).for_each(|(p, m)| {
                    *p = Vec3::new(fx(m[1] * 16), fx(m[2] * 16), fx(m[0] * 16));
                }),
                // One node fewer, or one more.
                1 => { pos.pop(); radius.pop(); }
                2 => { pos.push(Vec3::ZERO); radius.push(fx(ONE / 3)); }
                // Moved a little.
                _ => pos.iter_mut().zip(&moves).for_each(|(p, m)| {
                    *p += Vec3::new(fx(m[0]), fx(m[1]), fx(m[2]));
                }),
            }
            let c = (pos.clone(), radius.clone());
            let want = pairs(&mut BruteForce, &c);
            prop_assert_eq!(&pairs(&mut grid, &c), &want, "grid");
            prop_assert_eq!(&pairs(&mut octree, &c), &want, "octree");
        }
    }
}

/// Nodes at both ends of the widest span the grid packs, and of one a cell wider, which it
/// does not (its unit tests check that limit): either way, rows reach the cells at the ends
/// of the occupied ones on every axis.
#[test]
fn spans_at_the_packing_limit() {
    // The occupied cells run from -1 to `span` on x and y; the grid packs at most 2^21 - 2
    // cells a side (2^21 - 3 between the first and the last).
    let widest = (1 << 21) - 4;
    for span in [widest, widest + 1] {
        let mut pos = Vec::new();
        for end in [0, span] {
            for (dx, dy, dz) in [
                (0, 0, 0),
                (1, 0, 0),
                (0, 1, 0),
                (0, 0, 1),
                (1, 1, -1),
                (-1, 1, 1),
            ] {
                // Radius 1/2: cells of one unit; a node just off each corner of the cell.
                let at = |c: i64, d: i64| fx(c * ONE + d * (ONE / 2 + 1));
                pos.push(Vec3::new(at(end, dx), at(end, dy), at(end / 2, dz)));
                pos.push(Vec3::new(at(end / 3, dz), at(end, dx), at(end, dy)));
            }
        }
        let radius = vec![fx(ONE / 2); pos.len()];
        let c = (pos, radius);
        assert!(!pairs(&mut BruteForce, &c).is_empty(), "span {span}");
        agree(&c).unwrap();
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

/// Far out, float positions fall in cells that saturate at i64's ends: neighbours there are
/// still found (rows along z stop at the end rather than vanish).
#[test]
fn float_cells_at_the_ends_of_i64() {
    for z in [1e20, -1e20] {
        let pos = vec![Vec3::<f64>::new(0.0, -0.05, z), Vec3::new(0.0, 0.9, z)];
        let radius = vec![0.5; 2];
        for bp in [
            &mut UniformGrid::default() as &mut dyn BroadPhase<f64>,
            &mut BruteForce,
        ] {
            let mut out = Vec::new();
            overlapping_pairs(bp, &pos, &radius, &mut out);
            assert_eq!(out, [(0, 1)], "{} at z = {z}", bp.name());
        }
    }
}
