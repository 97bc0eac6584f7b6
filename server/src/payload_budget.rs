//! The relay's budget for checkpoints and dumps, shared by every match. Each match holds at
//! most a few of them (two checkpoints and one upload; two dumps), but a relay holds many
//! matches: without a bound across them, hostile pairs in matches of their own add up to
//! whatever the machine has. An upload reserves its whole size when its first part arrives
//! and gives it back when the match lets it go; an upload that does not fit is refused. That
//! is all a payload costs: its recipients' parts are views of it, not copies. Dumps may fill
//! only half of it: they only help find a desync's cause, and must not crowd out the
//! checkpoints other matches need to admit joiners.

use prometheus_client::metrics::gauge::Gauge;
use std::sync::atomic::Ordering;

/// Bytes the relay may hold in checkpoints and dumps at once, and those it holds.
#[derive(Clone, Debug)]
pub struct PayloadBudget {
    limit: i64,
    /// Shared by every clone: the relay's `springlock_payload_bytes` gauge.
    held: Gauge,
}

/// What room is reserved for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Use {
    /// A checkpoint, kept or arriving: up to the whole budget.
    Checkpoint,
    /// A state dump: only while at least half the budget stays free for checkpoints.
    Dump,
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

    /// Reserves room for a payload of `len` bytes used as `what`, if it fits.
    pub(crate) fn reserve(&self, len: usize, what: Use) -> Option<Reserved> {
        let bytes = i64::try_from(len).ok()?;
        let limit = match what {
            Use::Checkpoint => self.limit,
            Use::Dump => self.limit / 2,
        };
        let fits = |held: i64| held.checked_add(bytes).filter(|&after| after <= limit);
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
        let first = budget.reserve(60, Use::Checkpoint).expect("60 of 100");
        assert_eq!(budget.held(), 60);
        assert!(
            budget.reserve(41, Use::Checkpoint).is_none(),
            "41 more: 101"
        );
        let second = budget.reserve(40, Use::Checkpoint).expect("exactly 100");
        assert_eq!(budget.clone().held(), 100, "clones share the count");
        drop(first);
        assert_eq!(budget.held(), 40);
        drop(second);
        assert_eq!(budget.held(), 0);
        assert!(
            budget.reserve(usize::MAX, Use::Checkpoint).is_none(),
            "no overflow"
        );
        let unlimited = PayloadBudget::unlimited();
        assert!(unlimited.reserve(1 << 40, Use::Dump).is_some());
    }

    #[test]
    fn dumps_leave_half_the_budget_to_checkpoints() {
        let budget = PayloadBudget::new(100);
        let dump = budget.reserve(50, Use::Dump).expect("half");
        assert!(budget.reserve(1, Use::Dump).is_none(), "past half");
        let checkpoint = budget.reserve(50, Use::Checkpoint).expect("the other half");
        drop(dump);
        assert!(
            budget.reserve(1, Use::Dump).is_none(),
            "checkpoints hold half"
        );
        drop(checkpoint);
        assert!(budget.reserve(50, Use::Dump).is_some());
    }
}
