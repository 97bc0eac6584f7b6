//! Spectators' hashes, checked against the players' majority but never counted in it.
//!
//! A spectator may report a tick before or after the players agree on it, so each side
//! waits for the other: the majority's hashes of recent ticks are kept, and a spectator's
//! hash of a tick not yet decided waits for the verdict. Both are bounded.

use springlock_net::{PlayerId, Tick};
use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Decided ticks whose majority hash is kept, for spectators that report late (one who joins
/// from a checkpoint reports up to two checkpoint intervals behind).
const DECIDED_KEPT: usize = 4096;
/// Spectator hashes that may wait for verdicts, across all spectators.
const WAITING_KEPT: usize = 4096;

/// The majority's recent hashes and the spectators' hashes waiting for one.
#[derive(Debug, Default)]
pub(crate) struct SpectatorChecks {
    /// `(tick, majority hash)`, in tick order: verdicts come in order, so this is a ring
    /// buffer, as cheap as the relay's every tick needs it to be.
    decided: VecDeque<(Tick, u64)>,
    waiting: BTreeMap<Tick, Vec<(PlayerId, u64)>>,
    waiting_len: usize,
    /// Spectators told they desynced (each is told once).
    told: BTreeSet<PlayerId>,
}

impl SpectatorChecks {
    /// The players' majority hashed `tick` to `hash`: the spectators whose waiting hash of it
    /// differs, each reported once.
    pub(crate) fn decided(&mut self, tick: Tick, hash: u64) -> Vec<PlayerId> {
        match self.decided.back() {
            Some(&(last, _)) if last >= tick => {
                if let Err(at) = self.decided.binary_search_by_key(&tick, |&(t, _)| t) {
                    self.decided.insert(at, (tick, hash));
                }
            }
            _ => self.decided.push_back((tick, hash)),
        }
        if self.decided.len() > DECIDED_KEPT {
            self.decided.pop_front();
        }
        if self.waiting.is_empty() {
            return Vec::new();
        }
        let waiting = self.waiting.remove(&tick).unwrap_or_default();
        self.waiting_len -= waiting.len();
        let wrong = waiting.into_iter().filter(|&(_, h)| h != hash);
        wrong.filter_map(|(s, _)| self.tell(s)).collect()
    }

    /// A spectator's hash of `tick`: whether it now stands out as wrong (for the first time).
    pub(crate) fn report(&mut self, tick: Tick, spectator: PlayerId, hash: u64) -> bool {
        if self.told.contains(&spectator) {
            return false;
        }
        let decided = self.decided.binary_search_by_key(&tick, |&(t, _)| t);
        match decided.ok().map(|i| self.decided[i].1) {
            Some(majority) => majority != hash && self.tell(spectator).is_some(),
            None => {
                if self.waiting_len >= WAITING_KEPT {
                    // Players far behind the spectators: drop the oldest waiting hash.
                    if let Some(mut oldest) = self.waiting.first_entry() {
                        oldest.get_mut().pop();
                        self.waiting_len -= 1;
                        if oldest.get().is_empty() {
                            oldest.remove();
                        }
                    }
                }
                self.waiting
                    .entry(tick)
                    .or_default()
                    .push((spectator, hash));
                self.waiting_len += 1;
                false
            }
        }
    }

    /// A spectator left: nothing of it is kept.
    pub(crate) fn forget(&mut self, spectator: PlayerId) {
        self.told.remove(&spectator);
        for hashes in self.waiting.values_mut() {
            let before = hashes.len();
            hashes.retain(|&(s, _)| s != spectator);
            self.waiting_len -= before - hashes.len();
        }
        self.waiting.retain(|_, hashes| !hashes.is_empty());
    }

    fn tell(&mut self, spectator: PlayerId) -> Option<PlayerId> {
        self.told.insert(spectator).then_some(spectator)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: PlayerId = PlayerId(9);
    const T: PlayerId = PlayerId(10);

    #[test]
    fn a_spectator_is_checked_whether_it_reports_before_or_after_the_verdict() {
        let mut c = SpectatorChecks::default();
        assert!(!c.report(Tick(1), S, 7), "waits");
        assert!(!c.report(Tick(1), T, 8), "waits");
        assert_eq!(c.decided(Tick(1), 7), vec![T]);
        assert!(!c.report(Tick(2), T, 0), "told once");
        assert!(!c.report(Tick(2), S, 5), "the verdict is not in yet");
        c.decided(Tick(3), 1);
        c.decided(Tick(2), 5);
        assert!(c.report(Tick(3), S, 2), "late, and wrong");
        assert_eq!(
            c.decided.iter().map(|d| d.0.0).collect::<Vec<_>>(),
            [1, 2, 3],
            "in order"
        );
        assert!(!c.report(Tick(3), S, 2), "told once");
        c.forget(S);
        c.forget(T);
        assert_eq!(c.waiting_len, 0);
        assert!(c.waiting.is_empty() && c.told.is_empty());
    }

    #[test]
    fn what_is_kept_is_bounded() {
        let mut c = SpectatorChecks::default();
        for t in 0..10_000 {
            c.report(Tick(t), S, t);
            c.decided(Tick(t + 20_000), t);
        }
        assert!(c.waiting_len <= WAITING_KEPT && c.decided.len() <= DECIDED_KEPT);
        let counted: usize = c.waiting.values().map(Vec::len).sum();
        assert_eq!(counted, c.waiting_len);
    }
}
