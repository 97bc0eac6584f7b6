//! The plugin's own cost per tick against the bare `Lockstep` it drives: the demo arena's
//! frames (four bots, recorded on a local world) fed one per tick through an in-memory
//! transport to player 0 of a predicting lockstep, which pushes its own recorded input.
//!
//! - **bare**: the game's loop by hand: `update`, then `push_input` for each tick owed;
//! - **empty app**: MinimalPlugins alone, updated as often: Bevy's own cost per frame,
//!   which any Bevy game pays (subtracted from the plugin's figures);
//! - **plugin**: a headless app (MinimalPlugins) with the plugin, one fixed step per
//!   `App::update`, the mirror off;
//! - **plugin + mirror**: the same with the mirror on (an entity per node moved, the spring
//!   lines rebuilt, smoothed), which a bare loop that drew would also have to do its own way.
//!
//! Five alternating runs of each; the median per tick. `cargo bench --bench plugin` in
//! `bevy/` (Bevy's single-threaded executor, as a headless app without the `render` feature
//! has it); with `--features render`, Bevy's multi-threaded executor, as a windowed game has.
//! `-- --only bare|empty|plugin|mirror|record` runs one mode alone (record: only the
//! frames recorded, which every mode does first), to count its instructions.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use client_demo::arena::{self, Settings};
use client_demo::bots::{Bot, BotKind};
use client_demo::brace;
use springlock_bevy::prelude::*;
use springlock_net::{
    InputLimits, JoinRequest, MemoryRelay, MemoryTransport, Role, ServerMsg, Session, Token,
    Welcome,
};
use std::time::{Duration, Instant};

const TICKS: u64 = 1200;
const RUNS: usize = 5;
const SETTINGS: Settings = Settings { seed: 7, ships: 4 };

type Frame = Vec<(PlayerId, Input)>;

fn main() {
    let frames = record();
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--only") {
        // One mode alone, for an instruction count (callgrind) to set against another's.
        let mode = args.get(i + 1).map(String::as_str);
        let took = match mode {
            Some("bare") => bare(&frames).0,
            Some("empty") => empty(frames.len()),
            Some("plugin") => plugin(&frames, false),
            Some("mirror") => plugin(&frames, true),
            // The recording alone, which every mode does first.
            Some("record") => 0.0,
            _ => panic!("--only bare|empty|plugin|mirror|record"),
        };
        return println!("{took:.2} us a tick");
    }
    let mut times: [Vec<f64>; 4] = Default::default();
    let mut rolled = None;
    for _ in 0..RUNS {
        let (took, stats) = bare(&frames);
        times[0].push(took);
        rolled = Some(stats);
        times[1].push(empty(frames.len()));
        times[2].push(plugin(&frames, false));
        times[3].push(plugin(&frames, true));
    }
    let [bare, empty, plugin, mirrored] = times.map(|mut t| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    });
    let arena = arena::build(&SETTINGS, 60).unwrap().sim;
    let world = arena.world();
    let executor = match cfg!(feature = "render") {
        true => "multi-threaded executor",
        false => "single-threaded executor",
    };
    println!(
        "demo arena ({} nodes, {} springs), {TICKS} ticks, median of {RUNS}, {executor}:",
        world.nodes().len(),
        world.springs().len()
    );
    println!("  bare lockstep         {bare:8.2} us a tick");
    if let Some(p) = rolled {
        let depth = p.resimulated_ticks as f64 / p.rollbacks.max(1) as f64;
        let (rollbacks, deepest) = (p.rollbacks, p.max_rollback_depth);
        println!(
            "    ({rollbacks} rollbacks, {depth:.1} ticks re-simulated each, deepest {deepest})"
        );
    }
    println!("  empty app's update    {empty:8.2} us (MinimalPlugins alone: Bevy's own frame)");
    let own = |total: f64| total - empty - bare;
    println!(
        "  plugin                {plugin:8.2} us a tick: the plugin's own {:+.2} us, {:.1} % of the bare tick",
        own(plugin),
        100.0 * own(plugin) / bare
    );
    println!(
        "  plugin + mirror       {mirrored:8.2} us a tick: the plugin's own {:+.2} us, {:.1} % of the bare tick",
        own(mirrored),
        100.0 * own(mirrored) / bare
    );
}

/// The frames of a match of four bots, as the relay would seal them.
fn record() -> Vec<Frame> {
    let mut a = arena::build(&SETTINGS, 60).unwrap();
    let mut bots: Vec<Bot> = (0..4)
        .map(|p| Bot::new(BotKind::Chaser, SETTINGS.seed, p))
        .collect();
    let mut frames = Vec::new();
    for _ in 0..TICKS {
        let frame: Frame = (0..4u8)
            .map(|p| {
                let input = bots[usize::from(p)].decide(a.sim.world(), usize::from(p), &a.ships);
                (PlayerId(p), input)
            })
            .collect();
        springlock_net::apply_frame(a.sim.world_mut(), &frame, brace::command);
        a.sim.step();
        frames.push(frame);
    }
    frames
}

/// Player 0 of the arena, welcomed over an in-memory transport, predicting.
fn welcomed() -> (Lockstep, MemoryRelay) {
    let (transport, relay) = MemoryTransport::pair();
    let welcome = Welcome {
        player: PlayerId(0),
        role: Role::Player,
        tick_rate: 60,
        input_delay: 2,
        settings: SETTINGS.to_bytes(),
        limits: InputLimits {
            max_forces_per_tick: 64,
            max_force_bits: i64::MAX,
            max_command_bytes: 64,
        },
        roster: (0..4).map(|p| (PlayerId(p), format!("p{p}"))).collect(),
        next_tick: Tick(0),
        checkpoint: None,
    };
    relay.to_client.send(ServerMsg::Welcome(welcome)).unwrap();
    let request = JoinRequest {
        match_id: "bench".into(),
        token: Token::mint_for(b"s", "bench", "p0", Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let session = Session::join(Box::new(transport), request, Duration::from_secs(1));
    let mut session = session.with_silence_timeout(None);
    while session.welcome().is_none() {
        session.poll();
    }
    let sim = arena::build(&SETTINGS, 60).unwrap().sim;
    let lockstep = Lockstep::new(session, sim).with_commands(brace::command);
    (lockstep.with_prediction(Prediction::default()), relay)
}

/// Player 0's own part of the frame of `tick`.
fn ours(frames: &[Frame], tick: Tick) -> Input {
    let frame = frames.get(tick.0 as usize);
    let mine = frame.and_then(|f| f.iter().find(|(p, _)| *p == PlayerId(0)));
    mine.map(|(_, input)| input.clone()).unwrap_or_default()
}

/// Sends each frame in turn, running `tick` after each; what the player sends is dropped.
fn feed(relay: &MemoryRelay, frames: &[Frame], mut tick: impl FnMut()) {
    for (t, inputs) in frames.iter().enumerate() {
        let frame = ServerMsg::Frame {
            tick: Tick(t as u64),
            inputs: inputs.clone(),
        };
        relay.to_client.send(frame).unwrap();
        tick();
        while relay.from_client.try_recv().is_ok() {}
    }
}

/// Microseconds a tick, the game's loop by hand, and what prediction did.
fn bare(frames: &[Frame]) -> (f64, springlock_net::PredictionStats) {
    let (mut lockstep, relay) = welcomed();
    let start = Instant::now();
    feed(&relay, frames, || {
        lockstep.update(64);
        while let Some(tick) = lockstep.wanted_input() {
            lockstep.push_input(ours(frames, tick)).unwrap();
        }
    });
    let took = start.elapsed().as_secs_f64() * 1e6 / TICKS as f64;
    assert_eq!(lockstep.next_tick(), Tick(TICKS));
    (took, lockstep.prediction_stats())
}

/// Microseconds an update of an app of MinimalPlugins alone: what any Bevy game's frame
/// costs before its own systems.
fn empty(updates: usize) -> f64 {
    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    app.finish();
    app.cleanup();
    app.update();
    let start = Instant::now();
    for _ in 0..updates {
        app.update();
    }
    start.elapsed().as_secs_f64() * 1e6 / updates as f64
}

/// The recorded frames, for the input system.
#[derive(Resource)]
struct Recorded(Vec<Frame>);

/// This tick's input: player 0's recorded one for the tick owed.
fn replay(
    mut springlock: ResMut<Springlock>,
    recorded: Res<Recorded>,
    mut input: ResMut<TickInput>,
) {
    if let Some(tick) = springlock.lockstep().and_then(|l| l.wanted_input()) {
        input.0 = ours(&recorded.0, tick);
    }
}

/// Microseconds a tick, through the plugin.
fn plugin(frames: &[Frame], mirror: bool) -> f64 {
    let (lockstep, relay) = welcomed();
    let mut app = App::new();
    let plugin = SpringlockPlugin {
        mirror,
        ..default()
    };
    app.add_plugins((MinimalPlugins, plugin))
        .insert_resource(TimeUpdateStrategy::FixedTimesteps(1))
        .insert_resource(Springlock::playing(lockstep))
        .insert_resource(Recorded(frames.to_vec()))
        .add_systems(FixedUpdate, replay.in_set(SpringlockSet::Input));
    app.finish();
    app.cleanup();
    // The first update runs no fixed step.
    app.update();
    let start = Instant::now();
    feed(&relay, frames, || app.update());
    let elapsed = start.elapsed();
    let status = app.world().resource::<MatchStatus>();
    assert_eq!(status.confirmed, Some(Tick(TICKS - 1)));
    elapsed.as_secs_f64() * 1e6 / TICKS as f64
}
