//! A bot: one player as a game's session would be, without simulating. It joins, answers
//! every frame with an empty input and a hash (the tick's number, so every bot agrees), answers
//! pings and checkpoint requests, follows the input delay; with churn it leaves after a
//! random stay (for good, or by dropping its connection and rejoining its slot), and when its
//! match ends it joins the next one.

use crate::tally::{Tally, kind};
use crate::wire::Dial;
use bytes::Bytes;
use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;
use springlock_net::{
    ClientMsg, CloseReason, MAX_HASHES_PER_MESSAGE, PROTOCOL_VERSION, PlayerId, ServerMsg, Tick,
    Token, split,
};
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// Who a bot is and how it behaves.
#[derive(Clone, Debug)]
pub struct Bot {
    /// Where the relay is, and over what.
    pub dial: Dial,
    /// The relay's secret, to mint tokens.
    pub secret: Arc<[u8]>,
    /// Its matches are `{series}.{n}`: the next one when one ends.
    pub series: String,
    /// Its name in every match.
    pub player: u8,
    /// Ticks per second.
    pub rate: u16,
    /// Mean seconds a connection stays before the bot leaves (none: it stays).
    pub churn: Option<f64>,
}

/// When a connection ends by the bot's choice, and how.
#[derive(Clone, Copy, Debug)]
struct Departure {
    after: Duration,
    /// A leave message; otherwise the connection just drops, as in a crash.
    for_good: bool,
}

/// One connection to make: to which match, into which slot, having missed which ticks since
/// the relay cut the last one, and when to leave.
struct Attempt<'a> {
    match_id: &'a str,
    rejoin: Option<PlayerId>,
    missed_from: Option<Tick>,
    stay: Option<Departure>,
}

/// How a connection ended.
enum Ended {
    /// The run is over.
    Stopped,
    /// The match is over: on to the next.
    MatchOver,
    /// The bot left, as planned: for good, or by dropping the connection (`slot` to rejoin).
    Left { slot: Option<PlayerId> },
    /// Refused; the kind is counted.
    Refused(CloseReason),
    /// The relay closed a connection the bot meant to keep: `missed_from` is the first tick
    /// it did not receive.
    Dropped {
        slot: Option<PlayerId>,
        missed_from: Option<Tick>,
        why: &'static str,
    },
}

/// What one connection tracks of its frames.
struct Frames {
    /// Ticks from here on are live (not catch-up).
    live_from: Tick,
    expected: Option<Tick>,
    /// The earliest `arrival - tick * period` of a live frame: the best case.
    base: Option<Instant>,
    /// Catch-up ticks whose hashes are not yet reported.
    unreported: Vec<Tick>,
}

impl Bot {
    /// Plays until `stop`.
    pub async fn run(self, tally: Arc<Tally>, stop: CancellationToken, seed: u64) {
        let mut rng = <Xoshiro256PlusPlus as rand::SeedableRng>::seed_from_u64(seed);
        let (mut series, mut rejoin, mut missed_from) = (0u64, None, None);
        let mut first = true;
        while !stop.is_cancelled() {
            // Half the departures are for good, half a crash that rejoins the slot.
            let stay = self.churn.map(|mean| Departure {
                after: Duration::from_secs_f64(mean * rng.random_range(0.5..1.5)),
                for_good: rng.random_bool(0.5),
            });
            let match_id = format!("{}.{series}", self.series);
            let attempt = Attempt {
                match_id: &match_id,
                rejoin,
                missed_from: missed_from.take(),
                stay,
            };
            let ended = self.connection(attempt, &tally, &stop, &mut first).await;
            match ended {
                Ok(Ended::Stopped) => return,
                Ok(Ended::MatchOver) => {
                    (series, rejoin) = (series + 1, None);
                    Tally::count(&tally.matches_ended, 1);
                }
                Ok(Ended::Left { slot }) => {
                    rejoin = slot;
                    Tally::count(&tally.departures, 1);
                    tokio::time::sleep(Duration::from_millis(rng.random_range(100..2000))).await;
                }
                Ok(Ended::Refused(refusal)) => {
                    tally.refused(&kind(&refusal));
                    match refusal {
                        CloseReason::MatchOver => (series, rejoin) = (series + 1, None),
                        // The slot is gone: join as who it is, into whichever slot.
                        CloseReason::NoSuchSlot | CloseReason::NotYourSlot => rejoin = None,
                        _ => {}
                    }
                    tokio::time::sleep(Duration::from_millis(rng.random_range(100..1000))).await;
                }
                Ok(Ended::Dropped {
                    slot,
                    missed_from: m,
                    why,
                })
                | Err((slot, m, why)) => {
                    tally.dropped(why);
                    (rejoin, missed_from) = (slot, m);
                }
            }
        }
    }

    /// One connection, from hello to its end.
    async fn connection(
        &self,
        attempt: Attempt<'_>,
        tally: &Tally,
        stop: &CancellationToken,
        first: &mut bool,
    ) -> Result<Ended, (Option<PlayerId>, Option<Tick>, &'static str)> {
        let Attempt {
            match_id,
            rejoin,
            missed_from,
            stay,
        } = attempt;
        let connected = self.dial.connect(match_id).await;
        let mut wire = connected.map_err(|why| (rejoin, missed_from, why))?;
        let name = format!("bot-{}", self.player);
        let hello = ClientMsg::Hello {
            protocol: PROTOCOL_VERSION,
            token: Token::mint_for(&self.secret, match_id, &name, Duration::from_secs(3600)),
            match_id: match_id.to_owned(),
            settings: Vec::new(),
            rejoin,
        };
        let mut slot = rejoin;
        let cut = |slot, frames: &Option<Frames>| {
            (
                slot,
                frames.as_ref().and_then(|f| f.expected),
                "send failed",
            )
        };
        wire.send(hello)
            .await
            .map_err(|_| (slot, missed_from, "send failed"))?;
        Tally::count(&tally.sent, 1);
        let leave_at = stay.map(|s| Instant::now() + s.after);
        let period = Duration::from_secs_f64(1.0 / f64::from(self.rate));
        let mut frames: Option<Frames> = None;
        let mut delay = 3u64;
        loop {
            let msg = tokio::select! {
                msg = wire.next() => msg,
                () = stop.cancelled() => return Ok(Ended::Stopped),
                () = sleep_until(leave_at) => {
                    if stay.is_some_and(|s| s.for_good) {
                        let _ = wire.send(ClientMsg::Leave).await;
                        return Ok(Ended::Left { slot: None });
                    }
                    return Ok(Ended::Left { slot });
                }
            };
            let msg = match msg {
                Ok(msg) => msg,
                Err(why) => {
                    let missed_from = cut(slot, &frames).1.or(missed_from);
                    return Ok(Ended::Dropped {
                        slot,
                        missed_from,
                        why,
                    });
                }
            };
            let reply = match msg {
                ServerMsg::Welcome(w) => {
                    slot = Some(w.player);
                    Tally::count(&tally.joins, 1);
                    if let Some(m) = missed_from.filter(|_| tally.measuring()) {
                        Tally::count(&tally.lost, w.next_tick.0.saturating_sub(m.0));
                    }
                    frames = Some(Frames {
                        live_from: w.next_tick,
                        expected: None,
                        base: None,
                        unreported: Vec::new(),
                    });
                    None
                }
                ServerMsg::Frame { tick, .. } => {
                    let Some(f) = frames.as_mut() else {
                        let why = "a frame before the welcome";
                        return Ok(Ended::Dropped {
                            slot,
                            missed_from,
                            why,
                        });
                    };
                    if *first {
                        Tally::count(&tally.started, 1);
                        *first = false;
                    }
                    self.frame(f, tick, period, tally);
                    if tick < f.live_from {
                        f.unreported.push(tick);
                        None
                    } else {
                        let expected = f.expected;
                        for run in f.unreported.chunks(MAX_HASHES_PER_MESSAGE) {
                            let hashes = run.iter().map(|t| t.0).collect();
                            let msg = ClientMsg::Hashes {
                                first: run[0],
                                hashes,
                            };
                            wire.feed(msg)
                                .await
                                .map_err(|_| (slot, expected, "send failed"))?;
                        }
                        f.unreported.clear();
                        Some(ClientMsg::Input {
                            tick: tick.plus(1 + delay),
                            forces: vec![],
                            command: Vec::new(),
                            hash: Some((tick, tick.0)),
                        })
                    }
                }
                ServerMsg::Ping { nonce, .. } => Some(ClientMsg::Pong { nonce }),
                ServerMsg::InputDelay { delay: d, .. } => {
                    delay = u64::from(d);
                    None
                }
                ServerMsg::CheckpointRequest { tick } => {
                    for part in split(Bytes::from_static(b"a bot's checkpoint")) {
                        let msg = ClientMsg::Checkpoint {
                            tick,
                            hash: tick.0,
                            part,
                        };
                        wire.feed(msg).await.map_err(|_| cut(slot, &frames))?;
                    }
                    None
                }
                ServerMsg::Desync(_) => {
                    Tally::count(&tally.desyncs, 1);
                    None
                }
                ServerMsg::MatchEnded(_) => return Ok(Ended::MatchOver),
                ServerMsg::Closing(r) => return Ok(Ended::Refused(r)),
                _ => None,
            };
            if let Some(reply) = reply {
                wire.send(reply).await.map_err(|_| cut(slot, &frames))?;
                Tally::count(&tally.sent, 1);
            }
        }
    }

    /// Counts a frame: a gap before it is lost ticks; a live one's delay after its best case.
    fn frame(&self, f: &mut Frames, tick: Tick, period: Duration, tally: &Tally) {
        let measuring = tally.measuring();
        if let Some(expected) = f.expected.filter(|&e| measuring && tick > e) {
            Tally::count(&tally.lost, tick.0 - expected.0);
        }
        f.expected = Some(tick.plus(1));
        if !measuring {
            return;
        }
        Tally::count(&tally.frames, 1);
        if tick < f.live_from {
            return;
        }
        let now = Instant::now();
        let since_start = period.mul_f64(tick.0 as f64);
        let scheduled = now.checked_sub(since_start).unwrap_or(now);
        let base = f.base.map_or(scheduled, |b| b.min(scheduled));
        f.base = Some(base);
        tally.delay(now.duration_since(base + since_start).as_micros() as u64);
    }
}

/// Sleeps until `at`, or forever.
async fn sleep_until(at: Option<Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}
