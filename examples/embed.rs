//! A complete game loop on springlock, from the connect to a clean exit: join, build the world
//! from the match settings, own a body, push forces and send a command, render between ticks,
//! and handle the match's end, the relay closing the connection, a lost link (rejoin) and desync reports.
//! `docs/embedding.md` walks through it.
//!
//! `cargo run --example embed` plays a short match on loopback: it starts a relay and a second
//! player (this same loop, on a thread) and prints what each saw. Against a relay of yours:
//! `cargo run --example embed -- HOST:PORT TOKEN` (a token from your backend,
//! `springlock-server token`).

use springlock::net::{
    Disconnect, EndReason, Event, Input, InputError, JoinRequest, Lockstep, Owners, PlayerId,
    Session, TcpTransport, Token,
};
use springlock::sim::{Fixed, Lattice, NodeId, Scalar, Simulation, SpringParams, Vec3, World};
use std::error::Error;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

type Result<T> = std::result::Result<T, Box<dyn Error + Send + Sync>>;

/// The game's match settings: every peer builds the same world from them. A real game puts
/// its scenario and seed here, in a format of its own.
const SETTINGS: &[u8] = b"two boxes, v1";

/// The game's one command: the player's boxes hop.
const HOP: &[u8] = b"hop";

/// Builds the world the settings describe, the same on every peer: a springy box per player
/// slot, each owned by its player, so that only its player's forces move it.
fn build(settings: &[u8], tick_rate: u16) -> Result<Simulation<Fixed>> {
    if settings != SETTINGS {
        return Err(format!("settings this game cannot read: {settings:?}").into());
    }
    let mut world = World::new(Fixed::from_ratio(1, i64::from(tick_rate)))?;
    let owners = Owners::attach(&mut world)?;
    let springs = SpringParams::new(Fixed::from_int(80), Fixed::ONE);
    for slot in 0..2 {
        let at = Vec3::from_int(4 * slot - 2, 0, 0);
        let body = Lattice::new([2, 2, 2], Fixed::ONE, Fixed::ONE, springs).at(at);
        let body = world.add_lattice(&body)?;
        owners.set(&mut world, body.structure, Some(PlayerId(slot as u8)))?;
    }
    Ok(Simulation::standard(world, Vec3::ZERO)?)
}

/// The game's rule for commands, run by every peer on every frame before the step: a hop
/// lifts the player's boxes. It changes only the world, and takes any bytes calmly (a
/// modified client may send anything).
fn commands(world: &mut World<Fixed>, player: PlayerId, command: &[u8]) {
    if command != HOP {
        return;
    }
    for node in owned(world, player) {
        if let Ok(v) = world.velocity(node) {
            let _ = world.set_velocity(node, v + Vec3::from_int(0, 2, 0));
        }
    }
}

/// The nodes `player` owns, as the world's owners say.
fn owned(world: &World<Fixed>, player: PlayerId) -> Vec<NodeId> {
    let Some(owners) = Owners::find(world) else {
        return Vec::new();
    };
    let ids = world.nodes().ids().iter().copied();
    ids.filter(|&n| owners.of_node(world, n) == Some(player))
        .collect()
}

/// What this player decides for `tick`, from its own world: push its box towards the middle,
/// and hop now and then.
fn decide(world: &World<Fixed>, me: PlayerId, tick: u64) -> Input {
    let towards = if me.0 == 0 { 1 } else { -1 };
    let push = Vec3::from_int(towards, 0, 0);
    let forces = owned(world, me)
        .into_iter()
        .map(|n| springlock::net::Force::new(n, push))
        .collect();
    let command = if tick % 90 == 45 {
        HOP.to_vec()
    } else {
        Vec::new()
    };
    Input { forces, command }
}

/// The positions a renderer draws: the last two ticks' and when the newer was applied.
struct Render {
    before: Vec<Vec3<Fixed>>,
    after: Vec<Vec3<Fixed>>,
    at: Instant,
}

impl Render {
    fn new(world: &World<Fixed>) -> Self {
        let now = world.nodes().positions().to_vec();
        Self {
            before: now.clone(),
            after: now,
            at: Instant::now(),
        }
    }

    /// A tick was applied: it becomes the newer of the two.
    fn stepped(&mut self, world: &World<Fixed>) {
        self.before = std::mem::replace(&mut self.after, world.nodes().positions().to_vec());
        self.at = Instant::now();
    }

    /// Where to draw each node now, `period` being a tick's length: between the last two
    /// ticks, by how far into the next one we are (floats: rendering is not simulation).
    fn interpolated(&self, period: Duration) -> Vec<[f32; 3]> {
        let t = (self.at.elapsed().as_secs_f32() / period.as_secs_f32()).min(1.0);
        let pairs = self.before.iter().zip(&self.after);
        let lerp = |(a, b): (&Vec3<Fixed>, &Vec3<Fixed>)| a.to_glam().lerp(b.to_glam(), t);
        pairs.map(lerp).map(|p| p.to_array()).collect()
    }
}

/// What a player saw of its match.
#[derive(Debug, Default)]
pub struct Played {
    /// Its slot.
    pub player: u8,
    /// Ticks applied.
    pub final_tick: u64,
    /// The state hash after the last of them.
    pub final_hash: u64,
    /// Its hops that the frames carried back, counted as applied.
    pub commands: u64,
    /// Times it rejoined after losing its link.
    pub rejoins: u32,
    /// Desync reports (there should be none).
    pub desyncs: Vec<String>,
    /// Why the match ended, if it ended before this player was done.
    pub ended: Option<EndReason>,
    /// Why the connection closed for good (no rejoin could help), if it did.
    pub closed: Option<Disconnect>,
}

/// Joining: returns at once, the welcome (or why not) comes from the session's polls.
fn join(server: SocketAddr, token: &Token, rejoin: Option<PlayerId>) -> Result<Session> {
    let request = JoinRequest {
        match_id: token.match_id().to_owned(),
        token: token.clone(),
        settings: SETTINGS.to_vec(),
        rejoin,
    };
    let transport = TcpTransport::connect(server)?;
    Ok(Session::join(
        Box::new(transport),
        request,
        Duration::from_secs(5),
    ))
}

/// One player's game, until `ticks` are applied or the match ends; `drop_at` cuts the link
/// once at that tick, as a network would, to show the rejoin.
pub fn play(server: SocketAddr, token: Token, ticks: u64, drop_at: Option<u64>) -> Result<Played> {
    // Connecting: nothing blocks, so a game keeps drawing its "connecting" screen.
    let mut session = join(server, &token, None)?;
    let welcome = 'welcome: loop {
        for event in session.poll() {
            match event {
                Event::Welcome(welcome) => break 'welcome welcome,
                Event::Disconnected(why) => return Err(why.to_string().into()),
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let me = welcome.player;
    let period = Duration::from_secs_f64(1.0 / f64::from(welcome.tick_rate));
    let sim = build(&welcome.settings, welcome.tick_rate)?;
    let mut game = Lockstep::new(session, sim).with_commands(commands);
    let mut render = Render::new(game.sim().world());
    let mut played = Played {
        player: me.0,
        ..Played::default()
    };
    // While the link is lost: since when, and when to try again.
    let mut lost: Option<(Instant, Instant)> = None;
    'game: while game.next_tick().0 < ticks {
        if let Some((since, retry)) = lost
            && game.session().is_closed()
            && Instant::now() >= retry
        {
            if since.elapsed() > Duration::from_secs(10) {
                return Err("the relay could not be reached again".into());
            }
            // A rejoin names our slot; the new session catches up from where we are.
            game.replace_session(join(server, &token, Some(me))?);
            lost = Some((since, Instant::now() + Duration::from_millis(250)));
        }
        let before = game.next_tick();
        // Every ready frame, at full speed when behind (a rejoin, a late join).
        for event in game.update(1000) {
            match event {
                Event::Welcome(_) => {
                    lost = None;
                    played.rejoins += 1;
                }
                Event::Ended(why) => {
                    played.ended = Some(why);
                    break 'game;
                }
                // The match ended while we were away, or coming back cannot help.
                Event::Disconnected(why) if !why.may_rejoin() => {
                    played.closed = Some(why);
                    break 'game;
                }
                Event::Disconnected(_) => {
                    lost.get_or_insert((Instant::now(), Instant::now()));
                }
                // The tick, both sides, the first effect, node and field that differ.
                Event::DesyncReport(report) => played.desyncs.push(report.to_string()),
                _ => {}
            }
        }
        if game.next_tick() > before {
            render.stepped(game.sim().world());
        }
        if drop_at.is_some_and(|t| before.0 < t && game.next_tick().0 >= t) {
            game.session_mut().drop_connection();
            lost = Some((Instant::now(), Instant::now()));
        }
        // One input per tick the relay wants one for: none while catching up.
        while let Some(tick) = game.wanted_input() {
            let input = decide(game.sim().world(), me, tick.0);
            match game.push_input(input) {
                Ok(_) => {}
                // Over the relay's limits: a game fixes its input; this one sends nothing.
                Err(InputError::OverLimit(why)) => {
                    eprintln!("player {}: {why}", me.0);
                    let _ = game.push_input(Input::default());
                }
                Err(_) => break,
            }
        }
        let _drawn = render.interpolated(period); // what a renderer would draw now
        std::thread::sleep(Duration::from_millis(2));
    }
    if !game.session().is_closed() {
        game.session_mut().leave();
    }
    played.final_tick = game.next_tick().0;
    played.final_hash = game.last_hash().map_or(0, |(_, h)| h);
    played.commands = game.input_stats().commands;
    Ok(played)
}

/// The secret of the loopback relay's tokens (a deployment's stays on its backend).
const SECRET: &[u8] = b"embed example";

/// Plays a match of two on a relay started here on loopback: the second player on a thread.
pub fn local_match(ticks: u64, drop_at: Option<u64>) -> Result<[Played; 2]> {
    let mut config = springlock_server::ServerConfig::new(SECRET.to_vec());
    config.matches = springlock_server::MatchConfig {
        tick_rate: 60,
        start_players: 2,
        ..springlock_server::MatchConfig::default()
    };
    config.stats_every = None;
    let runtime = tokio::runtime::Runtime::new()?;
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))?;
    let server = listener.local_addr()?;
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let relay = runtime.spawn(springlock_server::run(listener, config, async {
        let _ = stopped.await;
    }));
    let token = |name: &str| Token::mint_for(SECRET, "embed", name, Duration::from_secs(3600));
    let (first, second) = (token("ada"), token("bob"));
    let other = std::thread::spawn(move || play(server, second, ticks, None));
    let mine = play(server, first, ticks, drop_at);
    let theirs = other.join().map_err(|_| "the second player panicked")?;
    let _ = stop.send(());
    runtime.block_on(relay)??;
    Ok([mine?, theirs?])
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match &args[..] {
        [] => {
            for p in local_match(600, None)? {
                println!(
                    "player {}: {} ticks, hash {:016x}, {} hops applied, {} rejoins, desyncs {:?}",
                    p.player, p.final_tick, p.final_hash, p.commands, p.rejoins, p.desyncs
                );
            }
        }
        [server, token] => {
            let p = play(server.parse()?, token.parse()?, 600, None)?;
            println!("{p:?}");
        }
        _ => return Err("usage: embed [HOST:PORT TOKEN]".into()),
    }
    Ok(())
}
