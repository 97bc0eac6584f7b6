//! Real players (a `Session` and a `Lockstep` over any transport) on threads of their own,
//! and what they saw: every tick's hash and when it was applied.

use super::request;
use springlock_net::{Event, Force, Lockstep, NodeId, Session, Transport};
use springlock_sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Eight nodes joined by springs: cheap enough for many peers in a debug build.
pub fn tiny_world() -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 100)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(50), Fixed::ONE);
    world
        .add_lattice(&Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs))
        .unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}

/// What a player saw.
#[derive(Debug, Default)]
pub struct Played {
    /// Every applied tick's hash.
    pub hashes: BTreeMap<u64, u64>,
    /// When each tick was applied.
    pub applied: BTreeMap<u64, Instant>,
}

impl Played {
    /// How late each tick was applied against the schedule of the earliest one at
    /// `rate` Hz (the earliest is 0): what a player waits for its frames beyond the best.
    pub fn lateness(&self, rate: u16) -> Vec<Duration> {
        let period = 1.0 / f64::from(rate);
        let Some(base) = self.applied.values().min() else {
            return Vec::new();
        };
        let offsets: Vec<f64> = self
            .applied
            .iter()
            .map(|(tick, at)| (*at - *base).as_secs_f64() - *tick as f64 * period)
            .collect();
        let best = offsets.iter().copied().fold(f64::INFINITY, f64::min);
        offsets
            .iter()
            .map(|o| Duration::from_secs_f64(o - best))
            .collect()
    }
}

/// One player of `match_id` until tick `ticks`, pushing node 0 every tick; or why it could
/// not play (the session's words). Gives up after `within`.
pub fn play(
    transport: Box<dyn Transport>,
    match_id: &str,
    name: &str,
    ticks: u64,
    within: Duration,
) -> Result<Played, String> {
    let request = request(match_id, name);
    // Long enough for a QUIC handshake through a lossy link (the lossy tests in quic.rs).
    let mut session = Session::join(transport, request, Duration::from_secs(30));
    loop {
        match session.poll().pop() {
            Some(Event::Welcome(_)) => break,
            Some(Event::Disconnected(why)) => return Err(why.to_string()),
            Some(other) => return Err(format!("{other:?}")),
            None => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    let mut game = Lockstep::new(session, tiny_world());
    let mut played = Played::default();
    let push = Force::new(NodeId(0), Vec3::new(Fixed::ONE, Fixed::ZERO, Fixed::ZERO));
    let started = Instant::now();
    while (played.hashes.len() as u64) < ticks {
        // One frame at a time, so that every tick's hash is seen.
        loop {
            let events = game.update(1);
            for event in &events {
                if let Event::Disconnected(_) | Event::Ended(_) = event {
                    return Err(format!("{event:?}"));
                }
            }
            let Some((tick, hash)) = game.last_hash() else {
                break;
            };
            if played.hashes.insert(tick.0, hash).is_some() {
                break;
            }
            played.applied.insert(tick.0, Instant::now());
            while game.wanted_input().is_some() {
                game.push_input(vec![push]).unwrap();
            }
        }
        if started.elapsed() > within {
            return Err(format!("only {} ticks in {within:?}", played.hashes.len()));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(played)
}

/// Asserts that every player applied each of ticks 0 to `ticks - 1`, with every hash equal
/// to the first player's.
pub fn agree(players: &[Played], ticks: u64) {
    for (i, player) in players.iter().enumerate() {
        for tick in 0..ticks {
            let hash = player.hashes.get(&tick);
            assert!(hash.is_some(), "player {i} never applied tick {tick}");
            assert_eq!(
                hash,
                players[0].hashes.get(&tick),
                "player {i}, tick {tick}"
            );
        }
    }
}
