//! Many peers and the relay in one process, over a simulated network: a deterministic test
//! harness for desync hunting.
//!
//! The harness drives the relay's real match logic ([`springlock_server::Match`]) and
//! each peer's real client code ([`Session`] and [`Lockstep`] over in-memory transports) on a
//! virtual clock, one millisecond at a time, in one thread. Links add latency and jitter (in
//! order, as TCP delivers) and can be partitioned; peers can crash and rejoin, join late, or be
//! perturbed. The same seed gives the same schedule, the same messages and the same hashes.
//!
//! With [`Stack::Server`] the relay is the real tokio server instead ([`springlock_server::run`]:
//! its listener, handshakes, rate limits, outboxes and match tasks) over in-memory streams, on
//! a paused tokio clock that follows the harness's; the links' delays apply as before. It is
//! slower, and what only the state machine can tell ([`Harness::relay_held`],
//! [`Harness::records`], [`Harness::dump_diff`], ...) is not available there.
//!
//! ```
//! use springlock::harness::{Harness, Link, Options};
//! use springlock::sim::{Fixed, Lattice, Scalar, Simulation, SpringParams, Vec3, World};
//!
//! // Every peer builds the same world from the match settings.
//! fn build(_settings: &[u8]) -> Simulation<Fixed> {
//!     let mut world = World::new(Fixed::from_ratio(1, 50)).unwrap();
//!     let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
//!     world.add_lattice(&Lattice::new([3, 3, 3], Fixed::ONE, Fixed::ONE, springs)).unwrap();
//!     Simulation::standard(world, Vec3::ZERO).unwrap()
//! }
//!
//! let mut h = Harness::new(Options { seed: 1, players: 3, ..Options::default() }, vec![], build);
//! for _ in 0..3 {
//!     // Each peer pushes node 0 a little every tick: its input, decided from its own world.
//!     h.add_peer(Box::new(|_world, _player, tick| {
//!         vec![springlock::net::Force::new(springlock::sim::NodeId(0), Vec3::from_int(0, (tick % 3) as i32, 0))]
//!     }));
//! }
//! h.set_link(1, Link { latency_ms: 40, jitter_ms: 25, bytes_per_ms: Some(2), loss_percent: 1 });
//! h.run_until_tick(200);
//! assert!(h.desyncs().is_empty());
//! assert!(h.all_agree());
//! ```

use rand_xoshiro::SplitMix64;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use springlock_net::{
    ClientMsg, Comparison, Event, Force, JoinRequest, Lockstep, MemoryRelay, MemoryTransport,
    PlayerId, Prediction, Role, ServerMsg, Session, Tick, Token, Transfer,
};
pub use springlock_server::{DelayPolicy, Record};
use springlock_server::{Held, Match, MatchConfig, Out, To};
use springlock_sim::{Fixed, NodeId, Scalar, Simulation, Snapshot, Vec3, World};
use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream};

/// A peer's link to the relay: every message takes `latency_ms` plus up to `jitter_ms` more,
/// without overtaking earlier ones; with a bandwidth, messages also queue to be transmitted.
/// The link delivers everything, in order, as TCP does: a message lost (`loss_percent` of
/// them) arrives a retransmission later, [`RETRANSMIT_MS`] plus a round trip, and holds up
/// those behind it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Link {
    /// One-way delay, milliseconds.
    pub latency_ms: u32,
    /// Extra random delay, up to this many milliseconds.
    pub jitter_ms: u32,
    /// Bytes per millisecond each way (as encoded on the wire); unlimited if `None`.
    pub bytes_per_ms: Option<u32>,
    /// Messages lost and sent again, in percent.
    pub loss_percent: u8,
}

/// What a lost message waits before it is sent again, beyond a round trip: Linux's least
/// retransmission timeout (a stream this sparse rarely has the three duplicate
/// acknowledgements a fast retransmit needs).
pub const RETRANSMIT_MS: u64 = 200;

impl Default for Link {
    fn default() -> Self {
        Self {
            latency_ms: 5,
            jitter_ms: 0,
            bytes_per_ms: None,
            loss_percent: 0,
        }
    }
}

/// How the simulated match runs.
#[derive(Clone, Debug)]
pub struct Options {
    /// Seeds the network's jitter.
    pub seed: u64,
    /// Ticks per second.
    pub tick_rate: u16,
    /// How the relay chooses the input delay (by default as the server does: from the
    /// peers' measured round trips).
    pub input_delay: DelayPolicy,
    /// Players whose joining starts the match (the match has at least this many slots).
    pub players: u8,
    /// The link every new peer gets.
    pub link: Link,
    /// Ticks between the relay's checkpoints (0: none).
    pub checkpoint_every: u64,
    /// What plays the relay.
    pub stack: Stack,
    /// Whether the harness keeps what it saw for the assertions: every peer's hashes,
    /// events and input latencies, and the replay's records. Off, it keeps of them only the
    /// events a match has a few of however long it runs (welcomes, desyncs and their
    /// reports, the end), so that the process's memory is what the relay and the peers hold.
    pub keep_log: bool,
    /// How long each peer's token admits, on the system clock the real server checks it by
    /// (a peer keeps its one token for its rejoins, as a game that never refreshes would).
    pub token_ttl: Duration,
    /// Runs every peer in the sync-check mode ([`Lockstep::with_sync_test`]) at this depth:
    /// each confirmed tick is stepped again from the save this many ticks before, and a
    /// different hash is an [`Event::SyncTestFailed`] in that peer's events.
    pub sync_test: Option<u16>,
}

/// What plays the relay.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Stack {
    /// The match state machine, driven directly: fast, and everything it holds can be read.
    #[default]
    Match,
    /// The real server (listener, connections, match tasks) over in-memory streams, on a
    /// paused tokio clock.
    Server,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            seed: 0,
            tick_rate: 50,
            input_delay: DelayPolicy::default(),
            players: 2,
            link: Link::default(),
            checkpoint_every: 300,
            stack: Stack::Match,
            keep_log: true,
            token_ttl: Duration::from_secs(3600),
            sync_test: None,
        }
    }
}

/// Decides a peer's input for a tick (the third argument) from its own world, as a player
/// would; called once for every tick the peer owes an input for.
pub type InputFn = Box<dyn FnMut(&World<Fixed>, PlayerId, u64) -> Vec<Force>>;
/// Builds a peer's simulation from the match settings.
pub type BuildFn = fn(&[u8]) -> Simulation<Fixed>;

struct Peer {
    name: String,
    /// Its token, minted when it was added.
    token: Token,
    player: PlayerId,
    /// Whether it watches instead of playing.
    spectator: bool,
    /// How it predicts, if it does.
    prediction: Option<Prediction>,
    build: BuildFn,
    input: InputFn,
    /// `None` while crashed.
    live: Option<(Lockstep, MemoryRelay)>,
    /// With [`Stack::Server`]: its connection's end, and what was read of it.
    wire: Option<(DuplexStream, bytes::BytesMut)>,
    link: Link,
    partitioned_until: u64,
    /// Messages on their way, with their arrival time: to the peer, and to the relay.
    inbound: VecDeque<(u64, ServerMsg)>,
    outbound: VecDeque<(u64, ClientMsg)>,
    /// When each direction's transmitter is next free (bandwidth-limited links).
    free_in: u64,
    free_out: u64,
    /// `(tick, hash)` this peer computed, every tick.
    hashes: BTreeMap<Tick, u64>,
    /// When each of its inputs was pushed, by tick, until the world it draws steps that tick.
    pushed: BTreeMap<Tick, u64>,
    /// Milliseconds from pushing an input to the world it draws having stepped its tick.
    latencies: Vec<u64>,
    /// How many predicted ticks each of its rollbacks undid.
    rollback_depths: Vec<u64>,
    events: Vec<Event>,
    /// Whether its checkpoint uploads are forged (a node moved by one ulp, the hash kept).
    forges: bool,
    /// The upload being forged: its tick, claimed hash and the bytes so far.
    forging: Option<(Tick, u64, Vec<u8>)>,
}

/// The relay: the match state machine, or the real server.
enum Relay {
    Match(Box<Match>),
    Server(Server),
}

/// The real server on a runtime of its own, with a paused clock.
struct Server {
    runtime: tokio::runtime::Runtime,
    /// Where new connections go in.
    connect: tokio::sync::mpsc::UnboundedSender<DuplexStream>,
    /// The tokio clock when the harness's read 0.
    start: tokio::time::Instant,
    /// Dropped, the server shuts down.
    _stop: tokio::sync::oneshot::Sender<()>,
}

impl Server {
    fn start(config: MatchConfig) -> Self {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()
            .expect("a runtime");
        let mut server = springlock_server::ServerConfig::new(SECRET);
        server.matches = config;
        server.same_runtime = true;
        server.stats_every = None;
        let (connect, incoming) = tokio::sync::mpsc::unbounded_channel();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let start = runtime.block_on(async { tokio::time::Instant::now() });
        runtime.spawn(springlock_server::run(incoming, server, async {
            let _ = stopped.await;
        }));
        Self {
            runtime,
            connect,
            start,
            _stop: stop,
        }
    }

    /// Moves the server's clock to `now_ms` and lets it do all it can.
    fn run_to(&self, now_ms: u64) {
        let at = self.start + Duration::from_millis(now_ms);
        self.runtime.block_on(async {
            let now = tokio::time::Instant::now();
            if at > now {
                tokio::time::advance(at - now).await;
            }
            // Each turn lets every task that can go on run once: a message crosses a
            // connection task, the match task and back in a few.
            for _ in 0..32 {
                tokio::task::yield_now().await;
            }
        });
    }
}

/// Whether a match has only a few events like `e` however long it runs: what a lean
/// harness keeps.
fn few_per_match(e: &Event) -> bool {
    matches!(
        e,
        Event::Welcome(_)
            | Event::Desync(_)
            | Event::DesyncReport(_)
            | Event::Ended(_)
            | Event::Disconnected(_)
    )
}

/// The secret the harness's relay mints and checks tokens with.
const SECRET: &[u8] = b"harness";

/// The relay, the peers and the network between them.
pub struct Harness {
    options: Options,
    build: BuildFn,
    settings: Vec<u8>,
    relay: Relay,
    peers: Vec<Peer>,
    now_ms: u64,
    ticks_emitted: u64,
    /// Whether a peer acted in the last step (it may have more to say at once).
    busy: bool,
    /// The network's jitter.
    rng: SplitMix64,
    records: Vec<Record>,
}

impl Harness {
    /// A harness whose match carries `settings`; peers build their worlds with `build`.
    pub fn new(options: Options, settings: Vec<u8>, build: BuildFn) -> Self {
        let config = MatchConfig {
            tick_rate: options.tick_rate,
            input_delay: options.input_delay,
            start_players: options.players,
            max_players: options.players.max(8),
            rejoin_grace: u64::MAX / 2,
            checkpoint_every: options.checkpoint_every,
            ..MatchConfig::default()
        };
        let relay = match options.stack {
            Stack::Match => Relay::Match(Box::new(Match::new(config, settings.clone()))),
            Stack::Server => Relay::Server(Server::start(config)),
        };
        Self {
            build,
            relay,
            settings,
            rng: SplitMix64::seed_from_u64(options.seed ^ 0x9e37_79b9_7f4a_7c15),
            options,
            peers: Vec::new(),
            now_ms: 0,
            ticks_emitted: 0,
            busy: false,
            records: Vec::new(),
        }
    }

    /// Adds a peer that builds its world with the harness's settings and decides with `input`;
    /// returns its index. Panics if the relay closes its join (more peers than slots): a harness
    /// scenario that does that is wrong.
    pub fn add_peer(&mut self, input: InputFn) -> usize {
        self.add_peer_with(input, None)
    }

    /// Adds a peer with its own way of building the world (a different build, say).
    pub fn add_peer_with(&mut self, input: InputFn, build: Option<BuildFn>) -> usize {
        self.add(input, build, false, None)
    }

    /// Adds a peer that predicts ([`Lockstep::with_prediction`]): its world runs ahead of
    /// the frames, and its inputs are decided from that world.
    pub fn add_predicting_peer(&mut self, input: InputFn, prediction: Prediction) -> usize {
        self.add(input, None, false, Some(prediction))
    }

    /// Adds a spectator: it joins from the newest checkpoint, receives every frame, checks
    /// its own hashes and sends no input. Panics if the relay closes its join.
    pub fn add_spectator(&mut self) -> usize {
        self.add(Box::new(|_, _, _| Vec::new()), None, true, None)
    }

    fn add(
        &mut self,
        input: InputFn,
        build: Option<BuildFn>,
        spectator: bool,
        prediction: Option<Prediction>,
    ) -> usize {
        let index = self.peers.len();
        let build = build.unwrap_or(self.build);
        let name = format!("peer-{index}");
        let role = if spectator {
            Role::Spectator
        } else {
            Role::Player
        };
        let expires = std::time::SystemTime::now() + self.options.token_ttl;
        let peer = Peer {
            token: Token::mint_as(role, SECRET, "harness", &name, expires),
            name,
            player: PlayerId(u8::MAX),
            spectator,
            prediction,
            build,
            input,
            live: None,
            wire: None,
            link: self.options.link,
            partitioned_until: 0,
            inbound: VecDeque::new(),
            outbound: VecDeque::new(),
            free_in: 0,
            free_out: 0,
            hashes: BTreeMap::new(),
            pushed: BTreeMap::new(),
            latencies: Vec::new(),
            rollback_depths: Vec::new(),
            events: Vec::new(),
            forges: false,
            forging: None,
        };
        self.peers.push(peer);
        self.connect(index, None);
        index
    }

    /// Sets a peer's link.
    pub fn set_link(&mut self, peer: usize, link: Link) {
        self.peers[peer].link = link;
    }

    /// Cuts a peer off for `ms` milliseconds: messages both ways wait until it heals.
    pub fn partition(&mut self, peer: usize, ms: u64) {
        self.peers[peer].partitioned_until = self.now_ms + ms;
    }

    /// The peer's process dies: its state is lost and the relay sees the connection drop.
    pub fn crash(&mut self, peer: usize) {
        let p = &mut self.peers[peer];
        p.live = None;
        p.inbound.clear();
        p.outbound.clear();
        p.pushed.clear();
        p.wire = None;
        let player = p.player;
        if let Relay::Match(state) = &mut self.relay {
            let out = state.drop_player(player);
            self.route(out);
        }
    }

    /// The crashed peer starts again and rejoins its slot, catching up from tick 0.
    pub fn rejoin(&mut self, peer: usize) {
        let player = self.peers[peer].player;
        self.connect(peer, Some(player));
    }

    /// Nudges `node`'s velocity by one ulp at the end of the step of frame `tick` on `peer`:
    /// a subtly broken build. Every other live peer gets the same effect, never firing, so
    /// that all run the same pipeline and a desync report can name the effect.
    pub fn perturb(&mut self, peer: usize, tick: u64, node: NodeId) {
        for (i, p) in self.peers.iter_mut().enumerate() {
            let Some((lockstep, _)) = &mut p.live else {
                continue;
            };
            let tick = Tick(if i == peer { tick } else { u64::MAX });
            let nudge = springlock_sim::Perturb { tick, node };
            lockstep
                .sim_mut()
                .push_effect(Box::new(nudge))
                .expect("a PostStep effect fits last");
        }
    }

    /// `peer` asks to resync from the match's newest checkpoint ([`Lockstep::resync`]), as a
    /// desync's minority may.
    pub fn resync(&mut self, peer: usize) {
        if let Some((lockstep, _)) = &mut self.peers[peer].live {
            lockstep.resync();
        }
    }

    /// From now on, `peer` uploads forged checkpoints under the correct hash: the snapshot
    /// with one node moved by one ulp. A joiner restoring one must notice.
    pub fn forge_checkpoints(&mut self, peer: usize) {
        self.peers[peer].forges = true;
    }

    /// Advances the virtual clock by `ms` milliseconds.
    pub fn run_ms(&mut self, ms: u64) {
        let end = self.now_ms + ms;
        while self.now_ms < end {
            let at = self.next_event().min(end);
            self.step_to(at);
        }
    }

    /// Runs until every live peer has applied `tick` frames (or the clock passes a bound).
    pub fn run_until_tick(&mut self, tick: u64) {
        let limit =
            self.now_ms + 1000 * tick / u64::from(self.options.tick_rate.max(1)) * 4 + 60_000;
        while self.now_ms < limit
            && self
                .peers
                .iter()
                .any(|p| p.live.as_ref().is_some_and(|(l, _)| l.next_tick().0 < tick))
        {
            let at = self.next_event().min(limit);
            self.step_to(at);
        }
    }

    /// The match state machine; panics with [`Stack::Server`], whose state is its tasks'.
    fn state(&self) -> &Match {
        match &self.relay {
            Relay::Match(state) => state,
            Relay::Server(_) => panic!("only the match state machine (Stack::Match) can tell"),
        }
    }

    /// What the relay holds for joiners now ([`Stack::Match`] only).
    pub fn relay_held(&self) -> Held {
        self.state().held()
    }
    /// The tick of the relay's newest checkpoint ([`Stack::Match`] only).
    pub fn checkpoint(&self) -> Option<Tick> {
        self.state().checkpoint()
    }

    /// What `peer`'s prediction did (all zero if it does not predict, or is crashed).
    pub fn prediction_stats(&self, peer: usize) -> springlock_net::PredictionStats {
        let live = self.peers[peer].live.as_ref();
        live.map(|(l, _)| l.prediction_stats()).unwrap_or_default()
    }

    /// The virtual time, in milliseconds.
    pub fn now_ms(&self) -> u64 {
        self.now_ms
    }
    /// The relay's verdicts: `(tick, players differing from the majority)`.
    pub fn desyncs(&self) -> Vec<(Tick, Vec<PlayerId>)> {
        if let Relay::Match(_) = self.relay {
            let desyncs = self.records.iter().filter_map(|r| match r {
                Record::Desync(t, p) => Some((*t, p.clone())),
                _ => None,
            });
            return desyncs.collect();
        }
        // The real server's verdicts, as its players were told them.
        let mut seen: Vec<(Tick, Vec<PlayerId>)> = Vec::new();
        let told = self
            .peers
            .iter()
            .filter(|p| !p.spectator)
            .flat_map(|p| &p.events);
        for event in told {
            if let Event::Desync(d) = event
                && seen.iter().all(|(t, _)| *t != d.tick)
            {
                seen.push((d.tick, d.disagreeing()));
            }
        }
        seen
    }
    /// A peer's player id.
    pub fn player(&self, peer: usize) -> PlayerId {
        self.peers[peer].player
    }
    /// Ticks a peer has applied (0 while crashed).
    pub fn tick_of(&self, peer: usize) -> u64 {
        self.peers[peer]
            .live
            .as_ref()
            .map_or(0, |(l, _)| l.next_tick().0)
    }
    /// Whether a peer is still restoring a checkpoint or re-simulating to the present.
    pub fn catching_up(&self, peer: usize) -> bool {
        let live = self.peers[peer].live.as_ref();
        live.is_none_or(|(l, _)| l.catching_up())
    }
    /// Milliseconds from each input a peer pushed to the world it draws having stepped that
    /// tick: what a player feels as input latency (until the frame of that tick is applied,
    /// in lockstep; none, predicting, unless the world is held back by its window).
    pub fn input_latencies_ms(&self, peer: usize) -> &[u64] {
        &self.peers[peer].latencies
    }
    /// How many predicted ticks each of a peer's rollbacks undid (one at most per update).
    pub fn rollback_depths(&self, peer: usize) -> &[u64] {
        &self.peers[peer].rollback_depths
    }
    /// Every event a peer's session produced (a lean harness keeps only a few kinds:
    /// [`Options::keep_log`]).
    pub fn events(&self, peer: usize) -> &[Event] {
        &self.peers[peer].events
    }
    /// `peer`'s hash of `tick`, its latest if it computed that tick more than once (after a
    /// resync); none in a lean harness.
    pub fn hash_of(&self, peer: usize, tick: u64) -> Option<u64> {
        self.peers[peer].hashes.get(&Tick(tick)).copied()
    }
    /// Whether every pair of peers agrees on every tick both computed (false in a lean
    /// harness, which keeps no hashes).
    pub fn all_agree(&self) -> bool {
        let first = &self.peers[0].hashes;
        self.peers.iter().all(|p| {
            p.hashes
                .iter()
                .all(|(t, h)| first.get(t).is_none_or(|x| x == h))
        }) && self.peers.iter().all(|p| !p.hashes.is_empty())
    }
    /// Where the first two dumps the relay holds for a desynced `tick` differ
    /// ([`Stack::Match`] only).
    pub fn dump_diff(&self, tick: Tick) -> Option<Comparison> {
        let dumps: Vec<&[u8]> = self.state().dumps(tick).map(|(_, bytes)| bytes).collect();
        match &dumps[..] {
            [a, b, ..] => springlock_net::diff_dumps(a, b).ok(),
            _ => None,
        }
    }
    /// What the relay recorded for the replay, in order ([`Stack::Match`] only).
    pub fn records(&self) -> &[Record] {
        let _ = self.state();
        &self.records
    }
    /// The input delay the relay has set for `peer`'s input for the frame of `tick` (as far
    /// as announced; [`Stack::Match`] only).
    pub fn input_delay(&self, peer: usize, tick: Tick) -> u16 {
        self.state().input_delay(self.player(peer), tick)
    }

    /// Joins (or rejoins) the relay as peer `index`; with [`Stack::Match`], panics if the
    /// relay closes (a scenario that does that is wrong).
    fn connect(&mut self, index: usize, rejoin: Option<PlayerId>) {
        let (name, spectator) = (self.peers[index].name.clone(), self.peers[index].spectator);
        let request = JoinRequest {
            match_id: "harness".into(),
            token: self.peers[index].token.clone(),
            settings: self.settings.clone(),
            rejoin,
        };
        let (transport, relay) = MemoryTransport::pair();
        // The relay's pings keep virtual time here, so no real-time silence means anything.
        let session = Session::join(Box::new(transport), request, Duration::from_secs(1))
            .with_silence_timeout(None);
        let hello = relay.drain();
        let sim = (self.peers[index].build)(&self.settings);
        let mut others = Vec::new();
        match &mut self.relay {
            Relay::Match(state) => {
                state.set_now(Duration::from_millis(self.now_ms));
                let admitted = match spectator {
                    false => state.join(name, rejoin),
                    true => state.watch(name),
                };
                let (player, out) = match admitted {
                    Ok(admitted) => admitted,
                    Err(why) => panic!("the relay closed peer {index}: {why}"),
                };
                // The welcome and the catch-up arrive at once; what follows travels the link.
                for o in out {
                    match o {
                        Out::Send(To::One(p), msg) if p == player => {
                            let _ = relay.to_client.send(msg);
                        }
                        o => others.push(o),
                    }
                }
                self.peers[index].player = player;
            }
            Relay::Server(server) => {
                // The hello travels the link; the welcome comes back over the connection.
                // As much in flight as a socket's buffers hold.
                let (ours, theirs) = tokio::io::duplex(256 << 10);
                let _ = server.connect.send(theirs);
                self.peers[index].wire = Some((ours, bytes::BytesMut::new()));
                for msg in hello {
                    self.send_to_relay(index, msg);
                }
            }
        }
        let mut lockstep = Lockstep::new(session, sim);
        if let Some(prediction) = self.peers[index].prediction {
            lockstep = lockstep.with_prediction(prediction);
        }
        if let Some(depth) = self.options.sync_test {
            lockstep = lockstep.with_sync_test(depth);
        }
        self.peers[index].live = Some((lockstep, relay));
        self.route(others);
    }

    /// Puts a message of peer `index` on its link to the relay.
    fn send_to_relay(&mut self, index: usize, msg: ClientMsg) {
        let last = self.peers[index].outbound.back().map(|m| m.0);
        let at = self.arrival(index, springlock_net::encoded_len(&msg), false, last);
        self.peers[index].outbound.push_back((at, msg));
    }

    /// Puts a message of the relay on its link to peer `index`.
    fn send_to_peer(&mut self, index: usize, msg: ServerMsg) {
        let last = self.peers[index].inbound.back().map(|m| m.0);
        let at = self.arrival(index, springlock_net::encoded_len(&msg), true, last);
        self.peers[index].inbound.push_back((at, msg));
    }

    fn jitter(&mut self, max: u32) -> u64 {
        self.rng.next_u64() % (u64::from(max) + 1)
    }

    /// When a message of `len` bytes sent now on `peer`'s link arrives: after the partition
    /// heals, after its transmission (behind earlier ones on a limited link), latency and
    /// jitter (and a retransmission if it is lost), and never before the message sent before it.
    fn arrival(&mut self, peer: usize, len: usize, inbound: bool, last: Option<u64>) -> u64 {
        let link = self.peers[peer].link;
        let jitter = self.jitter(link.jitter_ms);
        let lost =
            link.loss_percent > 0 && self.rng.next_u64() % 100 < u64::from(link.loss_percent);
        let resent = match lost {
            true => RETRANSMIT_MS + 2 * u64::from(link.latency_ms),
            false => 0,
        };
        let p = &mut self.peers[peer];
        let start = self.now_ms.max(p.partitioned_until);
        let free = if inbound {
            &mut p.free_in
        } else {
            &mut p.free_out
        };
        let sent = match link.bytes_per_ms {
            Some(rate) => {
                let done = start.max(*free) + (len as u64).div_ceil(u64::from(rate.max(1)));
                *free = done;
                done
            }
            None => start,
        };
        (sent + resent + u64::from(link.latency_ms) + jitter).max(last.unwrap_or(0))
    }

    fn route(&mut self, out: Vec<Out>) {
        for o in out {
            match o {
                Out::Send(to, msg) => {
                    for i in 0..self.peers.len() {
                        let p = &self.peers[i];
                        if to.includes(p.player) && p.live.is_some() {
                            self.send_to_peer(i, msg.clone());
                        }
                    }
                }
                Out::Record(r) if self.options.keep_log => self.records.push(r),
                Out::Record(_) => {}
                Out::Close(_) | Out::Silent(_) => {}
            }
        }
    }

    /// When something next happens: a frame is due, a message arrives, or (if a peer acted
    /// last time) the next millisecond. Nothing happens in between, so the clock skips there.
    fn next_event(&self) -> u64 {
        if self.busy {
            return self.now_ms + 1;
        }
        let rate = u64::from(self.options.tick_rate.max(1));
        let frame_due = ((self.ticks_emitted + 1) * 1000).div_ceil(rate);
        let arrivals = self.peers.iter().flat_map(|p| {
            let inbound = p.inbound.front().map(|m| m.0);
            inbound.into_iter().chain(p.outbound.front().map(|m| m.0))
        });
        arrivals.fold(frame_due, u64::min).max(self.now_ms + 1)
    }

    /// Moves the clock to `now` and lets everything due happen.
    fn step_to(&mut self, now: u64) {
        self.now_ms = now;
        self.busy = false;
        let due = self.now_ms * u64::from(self.options.tick_rate) / 1000;
        let mut outs = Vec::new();
        match &mut self.relay {
            Relay::Match(state) => {
                state.set_now(Duration::from_millis(now));
                while self.ticks_emitted < due {
                    self.ticks_emitted += 1;
                    outs.extend(state.tick());
                }
            }
            // The server's own clock ticks its matches.
            Relay::Server(_) => {
                self.ticks_emitted = self.ticks_emitted.max(due);
                self.exchange();
            }
        }
        self.route(outs);
        for i in 0..self.peers.len() {
            // Deliver what reached the state machine.
            while let Relay::Match(_) = self.relay
                && self.peers[i]
                    .outbound
                    .front()
                    .is_some_and(|m| m.0 <= self.now_ms)
            {
                let (_, msg) = self.peers[i].outbound.pop_front().expect("just seen");
                let player = self.peers[i].player;
                let Relay::Match(state) = &mut self.relay else {
                    unreachable!("matched above")
                };
                let out = state.handle(player, msg);
                self.route(out);
            }
            // Deliver what reached the peer, and let it run.
            let (now, keep) = (self.now_ms, self.options.keep_log);
            let p = &mut self.peers[i];
            let Some((lockstep, relay)) = &mut p.live else {
                continue;
            };
            while p.inbound.front().is_some_and(|m| m.0 <= now) {
                let (_, msg) = p.inbound.pop_front().expect("just seen");
                let _ = relay.to_client.send(msg);
            }
            let before = lockstep.next_tick();
            let rollbacks = lockstep.prediction_stats().rollbacks;
            let events = lockstep.update(10_000);
            let after = lockstep.next_tick();
            let stats = lockstep.prediction_stats();
            if stats.rollbacks > rollbacks && keep {
                p.rollback_depths.push(stats.last_rollback_depth);
            }
            // A resync rewound the world: what was recorded after its checkpoint is undone.
            for e in &events {
                if let Event::Transfer(Transfer::Resync(from)) = e {
                    p.hashes.split_off(&from.plus(1));
                }
            }
            if let Some((t, h)) = lockstep.last_hash()
                && after > before
                && keep
            {
                p.hashes.insert(t, h);
            }
            while let Some(tick) = lockstep.wanted_input() {
                let forces = (p.input)(lockstep.sim().world(), p.player, tick.0);
                let pushed = lockstep.push_input(forces);
                debug_assert_eq!(pushed, Ok(tick), "the wanted tick is the one pushed");
                p.pushed.insert(tick, now);
            }
            let drawn = lockstep.predicted_tick();
            let shown: Vec<Tick> = p.pushed.range(..drawn).map(|(&t, _)| t).collect();
            for t in shown {
                let at = p.pushed.remove(&t).expect("just seen");
                if keep {
                    p.latencies.push(now - at);
                }
            }
            let kept = events.into_iter().filter(|e| keep || few_per_match(e));
            p.events.extend(kept);
            let mut sent: Vec<ClientMsg> = relay.drain().into_iter().collect();
            if let Some(player) = lockstep.session().player() {
                p.player = player;
            }
            if p.forges {
                sent = forge(p, &self.settings, sent);
            }
            self.busy |= after > before || !sent.is_empty();
            for msg in sent {
                self.send_to_relay(i, msg);
            }
        }
    }
}

impl Harness {
    /// With the real server: writes what has reached it to the peers' connections, lets it
    /// run to the harness's time, and puts what it wrote on the links back.
    fn exchange(&mut self) {
        let Relay::Server(server) = &self.relay else {
            return;
        };
        let now = self.now_ms;
        for p in &mut self.peers {
            let Some((stream, _)) = &mut p.wire else {
                continue;
            };
            let mut bytes = bytes::BytesMut::new();
            while p.outbound.front().is_some_and(|m| m.0 <= now) {
                let (_, msg) = p.outbound.pop_front().expect("just seen");
                let mut codec = springlock_net::ClientCodec::default();
                codec
                    .encode(msg, &mut bytes)
                    .expect("a client message encodes");
            }
            if !bytes.is_empty() && server.runtime.block_on(stream.write_all(&bytes)).is_err() {
                p.wire = None;
            }
        }
        server.run_to(now);
        let mut arrived = Vec::new();
        for (i, p) in self.peers.iter_mut().enumerate() {
            // A cut-off peer reads nothing: the relay's writes back up, as over TCP.
            let Some((stream, read)) = p.wire.as_mut().filter(|_| p.partitioned_until <= now)
            else {
                continue;
            };
            let ended = server.runtime.block_on(async {
                loop {
                    // Only what is there already: a zero timeout, on the paused clock.
                    let chunk = tokio::time::timeout(Duration::ZERO, stream.read_buf(read));
                    match chunk.await {
                        Ok(Ok(0)) | Ok(Err(_)) => return true,
                        Ok(Ok(_)) => {}
                        Err(_) => return false,
                    }
                }
            });
            let mut codec = springlock_net::ClientCodec::default();
            while let Some(msg) = codec.decode(read).expect("the relay speaks the protocol") {
                arrived.push((i, msg));
            }
            if ended {
                p.wire = None;
            }
        }
        for (i, msg) in arrived {
            self.send_to_peer(i, msg);
        }
    }
}

/// Replaces a forging peer's checkpoint upload, once whole, with a forged one: the same world
/// with one node moved by one ulp, under the hash of the true one.
fn forge(peer: &mut Peer, settings: &[u8], sent: Vec<ClientMsg>) -> Vec<ClientMsg> {
    let mut out = Vec::new();
    for msg in sent {
        let ClientMsg::Checkpoint { tick, hash, part } = msg else {
            out.push(msg);
            continue;
        };
        let (_, _, bytes) = peer.forging.get_or_insert((tick, hash, Vec::new()));
        bytes.extend_from_slice(&part.bytes);
        if bytes.len() < part.total as usize {
            continue;
        }
        let (tick, hash, bytes) = peer.forging.take().expect("just filled");
        let mut sim = (peer.build)(settings);
        let restored = Snapshot::<Fixed>::from_bytes(&bytes).and_then(|s| sim.restore(&s));
        let node = sim.world().nodes().ids().first().copied();
        let forged = match (restored, node) {
            (Ok(()), Some(node)) => {
                let nudge = Vec3::new(Fixed::ULP, Fixed::ZERO, Fixed::ZERO);
                let _ = sim.world_mut().translate(&[node], nudge);
                sim.snapshot().to_bytes()
            }
            _ => bytes,
        };
        let parts = springlock_net::split(forged.into()).into_iter();
        out.extend(parts.map(|part| ClientMsg::Checkpoint { tick, hash, part }));
    }
    out
}
