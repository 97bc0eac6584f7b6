//! The relay's match state machine under arbitrary sequences of joins, spectators, inputs,
//! hashes, dumps, checkpoints, disputes, pings, leaves, drops and ticks, with small limits so
//! that the fuzzer reaches them.
//!
//! Invariants, after every event:
//! - no panic;
//! - frames go out in strict tick order, one per tick, and only while the match runs;
//! - a frame's inputs are sorted by player, one entry per player, each from a player (not a
//!   spectator) who sent forces for that tick or an earlier one, within the force limits;
//! - a connection the match closes (but at its end) leaves no ghost: its player is no longer
//!   connected;
//! - the memory the match holds stays within a bound set by its limits and the ticks played
//!   (counted by a counting allocator, so nothing the match keeps escapes it).
//!
//! Disputes name any tick, players rejoin and dispute again, fall silent, and report after a
//! desync; spectators take players' names.

#![no_main]

use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use springlock_net::{ClientMsg, Force, NodeId, Part, PlayerId, ServerMsg, Tick};
use springlock_server::{DelayPolicy, Match, MatchConfig, Out, PayloadBudget, Phase, To};
use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

/// Bytes allocated and not yet freed, by everything in this process.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, counting sizes on the way.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

const PLAYERS: u8 = 4;
const SPECTATORS: u8 = 2;
const MAX_FORCES: u32 = 4;
const MAX_FORCE_BITS: i64 = 1 << 40;
const MAX_SNAPSHOT: usize = 2048;
/// Room for two of the largest snapshots (one dump), so that some uploads find none.
const BUDGET: usize = 2 * MAX_SNAPSHOT;
const TICK_RATE: u16 = 30;
/// Short, so that some commands are too long.
const MAX_COMMAND: u16 = 4;

fn config() -> MatchConfig {
    MatchConfig {
        tick_rate: TICK_RATE,
        input_delay: DelayPolicy::Auto { min: 1, max: 8 },
        max_players: PLAYERS,
        start_players: 2,
        max_force_bits: MAX_FORCE_BITS,
        max_forces_per_tick: MAX_FORCES,
        max_command_bytes: MAX_COMMAND,
        input_window: 16,
        rejoin_grace: 10,
        tick_limit: Some(400),
        checkpoint_every: 8,
        max_snapshot_bytes: MAX_SNAPSHOT,
        max_spectators: SPECTATORS,
        hash_silence: 20,
    }
}

/// A tick near the match's next one: mostly just behind or ahead of it, sometimes anywhere.
#[derive(Arbitrary, Debug, Clone, Copy)]
enum When {
    Near(i8),
    Far(u64),
}

impl When {
    fn at(self, next: Tick) -> Tick {
        match self {
            When::Near(d) => Tick(next.0.saturating_add_signed(i64::from(d))),
            When::Far(t) => Tick(t),
        }
    }
}

/// A part of a payload: a short run of bytes with whatever offset and total it claims.
#[derive(Arbitrary, Debug)]
struct Piece {
    total: u16,
    offset: u16,
    len: u8,
    fill: u8,
}

impl Piece {
    fn part(&self) -> Part {
        Part {
            total: u32::from(self.total),
            offset: u32::from(self.offset),
            bytes: vec![self.fill; usize::from(self.len) * 8].into(),
        }
    }
}

#[derive(Arbitrary, Debug)]
enum Event {
    Join {
        name: u8,
        rejoin: Option<u8>,
    },
    Watch {
        name: u8,
    },
    Input {
        who: u8,
        when: When,
        forces: Vec<(u32, i64)>,
        command: Vec<u8>,
        hash: Option<(When, u8)>,
    },
    Hashes {
        who: u8,
        first: When,
        hashes: Vec<u8>,
    },
    Start {
        who: u8,
    },
    Dump {
        who: u8,
        when: When,
        piece: Piece,
    },
    Checkpoint {
        who: u8,
        when: When,
        hash: u8,
        piece: Piece,
    },
    BadCheckpoint {
        who: u8,
        when: When,
    },
    FetchDumps {
        who: u8,
        when: When,
    },
    Pong {
        who: u8,
        nonce: u8,
    },
    Hello {
        who: u8,
    },
    Leave {
        who: u8,
    },
    Resync {
        who: u8,
    },
    Drop {
        who: u8,
    },
    Tick {
        ms: u8,
    },
}

/// What the checks remember between events.
#[derive(Default)]
struct Watcher {
    /// The tick of the last frame sent.
    last_frame: Option<Tick>,
    frames: u64,
    /// Per player, the earliest tick it sent an input (forces or a command) for.
    forces_from: BTreeMap<PlayerId, Tick>,
    spectators: Vec<PlayerId>,
}

impl Watcher {
    fn check(&mut self, state: &Match, out: &[Out]) {
        // Catch-up frames (to one joiner) are ticks already played, in order.
        let mut catch_up: Option<Tick> = None;
        for o in out {
            if let Out::Close(p) = o
                && state.phase() != Phase::Ended
            {
                assert!(!state.is_connected(*p), "{p:?} closed but still connected");
            }
            let Out::Send(to, ServerMsg::Frame { tick, inputs }) = o else {
                continue;
            };
            if let To::One(_) = to {
                assert!(
                    self.last_frame.is_some_and(|last| *tick <= last),
                    "a frame not played"
                );
                assert!(
                    catch_up.is_none_or(|c| *tick == c.plus(1)),
                    "catch-up out of order"
                );
                catch_up = Some(*tick);
            } else {
                assert_eq!(*to, To::All, "a live frame goes to everyone");
                assert!(
                    state.phase() != Phase::Waiting,
                    "frames only once the match runs"
                );
                if let Some(last) = self.last_frame {
                    assert_eq!(*tick, last.plus(1), "frames in strict tick order");
                }
                self.last_frame = Some(*tick);
                self.frames += 1;
            }
            assert!(
                inputs.is_sorted_by(|a, b| a.0 < b.0),
                "sorted, one per player"
            );
            for (player, input) in inputs {
                assert!(!self.spectators.contains(player), "a spectator's input");
                let from = self.forces_from.get(player);
                assert!(
                    from.is_some_and(|f| f <= tick),
                    "input {player:?} never sent"
                );
                let forces = &input.forces;
                assert!(!input.is_empty() && forces.len() <= MAX_FORCES as usize);
                assert!(input.command.len() <= usize::from(MAX_COMMAND));
                for f in forces {
                    assert!(
                        f.bits
                            .iter()
                            .all(|b| b.unsigned_abs() <= MAX_FORCE_BITS as u64)
                    );
                }
            }
        }
    }

    /// The most the match may hold: a base, the frames played (each at most every player's
    /// largest input), and the snapshots its limits admit (checkpoints kept and uploading,
    /// dumps).
    fn bound(&self) -> usize {
        let frame = usize::from(PLAYERS) * (64 + MAX_FORCES as usize * 40);
        let slots = usize::from(PLAYERS + SPECTATORS);
        (256 << 10) + (self.frames as usize + 64) * frame + 4 * slots * MAX_SNAPSHOT * 2
    }
}

fn id(who: u8) -> PlayerId {
    PlayerId(who % (PLAYERS + SPECTATORS + 1))
}

fn message(event: &Event, next: Tick, watcher: &mut Watcher) -> Option<(PlayerId, ClientMsg)> {
    let msg = match event {
        Event::Input {
            who,
            when,
            forces,
            command,
            hash,
        } => {
            let tick = when.at(next);
            let forces: Vec<Force> = forces
                .iter()
                .map(|&(node, x)| Force {
                    node: NodeId(node % 64),
                    bits: [x, x.wrapping_neg(), x / 3],
                })
                .collect();
            if !forces.is_empty() || !command.is_empty() {
                let from = watcher.forces_from.entry(id(*who)).or_insert(tick);
                *from = (*from).min(tick);
            }
            let hash = hash.map(|(w, h)| (w.at(next), u64::from(h % 4)));
            let command = command.clone();
            let msg = ClientMsg::Input {
                tick,
                forces,
                command,
                hash,
            };
            (*who, msg)
        }
        Event::Hashes { who, first, hashes } => {
            let hashes = hashes.iter().map(|&h| u64::from(h % 4)).collect();
            (
                *who,
                ClientMsg::Hashes {
                    first: first.at(next),
                    hashes,
                },
            )
        }
        Event::Start { who } => (*who, ClientMsg::Start),
        Event::Dump { who, when, piece } => (
            *who,
            ClientMsg::Dump {
                tick: when.at(next),
                part: piece.part(),
            },
        ),
        Event::Checkpoint {
            who,
            when,
            hash,
            piece,
        } => {
            let (tick, hash, part) = (when.at(next), u64::from(hash % 4), piece.part());
            (*who, ClientMsg::Checkpoint { tick, hash, part })
        }
        Event::BadCheckpoint { who, when } => (
            *who,
            ClientMsg::BadCheckpoint {
                tick: when.at(next),
            },
        ),
        Event::FetchDumps { who, when } => (
            *who,
            ClientMsg::FetchDumps {
                tick: when.at(next),
            },
        ),
        Event::Pong { who, nonce } => (
            *who,
            ClientMsg::Pong {
                nonce: u64::from(*nonce),
            },
        ),
        Event::Hello { who } => {
            let token = springlock_net::Token::mint_for(b"s", "m", "x", Duration::from_secs(9));
            let hello = ClientMsg::Hello {
                protocol: springlock_net::PROTOCOL_VERSION,
                match_id: "m".into(),
                token,
                settings: vec![],
                rejoin: None,
            };
            (*who, hello)
        }
        Event::Leave { who } => (*who, ClientMsg::Leave),
        Event::Resync { who } => (*who, ClientMsg::Resync),
        _ => return None,
    };
    Some((id(msg.0), msg.1))
}

fuzz_target!(|events: Vec<Event>| {
    let base = LIVE.load(Ordering::Relaxed);
    let budget = PayloadBudget::new(BUDGET);
    let mut state = Match::with_budget(config(), b"fuzz".to_vec(), budget.clone());
    let mut watcher = Watcher::default();
    let mut now = Duration::ZERO;
    for event in &events {
        let out = match event {
            Event::Join { name, rejoin } => {
                let rejoin = rejoin.map(id);
                match state.join(format!("p{}", name % 6), rejoin) {
                    Ok((_, out)) => out,
                    Err(_) => continue,
                }
            }
            Event::Watch { name } => match state.watch(format!("p{}", name % 8)) {
                Ok((spectator, out)) => {
                    watcher.spectators.push(spectator);
                    out
                }
                Err(_) => continue,
            },
            Event::Drop { who } => state.drop_player(id(*who)),
            Event::Tick { ms } => {
                now += Duration::from_millis(u64::from(*ms));
                state.set_now(now);
                state.tick()
            }
            other => match message(other, state.next_tick(), &mut watcher) {
                Some((player, msg)) => state.handle(player, msg),
                None => continue,
            },
        };
        watcher.check(&state, &out);
        drop(out);
        let held = LIVE.load(Ordering::Relaxed).saturating_sub(base);
        assert!(held <= watcher.bound(), "the match holds {held} bytes");
        assert!(budget.held() <= BUDGET as i64, "past the budget");
    }
    let out = state.shut_down();
    watcher.check(&state, &out);
    drop(state);
    assert_eq!(budget.held(), 0, "a match gone holds no room");
});
