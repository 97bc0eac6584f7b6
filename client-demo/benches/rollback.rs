//! The worst a predicting peer's frame costs: every frame undoes the whole window. Player 0
//! predicts with the input delay at 7, so its world is 8 ticks (the default window) past its
//! frames, while the other three players change their pushes every tick (the demo's bots
//! steer every tick): each frame is a rollback of 8 ticks, a load, 8 steps and 8 saves. Timed
//! per frame (`update` and the push after it), beside a lockstep peer fed the same frames, for
//! the demo arena and for a 10^3 lattice.
//!
//! `cargo bench -p client-demo --bench rollback`

use client_demo::arena::{self, Settings};
use client_demo::bots::{Bot, BotKind};
use client_demo::brace;
use springlock_net::{
    Force, Input, JoinRequest, Lockstep, MemoryTransport, NodeId, PlayerId, Prediction, Role,
    ServerMsg, Session, Tick, Token, Welcome,
};
use springlock_sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};
use std::time::Instant;

const TICKS: u64 = 600;
/// The first frames fill the window: not measured.
const WARM_UP: usize = 16;

type Frame = Vec<(PlayerId, Input)>;

fn main() {
    let settings = Settings { seed: 7, ships: 4 };
    let mut a = arena::build(&settings, 60).unwrap();
    let mut bots: Vec<Bot> = (0..4)
        .map(|p| Bot::new(BotKind::Chaser, settings.seed, p))
        .collect();
    let mut frames = Vec::new();
    for _ in 0..TICKS {
        let frame: Frame = (0..4)
            .map(|p| {
                (
                    PlayerId(p as u8),
                    bots[p].decide(a.sim.world(), p, &a.ships),
                )
            })
            .collect();
        springlock_net::apply_frame(a.sim.world_mut(), &frame, brace::command);
        a.sim.step();
        frames.push(frame);
    }
    let arena = || arena::build(&settings, 60).unwrap().sim;
    report("demo arena", &arena, &frames);

    let lattice = || {
        let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
        let springs = SpringParams::new(Fixed::from_int(400), Fixed::ONE);
        let cube = Lattice::new([10, 10, 10], Fixed::ONE, Fixed::ONE, springs);
        world.add_lattice(&cube).unwrap();
        Simulation::standard(world, Vec3::ZERO).unwrap()
    };
    let pushes: Vec<Frame> = (0..TICKS)
        .map(|t| {
            (0..4u8)
                .map(|p| {
                    let node = NodeId(((t * 37 + u64::from(p) * 251) % 1000) as u32);
                    let way = (t % 5) as i32 - 2;
                    let push = Force::new(node, Vec3::from_int(way, 1, 0));
                    (PlayerId(p), vec![push].into())
                })
                .collect()
        })
        .collect();
    report("10^3 lattice", &lattice, &pushes);
}

fn report(name: &str, build: &dyn Fn() -> Simulation<Fixed>, frames: &[Frame]) {
    let sim = build();
    let (nodes, springs) = (sim.world().nodes().len(), sim.world().springs().len());
    let name = format!("{name} ({nodes} nodes, {springs} springs)");
    let (plain, _) = frame_times(build(), frames, None);
    let (predicting, stats) = frame_times(build(), frames, Some(Prediction::default()));
    let line = |mode: &str, ms: &[f64]| {
        println!(
            "{name}, {mode}: a frame's work p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            at(ms, 0.5),
            at(ms, 0.99),
            ms.last().copied().unwrap_or(0.0)
        );
    };
    line("lockstep  ", &plain);
    line("predicting", &predicting);
    let rolled = stats.rollbacks.max(1) as f64;
    println!(
        "  {} rollbacks, {:.1} ticks re-simulated each, deepest {}; p99 {:.1}x lockstep's",
        stats.rollbacks,
        stats.resimulated_ticks as f64 / rolled,
        stats.max_rollback_depth,
        at(&predicting, 0.99) / at(&plain, 0.99)
    );
}

/// Feeds `frames` to player 0 of `sim` one per redraw, pushing player 0's part of each frame
/// as its input; returns each redraw's milliseconds, sorted, and what prediction did.
fn frame_times(
    sim: Simulation<Fixed>,
    frames: &[Frame],
    prediction: Option<Prediction>,
) -> (Vec<f64>, springlock_net::PredictionStats) {
    let (transport, relay) = MemoryTransport::pair();
    let welcome = Welcome {
        player: PlayerId(0),
        role: Role::Player,
        tick_rate: 60,
        input_delay: 7,
        settings: vec![],
        limits: springlock_net::InputLimits {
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
        token: Token::mint_for(b"s", "bench", "p0", std::time::Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let session = Session::join(
        Box::new(transport),
        request,
        std::time::Duration::from_secs(1),
    )
    .with_silence_timeout(None);
    let mut lockstep = Lockstep::new(session, sim).with_commands(brace::command);
    if let Some(prediction) = prediction {
        lockstep = lockstep.with_prediction(prediction);
    }
    let ours = |tick: Tick| -> Input {
        let frame = frames.get(tick.0 as usize);
        let mine = frame.and_then(|f| f.iter().find(|(p, _)| *p == PlayerId(0)));
        mine.map(|(_, input)| input.clone()).unwrap_or_default()
    };
    let mut ms = Vec::new();
    lockstep.update(0);
    for (t, frame) in frames.iter().enumerate() {
        let frame = ServerMsg::Frame {
            tick: Tick(t as u64),
            inputs: frame.clone(),
        };
        relay.to_client.send(frame).unwrap();
        let start = Instant::now();
        lockstep.update(1000);
        while let Some(tick) = lockstep.wanted_input() {
            lockstep.push_input(ours(tick)).unwrap();
        }
        if t >= WARM_UP {
            ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
        relay.drain();
    }
    assert_eq!(
        lockstep.next_tick(),
        Tick(frames.len() as u64),
        "every frame applied"
    );
    ms.sort_by(f64::total_cmp);
    (ms, lockstep.prediction_stats())
}

/// The `q` quantile of sorted `v`.
fn at(v: &[f64], q: f64) -> f64 {
    v.get(((v.len().max(1) - 1) as f64 * q) as usize)
        .copied()
        .unwrap_or(0.0)
}
