//! A player's input delay: fixed, or chosen from its measured round trip.
//!
//! A peer sends its input for tick `t + 1 + d` as soon as it has applied frame `t`, so the
//! input arrives one round trip after that frame went out, and must arrive before the relay
//! closes its tick `1 + d` ticks after that frame: `d` ticks must cover the player's round
//! trip (its mean plus four deviations). Each player has its own: the relay's clock closes
//! the ticks, so a slow link (or one that delays its pongs on purpose) delays only the
//! inputs that cross it. Raising the delay is urgent (inputs are late
//! until it happens), lowering it is not, so it is lowered only once a lower delay has been
//! enough for a while. Every change is announced ahead of the tick it applies from, so the
//! peer switches at that tick.

use crate::rtt::Estimate;
use springlock_net::Tick;
use std::time::Duration;

/// How a match's input delay is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DelayPolicy {
    /// Always this many ticks.
    Fixed(u16),
    /// From the players' round trips, within `[min, max]` ticks.
    Auto {
        /// The least delay.
        min: u16,
        /// The most.
        max: u16,
    },
}

impl Default for DelayPolicy {
    fn default() -> Self {
        DelayPolicy::Auto { min: 1, max: 30 }
    }
}

/// The delay an auto match starts with, before any round trip is measured (clamped to the
/// policy's bounds): enough for about 100 ms at 30 Hz.
const START: u16 = 3;

/// Evaluations in a row that a lower delay must suffice before the delay is lowered.
const LOWER_AFTER: u32 = 5;

impl DelayPolicy {
    /// The delay a match starts with.
    pub fn start(self) -> u16 {
        match self {
            DelayPolicy::Fixed(d) => d,
            DelayPolicy::Auto { min, max } => START.clamp(min, max.max(min)),
        }
    }

    /// The longest delay it can set.
    pub fn longest(self) -> u16 {
        match self {
            DelayPolicy::Fixed(d) => d,
            DelayPolicy::Auto { max, .. } => max,
        }
    }
}

impl std::str::FromStr for DelayPolicy {
    type Err = String;
    /// `auto` (within 1..=30 ticks) or a number of ticks.
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(DelayPolicy::default());
        }
        s.parse()
            .map(DelayPolicy::Fixed)
            .map_err(|_| format!("`{s}` is neither `auto` nor a number of ticks"))
    }
}

/// The ticks of delay a round trip of `bound` needs at `tick_rate` ticks a second.
pub(crate) fn needed(bound: Duration, tick_rate: u16) -> u64 {
    let ticks = (bound.as_micros() * u128::from(tick_rate)).div_ceil(1_000_000);
    u64::try_from(ticks).unwrap_or(u64::MAX)
}

/// One match's delay, and a change announced but not yet in effect.
#[derive(Clone, Debug)]
pub(crate) struct InputDelay {
    policy: DelayPolicy,
    tick_rate: u16,
    current: u16,
    pending: Option<(Tick, u16)>,
    /// Evaluations in a row a lower delay would have been enough.
    lower_streak: u32,
}

impl InputDelay {
    /// A match's delay under `policy` at `tick_rate` ticks a second.
    pub(crate) fn new(policy: DelayPolicy, tick_rate: u16) -> Self {
        Self {
            policy,
            tick_rate,
            current: policy.start(),
            pending: None,
            lower_streak: 0,
        }
    }

    /// The delay in effect for the frame of `tick`.
    pub(crate) fn at(&self, tick: Tick) -> u16 {
        match self.pending {
            Some((from, delay)) if tick >= from => delay,
            _ => self.current,
        }
    }

    /// The change announced and not yet in effect at `next_tick`, if any.
    pub(crate) fn pending(&self, next_tick: Tick) -> Option<(Tick, u16)> {
        self.pending.filter(|&(from, _)| from > next_tick)
    }

    /// Looks at the players' round trips as the frame of `next_tick` is about to be made;
    /// returns a change to announce, `(from, delay)`.
    pub(crate) fn evaluate(
        &mut self,
        next_tick: Tick,
        estimates: impl Iterator<Item = Estimate>,
    ) -> Option<(Tick, u16)> {
        let DelayPolicy::Auto { min, max } = self.policy else {
            return None;
        };
        if let Some((from, delay)) = self.pending {
            if next_tick < from {
                return None;
            }
            self.current = delay;
            self.pending = None;
        }
        let bound = estimates.map(Estimate::bound).max()?;
        let want =
            needed(bound, self.tick_rate).clamp(u64::from(min), u64::from(max.max(min))) as u16;
        let change = match want.cmp(&self.current) {
            std::cmp::Ordering::Greater => true,
            std::cmp::Ordering::Less => {
                self.lower_streak += 1;
                self.lower_streak >= LOWER_AFTER
            }
            std::cmp::Ordering::Equal => false,
        };
        if want >= self.current {
            self.lower_streak = 0;
        }
        if !change {
            return None;
        }
        self.lower_streak = 0;
        // Far enough ahead that the announcement reaches every peer before it applies.
        let from = next_tick.plus(u64::from(self.current) + 1);
        self.pending = Some((from, want));
        self.pending
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    fn rtt(ms: u32) -> Estimate {
        Estimate {
            mean: ms * MS,
            deviation: Duration::ZERO,
        }
    }

    #[test]
    fn the_delay_covers_the_slowest_round_trip_in_whole_ticks() {
        assert_eq!(needed(20 * MS, 30), 1);
        assert_eq!(needed(200 * MS, 30), 6);
        assert_eq!(needed(201 * MS, 30), 7);
        assert_eq!(needed(Duration::ZERO, 30), 0);
        let mut d = InputDelay::new(DelayPolicy::Auto { min: 1, max: 10 }, 30);
        assert_eq!(d.at(Tick(0)), 3);
        let change = d.evaluate(Tick(100), [rtt(20), rtt(200)].into_iter());
        assert_eq!(
            change,
            Some((Tick(104), 6)),
            "raised at once, announced ahead"
        );
        assert_eq!(d.at(Tick(103)), 3);
        assert_eq!(d.at(Tick(104)), 6);
        assert_eq!(d.pending(Tick(103)), Some((Tick(104), 6)));
        assert_eq!(d.pending(Tick(104)), None);
        assert_eq!(
            d.evaluate(Tick(102), [rtt(900)].into_iter()),
            None,
            "one at a time"
        );
        let capped = d.evaluate(Tick(110), [rtt(900)].into_iter());
        assert_eq!(capped, Some((Tick(117), 10)), "never past max");
    }

    #[test]
    fn the_delay_is_lowered_only_after_a_lower_one_has_sufficed_a_while() {
        let mut d = InputDelay::new(DelayPolicy::Auto { min: 2, max: 10 }, 30);
        for i in 0..LOWER_AFTER - 1 {
            assert_eq!(d.evaluate(Tick(u64::from(i)), [rtt(5)].into_iter()), None);
        }
        let lowered = d.evaluate(Tick(50), [rtt(5)].into_iter());
        assert_eq!(lowered, Some((Tick(54), 2)), "never under min");
        assert_eq!(
            d.evaluate(Tick(60), std::iter::empty()),
            None,
            "no estimates, no change"
        );
        assert_eq!(d.at(Tick(60)), 2);
    }

    #[test]
    fn a_fixed_delay_never_changes_and_policies_parse() {
        let mut d = InputDelay::new(DelayPolicy::Fixed(4), 30);
        assert_eq!(d.evaluate(Tick(10), [rtt(900)].into_iter()), None);
        assert_eq!(d.at(Tick(1000)), 4);
        assert_eq!("auto".parse(), Ok(DelayPolicy::Auto { min: 1, max: 30 }));
        assert_eq!("7".parse(), Ok(DelayPolicy::Fixed(7)));
        assert!("-1".parse::<DelayPolicy>().is_err());
        assert!("fast".parse::<DelayPolicy>().is_err());
        assert_eq!(
            DelayPolicy::Auto { min: 5, max: 2 }.start(),
            5,
            "a bad range: min wins"
        );
    }
}
