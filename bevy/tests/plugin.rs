//! The plugin against an in-memory relay whose every message the test writes: a lost
//! connection's end after every frame received, input past the relay's limits, and a new
//! match replacing the last.

mod common;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use common::{Seen, confirmed, record};
use springlock_bevy::prelude::*;
use springlock_net::{
    ClientMsg, InputError, InputLimits, JoinRequest, MemoryRelay, MemoryTransport, Role, ServerMsg,
    Session, Token, Welcome,
};
use springlock_sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};
use std::time::Duration;

const LIMITS: InputLimits = InputLimits {
    max_forces_per_tick: 8,
    max_force_bits: i64::MAX,
    max_command_bytes: 4,
};

/// A session welcomed as `player` at `tick_rate` by an in-memory relay.
fn joined(player: u8, tick_rate: u16) -> (Session, MemoryRelay) {
    let (transport, relay) = MemoryTransport::pair();
    let welcome = Welcome {
        player: PlayerId(player),
        role: Role::Player,
        tick_rate,
        input_delay: 1,
        settings: vec![],
        limits: LIMITS,
        roster: vec![(PlayerId(player), "me".into())],
        next_tick: Tick(0),
        checkpoint: None,
    };
    relay.to_client.send(ServerMsg::Welcome(welcome)).unwrap();
    let request = JoinRequest {
        match_id: "m".into(),
        token: Token::mint_for(b"s", "m", "me", Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let session = Session::join(Box::new(transport), request, Duration::from_secs(1));
    (session.with_silence_timeout(None), relay)
}

/// A cube of `side`^3 nodes.
fn cube(side: u32) -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
    let lattice = Lattice::new([side; 3], Fixed::ONE, Fixed::ONE, springs);
    world.add_lattice(&lattice).unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}

fn springlock(session: Session, side: u32) -> Springlock {
    Springlock::join(session, move |session, _| {
        Ok(Lockstep::new(session, cube(side)))
    })
}

fn app(plugin: SpringlockPlugin, springlock: Springlock) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, plugin))
        .insert_resource(TimeUpdateStrategy::FixedTimesteps(1))
        .insert_resource(springlock)
        .init_resource::<Seen>()
        .add_systems(Update, record);
    app.finish();
    app.cleanup();
    // The first update runs no fixed step.
    app.update();
    app
}

fn frame(tick: u64) -> ServerMsg {
    ServerMsg::Frame {
        tick: Tick(tick),
        inputs: vec![],
    }
}

#[test]
fn a_lost_connections_end_comes_after_every_frame_received() {
    let (session, relay) = joined(0, 60);
    let plugin = SpringlockPlugin {
        max_steps: 10,
        ..default()
    };
    let mut app = app(plugin, springlock(session, 2));
    app.update();
    for tick in 0..100 {
        relay.to_client.send(frame(tick)).unwrap();
    }
    drop(relay);
    for _ in 0..15 {
        app.update();
    }
    let seen = &app.world().resource::<Seen>().0;
    let ticks: Vec<u64> = confirmed(seen).iter().map(|(t, _)| t.0).collect();
    assert_eq!(ticks, (0..100).collect::<Vec<_>>(), "ten a step, every one");
    assert!(
        matches!(seen.last(), Some(MatchEvent::Disconnected(_))),
        "{:?}",
        seen.last()
    );
    assert_eq!(seen.iter().filter(|e| e.is_final()).count(), 1);
    assert!(app.world().resource::<MatchStatus>().over);
}

#[test]
fn an_input_past_the_limits_goes_empty_and_its_command_is_dropped() {
    let (session, relay) = joined(0, 60);
    let mut app = app(SpringlockPlugin::default(), springlock(session, 2));
    app.update();
    app.world_mut().resource_mut::<TickInput>().command = vec![7; 10];
    for tick in 0..5 {
        relay.to_client.send(frame(tick)).unwrap();
        app.update();
    }
    let inputs: Vec<(Tick, Vec<u8>)> = relay
        .drain()
        .into_iter()
        .filter_map(|m| match m {
            ClientMsg::Input { tick, command, .. } => Some((tick, command)),
            _ => None,
        })
        .collect();
    let ticks: Vec<u64> = inputs.iter().map(|(t, _)| t.0).collect();
    // The input delay is 1: after frame 4, the input of tick 6 is owed.
    assert_eq!(ticks, (1..=6).collect::<Vec<_>>(), "every tick owed, once");
    assert!(inputs.iter().all(|(_, c)| c.is_empty()), "{inputs:?}");
    let refused: Vec<&MatchEvent> = app
        .world()
        .resource::<Seen>()
        .0
        .iter()
        .filter(|e| matches!(e, MatchEvent::InputNotSent(InputError::OverLimit(_))))
        .collect();
    assert_eq!(refused.len(), 1, "told once: the command is dropped");
    assert!(app.world().resource::<TickInput>().command.is_empty());
}

#[test]
fn a_new_match_starts_the_status_the_clock_and_the_mirror_afresh() {
    let (session, first) = joined(0, 60);
    let mut app = app(SpringlockPlugin::default(), springlock(session, 2));
    app.update();
    for tick in 0..3 {
        first.to_client.send(frame(tick)).unwrap();
        app.update();
    }
    drop(first);
    for _ in 0..3 {
        app.update();
    }
    assert!(app.world().resource::<MatchStatus>().over);
    let nodes = |app: &mut App| {
        let mut q = app.world_mut().query::<&MirroredNode>();
        q.iter(app.world()).count()
    };
    assert_eq!(nodes(&mut app), 8);
    let mut q = app
        .world_mut()
        .query_filtered::<Entity, With<MirroredNode>>();
    let old: Vec<Entity> = q.iter(app.world()).collect();

    // Rejoined, as another slot of a match at another rate, with a bigger world.
    let (session, second) = joined(3, 20);
    app.insert_resource(springlock(session, 3));
    app.update();
    second.to_client.send(frame(0)).unwrap();
    app.update();
    let status = app.world().resource::<MatchStatus>().clone();
    assert_eq!(status.player, Some(PlayerId(3)));
    assert!(!status.over, "the new match is not over");
    assert_eq!(status.confirmed, Some(Tick(0)));
    let step = app.world().resource::<Time<bevy::time::Fixed>>().timestep();
    assert_eq!(step, Duration::from_millis(50), "20 ticks a second");
    assert_eq!(nodes(&mut app), 27);
    let gone = old.iter().all(|&e| app.world().get_entity(e).is_err());
    assert!(
        gone,
        "the last match's node entities are despawned, not reused"
    );
    let welcomes = app
        .world()
        .resource::<Seen>()
        .0
        .iter()
        .filter(|e| matches!(e, MatchEvent::Welcomed(_)))
        .count();
    assert_eq!(welcomes, 2);
}
