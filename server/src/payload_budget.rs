//! The relay's budget for checkpoints and dumps, shared by every match. Each match holds at
//! most a few of them (two checkpoints and one upload; two dumps), but a relay holds many
//! matches: without a bound across them, hostile pairs in matches of their own add up to
//! whatever the machine has. An upload reserves its whole size when its first part arrives
//! and gives it back when the match lets it go; an upload that does not fit is refused. That
//! is all a payload costs: its recipients' parts are views of it, not copies.

use prometheus_client::metrics::gauge::Gauge;
use std::sync::atomic::Ordering;

/// Bytes the relay may hold in checkpoints and dumps at once, and those it holds.
#[derive(Clone, Debug)]
pub struct PayloadBudget {
    limit: i64,
    /// Shared by every clone: the relay's `springlock_payload_bytes` gauge.
    held: Gauge,
}

/// Bytes reserved from a budget, given back when dropped.
#[derive(Debug)]
pub(crate) struct Reserved {
    budget: PayloadBudget,
    bytes: i64,
}

impl PayloadBudget {
    /// A budget of `limit` bytes, shared by its clones.
    pub fn new(limit: usize) -> Self {
        Self::counted_in(limit, Gauge::default())
    }

    /// A budget nothing exhausts (a match on its own, in tests and tools).
    pub fn unlimited() -> Self {
        Self::new(usize::MAX)
    }

    /// A budget of `limit` bytes counted in `held`: every budget counted in one gauge is
    /// one budget.
    pub(crate) fn counted_in(limit: usize, held: Gauge) -> Self {
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        Self { limit, held }
    }

    /// Bytes held now.
    pub fn held(&self) -> i64 {
        self.held.get()
    }

    /// Reserves room for a payload of `len` bytes, if it fits.
    pub(crate) fn reserve(&self, len: usize) -> Option<Reserved> {
        let bytes = i64::try_from(len).ok()?;
        let fits = |held: i64| held.checked_add(bytes).filter(|&after| after <= self.limit);
        let atomic = self.held.inner();
        atomic
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, fits)
            .ok()?;
        let budget = self.clone();
        Some(Reserved { budget, bytes })
    }
}

impl Drop for Reserved {
    fn drop(&mut self) {
        self.budget.held.dec_by(self.bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reservation_fits_or_is_refused_and_is_given_back() {
        let budget = PayloadBudget::new(100);
        let first = budget.reserve(60).expect("60 of 100");
        assert_eq!(budget.held(), 60);
        assert!(budget.reserve(41).is_none(), "41 more would be 101");
        let second = budget.reserve(40).expect("exactly 100");
        assert_eq!(budget.clone().held(), 100, "clones share the count");
        drop(first);
        assert_eq!(budget.held(), 40);
        drop(second);
        assert_eq!(budget.held(), 0);
        assert!(budget.reserve(usize::MAX).is_none(), "no overflow");
        assert!(PayloadBudget::unlimited().reserve(1 << 40).is_some());
    }
}
