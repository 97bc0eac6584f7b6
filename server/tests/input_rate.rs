//! A game loop faster or slower than the tick rate still sends exactly one input per tick:
//! the match's frames show one push per tick from the player, none merged, none missing.

use springlock_net::{
    ClientMsg, Force, JoinRequest, Lockstep, MemoryRelay, MemoryTransport, NodeId, PlayerId,
    Session, Tick, Token,
};
use springlock_server::{DelayPolicy, Match, MatchConfig, Out, Record};
use springlock_sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};
use std::collections::BTreeMap;
use std::time::Duration;

fn world() -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 30)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(50), Fixed::ONE);
    world
        .add_lattice(&Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs))
        .unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}

/// Sends the player's messages in `out` to it; returns the frames recorded.
fn deliver(out: Vec<Out>, player: PlayerId, relay: &MemoryRelay) -> Vec<(Tick, usize)> {
    let mut frames = Vec::new();
    for o in out {
        match o {
            Out::Send(to, msg) if to.includes(player) => relay.to_client.send(msg).unwrap(),
            Out::Record(Record::Frame(tick, inputs)) => {
                let forces = inputs.iter().filter(|(p, _)| *p == player);
                frames.push((tick, forces.map(|(_, f)| f.forces.len()).sum()));
            }
            _ => {}
        }
    }
    frames
}

/// Substeps of the relay's tick: the clock fires every `TICK` substeps.
const TICK: u64 = 6;

/// Plays 300 ticks with a game loop running every `every` substeps (2: three times a tick;
/// 12: every other tick); returns how many forces the player has in each frame.
fn play(every: u64) -> BTreeMap<Tick, usize> {
    let config = MatchConfig {
        start_players: 1,
        input_delay: DelayPolicy::Fixed(3),
        checkpoint_every: 0,
        ..MatchConfig::default()
    };
    let mut relay_match = Match::new(config, vec![]);
    let (player, out) = relay_match.join("p".into(), None).unwrap();
    let (transport, relay) = MemoryTransport::pair();
    deliver(out, player, &relay);
    let request = JoinRequest {
        match_id: "m".into(),
        token: Token::mint_for(b"s", "m", "p", Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let session = Session::join(Box::new(transport), request, Duration::from_secs(1));
    assert!(matches!(
        relay.drain().front(),
        Some(ClientMsg::Hello { .. })
    ));
    let mut game = Lockstep::new(session, world());
    let mut frames = BTreeMap::new();
    let push = Force::new(NodeId(0), Vec3::from_int(1, 0, 0));
    for substep in 0..300 * TICK {
        if substep % TICK == 0 {
            frames.extend(deliver(relay_match.tick(), player, &relay));
        }
        if substep % every == 0 {
            game.update(100);
            while let Some(tick) = game.wanted_input() {
                assert_eq!(game.push_input(vec![push]), Ok(tick));
            }
            assert!(game.push_input(vec![push]).is_err(), "nothing more is owed");
            for msg in relay.drain() {
                frames.extend(deliver(relay_match.handle(player, msg), player, &relay));
            }
        }
    }
    frames
}

fn assert_one_push_per_tick(frames: &BTreeMap<Tick, usize>) {
    let first = frames
        .iter()
        .find(|(_, n)| **n > 0)
        .map(|(t, _)| *t)
        .unwrap();
    assert!(
        first <= Tick(8),
        "the first input arrives at once ({first})"
    );
    for (tick, n) in frames.range(first..) {
        assert_eq!(*n, 1, "{tick}: one push, not merged, not missing");
    }
    assert!(frames.len() >= 299);
}

#[test]
fn a_loop_at_three_times_the_tick_rate_sends_one_input_per_tick() {
    assert_one_push_per_tick(&play(TICK / 3));
}

#[test]
fn a_loop_at_half_the_tick_rate_sends_one_input_per_tick() {
    assert_one_push_per_tick(&play(TICK * 2));
}
