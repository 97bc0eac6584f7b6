//! The lockstep loop over an in-memory relay: a peer behind the relay when the match ends
//! still applies every frame sent before the end, and hears of the end after the last one.

use springlock_net::{
    ClientMsg, EndReason, Event, Force, Input, InputError, InputLimits, JoinRequest, Lockstep,
    MemoryTransport, NodeId, PlayerId, Rejection, Role, ServerMsg, Session, Tick, Token, Welcome,
};
use springlock_sim::{Fixed, Node, Scalar, Simulation, Vec3, World};
use std::time::Duration;

fn joined() -> (Lockstep, springlock_net::MemoryRelay) {
    joined_with(InputLimits {
        max_forces_per_tick: 64,
        max_force_bits: i64::MAX,
        max_command_bytes: 64,
    })
}

/// A player welcomed by the in-memory relay under `limits`.
fn joined_with(limits: InputLimits) -> (Lockstep, springlock_net::MemoryRelay) {
    let world = World::new(Fixed::from_ratio(1, 60)).unwrap();
    joined_on(
        limits,
        Simulation::standard(world, Vec3::ZERO).unwrap(),
        |l| l,
    )
}

/// A player of `sim` (set up by `setup`) welcomed by the in-memory relay under `limits`.
fn joined_on(
    limits: InputLimits,
    sim: Simulation<Fixed>,
    setup: impl FnOnce(Lockstep) -> Lockstep,
) -> (Lockstep, springlock_net::MemoryRelay) {
    let (transport, relay) = MemoryTransport::pair();
    relay
        .to_client
        .send(ServerMsg::Welcome(Welcome {
            player: PlayerId(0),
            role: Role::Player,
            tick_rate: 60,
            input_delay: 1,
            settings: vec![],
            limits,
            roster: vec![(PlayerId(0), "n".into())],
            next_tick: Tick(0),
            checkpoint: None,
        }))
        .unwrap();
    let request = JoinRequest {
        match_id: "m".into(),
        token: Token::mint_for(b"s", "m", "n", Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let session = Session::join(Box::new(transport), request, Duration::from_secs(1));
    let mut lockstep = setup(Lockstep::new(session, sim));
    assert!(matches!(&lockstep.update(0)[..], [Event::Welcome(_)]));
    (lockstep, relay)
}

fn frame(tick: u64) -> ServerMsg {
    ServerMsg::Frame {
        tick: Tick(tick),
        inputs: vec![],
    }
}

#[test]
fn the_end_comes_after_the_last_frame_sent_before_it_is_applied() {
    let (mut lockstep, relay) = joined();
    for tick in 0..10 {
        relay.to_client.send(frame(tick)).unwrap();
    }
    relay
        .to_client
        .send(ServerMsg::MatchEnded(EndReason::TickLimit))
        .unwrap();
    let mut ended_at = None;
    for _ in 0..6 {
        let events = lockstep.update(3);
        if events.contains(&Event::Ended(EndReason::TickLimit)) {
            assert_eq!(ended_at, None, "the end is told once");
            ended_at = Some(lockstep.next_tick());
        }
    }
    assert_eq!(ended_at, Some(Tick(10)));
    assert!(lockstep.session().is_closed());
}

#[test]
fn an_update_names_every_tick_it_confirmed_with_its_hash() {
    let falling = || {
        let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
        let body = world.add_structure().unwrap();
        let node = Node::new(Vec3::ZERO, Fixed::from_int(1));
        world.add_node(body, node).unwrap();
        Simulation::standard(
            world,
            Vec3::new(Fixed::ZERO, Fixed::from_int(-10), Fixed::ZERO),
        )
        .unwrap()
    };
    let limits = InputLimits {
        max_forces_per_tick: 64,
        max_force_bits: i64::MAX,
        max_command_bytes: 64,
    };
    // A history of two ticks: the hashes of an update's frames do not depend on it.
    let (mut lockstep, relay) = joined_on(limits, falling(), |l| l.with_history(2));
    for tick in 0..20 {
        relay.to_client.send(frame(tick)).unwrap();
    }
    lockstep.update(usize::MAX);
    assert_eq!(lockstep.next_tick(), Tick(20));
    let mut alone = falling();
    let expected: Vec<(Tick, u64)> = (0..20)
        .map(|tick| {
            alone.step();
            (Tick(tick), alone.state_hash())
        })
        .collect();
    assert_eq!(lockstep.confirmed_hashes(), expected.as_slice());
    let distinct: std::collections::BTreeSet<u64> = expected.iter().map(|e| e.1).collect();
    assert_eq!(
        distinct.len(),
        20,
        "a falling node hashes differently every tick"
    );
    lockstep.update(usize::MAX);
    assert_eq!(lockstep.confirmed_hashes(), &[], "nothing new confirmed");
}

#[test]
fn an_end_with_a_frame_missing_before_it_is_not_held_back() {
    let (mut lockstep, relay) = joined();
    for tick in [0, 1, 3] {
        relay.to_client.send(frame(tick)).unwrap();
    }
    relay
        .to_client
        .send(ServerMsg::MatchEnded(EndReason::TickLimit))
        .unwrap();
    let events = lockstep.update(100);
    assert!(
        events.contains(&Event::Ended(EndReason::TickLimit)),
        "{events:?}"
    );
    assert_eq!(lockstep.next_tick(), Tick(2));
}

/// Found by review: `push_input` said `Ok` to forces the relay would reject (the loss showed
/// up a round trip later as a rejection) and to anything while the connection was closed.
#[test]
fn push_input_refuses_what_the_relay_would_reject_and_anything_once_closed() {
    let limits = InputLimits {
        max_forces_per_tick: 2,
        max_force_bits: 1 << 32,
        max_command_bytes: 64,
    };
    let (mut lockstep, relay) = joined_with(limits);
    relay.to_client.send(frame(0)).unwrap();
    lockstep.update(1);
    let tick = lockstep.wanted_input().expect("an input is owed");
    let push = |n: u32, newtons: i32| -> Vec<Force> {
        let force = |i| Force::new(NodeId(i), Vec3::from_int(newtons, 0, 0));
        (0..n).map(force).collect()
    };
    let many = Rejection::TooManyForces { tick, max: 2 };
    assert_eq!(
        lockstep.push_input(push(3, 1)),
        Err(InputError::OverLimit(many))
    );
    let (node, max_bits) = (NodeId(0), 1 << 32);
    let strong = Rejection::ForceTooLarge { node, max_bits };
    assert_eq!(
        lockstep.push_input(push(1, -2)),
        Err(InputError::OverLimit(strong))
    );
    assert_eq!(lockstep.wanted_input(), Some(tick), "still owed");
    assert_eq!(lockstep.push_input(push(2, 1)), Ok(tick), "at the limits");
    let sent: Vec<ClientMsg> = std::iter::from_fn(|| relay.from_client.try_recv().ok()).collect();
    let inputs = sent.iter().filter(|m| matches!(m, ClientMsg::Input { .. }));
    assert_eq!(
        inputs.count(),
        1,
        "only the input within the limits: {sent:?}"
    );

    let ended = ServerMsg::MatchEnded(EndReason::TickLimit);
    relay.to_client.send(ended).unwrap();
    lockstep.update(10);
    assert!(lockstep.session().is_closed());
    assert_eq!(lockstep.push_input(Vec::new()), Err(InputError::Closed));
}

/// A command rule that keeps its tally in a structure column, as a game keeps its state.
fn tally(world: &mut World<Fixed>, player: PlayerId, bytes: &[u8]) {
    let Some(column) = world.find_structure_column::<u64>("tally") else {
        return;
    };
    if let Ok((values, _, _)) = world.structure_column_mut(column) {
        values[0] += 1000 * u64::from(player.0) + bytes.len() as u64;
    }
}

/// Commands reach the game's rule before the step, live and when a dump re-simulates the
/// tick from the history; push_input refuses one over the limit.
#[test]
fn commands_go_through_the_games_rule_live_and_in_re_simulation() {
    let limits = InputLimits {
        max_forces_per_tick: 4,
        max_force_bits: i64::MAX,
        max_command_bytes: 8,
    };
    let tallied = || {
        let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
        world.add_structure().unwrap();
        world.attach_structure_column("tally", 0u64).unwrap();
        Simulation::standard(world, Vec3::ZERO).unwrap()
    };
    let (mut lockstep, relay) = joined_on(limits, tallied(), |l| l.with_commands(tally));

    let mut hashes = std::collections::BTreeMap::new();
    for tick in 0..40u64 {
        let inputs = match tick % 5 {
            0 => vec![(
                PlayerId(2),
                Input {
                    forces: vec![],
                    command: vec![1; (tick % 7) as usize + 1],
                },
            )],
            _ => vec![],
        };
        let tick = Tick(tick);
        relay
            .to_client
            .send(ServerMsg::Frame { tick, inputs })
            .unwrap();
        lockstep.update(1);
        hashes.insert(tick, lockstep.last_hash().unwrap().1);
    }
    let column = lockstep.sim().world().find_structure_column::<u64>("tally");
    let value = lockstep
        .sim()
        .world()
        .structure_column(column.unwrap())
        .unwrap()[0];
    let expected: u64 = (0..40).step_by(5).map(|t| 2000 + t % 7 + 1).sum();
    assert_eq!(value, expected);
    assert_eq!(lockstep.input_stats().commands, 8);

    // A dump of tick 36 is re-simulated from the keyframe of tick 32, commands and all.
    while relay.from_client.try_recv().is_ok() {}
    let tick = Tick(36);
    relay
        .to_client
        .send(ServerMsg::DumpRequest { tick })
        .unwrap();
    lockstep.update(0);
    let part = std::iter::from_fn(|| relay.from_client.try_recv().ok())
        .find_map(|m| match m {
            ClientMsg::Dump {
                tick: Tick(36),
                part,
            } => Some(part),
            _ => None,
        })
        .expect("the dump was uploaded");
    let (_, bytes) = springlock_net::Assembly::start(part, 1 << 20).unwrap();
    let dump = springlock_net::Dump::from_bytes(&bytes.expect("one part")).unwrap();
    let mut check = tallied();
    check.restore(&dump.snapshot).unwrap();
    assert_eq!(
        check.state_hash(),
        hashes[&tick],
        "re-simulated with its commands"
    );

    let owed = lockstep.wanted_input().expect("an input is owed");
    let long = Input {
        forces: vec![],
        command: vec![0; 9],
    };
    let refused = Rejection::CommandTooLong {
        tick: owed,
        len: 9,
        max: 8,
    };
    assert_eq!(
        lockstep.push_input(long),
        Err(InputError::OverLimit(refused))
    );
}
