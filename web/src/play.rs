//! One browser peer's match, as the page runs it once per redraw: join, build the
//! arena from the welcome, then apply frames, push this player's thrust, record every tick's
//! hash, and keep what the HUD shows. Nothing here touches the browser: the transport is given
//! and the clock is passed in, so native tests drive it over TCP.

use client_demo::arena::{self, Settings, Ship};
use client_demo::bots;
use springlock_net::{
    Event, Input, JoinRequest, Lockstep, PlayerId, Prediction, Session, Tick, Token, Transport,
};
use std::collections::BTreeSet;
use std::time::Duration;

/// How long a join may wait for the relay's welcome.
const JOIN_TIMEOUT: Duration = Duration::from_secs(10);

/// Most time one redraw spends applying frames (ms): a peer that is far behind
/// (a late join re-simulating) catches up over several redraws and the page stays live.
const STEP_BUDGET_MS: f64 = 12.0;

/// A running mean and maximum of a duration, in milliseconds.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timing {
    total: f64,
    count: u64,
    max: f64,
}

impl Timing {
    /// Adds one measurement.
    pub fn add(&mut self, ms: f64) {
        self.total += ms;
        self.count += 1;
        self.max = self.max.max(ms);
    }
    /// The mean, 0 before any measurement.
    pub fn mean(&self) -> f64 {
        self.total / self.count.max(1) as f64
    }
    /// The largest.
    pub fn max(&self) -> f64 {
        self.max
    }
}

/// The match once welcomed.
pub struct Game {
    /// The session and the simulation it keeps in step.
    pub lockstep: Lockstep,
    /// The arena's ships, by player slot.
    pub ships: Vec<Ship>,
    /// This peer's slot.
    pub player: PlayerId,
}

impl Game {
    /// The ship this peer flies, if it plays and the arena has one for its slot (the only
    /// ship its pushes move).
    pub fn own_ship(&self) -> Option<&Ship> {
        let ship = self.ships.get(usize::from(self.player.0))?;
        (!self.lockstep.spectating()).then_some(ship)
    }
}

/// One peer of a match, from its join to its end.
pub struct Peer {
    joining: Option<Session>,
    game: Option<Game>,
    /// Every applied tick's hash, in tick order.
    hashes: Vec<(Tick, u64)>,
    roster: BTreeSet<PlayerId>,
    desync: Option<String>,
    over: Option<String>,
    step: Timing,
    /// A brace asked for and not yet sent: it goes with the next input.
    brace: bool,
}

impl Peer {
    /// Starts joining the match the token names over `transport`; returns at once.
    pub fn join(transport: Box<dyn Transport>, token: Token) -> Self {
        let request = JoinRequest {
            match_id: token.match_id().to_string(),
            token,
            // Used only if this join creates the match: the demo's own arena.
            settings: Settings::DEMO.to_bytes(),
            rejoin: None,
        };
        Self {
            joining: Some(Session::join(transport, request, JOIN_TIMEOUT)),
            game: None,
            hashes: Vec::new(),
            roster: BTreeSet::new(),
            desync: None,
            over: None,
            step: Timing::default(),
            brace: false,
        }
    }

    /// One redraw: take in what arrived, apply the frames that are ready (within a
    /// time budget), and send this player's `thrust` for each tick an input is owed for, the
    /// first with a brace if `brace` (or an earlier one not sent yet) asks for it. `now` reads
    /// a clock in milliseconds.
    pub fn redraw(&mut self, thrust: Option<[f64; 3]>, brace: bool, now: &dyn Fn() -> f64) {
        self.brace |= brace;
        if let Some(session) = &mut self.joining {
            let events = session.poll();
            if let Err(why) = self.welcomed(events) {
                self.over = Some(why);
                self.joining = None;
            }
            return;
        }
        let Some(game) = &mut self.game else {
            return;
        };
        let start = now();
        loop {
            let before = game.lockstep.next_tick();
            let began = now();
            let events = game.lockstep.update(1);
            if game.lockstep.next_tick() > before {
                self.step.add(now() - began);
                if let Some(hash) = game.lockstep.last_hash() {
                    self.hashes.push(hash);
                }
            }
            for event in events {
                note(event, &mut self.roster, &mut self.desync, &mut self.over);
            }
            if game.lockstep.next_tick() == before || now() - start > STEP_BUDGET_MS {
                break;
            }
        }
        while game.lockstep.wanted_input().is_some() {
            let forces = match (thrust, game.own_ship()) {
                (Some(newtons), Some(ship)) => {
                    bots::thrust(game.lockstep.sim().world(), ship, newtons)
                }
                _ => Vec::new(),
            };
            let command = match self.brace {
                true => client_demo::brace::BRACE.to_vec(),
                false => Vec::new(),
            };
            if game.lockstep.push_input(Input { forces, command }).is_err() {
                break;
            }
            self.brace = false;
        }
    }

    /// Handles the joining session's events: builds the game once welcomed.
    fn welcomed(&mut self, events: Vec<Event>) -> Result<(), String> {
        for event in events {
            match event {
                Event::Welcome(welcome) => {
                    let session = self.joining.take().expect("joining");
                    let settings =
                        Settings::from_bytes(&welcome.settings).map_err(|e| e.to_string())?;
                    let arena =
                        arena::build(&settings, welcome.tick_rate).map_err(|e| e.to_string())?;
                    self.roster = welcome.roster.iter().map(|(p, _)| *p).collect();
                    // The player's ship answers its keys at once; a spectator never predicts.
                    self.game = Some(Game {
                        lockstep: Lockstep::new(session, arena.sim)
                            .with_commands(client_demo::brace::command)
                            .with_prediction(Prediction::default()),
                        ships: arena.ships,
                        player: welcome.player,
                    });
                    return Ok(());
                }
                Event::Disconnected(d) => return Err(d.to_string()),
                _ => {}
            }
        }
        Ok(())
    }

    /// The match, once welcomed.
    pub fn game(&self) -> Option<&Game> {
        self.game.as_ref()
    }
    /// The match, once welcomed, to draw (drawing takes the lockstep's corrections).
    pub fn game_mut(&mut self) -> Option<&mut Game> {
        self.game.as_mut()
    }
    /// Every applied tick's hash, in tick order.
    pub fn hashes(&self) -> &[(Tick, u64)] {
        &self.hashes
    }
    /// The players connected to the match.
    pub fn roster(&self) -> &BTreeSet<PlayerId> {
        &self.roster
    }
    /// The relay's desync verdict, if it announced one.
    pub fn desync(&self) -> Option<&str> {
        self.desync.as_deref()
    }
    /// Why this peer's match is over (ended, closed by the relay, disconnected), once it is.
    pub fn over(&self) -> Option<&str> {
        self.over.as_deref()
    }
    /// How long applying one frame took: the step, its hash and its bookkeeping, and any
    /// rollback and re-simulation it caused.
    pub fn step_time(&self) -> Timing {
        self.step
    }
}

/// What an event of the running match changes in what the page shows.
fn note(
    event: Event,
    roster: &mut BTreeSet<PlayerId>,
    desync: &mut Option<String>,
    over: &mut Option<String>,
) {
    match event {
        Event::PlayerJoined(p, _) | Event::PlayerRejoined(p) => {
            roster.insert(p);
        }
        Event::PlayerLeft(p) => {
            roster.remove(&p);
        }
        Event::Desync(d) => {
            desync.get_or_insert_with(|| {
                let players: Vec<u8> = d.disagreeing().iter().map(|p| p.0).collect();
                format!("desync at tick {}: players {players:?} differ", d.tick.0)
            });
        }
        Event::DesyncReport(report) => *desync = Some(report.to_string()),
        Event::Ended(why) => *over = Some(format!("the match ended: {why}")),
        Event::Disconnected(d) => *over = Some(d.to_string()),
        _ => {}
    }
}
