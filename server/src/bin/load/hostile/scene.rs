//! Where a hostile attempt that plays by the protocol happens: its connections to one match,
//! the players that keep the match going, and what they saw.

use super::*;

/// Where an attempt plays: the relay, its secret, the attempt's match.
pub(super) struct Scene<'a> {
    pub(super) addr: SocketAddr,
    pub(super) secret: &'a [u8],
    pub(super) match_id: &'a str,
}

impl Scene<'_> {
    /// A connection joined as `name` in `role`: its welcome, or the outcome of the refusal
    /// (or the end) that came instead. `recv_buffer` makes its socket's receive buffer
    /// small, for a slow reader.
    pub(super) async fn join(
        &self,
        name: &str,
        role: Role,
        rejoin: Option<PlayerId>,
        recv_buffer: Option<u32>,
    ) -> Result<(Wire, Welcome), String> {
        // Unavailable may only mean that too many connections from this address are in their
        // handshake at once (every client of a load run has the same): tried again.
        for wait in [100, 200, 400, 800] {
            match self.join_once(name, role, rejoin, recv_buffer).await {
                Err(e) if e == "refused Unavailable" => {
                    tokio::time::sleep(Duration::from_millis(wait)).await;
                }
                joined => return joined,
            }
        }
        self.join_once(name, role, rejoin, recv_buffer).await
    }

    /// [`Scene::join`], once.
    pub(super) async fn join_once(
        &self,
        name: &str,
        role: Role,
        rejoin: Option<PlayerId>,
        recv_buffer: Option<u32>,
    ) -> Result<(Wire, Welcome), String> {
        let closed = |_| "closed".to_owned();
        let stream = match recv_buffer {
            Some(size) => {
                let socket = tokio::net::TcpSocket::new_v4().map_err(closed)?;
                socket.set_recv_buffer_size(size).map_err(closed)?;
                socket.connect(self.addr).await.map_err(closed)?
            }
            None => TcpStream::connect(self.addr).await.map_err(closed)?,
        };
        let _ = stream.set_nodelay(true);
        let mut wire = Framed::new(stream, ClientCodec::default());
        let ttl = Duration::from_secs(3600);
        let token = match role {
            Role::Player => Token::mint_for(self.secret, self.match_id, name, ttl),
            Role::Spectator => Token::spectator_for(self.secret, self.match_id, name, ttl),
        };
        let hello = ClientMsg::Hello {
            protocol: PROTOCOL_VERSION,
            token,
            match_id: self.match_id.to_owned(),
            settings: Vec::new(),
            rejoin,
        };
        wire.send(hello).await.map_err(|_| "closed".to_owned())?;
        loop {
            match wire.next().await {
                Some(Ok(ServerMsg::Welcome(welcome))) => return Ok((wire, welcome)),
                Some(Ok(ServerMsg::Closing(r))) => return Err(format!("refused {}", kind(&r))),
                Some(Ok(_)) => {}
                _ => return Err("closed".to_owned()),
            }
        }
    }

    /// A player (or spectator) joined and playing as `how` says, on a task of `tasks`: what
    /// it sees.
    pub(super) async fn player(
        &self,
        tasks: &mut JoinSet<()>,
        name: &str,
        role: Role,
        how: Play,
    ) -> Result<Arc<Seen>, String> {
        let buffer = how.fetch.map(|_| 64 << 10);
        let (wire, welcome) = self.join(name, role, None, buffer).await?;
        let seen = Arc::new(Seen::default());
        tasks.spawn(play(wire, welcome, how, seen.clone()));
        Ok(seen)
    }
}

/// How a scripted connection plays, beyond keeping up (an input with a hash for every
/// frame, a pong for every ping, a small checkpoint when asked).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Play {
    /// The hashes it reports.
    pub(super) hashes: Hashing,
    /// How long it holds each ping before its pong.
    pub(super) pong_after: Duration,
    /// Reports the hashes of old ticks again and again.
    pub(super) spam: bool,
    /// Answers a dump request with the largest dump the relay accepts.
    pub(super) dumps: bool,
    /// Asks for the dumps once a desync is announced, then reads each over this long.
    pub(super) fetch: Option<Duration>,
}

/// The hashes a scripted player reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) enum Hashing {
    /// The tick's number, as every bot does.
    #[default]
    Agreed,
    /// None at all.
    Never,
    /// The agreed ones but for this tick's.
    WrongAt(Tick),
}

impl Hashing {
    /// The hash reported for `tick`, if any.
    pub(super) fn of(self, tick: Tick) -> Option<u64> {
        match self {
            Hashing::Agreed => Some(tick.0),
            Hashing::Never => None,
            Hashing::WrongAt(t) => Some(if t == tick { !tick.0 } else { tick.0 }),
        }
    }
}

/// What a scripted connection saw, shared with its attempt.
#[derive(Debug, Default)]
pub(super) struct Seen {
    /// Frames received.
    pub(super) frames: AtomicU64,
    /// The newest frame's tick.
    pub(super) tick: AtomicU64,
    /// The ticks of the checkpoints it was asked for.
    pub(super) checkpoint_requests: Mutex<Vec<Tick>>,
    /// The desynced tick, once announced.
    pub(super) desync: Mutex<Option<Tick>>,
    /// The largest input delay announced.
    pub(super) max_delay: AtomicU64,
    /// Dumps it uploaded.
    pub(super) uploaded: AtomicU64,
    /// Dumps it received whole.
    pub(super) dumps: AtomicU64,
    /// Kinds of its messages rejected (not counting a dump too large, which it sends to
    /// learn the limit).
    pub(super) rejected: Mutex<Vec<String>>,
    /// How it ended: "closed", "refused KIND", "match over".
    pub(super) end: Mutex<Option<String>>,
    /// Tells it to start the match.
    pub(super) start: tokio::sync::Notify,
}

impl Seen {
    /// Has the player start the match (now, or once it has joined).
    pub(super) fn start(&self) {
        self.start.notify_one();
    }
    pub(super) fn frames(&self) -> u64 {
        self.frames.load(Ordering::Relaxed)
    }
    pub(super) fn tick(&self) -> u64 {
        self.tick.load(Ordering::Relaxed)
    }
    pub(super) fn end(&self) -> Option<String> {
        self.end.lock().expect("not poisoned").clone()
    }
    pub(super) fn desync(&self) -> Option<Tick> {
        *self.desync.lock().expect("not poisoned")
    }
    pub(super) fn requests(&self) -> Vec<Tick> {
        self.checkpoint_requests
            .lock()
            .expect("not poisoned")
            .clone()
    }
}

/// Plays `how` until the connection ends, then says how it ended in `seen`.
pub(super) async fn play(mut wire: Wire, welcome: Welcome, how: Play, seen: Arc<Seen>) {
    let Err(end) = playing(&mut wire, &welcome, how, &seen).await;
    *seen.end.lock().expect("not poisoned") = Some(end);
}

/// Plays `how` until the connection ends: how it ended, as an error.
pub(super) async fn playing(
    wire: &mut Wire,
    welcome: &Welcome,
    how: Play,
    seen: &Seen,
) -> Result<std::convert::Infallible, String> {
    let closed = |_| "closed".to_owned();
    let plays = welcome.role == Role::Player;
    let rate = f64::from(welcome.tick_rate.max(1));
    let mut delay = u64::from(welcome.input_delay);
    seen.max_delay.fetch_max(delay, Ordering::Relaxed);
    let mut pongs: VecDeque<(Instant, u64)> = VecDeque::new();
    // Catch-up frames' ticks, reported with the first live frame.
    let mut unreported: Vec<Tick> = Vec::new();
    // The newest tick whose hash it reported: every one up to it has been.
    let mut reported: Option<Tick> = None;
    // Twice the tick rate, with one input a tick: within the relay's four messages a tick.
    let mut spam = tokio::time::interval(Duration::from_secs_f64(0.5 / rate));
    spam.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut spam_round = 0u64;
    let mut fetching = false;
    let mut probing = None;
    loop {
        let pong_at = pongs.front().map(|&(at, _)| at);
        let msg = tokio::select! {
            msg = wire.next() => msg,
            () = seen.start.notified(), if plays => {
                wire.send(ClientMsg::Start).await.map_err(closed)?;
                continue;
            }
            () = sleep_until(pong_at) => {
                if let Some((_, nonce)) = pongs.pop_front() {
                    wire.send(ClientMsg::Pong { nonce }).await.map_err(closed)?;
                }
                continue;
            }
            _ = spam.tick(), if how.spam && plays && reported.is_some() => {
                let last = reported.unwrap_or(Tick(0)).0;
                let first = last.saturating_sub(MAX_HASHES_PER_MESSAGE as u64 - 1);
                spam_round += 1;
                // Every other round the wrong hashes: repeats, which must not count.
                let wrong = spam_round.is_multiple_of(2);
                let hashes = (first..=last).map(|t| if wrong { t ^ 0x5a5a_5a5a } else { t });
                let msg = ClientMsg::Hashes { first: Tick(first), hashes: hashes.collect() };
                wire.send(msg).await.map_err(closed)?;
                continue;
            }
        };
        let Some(Ok(msg)) = msg else {
            return Err("closed".to_owned());
        };
        match msg {
            ServerMsg::Frame { tick, .. } => {
                seen.frames.fetch_add(1, Ordering::Relaxed);
                seen.tick.store(tick.0, Ordering::Relaxed);
                if !plays {
                    continue;
                }
                if tick < welcome.next_tick {
                    unreported.push(tick);
                    continue;
                }
                for run in unreported.chunks(MAX_HASHES_PER_MESSAGE) {
                    let hashes: Option<Vec<u64>> = run.iter().map(|&t| how.hashes.of(t)).collect();
                    if let Some(hashes) = hashes {
                        let first = run[0];
                        let msg = ClientMsg::Hashes { first, hashes };
                        wire.feed(msg).await.map_err(closed)?;
                    }
                }
                unreported.clear();
                let hash = how.hashes.of(tick).map(|h| (tick, h));
                if hash.is_some() {
                    reported = Some(tick);
                }
                let input = ClientMsg::Input {
                    tick: tick.plus(1 + delay),
                    forces: vec![],
                    command: Vec::new(),
                    hash,
                };
                wire.send(input).await.map_err(closed)?;
            }
            ServerMsg::Ping { nonce, .. } => {
                pongs.push_back((Instant::now() + how.pong_after, nonce))
            }
            ServerMsg::InputDelay { delay: d, .. } => {
                delay = u64::from(d);
                seen.max_delay.fetch_max(delay, Ordering::Relaxed);
            }
            ServerMsg::CheckpointRequest { tick } if plays => {
                seen.checkpoint_requests
                    .lock()
                    .expect("not poisoned")
                    .push(tick);
                for part in split(Bytes::from_static(b"a hostile client's checkpoint")) {
                    let hash = tick.0;
                    let msg = ClientMsg::Checkpoint { tick, hash, part };
                    wire.feed(msg).await.map_err(closed)?;
                }
                wire.flush().await.map_err(closed)?;
            }
            ServerMsg::Desync(d) => {
                *seen.desync.lock().expect("not poisoned") = Some(d.tick);
                if how.fetch.is_some() && !fetching {
                    fetching = true;
                    let msg = ClientMsg::FetchDumps { tick: d.tick };
                    wire.send(msg).await.map_err(closed)?;
                }
            }
            ServerMsg::DumpRequest { tick } if how.dumps && plays => {
                // A dump larger than any: the relay's refusal names its limit.
                probing = Some(tick);
                let part = Part {
                    total: u32::MAX,
                    offset: 0,
                    bytes: Bytes::new(),
                };
                wire.send(ClientMsg::Dump { tick, part })
                    .await
                    .map_err(closed)?;
            }
            ServerMsg::Rejected(Rejection::BadPart {
                tick,
                error: PartError::TooLarge { max, .. },
            }) if probing == Some(tick) => {
                probing = None;
                upload_dump(wire, tick, max).await.map_err(closed)?;
                seen.uploaded.fetch_add(1, Ordering::Relaxed);
            }
            ServerMsg::Rejected(r) => {
                let mut rejected = seen.rejected.lock().expect("not poisoned");
                rejected.push(kind(&r));
            }
            ServerMsg::Dump { part, .. } => {
                let end = u64::from(part.offset) + part.bytes.len() as u64;
                if end == u64::from(part.total) {
                    seen.dumps.fetch_add(1, Ordering::Relaxed);
                }
                if let Some(whole) = how.fetch {
                    let share = part.bytes.len() as f64 / f64::from(part.total.max(1));
                    tokio::time::sleep(whole.mul_f64(share)).await;
                }
            }
            ServerMsg::MatchEnded(_) => return Err("match over".to_owned()),
            ServerMsg::Closing(r) => return Err(format!("refused {}", kind(&r))),
            _ => {}
        }
    }
}

/// Uploads a dump of `tick` of `total` bytes, in parts.
pub(super) async fn upload_dump(
    wire: &mut Wire,
    tick: Tick,
    total: u32,
) -> Result<(), springlock_net::Error> {
    let mut offset = 0u32;
    loop {
        let len = (total - offset).min(MAX_PART as u32);
        let part = Part {
            total,
            offset,
            bytes: Bytes::from(vec![0x5d; len as usize]),
        };
        wire.feed(ClientMsg::Dump { tick, part }).await?;
        offset += len;
        if offset >= total {
            break;
        }
    }
    wire.flush().await
}

/// Sleeps until `at`, or forever.
pub(super) async fn sleep_until(at: Option<Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}

/// Waits (checking every 50 ms) until `done` holds, for at most `limit`: whether it did.
pub(super) async fn wait_for(limit: Duration, mut done: impl FnMut() -> bool) -> bool {
    let until = Instant::now() + limit;
    while !done() {
        if Instant::now() >= until {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    true
}

/// Whether a match's players (what they saw) still get frames: more in the next `within`,
/// and none of them ended. `Err` with the outcome if not.
pub(super) async fn goes_on(players: &[&Seen], within: Duration) -> Result<(), String> {
    let before: Vec<u64> = players.iter().map(|s| s.frames()).collect();
    tokio::time::sleep(within).await;
    for (seen, before) in players.iter().zip(before) {
        match seen.end() {
            Some(end) if end == "match over" => return Err(end),
            Some(_) => return Err("stalled".to_owned()),
            None if seen.frames() <= before => return Err("stalled".to_owned()),
            None => {}
        }
    }
    Ok(())
}

/// What a dispute was answered with.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum Answer {
    /// Refused, of this kind, and closed.
    Refused(String),
    /// Told to start again from this checkpoint (or tick 0).
    Fallback(Option<Tick>),
    /// Closed without a word.
    Closed,
    /// Nothing within a few seconds: the connection goes on.
    Open,
}

/// Reads what the relay answers a dispute with; after a refusal, on to the end.
pub(super) async fn answer(wire: &mut Wire) -> Answer {
    let read = async {
        loop {
            match wire.next().await {
                Some(Ok(ServerMsg::Closing(r))) => {
                    while let Some(Ok(_)) = wire.next().await {}
                    return Answer::Refused(kind(&r));
                }
                Some(Ok(ServerMsg::Fallback { checkpoint })) => {
                    return Answer::Fallback(checkpoint);
                }
                Some(Ok(_)) => {}
                _ => return Answer::Closed,
            }
        }
    };
    tokio::time::timeout(Duration::from_secs(3), read)
        .await
        .unwrap_or(Answer::Open)
}
