//! Joining two structures into one with springs between their nearby nodes.

use crate::error::{Error, check};
use crate::{Scalar, SpringId, SpringParams, StructureId, World};

impl<S: Scalar> World<S> {
    /// Merges `from` into `into`, adding a spring (at rest at its current length) between
    /// every pair of their nodes at most `max_distance` apart. `into` keeps its id and its
    /// structure-column values; `from` is gone afterwards. Pairs are visited in id order, so
    /// the new spring ids do not depend on storage order. Fails, changing nothing, if no pair
    /// is close enough ([`Error::NothingToJoin`]): the result would not be one connected body.
    ///
    /// Compares every pair (n·m work): a modelling tool, not for the step.
    pub fn join(
        &mut self,
        into: StructureId,
        from: StructureId,
        max_distance: S,
        params: SpringParams<S>,
    ) -> Result<Vec<SpringId>, Error> {
        let (a, b) = (self.nodes_of(into)?, self.nodes_of(from)?);
        if into == from {
            return Err(Error::SelfJoin(into));
        }
        check(
            max_distance > S::ZERO,
            "join distance",
            max_distance,
            "must be greater than 0",
        )?;
        params.validate()?;
        let mut pairs = Vec::new();
        for &na in &a {
            for &nb in &b {
                let d = self.distance(na, nb)?;
                if d > S::ZERO && d <= max_distance {
                    pairs.push((na, nb, d));
                }
            }
        }
        if pairs.is_empty() {
            return Err(Error::NothingToJoin {
                into,
                from,
                max_distance: max_distance.to_string(),
            });
        }
        self.merge_structures(into, from);
        pairs
            .into_iter()
            .map(|(na, nb, d)| self.add_spring_with_rest(na, nb, d, params))
            .collect()
    }
}
