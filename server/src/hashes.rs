//! Comparing the players' state hashes: collect each tick's reports, and once every connected
//! player has reported a tick, say whether they agree and, if not, who is in the majority.

use springlock_net::{PlayerId, Tick};
use std::collections::{BTreeMap, VecDeque};

/// What a tick's complete reports say.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// Not every connected player has reported the tick yet.
    Pending,
    /// Every report is this hash.
    Agree(u64),
    /// The reports differ: the players grouped by hash, largest group first (ties: the
    /// group holding the smallest player id first), and the largest group's hash if it is
    /// larger than every other.
    Disagree {
        groups: Vec<Vec<PlayerId>>,
        majority: Option<u64>,
    },
}

/// Hashes reported for ticks not yet complete: per tick, the reports sorted by player.
#[derive(Debug, Default)]
pub(crate) struct HashVotes {
    /// The ticks not yet judged, oldest first (reports come for the newest few).
    reports: VecDeque<(Tick, Reports)>,
    /// Lists emptied by judging, for the next ticks: a tick allocates nothing once a match
    /// has run a few.
    spare: Vec<Reports>,
    /// The newest tick judged: it and every older tick take no more reports.
    judged: Option<Tick>,
}

/// One tick's reports, sorted by player.
type Reports = Vec<(PlayerId, u64)>;

/// The most emptied lists kept: past the few ticks open at once, more would only hold memory.
const SPARE_LISTS: usize = 16;

impl HashVotes {
    /// Files `player`'s hash of `tick`, if it is its first of a tick not yet judged (`None`:
    /// ignored); `required` are the players whose reports the tick needs. A complete tick is
    /// judged and forgotten, with every older tick: those never completed and now will not.
    pub(crate) fn report(
        &mut self,
        tick: Tick,
        player: PlayerId,
        hash: u64,
        mut required: impl Iterator<Item = PlayerId>,
    ) -> Option<Verdict> {
        if self.judged.is_some_and(|judged| tick <= judged) {
            return None;
        }
        let at = match self.reports.binary_search_by_key(&tick, |&(t, _)| t) {
            Ok(at) => at,
            Err(at) => {
                let list = self.spare.pop().unwrap_or_default();
                self.reports.insert(at, (tick, list));
                at
            }
        };
        let reports = &mut self.reports[at].1;
        let find = |reports: &[(PlayerId, u64)], id| reports.binary_search_by_key(&id, |r| r.0);
        match find(reports, player) {
            Ok(_) => return None,
            Err(at) => reports.insert(at, (player, hash)),
        }
        if !required.all(|id| find(reports, id).is_ok()) {
            return Some(Verdict::Pending);
        }
        Some(self.judge(tick))
    }

    /// Forgets `player`'s reports of the ticks not yet judged: they no longer count.
    pub(crate) fn forget(&mut self, player: PlayerId) {
        for (_, reports) in &mut self.reports {
            reports.retain(|&(p, _)| p != player);
        }
    }

    /// The verdict of `tick`, whose reports are complete; it and every older tick are done.
    fn judge(&mut self, tick: Tick) -> Verdict {
        self.judged = Some(tick);
        let mut reports = Reports::new();
        while self.reports.front().is_some_and(|&(t, _)| t <= tick) {
            let (t, list) = self.reports.pop_front().expect("a front");
            let done = if t == tick {
                std::mem::replace(&mut reports, list)
            } else {
                list
            };
            self.recycle(done);
        }
        let verdict = verdict(&reports);
        self.recycle(reports);
        verdict
    }

    /// Keeps an emptied list for a later tick (a few: as many as ticks are usually open).
    fn recycle(&mut self, mut list: Reports) {
        list.clear();
        if list.capacity() > 0 && self.spare.len() < SPARE_LISTS {
            self.spare.push(list);
        }
    }
}

/// What a tick's complete reports (at least one) say.
fn verdict(reports: &[(PlayerId, u64)]) -> Verdict {
    let first = reports[0].1;
    if reports.iter().all(|&(_, h)| h == first) {
        return Verdict::Agree(first);
    }
    let mut groups: BTreeMap<u64, Vec<PlayerId>> = BTreeMap::new();
    for &(p, h) in reports {
        groups.entry(h).or_default().push(p);
    }
    let mut groups: Vec<(u64, Vec<PlayerId>)> = groups.into_iter().collect();
    groups.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.1[0].cmp(&b.1[0])));
    let majority = (groups[0].1.len() > groups[1].1.len()).then_some(groups[0].0);
    let groups = groups.into_iter().map(|(_, g)| g).collect();
    Verdict::Disagree { groups, majority }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [PlayerId; 3] = [PlayerId(0), PlayerId(1), PlayerId(2)];

    #[test]
    fn a_tick_is_judged_once_every_connected_player_reported_it() {
        let mut votes = HashVotes::default();
        assert_eq!(
            votes.report(Tick(4), PlayerId(0), 7, ALL.into_iter()),
            Some(Verdict::Pending)
        );
        assert_eq!(
            votes.report(Tick(4), PlayerId(2), 7, ALL.into_iter()),
            Some(Verdict::Pending)
        );
        assert_eq!(
            votes.report(Tick(4), PlayerId(1), 7, ALL.into_iter()),
            Some(Verdict::Agree(7))
        );
    }

    #[test]
    fn reports_are_grouped_by_hash_largest_first_and_ties_by_the_smallest_id() {
        let mut votes = HashVotes::default();
        votes.report(Tick(1), PlayerId(0), 5, ALL.into_iter());
        votes.report(Tick(1), PlayerId(1), 6, ALL.into_iter());
        let verdict = votes.report(Tick(1), PlayerId(2), 5, ALL.into_iter());
        let groups = vec![vec![PlayerId(0), PlayerId(2)], vec![PlayerId(1)]];
        let majority = Some(5);
        assert_eq!(verdict, Some(Verdict::Disagree { groups, majority }));
        let two = [PlayerId(0), PlayerId(1)];
        votes.report(Tick(2), PlayerId(1), 1, two.into_iter());
        let verdict = votes.report(Tick(2), PlayerId(0), 2, two.into_iter());
        let groups = vec![vec![PlayerId(0)], vec![PlayerId(1)]];
        let tie = Verdict::Disagree {
            groups,
            majority: None,
        };
        assert_eq!(
            verdict,
            Some(tie),
            "a tie: no majority, the smallest id first"
        );
    }

    #[test]
    fn a_repeated_report_is_ignored_and_every_reporter_is_judged() {
        let mut votes = HashVotes::default();
        let two = [PlayerId(2), PlayerId(0)];
        votes.report(Tick(3), PlayerId(2), 8, two.into_iter());
        let repeat = votes.report(Tick(3), PlayerId(2), 1, two.into_iter());
        assert_eq!(repeat, None, "the first report counts");
        // Player 1 is not required (it joined later) but has reported: it is judged too.
        votes.report(Tick(3), PlayerId(1), 9, two.into_iter());
        let verdict = votes.report(Tick(3), PlayerId(0), 8, two.into_iter());
        let groups = vec![vec![PlayerId(0), PlayerId(2)], vec![PlayerId(1)]];
        let majority = Some(8);
        assert_eq!(verdict, Some(Verdict::Disagree { groups, majority }));
        let late = votes.report(Tick(3), PlayerId(1), 8, two.into_iter());
        assert_eq!(late, None, "a judged tick takes no more reports");
    }

    #[test]
    fn a_forgotten_players_pending_reports_no_longer_count() {
        let mut votes = HashVotes::default();
        let two = [PlayerId(0), PlayerId(2)];
        votes.report(Tick(5), PlayerId(1), 3, two.into_iter());
        votes.forget(PlayerId(1));
        votes.report(Tick(5), PlayerId(0), 9, two.into_iter());
        let verdict = votes.report(Tick(5), PlayerId(2), 9, two.into_iter());
        assert_eq!(verdict, Some(Verdict::Agree(9)));
    }

    #[test]
    fn a_judged_ticks_list_serves_a_later_tick_empty() {
        let mut votes = HashVotes::default();
        for t in 1..100 {
            // A tick left open, judged with the next: its list is taken back too.
            votes.report(Tick(2 * t), PlayerId(1), t, ALL.into_iter());
            for p in [PlayerId(2), PlayerId(0)] {
                let pending = votes.report(Tick(2 * t + 1), p, t, ALL.into_iter());
                assert_eq!(pending, Some(Verdict::Pending), "tick {}", 2 * t + 1);
            }
            let done = votes.report(Tick(2 * t + 1), PlayerId(1), t, ALL.into_iter());
            assert_eq!(done, Some(Verdict::Agree(t)));
        }
        assert!(votes.reports.is_empty());
        assert!(votes.spare.len() <= SPARE_LISTS);
    }

    #[test]
    fn a_complete_tick_forgets_older_incomplete_ones() {
        let mut votes = HashVotes::default();
        votes.report(Tick(1), PlayerId(0), 5, ALL.into_iter());
        for p in ALL {
            votes.report(Tick(2), p, 9, ALL.into_iter());
        }
        // Tick 1 was forgotten, and is older than a judged tick: its reports are ignored.
        assert_eq!(votes.report(Tick(1), PlayerId(1), 5, ALL.into_iter()), None);
        assert_eq!(
            votes.report(Tick(3), PlayerId(1), 5, ALL.into_iter()),
            Some(Verdict::Pending)
        );
    }
}
