//! Catch-up speed of the demo arena (ticks re-simulated per second against real time), the
//! per-tick client overhead (hash and dump history; then session, hash and history, in situ)
//! as a fraction of a step, and what rollback pays to save and load the arena against a step
//! (and against the snapshot and restore that were the only way before).
//!
//! `cargo bench -p client-demo --bench catch_up`. Frames come from four bots flying a local
//! copy of the arena, then are fed through an in-memory transport to a fresh [`Lockstep`].
//! `-- --count TICKS` only flies the arena, for `sim/benches/callgrind.sh` to count its steps.

use client_demo::arena::{self, Settings};
use client_demo::bots::{Bot, BotKind};
use client_demo::brace;
use springlock_net::{
    JoinRequest, KEYFRAME_EVERY, Lockstep, MemoryTransport, PlayerId, Role, ServerMsg, Session,
    Tick, Token, Welcome,
};
use std::time::{Duration, Instant};

const TICKS: u64 = 3000;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--count") {
        let ticks = args.get(i + 1).and_then(|t| t.parse().ok());
        return count(ticks.expect("--count TICKS"));
    }
    let settings = Settings { seed: 7, ships: 4 };
    // Record a match: bots decide on a local world, exactly as peers would.
    let mut a = arena::build(&settings, 60).unwrap();
    let mut bots: Vec<Bot> = (0..4)
        .map(|p| Bot::new(BotKind::Chaser, settings.seed, p))
        .collect();
    let mut frames = Vec::new();
    let (mut step_time, mut hash_time, mut key_time) =
        (Duration::ZERO, Duration::ZERO, Duration::ZERO);
    let (mut load_time, mut snapshot_time, mut restore_time) =
        (Duration::ZERO, Duration::ZERO, Duration::ZERO);
    for t in 0..TICKS {
        let inputs: Vec<(PlayerId, springlock_net::Input)> = (0..4)
            .map(|p| {
                (
                    PlayerId(p as u8),
                    bots[p].decide(a.sim.world(), p, &a.ships),
                )
            })
            .collect();
        if t.is_multiple_of(KEYFRAME_EVERY) {
            // Each taken back at once: the world goes on unchanged.
            let s = Instant::now();
            let save = a.sim.save();
            key_time += s.elapsed();
            let s = Instant::now();
            a.sim.load(&save).unwrap();
            load_time += s.elapsed();
            let s = Instant::now();
            let snapshot = a.sim.snapshot();
            snapshot_time += s.elapsed();
            let s = Instant::now();
            a.sim.restore(&snapshot).unwrap();
            restore_time += s.elapsed();
        }
        springlock_net::apply_frame(a.sim.world_mut(), &inputs, brace::command);
        let s = Instant::now();
        a.sim.step();
        step_time += s.elapsed();
        let s = Instant::now();
        std::hint::black_box(a.sim.state_hash());
        hash_time += s.elapsed();
        frames.push(ServerMsg::Frame {
            tick: Tick(t),
            inputs,
        });
    }
    let per = |d: Duration| d.as_secs_f64() * 1e6 / TICKS as f64;
    let nodes = a.sim.world().nodes().len();
    println!("demo arena: {nodes} nodes, 4 ships, bots pushing every tick");
    println!(
        "step {:.1} us, hash {:.2} us, keyframe (a save every {KEYFRAME_EVERY} ticks) {:.2} us per tick",
        per(step_time),
        per(hash_time),
        per(key_time)
    );
    let keyframes = TICKS.div_ceil(KEYFRAME_EVERY) as f64;
    let each = |d: Duration| d.as_secs_f64() * 1e6 / keyframes;
    let step = per(step_time);
    println!(
        "save {:.2} us ({:.1}% of a step), load {:.2} us ({:.1}%); snapshot {:.2} us, restore {:.2} us ({:.1}%)",
        each(key_time),
        100.0 * each(key_time) / step,
        each(load_time),
        100.0 * each(load_time) / step,
        each(snapshot_time),
        each(restore_time),
        100.0 * each(restore_time) / step,
    );
    println!(
        "client overhead per tick (hash + history), measured apart: {:.1}% of a step",
        100.0 * (hash_time + key_time).as_secs_f64() / step_time.as_secs_f64()
    );

    // The same frames, three times each, alternating: stepped bare, and through Lockstep (a
    // fresh late peer receiving every frame at once).
    let (mut bare, mut through) = (f64::MAX, f64::MAX);
    for _ in 0..3 {
        let mut sim = arena::build(&settings, 60).unwrap().sim;
        let start = Instant::now();
        for f in &frames {
            if let ServerMsg::Frame { inputs, .. } = f {
                springlock_net::apply_frame(sim.world_mut(), inputs, brace::command);
                sim.step();
            }
        }
        bare = bare.min(start.elapsed().as_secs_f64());
        through = through.min(catch_up(&settings, &frames));
    }
    let rate = TICKS as f64 / through;
    println!(
        "catch-up: {TICKS} ticks stepped bare in {bare:.3} s, through Lockstep (session, hash, history) in {through:.3} s: {:.1}% more",
        100.0 * (through / bare - 1.0)
    );
    println!(
        "catch-up through Lockstep: {rate:.0} ticks/s = {:.0}x real time at 60 Hz",
        rate / 60.0
    );
}

/// Seconds a fresh peer takes to apply `frames` through [`Lockstep`].
fn catch_up(settings: &Settings, frames: &[ServerMsg]) -> f64 {
    let (transport, relay) = MemoryTransport::pair();
    let welcome = Welcome {
        player: PlayerId(4),
        role: Role::Player,
        tick_rate: 60,
        input_delay: 3,
        settings: settings.to_bytes(),
        limits: springlock_net::InputLimits {
            max_forces_per_tick: 64,
            max_force_bits: i64::MAX,
            max_command_bytes: 64,
        },
        roster: vec![],
        next_tick: Tick(TICKS),
        checkpoint: None,
    };
    relay.to_client.send(ServerMsg::Welcome(welcome)).unwrap();
    for f in frames {
        relay.to_client.send(f.clone()).unwrap();
    }
    let request = JoinRequest {
        match_id: "bench".into(),
        token: Token::mint_for(b"bench", "bench", "late", Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let session = Session::join(Box::new(transport), request, Duration::from_secs(1));
    let sim = arena::build(settings, 60).unwrap().sim;
    let mut lockstep = Lockstep::new(session, sim).with_commands(brace::command);
    let start = Instant::now();
    while lockstep.next_tick().0 < TICKS {
        lockstep.update(usize::MAX);
        relay.drain();
    }
    start.elapsed().as_secs_f64()
}

/// The arena flown by the four bots for `ticks` ticks, every step through [`counted_step`]:
/// callgrind, told to count inside it alone, counts the steps and nothing else.
fn count(ticks: u64) {
    let settings = Settings { seed: 7, ships: 4 };
    let mut a = arena::build(&settings, 60).unwrap();
    let mut bots: Vec<Bot> = (0..4)
        .map(|p| Bot::new(BotKind::Chaser, settings.seed, p))
        .collect();
    for _ in 0..ticks {
        let inputs: Vec<_> = (0..4)
            .map(|p| {
                (
                    PlayerId(p as u8),
                    bots[p].decide(a.sim.world(), p, &a.ships),
                )
            })
            .collect();
        springlock_net::apply_frame(a.sim.world_mut(), &inputs, brace::command);
        counted_step(&mut a.sim);
    }
    println!("nodes {}", a.sim.world().nodes().len());
}

/// One step, never inlined, so a profiler can count inside it alone.
#[inline(never)]
fn counted_step(sim: &mut springlock_sim::Simulation<springlock_sim::Fixed>) {
    sim.step();
}
