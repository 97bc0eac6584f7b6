//! A histogram of durations kept in one part per shard: a shard's matches observe into their
//! own part, which no other thread writes, and a scrape adds the parts up.
//!
//! Every match observes twice a tick; into one histogram behind a lock (as
//! `prometheus_client`'s is) that was a lock and its cache line passed between the shards
//! twice a tick per match. Here an observation is three relaxed additions to atomics on the
//! shard's own cache lines, and its bucket is found from the duration's bits, not by a search.

use prometheus_client::encoding::{EncodeMetric, MetricEncoder, NoLabelSet};
use prometheus_client::metrics::{MetricType, TypedMetric};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// The buckets' bounds: 10 µs, doubling, to about 1.3 s; and one for everything beyond.
const BUCKETS: usize = 18;
const FIRST_BOUND_NANOS: u64 = 10_000;
const FIRST_BOUND_SECONDS: f64 = 10e-6;

/// One shard's counts, on cache lines of its own.
#[derive(Debug, Default)]
#[repr(align(128))]
struct Part {
    count: AtomicU64,
    sum_nanos: AtomicU64,
    /// Observations by bucket (not cumulative); the last is beyond every bound.
    buckets: [AtomicU64; BUCKETS + 1],
}

/// Durations by bucket, in parts shards observe into; clones share the parts.
#[derive(Clone, Debug)]
pub struct DurationHistogram {
    parts: Arc<[Part]>,
}

impl DurationHistogram {
    /// A histogram in `shards` parts (at least one).
    pub fn new(shards: usize) -> Self {
        let parts = (0..shards.max(1)).map(|_| Part::default()).collect();
        Self { parts }
    }

    /// Counts `d`, observed on shard `shard` (shards beyond the parts share the last).
    pub fn observe(&self, shard: usize, d: Duration) {
        let part = &self.parts[shard.min(self.parts.len() - 1)];
        let nanos = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        part.count.fetch_add(1, Ordering::Relaxed);
        part.sum_nanos.fetch_add(nanos, Ordering::Relaxed);
        part.buckets[bucket(nanos)].fetch_add(1, Ordering::Relaxed);
    }

    /// How many durations were observed, on every shard.
    pub fn count(&self) -> u64 {
        let parts = self.parts.iter();
        parts.map(|p| p.count.load(Ordering::Relaxed)).sum()
    }

    /// Their sum, on every shard.
    pub fn sum(&self) -> Duration {
        let parts = self.parts.iter();
        Duration::from_nanos(parts.map(|p| p.sum_nanos.load(Ordering::Relaxed)).sum())
    }
}

/// The bucket of `nanos`: the first whose bound (10 µs × 2^i) it does not exceed, or the last.
fn bucket(nanos: u64) -> usize {
    let tens_of_micros = nanos.div_ceil(FIRST_BOUND_NANOS).max(1);
    // The smallest i with 2^i >= tens_of_micros.
    let i = (u64::BITS - (tens_of_micros - 1).leading_zeros()) as usize;
    i.min(BUCKETS)
}

/// Bucket `i`'s upper bound in seconds, as `prometheus_client::metrics::histogram::
/// exponential_buckets` computes it (so the labels are those it wrote); the last is beyond
/// every bound, as the encoder expects it (`f64::MAX` is written `+Inf`).
fn bound(i: usize) -> f64 {
    match i {
        BUCKETS => f64::MAX,
        i => FIRST_BOUND_SECONDS * 2f64.powf(i as f64),
    }
}

impl TypedMetric for DurationHistogram {
    const TYPE: MetricType = MetricType::Histogram;
}

impl EncodeMetric for DurationHistogram {
    fn encode(&self, mut encoder: MetricEncoder) -> Result<(), std::fmt::Error> {
        let buckets: Vec<(f64, u64)> = (0..=BUCKETS)
            .map(|i| {
                let parts = self.parts.iter();
                (
                    bound(i),
                    parts.map(|p| p.buckets[i].load(Ordering::Relaxed)).sum(),
                )
            })
            .collect();
        let (sum, count) = (self.sum().as_secs_f64(), self.count());
        encoder.encode_histogram::<NoLabelSet>(sum, count, &buckets, None)
    }

    fn metric_type(&self) -> MetricType {
        Self::TYPE
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
    use prometheus_client::registry::Registry;

    #[test]
    fn a_duration_falls_in_the_first_bucket_whose_bound_it_does_not_exceed() {
        let us = |n: u64| n * 1_000;
        assert_eq!(bucket(0), 0);
        assert_eq!(bucket(us(10)), 0, "on the bound");
        assert_eq!(bucket(us(10) + 1), 1);
        assert_eq!(bucket(us(20)), 1);
        assert_eq!(bucket(us(21)), 2);
        assert_eq!(bucket(us(40)), 2);
        assert_eq!(bucket(us(41)), 3);
        assert_eq!(bucket(us(10) << 17), 17, "the last bound");
        assert_eq!(bucket((us(10) << 17) + 1), BUCKETS, "beyond every bound");
        assert_eq!(bucket(u64::MAX), BUCKETS);
    }

    /// The parts, added up, read as one `prometheus_client` histogram of the same bounds fed
    /// the same durations.
    #[test]
    fn parts_added_up_encode_as_one_histogram_of_the_same_observations() {
        let ours = DurationHistogram::new(3);
        let theirs = Histogram::new(exponential_buckets(
            FIRST_BOUND_SECONDS,
            2.0,
            BUCKETS as u16,
        ));
        let durations = (0..200u64).map(|i| Duration::from_nanos(i * i * 97_001 % 3_000_000_000));
        for (i, d) in durations.enumerate() {
            ours.observe(i % 4, d);
            theirs.observe(d.as_secs_f64());
        }
        let text = |name, metric: Box<dyn FnOnce(&mut Registry)>| {
            let mut registry = Registry::default();
            metric(&mut registry);
            let mut text = String::new();
            prometheus_client::encoding::text::encode(&mut text, &registry).unwrap();
            text.replace(name, "h")
        };
        let ours_text = text("ours", Box::new(move |r| r.register("ours", "d", ours)));
        let theirs_text = text(
            "theirs",
            Box::new(move |r| r.register("theirs", "d", theirs)),
        );
        let buckets = |t: &str| -> Vec<String> {
            t.lines()
                .filter(|l| l.contains("_bucket"))
                .map(String::from)
                .collect()
        };
        assert_eq!(buckets(&ours_text).len(), BUCKETS + 1);
        assert_eq!(buckets(&ours_text), buckets(&theirs_text));
        let count = |t: &str| {
            t.lines()
                .find(|l| l.starts_with("h_count"))
                .map(String::from)
        };
        assert_eq!(count(&ours_text), Some("h_count 200".into()));
        assert_eq!(count(&ours_text), count(&theirs_text));
    }
}
