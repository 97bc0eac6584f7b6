//! A world of more than 200 000 springs over loopback TCP: its checkpoint (megabytes, in
//! parts) is uploaded, confirmed, and restored by a joiner, who then agrees tick for tick.

mod support;

use springlock_net::{JoinRequest, Lockstep, Session, TcpTransport, Tick};
use springlock_sim::{Bracing, Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use support::*;

fn big_world() -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 20)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
    let lattice = Lattice::new([32, 32, 17], Fixed::ONE, Fixed::ONE, springs).braced(Bracing::Both);
    world.add_lattice(&lattice).unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}

type Hashes = Arc<Mutex<BTreeMap<Tick, u64>>>;

/// One peer over TCP until `stop`: every applied tick's hash into `hashes`; returns the
/// checkpoint it was welcomed with.
fn peer(
    addr: std::net::SocketAddr,
    name: &str,
    hashes: Hashes,
    stop: Arc<AtomicBool>,
) -> Option<Tick> {
    let transport = TcpTransport::connect(addr).unwrap();
    let request = JoinRequest {
        match_id: "big".into(),
        token: token("big", name),
        settings: vec![],
        rejoin: None,
    };
    let mut session = Session::join(Box::new(transport), request, Duration::from_secs(10));
    let welcome = loop {
        match session.poll().pop() {
            Some(springlock_net::Event::Welcome(welcome)) => break welcome,
            None => std::thread::sleep(Duration::from_millis(1)),
            Some(other) => panic!("{name} was not welcomed: {other:?}"),
        }
    };
    let checkpoint = welcome.checkpoint;
    let mut game = Lockstep::new(session, big_world()).with_history(4);
    let mut last = None;
    while !stop.load(Ordering::Relaxed) {
        // One tick at a time, so that every applied tick's hash is seen (a peer behind
        // applies several in one update, and the last hash would hide the others').
        for event in game.update(1) {
            use springlock_net::Event;
            if let Event::Disconnected(_) | Event::Ended(_) = event {
                panic!("{name}: {event:?}");
            }
        }
        if game.last_hash() != last {
            last = game.last_hash();
            let (tick, hash) = last.expect("just applied");
            hashes.lock().unwrap().insert(tick, hash);
            while game.wanted_input().is_some() {
                game.push_input(vec![]).unwrap();
            }
        }
        assert!(!game.session().is_closed(), "{name} was dropped");
        std::thread::sleep(Duration::from_millis(1));
    }
    checkpoint
}

#[test]
fn a_world_of_200_000_springs_checkpoints_and_a_joiner_restores_it() {
    let springs = big_world().world().springs().len();
    assert!(springs >= 200_000, "{springs} springs");
    let snapshot = big_world().snapshot().to_bytes().len();
    assert!(
        snapshot > 4 * springlock_net::MAX_PART,
        "{snapshot} bytes: many parts"
    );

    let runtime = tokio::runtime::Runtime::new().unwrap();
    let mut cfg = config();
    // Slow ticks: an unoptimised test build takes a good part of a second per tick for
    // stepping, hashing and snapshotting this world on three peers.
    cfg.matches.tick_rate = 4;
    cfg.matches.checkpoint_every = 8;
    cfg.write_timeout = Duration::from_secs(5);
    let server = runtime.block_on(start(cfg));
    let addr = server.addr;
    let stop = Arc::new(AtomicBool::new(false));
    let players: Vec<(Hashes, _)> = ["ada", "bob"]
        .into_iter()
        .map(|name| {
            let hashes = Hashes::default();
            let (h, s) = (hashes.clone(), stop.clone());
            (hashes, std::thread::spawn(move || peer(addr, name, h, s)))
        })
        .collect();
    // Wait for a checkpoint to be confirmed: a few intervals.
    let started = Instant::now();
    while players[0].0.lock().unwrap().len() < 20 {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the match runs"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let late = Hashes::default();
    let joiner = {
        let (h, s) = (late.clone(), stop.clone());
        std::thread::spawn(move || peer(addr, "cyd", h, s))
    };
    while late.lock().unwrap().len() < 6 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the joiner plays"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, Ordering::Relaxed);
    let welcomed_with = joiner.join().unwrap();
    let ada = players[0].0.clone();
    for (_, p) in players {
        assert_eq!(
            p.join().unwrap(),
            None,
            "the first players started from tick 0"
        );
    }
    let checkpoint = welcomed_with.expect("the joiner was welcomed with a checkpoint");
    let late = late.lock().unwrap();
    let first = *late.keys().next().unwrap();
    // Its first hash is of a tick after the checkpoint: it never simulated the ticks before.
    assert!(
        first > checkpoint,
        "restored {checkpoint}, first hash at {first}"
    );
    let ada = ada.lock().unwrap();
    let common: Vec<&Tick> = late.keys().filter(|t| ada.contains_key(t)).collect();
    assert!(common.len() >= 5, "{} ticks compared", common.len());
    for t in common {
        assert_eq!(late[t], ada[t], "{t}");
    }
    runtime.block_on(server.shutdown());
}
