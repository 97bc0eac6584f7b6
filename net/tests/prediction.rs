//! Prediction over an in-memory relay that seals frames as the real one does: a predicting
//! peer steps its own input at once, agrees with a lockstep peer at every confirmed tick (and
//! with a match where nobody predicts), rolls back when the relay moves its input later, stops
//! at its window and at its step cap, and answers checkpoint requests from predicted ticks.

use springlock_net::{
    ClientMsg, Correction, Event, Force, Input, InputLimits, JoinRequest, Lockstep, MemoryRelay,
    MemoryTransport, NodeId, PlayerId, Prediction, Role, ServerMsg, Session, Tick, Token, Welcome,
};
use springlock_sim::{Fixed, Lattice, Scalar, Simulation, Snapshot, SpringParams, Vec3, World};
use std::collections::BTreeMap;
use std::time::Duration;

fn build() -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
    let lattice = Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs);
    world.add_lattice(&lattice).unwrap();
    Simulation::standard(world, Vec3::ZERO).unwrap()
}

/// What player `p` pushes for tick `t`: node `p`, one way for seven ticks, then the next
/// (none a third of the time), so that repeating the last input is mostly right.
fn script(p: PlayerId, t: Tick) -> Input {
    let x = ((t.0 / 7 + u64::from(p.0)) % 3) as i32 - 1;
    match x {
        0 => Input::default(),
        x => vec![Force::new(
            NodeId(u32::from(p.0)),
            Vec3::from_int(x * 40, 0, 0),
        )]
        .into(),
    }
}

struct Peer {
    lockstep: Lockstep,
    relay: MemoryRelay,
    player: PlayerId,
    /// Frames sealed but not yet handed to this peer's link.
    held: Vec<ServerMsg>,
    /// Every confirmed tick's hash.
    hashes: BTreeMap<Tick, u64>,
    /// What it sent besides inputs.
    uploads: Vec<ClientMsg>,
    /// Each correction taken after an update, with the world drawn before it and after it.
    corrections: Vec<(Drawn, Correction, Drawn)>,
}

/// A world's tick and its nodes' ids and positions.
type Drawn = (Tick, Vec<NodeId>, Vec<Vec3<Fixed>>);

fn drawn(lockstep: &Lockstep) -> Drawn {
    let world = lockstep.sim().world();
    let nodes = world.nodes();
    (
        world.tick(),
        nodes.ids().to_vec(),
        nodes.positions().to_vec(),
    )
}

fn join(player: u8, delay: u16, prediction: Option<Prediction>) -> Peer {
    let (transport, relay) = MemoryTransport::pair();
    let limits = InputLimits {
        max_forces_per_tick: 64,
        max_force_bits: i64::MAX,
        max_command_bytes: 64,
    };
    let welcome = Welcome {
        player: PlayerId(player),
        role: Role::Player,
        tick_rate: 60,
        input_delay: delay,
        settings: vec![],
        limits,
        roster: vec![(PlayerId(0), "a".into()), (PlayerId(1), "b".into())],
        next_tick: Tick(0),
        checkpoint: None,
    };
    relay.to_client.send(ServerMsg::Welcome(welcome)).unwrap();
    let request = JoinRequest {
        match_id: "m".into(),
        token: Token::mint_for(b"s", "m", "n", Duration::from_secs(60)),
        settings: vec![],
        rejoin: None,
    };
    let session = Session::join(Box::new(transport), request, Duration::from_secs(1))
        .with_silence_timeout(None);
    let mut lockstep = Lockstep::new(session, build());
    if let Some(prediction) = prediction {
        lockstep = lockstep.with_prediction(prediction);
    }
    lockstep.update(0);
    Peer {
        lockstep,
        relay,
        player: PlayerId(player),
        held: Vec::new(),
        hashes: BTreeMap::new(),
        uploads: Vec::new(),
        corrections: Vec::new(),
    }
}

/// The relay's part: frames sealed on its clock from the inputs that reached it, a late
/// input moved to the next open tick (and its sender told).
struct Relay {
    peers: Vec<Peer>,
    next: Tick,
    pending: BTreeMap<Tick, BTreeMap<PlayerId, Input>>,
    /// Peer 0's input for this tick reaches the relay only after the tick is sealed.
    /// Which of peer 0's inputs reach the relay only after their tick is sealed.
    late: fn(Tick) -> bool,
    late_inputs: Vec<(Tick, Input)>,
    /// Peer 0 gets its frames in bursts of this many ticks.
    burst: u64,
}

impl Relay {
    fn new(peers: Vec<Peer>) -> Self {
        Self {
            peers,
            next: Tick(0),
            pending: BTreeMap::new(),
            late: |_| false,
            late_inputs: Vec::new(),
            burst: 1,
        }
    }

    /// One tick of the relay's clock, then every peer updates and pushes what it owes.
    fn tick(&mut self) -> Vec<Vec<Event>> {
        let tick = self.next;
        let inputs: Vec<_> = self
            .pending
            .remove(&tick)
            .unwrap_or_default()
            .into_iter()
            .collect();
        self.next = tick.plus(1);
        for (i, peer) in self.peers.iter_mut().enumerate() {
            peer.held.push(ServerMsg::Frame {
                tick,
                inputs: inputs.clone(),
            });
            if i != 0 || self.next.0.is_multiple_of(self.burst) {
                for msg in peer.held.drain(..) {
                    peer.relay.to_client.send(msg).unwrap();
                }
            }
        }
        let (due, held) = std::mem::take(&mut self.late_inputs)
            .into_iter()
            .partition(|(requested, _)| self.next > *requested);
        self.late_inputs = held;
        for (requested, input) in due {
            self.receive(0, requested, input);
        }
        let mut all = Vec::new();
        for i in 0..self.peers.len() {
            let peer = &mut self.peers[i];
            let before = drawn(&peer.lockstep);
            let events = peer.lockstep.update(1000);
            if let Some(correction) = peer.lockstep.take_correction() {
                let after = drawn(&peer.lockstep);
                peer.corrections.push((before, correction, after));
            }
            if let Some((t, h)) = peer.lockstep.last_hash() {
                peer.hashes.insert(t, h);
            }
            while let Some(t) = peer.lockstep.wanted_input() {
                let pushed = peer.lockstep.push_input(script(peer.player, t));
                assert_eq!(pushed, Ok(t));
            }
            let sent = peer.relay.drain();
            for msg in sent {
                let ClientMsg::Input {
                    tick,
                    forces,
                    command,
                    ..
                } = msg
                else {
                    self.peers[i].uploads.push(msg);
                    continue;
                };
                let input = Input { forces, command };
                if i == 0 && (self.late)(tick) {
                    self.late_inputs.push((tick, input));
                } else {
                    self.receive(i, tick, input);
                }
            }
            all.push(events);
        }
        all
    }

    /// An input reaches the relay: onto its tick, or the next open one if that is sealed.
    fn receive(&mut self, peer: usize, requested: Tick, input: Input) {
        if input.is_empty() {
            return;
        }
        let scheduled = requested.max(self.next);
        let p = &self.peers[peer];
        let queued = self.pending.entry(scheduled).or_default();
        let queued = queued.entry(p.player).or_default();
        queued.forces.extend(input.forces);
        if scheduled != requested {
            let moved = ServerMsg::InputMoved {
                requested,
                scheduled,
            };
            p.relay.to_client.send(moved).unwrap();
        }
    }

    fn run(&mut self, ticks: u64) {
        for _ in 0..ticks {
            self.tick();
        }
    }
}

fn hashes_of(delay: u16, predict: bool, setup: impl FnOnce(&mut Relay), ticks: u64) -> Relay {
    let prediction = predict.then(Prediction::default);
    let mut relay = Relay::new(vec![join(0, delay, prediction), join(1, delay, None)]);
    setup(&mut relay);
    relay.run(ticks);
    relay
}

#[test]
fn a_predicting_peer_agrees_with_a_lockstep_peer_and_with_a_match_where_nobody_predicts() {
    let bursty = |r: &mut Relay| r.burst = 3;
    let predicted = hashes_of(3, true, bursty, 300);
    let plain = hashes_of(3, false, bursty, 300);
    let (p0, p1) = (&predicted.peers[0], &predicted.peers[1]);
    // Its frames come three at a time: the hash of each burst's last tick is compared.
    assert!(
        p0.hashes.len() >= 95,
        "{} bursts confirmed",
        p0.hashes.len()
    );
    for (tick, hash) in &p0.hashes {
        assert_eq!(p1.hashes.get(tick), Some(hash), "{tick}: the two peers");
        let nobody = plain.peers[0].hashes.get(tick);
        assert_eq!(nobody, Some(hash), "{tick}: against nobody predicting");
    }
    let stats = p0.lockstep.prediction_stats();
    assert!(
        stats.rollbacks > 10,
        "the other's changes are guessed wrong: {stats:?}"
    );
    assert!(stats.predicted_right > 100, "and mostly right: {stats:?}");
    assert!(stats.resimulated_ticks > 0, "{stats:?}");
    assert_eq!(p1.lockstep.prediction_stats(), Default::default());
}

#[test]
fn a_rollback_tells_what_it_moved_in_the_world_drawn() {
    let relay = hashes_of(3, true, |_| {}, 300);
    let p0 = &relay.peers[0];
    let rollbacks = p0.lockstep.prediction_stats().rollbacks;
    assert!(rollbacks > 10, "{rollbacks}");
    assert_eq!(
        p0.corrections.len() as u64,
        rollbacks,
        "one correction each"
    );
    let mut moved = 0;
    for ((tick, ids, shown), correction, (again, after_ids, after)) in &p0.corrections {
        assert_eq!(
            (correction.tick, *again),
            (*tick, *tick),
            "compared at the tick drawn"
        );
        assert_eq!(ids, after_ids);
        let expected: Vec<(NodeId, glam::Vec3)> = ids
            .iter()
            .zip(shown.iter().zip(after))
            .filter(|(_, (was, now))| was != now)
            .map(|(&id, (&was, &now))| (id, (now - was).to_glam()))
            .collect();
        assert_eq!(correction.moved, expected, "{tick}");
        moved += expected.len();
    }
    assert!(moved > 0, "the wrong guesses moved nodes");
    let lockstep = &relay.peers[1];
    assert!(lockstep.corrections.is_empty(), "a lockstep peer has none");
}

/// Ticks 14 to 20 are one seven-tick run of both scripts: guessed right from frame 16.
#[test]
fn our_input_is_stepped_as_soon_as_it_is_pushed_and_a_right_guess_is_the_match_to_come() {
    let mut relay = hashes_of(3, true, |_| {}, 17);
    let p0 = &relay.peers[0].lockstep;
    assert_eq!(p0.next_tick(), Tick(17), "every sealed frame is confirmed");
    assert_eq!(
        p0.last_hash().map(|h| h.0),
        Some(Tick(16)),
        "and only those"
    );
    // Our input for tick 20 was pushed: the world drawn is after it, three ticks early.
    assert_eq!(p0.predicted_tick(), Tick(21));
    let drawn = p0.sim().state_hash();
    let p1 = &relay.peers[1].lockstep;
    assert_eq!(
        p1.predicted_tick(),
        p1.next_tick(),
        "a lockstep peer draws what it confirmed"
    );
    relay.run(4);
    assert_eq!(relay.peers[1].hashes[&Tick(20)], drawn);
}

#[test]
fn an_input_the_relay_moved_later_is_rolled_back_and_then_guessed_right() {
    // Peer 0's input for tick 25 pushes; it reaches the relay after tick 25 is sealed, which
    // files it at 26 (beside the same push sent for 26) and says so.
    let late = |r: &mut Relay| r.late = |t| t == Tick(25);
    let mut relay = hashes_of(2, true, late, 25);
    let before = relay.peers[0].lockstep.prediction_stats();
    relay.run(2);
    let after = relay.peers[0].lockstep.prediction_stats();
    assert_eq!(after.rollbacks, before.rollbacks + 1, "frame 25 lacks it");
    assert_eq!(
        after.predicted_right,
        before.predicted_right + 1,
        "tick 26 was stepped again with it"
    );
    relay.run(53);
    let plain = hashes_of(2, false, late, 80);
    assert!(relay.peers[0].hashes.len() >= 78);
    for (tick, hash) in &relay.peers[0].hashes {
        assert_eq!(relay.peers[1].hashes.get(tick), Some(hash), "{tick}");
        assert_eq!(plain.peers[0].hashes.get(tick), Some(hash), "{tick}");
    }
}

/// A fixed delay below the round trip: every input is filed a tick later than sent for.
#[test]
fn every_input_moved_later_still_agrees() {
    let late = |r: &mut Relay| r.late = |_| true;
    let predicted = hashes_of(2, true, late, 200);
    let plain = hashes_of(2, false, late, 200);
    assert!(predicted.peers[0].hashes.len() >= 198);
    for (tick, hash) in &predicted.peers[0].hashes {
        assert_eq!(predicted.peers[1].hashes.get(tick), Some(hash), "{tick}");
        assert_eq!(plain.peers[0].hashes.get(tick), Some(hash), "{tick}");
    }
    let moved = predicted.peers[0].lockstep.input_stats().forces_applied;
    assert!(
        moved >= 120,
        "peer 0's pushes all applied, a tick late: {moved}"
    );
}

#[test]
fn prediction_stops_at_the_window() {
    let window = Prediction {
        window: 2,
        ..Prediction::default()
    };
    let mut relay = Relay::new(vec![join(0, 6, Some(window)), join(1, 6, None)]);
    for _ in 0..60 {
        relay.tick();
        let l = &relay.peers[0].lockstep;
        assert!(l.predicted_tick().since(l.next_tick()) <= 2);
    }
    let l = &relay.peers[0].lockstep;
    assert_eq!(l.predicted_tick(), l.next_tick().plus(2));
    assert_eq!(relay.peers[0].hashes, relay.peers[1].hashes);
}

#[test]
fn the_step_cap_leaves_the_world_behind_and_it_catches_up() {
    let capped = Prediction {
        max_steps_per_update: 3,
        ..Prediction::default()
    };
    let mut relay = Relay::new(vec![join(0, 6, Some(capped)), join(1, 6, None)]);
    let mut behind = Vec::new();
    // Peer 1's input changes every seven ticks, undoing seven predicted ticks: three steps
    // an update re-simulate them over three updates. The last change is at tick 112.
    for _ in 0..117 {
        let events = relay.tick();
        behind.extend(events[0].iter().filter_map(|e| match e {
            Event::PredictionCapped { behind } => Some(*behind),
            _ => None,
        }));
    }
    let l = &relay.peers[0].lockstep;
    let stats = l.prediction_stats();
    assert!(behind.len() >= 10, "capped at every change: {stats:?}");
    assert!(
        behind.iter().all(|&b| b <= 8),
        "within the window: {behind:?}"
    );
    // Between rollbacks it caught up: the world is at the tick after our newest input.
    assert_eq!(l.predicted_tick(), l.next_tick().plus(7));
    assert_eq!(relay.peers[0].hashes, relay.peers[1].hashes);
}

#[test]
fn a_checkpoint_asked_of_a_predicted_tick_is_the_confirmed_world() {
    let mut relay = Relay::new(vec![
        join(0, 3, Some(Prediction::default())),
        join(1, 3, None),
    ]);
    relay.run(10);
    let ask = ServerMsg::CheckpointRequest { tick: Tick(12) };
    relay.peers[0].relay.to_client.send(ask).unwrap();
    // Ticks 10 to 13 are in one seven-tick run of both scripts: all guessed right.
    let rollbacks = relay.peers[0].lockstep.prediction_stats().rollbacks;
    relay.run(4);
    let stats = relay.peers[0].lockstep.prediction_stats();
    assert_eq!(stats.rollbacks, rollbacks, "tick 12 stood as predicted");
    let p0 = &relay.peers[0];
    let part = p0.uploads.iter().cloned().find_map(|m| match m {
        ClientMsg::Checkpoint {
            tick: Tick(12),
            hash,
            part,
        } => Some((hash, part)),
        _ => None,
    });
    let (hash, part) = part.expect("the checkpoint was uploaded");
    assert_eq!(hash, relay.peers[1].hashes[&Tick(12)]);
    let (_, bytes) = springlock_net::Assembly::start(part, 1 << 20).unwrap();
    let snapshot = Snapshot::<Fixed>::from_bytes(&bytes.expect("one part")).unwrap();
    let mut check = build();
    check.restore(&snapshot).unwrap();
    assert_eq!(check.state_hash(), hash);
}
