//! The thesis's experiments reach the outcomes the thesis expected (and ours improves on).

use springlock_sim::Fixed;
use springlock_sim::experiments::{self, Integrator};

#[test]
fn basic_deformation_jumps_at_each_push_and_returns_near_zero() {
    let d = experiments::basic::<Fixed>(Integrator::Symplectic).unwrap();
    let at = |t: f64| d.iter().find(|r| r.0 >= t).unwrap().1;
    let peak = |from: f64, to: f64| {
        d.iter()
            .filter(|r| r.0 >= from && r.0 < to)
            .map(|r| r.1.abs())
            .fold(0.0, f64::max)
    };
    for (push, next) in [(1.0, 4.0), (4.0, 7.0), (7.0, 10.0)] {
        assert!(
            peak(push, push + 0.3) > 5.0 * at(next - 0.1).abs(),
            "a push at {push} s deforms, then it relaxes"
        );
        assert!(
            at(next - 0.1).abs() < 0.005,
            "d before the next push: {}",
            at(next - 0.1)
        );
    }
}

#[test]
fn symplectic_euler_keeps_energy_in_a_band_and_momentum_at_zero() {
    let rows = experiments::conservation::<Fixed>(Integrator::Symplectic, 0.0).unwrap();
    assert_eq!(rows[0].e.round(), 200.0);
    let late: Vec<f64> = rows.iter().filter(|r| r.t > 5.0).map(|r| r.e).collect();
    let (lo, hi) = late
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &e| (a.min(e), b.max(e)));
    assert!(
        lo > 50.0 && hi < 201.0,
        "kinetic energy stays in a band: {lo}..{hi}"
    );
    for r in &rows {
        assert!(
            r.p.iter().all(|c| c.abs() < 1e-4),
            "momentum at {}: {:?}",
            r.t,
            r.p
        );
        assert!(
            (r.l[1] - rows[0].l[1]).abs() < 1e-3,
            "angular momentum at {}: {:?}",
            r.t,
            r.l
        );
    }
}

#[test]
fn explicit_euler_at_the_thesis_step_gains_energy() {
    let rows = experiments::conservation::<Fixed>(Integrator::Explicit, 0.0).unwrap();
    assert!(rows[9].e > 1000.0, "E at 0.5 s: {}", rows[9].e);
}

#[test]
fn the_spinning_bar_tilts_rather_than_flips() {
    let r = experiments::rotation::<Fixed>(Integrator::Symplectic).unwrap();
    let cos = |(_, a, b): &(f64, [f64; 3], [f64; 3])| {
        let axis = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        axis[2] / (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt()
    };
    assert!(cos(&r[19]) > 0.999, "steady before the push");
    assert!(
        r[40..].iter().any(|x| cos(x) < 0.99),
        "the push tilts the axis"
    );
    assert!(r.iter().all(|x| cos(x) > 0.0), "the axis never flips over");
}

#[test]
fn the_falling_cube_stops_on_the_edge_and_fixed_point_masks_agree_to_the_bit() {
    let masks: Vec<u64> = (0..8).collect();
    let fixed = experiments::determinism::<Fixed>(Integrator::Symplectic, &masks).unwrap();
    assert!(
        fixed
            .windows(2)
            .all(|w| w[0] == w[1].clone_with_mask(w[0].mask)),
        "{fixed:?}"
    );
    // The edge caught the cube: it turned sideways and spins off, instead of falling straight.
    let v = fixed[0].velocity;
    assert!(v[0].abs() > 1.0, "the cube was knocked sideways: {v:?}");
    let floats = experiments::determinism::<f32>(Integrator::Symplectic, &masks).unwrap();
    assert!(
        floats.windows(2).any(|w| w[0].position != w[1].position),
        "f32 drifts with the mask, as the thesis found"
    );
    let close = floats
        .iter()
        .all(|m| (m.position[0] - fixed[0].position[0]).abs() < 1e-2);
    assert!(close, "but stays near the exact answer");
}

trait WithMask {
    fn clone_with_mask(&self, mask: u64) -> Self;
}

impl WithMask for experiments::MaskResult {
    fn clone_with_mask(&self, mask: u64) -> Self {
        Self {
            mask,
            ..self.clone()
        }
    }
}

#[test]
fn the_satellite_ends_in_two_or_more_large_parts() {
    let sizes =
        experiments::destruction::<Fixed>(Integrator::Symplectic, 480, 120, |_| {}).unwrap();
    let last = &sizes.last().unwrap().1;
    let large = last.iter().filter(|&&s| s >= 10 && s != 48).count();
    assert!(large >= 2, "{last:?}");
    assert!(
        sizes[0].1.len() == 2 && last.len() > 4,
        "it broke into pieces: {last:?}"
    );
}
