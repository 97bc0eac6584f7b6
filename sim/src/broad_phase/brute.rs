//! Every pair: the reference the others are tested against.

use super::BroadPhase;
use crate::{Scalar, Vec3};

/// Proposes every pair of nodes: O(n²), for tests and tiny worlds.
#[derive(Clone, Copy, Debug, Default)]
pub struct BruteForce;

impl<S: Scalar> BroadPhase<S> for BruteForce {
    fn name(&self) -> &str {
        "brute-force"
    }
    fn candidates(&mut self, pos: &[Vec3<S>], _radius: &[S], out: &mut Vec<(u32, u32)>) {
        let n = pos.len() as u32;
        out.extend((0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j))));
    }
}
