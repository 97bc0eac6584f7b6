//! What a match does for its connections on its clock: tops up what each may still send, and
//! closes those that have said nothing for the idle timeout.
//!
//! A connection spends its [`Allowance`] one message at a time and refuses its client once
//! it is spent; it reads no clock and runs no timer of its own. Its match, which ticks anyway,
//! adds the rate's worth every few ticks (at most a second apart), up to the burst, and counts
//! the looks in a row in which a connection sent nothing. Per message that is one atomic
//! subtraction, where a token bucket read the clock and a timer was polled on every turn of
//! the connection's task.

use crate::ServerConfig;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// The messages a connection may still send before its match tops it up again.
#[derive(Debug)]
pub(crate) struct Allowance {
    left: AtomicU32,
}

impl Allowance {
    /// An allowance of `n` messages.
    pub(crate) fn new(n: u32) -> Self {
        Self {
            left: AtomicU32::new(n),
        }
    }

    /// Spends one message; false (spending nothing) if none is left.
    pub(crate) fn spend(&self) -> bool {
        let spend = |left: u32| left.checked_sub(1);
        self.left
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, spend)
            .is_ok()
    }

    /// Adds `n` messages, holding at most `most`.
    fn top_up(&self, n: u32, most: u32) {
        let add = |left: u32| Some(left.saturating_add(n).min(most));
        let _ = self
            .left
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, add);
    }
}

/// How a match looks after its connections, from the server's settings.
#[derive(Clone, Debug)]
pub(crate) struct Upkeep {
    /// Clock ticks from one look to the next.
    every: u64,
    /// Messages added to each allowance at each look: the rate's worth.
    top_up: u32,
    /// The most an allowance holds: the burst (and what it starts with).
    pub(crate) burst: u32,
    /// Looks in a row without a message that make a connection idle: the idle timeout.
    quiet_looks: u32,
}

impl Upkeep {
    /// Looks every half idle timeout, at most a second apart, in whole ticks.
    pub(crate) fn new(config: &ServerConfig) -> Self {
        let tick_rate = f64::from(config.matches.tick_rate.max(1));
        let idle = config.idle_timeout.max(Duration::from_millis(2));
        let look = (idle / 2).min(Duration::from_secs(1));
        let every = (look.as_secs_f64() * tick_rate).floor().max(1.0);
        let period = every / tick_rate;
        let rate = config.message_rate();
        Self {
            every: every as u64,
            top_up: (f64::from(rate) * period).ceil() as u32,
            burst: rate.saturating_mul(config.message_burst_seconds.max(1)),
            quiet_looks: (idle.as_secs_f64() / period).ceil().max(1.0) as u32,
        }
    }

    /// Whether clock tick number `tick` (counted from 1) is a look.
    pub(crate) fn due(&self, tick: u64) -> bool {
        tick.is_multiple_of(self.every)
    }

    /// A look at one connection: tops up its allowance and counts the look as quiet if it
    /// sent nothing since the last one (`heard`, which the look clears); true once it has
    /// been quiet for the idle timeout.
    pub(crate) fn look(&self, allowance: &Allowance, heard: &mut bool, quiet: &mut u32) -> bool {
        allowance.top_up(self.top_up, self.burst);
        *quiet = match std::mem::take(heard) {
            true => 0,
            false => quiet.saturating_add(1),
        };
        *quiet >= self.quiet_looks
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn upkeep(tick_rate: u16, idle: Duration) -> Upkeep {
        let mut config = ServerConfig::new(b"a secret of at least thirty-two bytes".to_vec());
        config.matches.tick_rate = tick_rate;
        config.idle_timeout = idle;
        config.messages_per_tick = 2;
        config.messages_per_second = 10;
        config.message_burst_seconds = 2;
        Upkeep::new(&config)
    }

    #[test]
    fn an_allowance_is_spent_one_message_at_a_time_and_topped_up_to_the_burst() {
        let up = upkeep(30, Duration::from_secs(10));
        // 30 Hz x 2 + 10 = 70 a second; a look every second; a burst of two seconds.
        assert_eq!(
            (up.every, up.top_up, up.burst, up.quiet_looks),
            (30, 70, 140, 10)
        );
        let allowance = Allowance::new(up.burst);
        assert!((0..140).all(|_| allowance.spend()), "the burst");
        assert!(!allowance.spend(), "then nothing");
        let (mut heard, mut quiet) = (true, 0);
        assert!(!up.look(&allowance, &mut heard, &mut quiet));
        assert!(
            (0..70).all(|_| allowance.spend()),
            "a look adds a second's worth"
        );
        assert!(!allowance.spend());
        for _ in 0..5 {
            up.look(&allowance, &mut heard, &mut quiet);
        }
        assert_eq!(
            allowance.left.load(Ordering::Relaxed),
            140,
            "never beyond the burst"
        );
    }

    #[test]
    fn a_connection_is_idle_after_the_timeout_of_quiet_looks_and_a_message_resets_it() {
        let up = upkeep(30, Duration::from_secs(3));
        let allowance = Allowance::new(up.burst);
        let (mut heard, mut quiet) = (false, 0);
        assert!(!up.look(&allowance, &mut heard, &mut quiet));
        assert!(!up.look(&allowance, &mut heard, &mut quiet));
        heard = true;
        assert!(
            !up.look(&allowance, &mut heard, &mut quiet),
            "heard: not quiet"
        );
        assert!(!heard, "the look clears it");
        assert!(!up.look(&allowance, &mut heard, &mut quiet));
        assert!(!up.look(&allowance, &mut heard, &mut quiet));
        assert!(
            up.look(&allowance, &mut heard, &mut quiet),
            "three quiet seconds"
        );
    }

    #[test]
    fn looks_are_whole_ticks_half_a_short_timeout_apart_and_one_tick_at_least() {
        // A 1 s timeout at 30 Hz: a look every 15 ticks, two quiet looks.
        let up = upkeep(30, Duration::from_secs(1));
        assert_eq!((up.every, up.quiet_looks), (15, 2));
        assert!(up.due(15) && up.due(30) && !up.due(16));
        // At 1 Hz a look every tick, the rate's worth of one second each.
        let up = upkeep(1, Duration::from_secs(1));
        assert_eq!((up.every, up.top_up, up.quiet_looks), (1, 12, 1));
        assert!(up.due(1) && up.due(2));
    }
}
