//! A player's round-trip time, measured by the match's pings and smoothed as TCP does
//! (RFC 6298): a mean and a mean deviation, so that the input delay covers the jitter too.

use std::collections::VecDeque;
use std::time::Duration;

/// Pings a player may leave unanswered before the oldest is forgotten.
const MAX_OUTSTANDING: usize = 8;

/// One player's pings in flight and what their answers measured.
#[derive(Clone, Debug, Default)]
pub(crate) struct Rtt {
    /// `(nonce, sent at)`, oldest first.
    outstanding: VecDeque<(u64, Duration)>,
    /// Smoothed round trip and its mean deviation, once measured.
    estimate: Option<Estimate>,
}

/// A smoothed round trip.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Estimate {
    /// The smoothed round trip.
    pub(crate) mean: Duration,
    /// Its smoothed mean deviation.
    pub(crate) deviation: Duration,
}

impl Estimate {
    /// A round trip that all but the rarest ones stay under: mean plus four deviations.
    pub(crate) fn bound(self) -> Duration {
        self.mean + 4 * self.deviation
    }
}

impl Rtt {
    /// A ping with `nonce` went out at `now`.
    pub(crate) fn sent(&mut self, nonce: u64, now: Duration) {
        if self.outstanding.len() == MAX_OUTSTANDING {
            self.outstanding.pop_front();
        }
        self.outstanding.push_back((nonce, now));
    }

    /// The pong of `nonce` came at `now`; a nonce never sent (or forgotten) is ignored.
    pub(crate) fn answered(&mut self, nonce: u64, now: Duration) {
        let Some(i) = self.outstanding.iter().position(|&(n, _)| n == nonce) else {
            return;
        };
        let (_, sent) = self.outstanding[i];
        // Older pings still unanswered were lost or overtaken: they will not count.
        self.outstanding.drain(..=i);
        let sample = now.saturating_sub(sent);
        self.estimate = Some(match self.estimate {
            None => Estimate {
                mean: sample,
                deviation: sample / 2,
            },
            Some(Estimate { mean, deviation }) => {
                let error = mean.abs_diff(sample);
                Estimate {
                    deviation: deviation - deviation / 4 + error / 4,
                    mean: mean - mean / 8 + sample / 8,
                }
            }
        });
    }

    /// The smoothed round trip, once a pong has come.
    pub(crate) fn estimate(&self) -> Option<Estimate> {
        self.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_steady_link_converges_on_its_round_trip_with_little_deviation() {
        let mut rtt = Rtt::default();
        assert_eq!(rtt.estimate(), None);
        for i in 0..40 {
            rtt.sent(i, i as u32 * 500 * MS);
            rtt.answered(i, (i as u32 * 500 + 80) * MS);
        }
        let e = rtt.estimate().unwrap();
        assert_eq!(e.mean, 80 * MS);
        assert!(e.deviation < 2 * MS, "{e:?}");
    }

    #[test]
    fn jitter_widens_the_bound_and_a_slower_link_raises_the_mean() {
        let mut rtt = Rtt::default();
        for i in 0..40u32 {
            let trip = if i % 2 == 0 { 60 } else { 100 };
            rtt.sent(u64::from(i), i * 500 * MS);
            rtt.answered(u64::from(i), (i * 500 + trip) * MS);
        }
        let e = rtt.estimate().unwrap();
        assert!(e.mean > 70 * MS && e.mean < 90 * MS, "{e:?}");
        assert!(
            e.bound() > 100 * MS,
            "the bound covers the slow trips: {e:?}"
        );
        for i in 40..80u32 {
            rtt.sent(u64::from(i), i * 500 * MS);
            rtt.answered(u64::from(i), (i * 500 + 300) * MS);
        }
        assert!(rtt.estimate().unwrap().mean > 280 * MS);
    }

    #[test]
    fn unknown_repeated_and_overtaken_pongs_are_ignored() {
        let mut rtt = Rtt::default();
        rtt.answered(7, 10 * MS);
        assert_eq!(rtt.estimate(), None, "never sent");
        rtt.sent(1, Duration::ZERO);
        rtt.sent(2, 100 * MS);
        rtt.answered(2, 150 * MS);
        assert_eq!(rtt.estimate().unwrap().mean, 50 * MS);
        rtt.answered(1, 900 * MS);
        rtt.answered(2, 900 * MS);
        assert_eq!(
            rtt.estimate().unwrap().mean,
            50 * MS,
            "1 was overtaken, 2 answered"
        );
        for n in 10..30 {
            rtt.sent(n, Duration::ZERO);
        }
        assert_eq!(
            rtt.outstanding.len(),
            MAX_OUTSTANDING,
            "a silent peer costs no memory"
        );
    }
}
