//! Two headless Bevy apps (MinimalPlugins) and a native bot through a real relay: every
//! tick's hash the same on all three, and the plugin's events in their documented order.

mod common;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use client_demo::arena::{self, Settings, Ship};
use client_demo::bots::{Bot, BotKind};
use common::{Seen, confirmed, record};
use springlock_bevy::prelude::*;
use springlock_net::{JoinRequest, Role, Session, TcpTransport, Token};
use springlock_server::{MatchConfig, ServerConfig};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

const SECRET: &[u8] = b"a test relay's secret, for loopback";
const MATCH: &str = "headless";
const TICKS: u64 = 600;
const SETTINGS: Settings = Settings { seed: 3, ships: 3 };

/// A relay on a loopback port, on a runtime of its own, for one match of three players that
/// ends at [`TICKS`].
fn relay() -> (SocketAddr, tokio::runtime::Runtime) {
    let mut config = ServerConfig::new(SECRET.to_vec());
    config.matches = MatchConfig {
        tick_rate: 120,
        start_players: 3,
        tick_limit: Some(TICKS),
        ..MatchConfig::default()
    };
    config.stats_every = None;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let addr = listener.local_addr().unwrap();
    runtime.spawn(springlock_server::run(
        listener,
        config,
        std::future::pending(),
    ));
    (addr, runtime)
}

fn join(addr: SocketAddr, name: &str) -> Session {
    let token = Token::mint_as(
        Role::Player,
        SECRET,
        MATCH,
        name,
        std::time::SystemTime::now() + Duration::from_secs(600),
    );
    let request = JoinRequest {
        match_id: MATCH.into(),
        token,
        settings: SETTINGS.to_bytes(),
        rejoin: None,
    };
    let transport = TcpTransport::connect(addr).unwrap();
    Session::join(Box::new(transport), request, Duration::from_secs(5))
}

/// The arena every peer builds from the welcome, with prediction.
fn build(session: Session, welcome: &springlock_net::Welcome) -> anyhow::Result<Lockstep> {
    let settings = Settings::from_bytes(&welcome.settings)?;
    let arena = arena::build(&settings, welcome.tick_rate)?;
    let lockstep = Lockstep::new(session, arena.sim).with_commands(client_demo::brace::command);
    Ok(lockstep.with_prediction(Prediction::default()))
}

/// A bot flying its ship, as a game's input system would.
#[derive(Resource)]
struct Pilot {
    bot: Bot,
    ships: Vec<Ship>,
}

fn steer(
    mut springlock: ResMut<Springlock>,
    status: Res<MatchStatus>,
    mut pilot: ResMut<Pilot>,
    mut input: ResMut<TickInput>,
) {
    let (Some(lockstep), Some(me)) = (springlock.lockstep(), status.player) else {
        return;
    };
    let Pilot { bot, ships } = &mut *pilot;
    input.0 = bot.decide(lockstep.sim().world(), usize::from(me.0), ships);
}

fn app(session: Session, seed: u64) -> App {
    let ships = arena::build(&SETTINGS, 120).unwrap().ships;
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, SpringlockPlugin::default()))
        // One fixed step per update: the test's loop is the game's clock.
        .insert_resource(TimeUpdateStrategy::FixedTimesteps(1))
        .insert_resource(Springlock::join(session, build))
        .insert_resource(Pilot {
            bot: Bot::new(BotKind::Chaser, seed, 0),
            ships,
        })
        .init_resource::<Seen>()
        .add_systems(FixedUpdate, steer.in_set(SpringlockSet::Input))
        .add_systems(Update, record);
    app.finish();
    app.cleanup();
    app
}

#[test]
fn two_bevy_apps_and_a_native_bot_agree_on_every_tick() {
    let (addr, _relay) = relay();
    let mut apps = [app(join(addr, "bevy-0"), 1), app(join(addr, "bevy-1"), 2)];
    let mut native: Option<Lockstep> = None;
    let mut joining = Some(join(addr, "native"));
    let ships = arena::build(&SETTINGS, 120).unwrap().ships;
    let mut bot = Bot::new(BotKind::Drifter, 3, 2);
    let mut native_hashes = BTreeMap::new();
    let mut native_ended = false;
    let deadline = Instant::now() + Duration::from_secs(60);
    let done = |apps: &[App; 2], native_ended: bool| {
        native_ended
            && apps
                .iter()
                .all(|a| a.world().resource::<MatchStatus>().over)
    };
    while !done(&apps, native_ended) {
        assert!(Instant::now() < deadline, "the match did not end in time");
        for app in &mut apps {
            app.update();
        }
        if let Some(session) = &mut joining {
            let events = session.poll();
            if events
                .iter()
                .any(|e| matches!(e, springlock_net::Event::Welcome(_)))
            {
                let session = joining.take().unwrap();
                let welcome = session.welcome().unwrap().clone();
                native = Some(build(session, &welcome).unwrap());
            }
        }
        if let Some(lockstep) = &mut native {
            let events = lockstep.update(64);
            native_hashes.extend(lockstep.confirmed_hashes().iter().copied());
            native_ended |= events
                .iter()
                .any(|e| matches!(e, springlock_net::Event::Ended(_)));
            let me = usize::from(lockstep.session().player().unwrap().0);
            while lockstep.wanted_input().is_some() {
                let input = bot.decide(lockstep.sim().world(), me, &ships);
                lockstep.push_input(input).unwrap();
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(
        native_hashes.len() as u64,
        TICKS,
        "the native bot played every tick"
    );
    for (i, app) in apps.iter_mut().enumerate() {
        let seen = &app.world().resource::<Seen>().0;
        let hashes: BTreeMap<Tick, u64> = confirmed(seen).into_iter().collect();
        let differ = native_hashes.iter().find(|(t, h)| hashes.get(t) != Some(h));
        assert_eq!(differ, None, "app {i}'s first tick unlike the native bot's");
        assert_eq!(hashes.len(), native_hashes.len(), "app {i}'s ticks");
        assert_order(seen);
        let status = app.world().resource::<MatchStatus>();
        assert_eq!(status.confirmed, Some(Tick(TICKS - 1)));
        assert_eq!(status.desync, None);
        assert_mirrored(app);
    }
    // The bots flew: the ships are not where they were built.
    let start = arena::build(&SETTINGS, 120).unwrap().sim;
    let end = native.unwrap();
    assert_ne!(
        start.world().nodes().positions(),
        end.confirmed_world().nodes().positions()
    );
}

/// The documented order: the welcome first, every tick confirmed once in order from tick 0,
/// and the end last.
fn assert_order(seen: &[MatchEvent]) {
    assert!(
        matches!(seen.first(), Some(MatchEvent::Welcomed(_))),
        "{:?}",
        seen.first()
    );
    let ticks: Vec<u64> = confirmed(seen).iter().map(|(t, _)| t.0).collect();
    assert_eq!(ticks, (0..TICKS).collect::<Vec<_>>());
    let end = seen.iter().position(MatchEvent::is_final).expect("an end");
    assert!(matches!(seen[end], MatchEvent::Ended(_)), "{:?}", seen[end]);
    let last_tick = seen
        .iter()
        .rposition(|e| matches!(e, MatchEvent::TickConfirmed { .. }));
    assert!(last_tick < Some(end), "a tick confirmed after the end");
    let welcomes = seen
        .iter()
        .filter(|e| matches!(e, MatchEvent::Welcomed(_)))
        .count();
    assert_eq!(welcomes, 1);
}

/// Every node of the world drawn has one entity, where the world has it, and every spring a
/// line.
fn assert_mirrored(app: &mut App) {
    let mut nodes = app.world_mut().query::<(&MirroredNode, &Transform)>();
    let drawn: BTreeMap<NodeId, Vec3> = nodes
        .iter(app.world())
        .map(|(node, at)| (node.id, at.translation))
        .collect();
    let lines = app.world().resource::<SpringLines>().0.len();
    let mut springlock = app.world_mut().resource_mut::<Springlock>();
    let world = springlock.lockstep().unwrap().sim().world();
    assert_eq!(drawn.len(), world.nodes().len());
    assert_eq!(lines, world.springs().len());
    for (row, id) in world.nodes().ids().iter().enumerate() {
        let at = world.nodes().positions()[row].to_glam();
        let at = Vec3::from_array(at.to_array());
        assert!(
            drawn[id].distance(at) < 0.5,
            "node {id:?} drawn far from its place"
        );
    }
}
