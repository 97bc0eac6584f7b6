//! The task that owns one match: it runs the clock, hands the players' messages to the
//! [`Match`], carries out what the match says (sending to the players' connections, closing
//! them) and appends records to the replay.
//!
//! Its events name the match's span as their parent rather than the task entering the span:
//! entering it on every poll costs more than relaying a message.

use crate::payload_budget::PayloadBudget;
use crate::piece::Piece;
use crate::queue::{self, TrySendError};
use crate::replay::{Header, Record};
use crate::replay_thread::ReplayFile;
use crate::shared_socket::Writer;
use crate::to_match::{ConnectionId, ToMatch};
use crate::upkeep::{Allowance, Upkeep};
use crate::{Match, Out, ServerConfig, Stats, To};
use bytes::BytesMut;
use springlock_net::{
    CloseReason, PROTOCOL_VERSION, PlayerId, Rejection, Role, ServerCodec, ServerMsg,
    settings_digest,
};
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::Duration;
use tokio_util::sync::CancellationToken;
use tracing::{Span, debug, info, warn};

/// The longest a frame waits for its record to be in the replay file.
const REPLAY_WAIT: Duration = Duration::from_millis(500);

/// The most messages taken from the queue in one look (the clock is looked at between).
const RUN: usize = 64;

/// One connected player's outbox, which connection it belongs to, and what the match keeps
/// of that connection's upkeep.
struct Outbox {
    conn: ConnectionId,
    tx: queue::Sender<Piece>,
    /// What the connection may still send.
    allowance: Arc<Allowance>,
    /// Whether a message came since the last look, and the quiet looks before it.
    heard: bool,
    quiet: u32,
    /// The connection's socket, once it is shared: written directly while nothing waits
    /// in the outbox.
    writer: Option<Writer>,
}

impl Outbox {
    /// Sends `piece`: written to the socket now if it can be, else queued. The bytes
    /// written now.
    fn send(&self, piece: Piece) -> Result<u64, TrySendError<Piece>> {
        match &self.writer {
            Some(writer) => writer.send(piece, &self.tx),
            None => self.tx.try_send(piece).map(|()| 0),
        }
    }
}

/// One match's task: the match's state, the outboxes of its connected players, and its
/// replay file.
pub(crate) struct MatchTask {
    state: Match,
    outboxes: BTreeMap<PlayerId, Outbox>,
    replay: Option<ReplayFile>,
    config: Arc<ServerConfig>,
    stats: Arc<Stats>,
    /// Encodes each message once for all its recipients.
    codec: ServerCodec,
    /// Where messages are encoded: each one is split off as shared bytes.
    encoded: BytesMut,
    /// Names the match in every line it logs (not the connection whose join created it).
    span: Span,
    /// The digest of the match's settings, for tokens that bind them.
    settings_digest: [u8; 32],
    /// When the match began, on the system clock tokens expire by.
    began: std::time::SystemTime,
    /// The number of the shard it runs on, whose part of the histograms it observes into.
    shard: usize,
    /// How it looks after its connections, and its clock's ticks so far (for when).
    upkeep: Upkeep,
    clock_ticks: u64,
}

impl MatchTask {
    /// A match with the settings of its first join; `replay` opens its replay file, given
    /// the header.
    pub(crate) fn new(
        id: String,
        settings: Vec<u8>,
        config: Arc<ServerConfig>,
        stats: Arc<Stats>,
        replay: impl FnOnce(Header) -> Option<ReplayFile>,
    ) -> Self {
        let span = tracing::info_span!(parent: None, "match", match_id = %id);
        // Every match's budget counts in the one gauge: together, the relay's budget.
        let budget = PayloadBudget::counted_in(config.payload_budget, stats.payload_bytes.clone());
        let mut state = Match::with_budget(config.matches.clone(), settings.clone(), budget);
        let replay = replay(Header {
            protocol: PROTOCOL_VERSION,
            match_id: id,
            settings,
            tick_rate: config.matches.tick_rate,
            input_delay: config.matches.input_delay.start(),
        });
        state.set_recording(replay.is_some());
        Self {
            upkeep: Upkeep::new(&config),
            settings_digest: settings_digest(state.settings()),
            began: std::time::SystemTime::now(),
            span,
            state,
            outboxes: BTreeMap::new(),
            replay,
            config,
            stats,
            codec: ServerCodec::new(usize::MAX),
            encoded: BytesMut::new(),
            shard: 0,
            clock_ticks: 0,
        }
    }

    /// The same match, to run on shard number `shard`.
    pub(crate) fn on_shard(self, shard: usize) -> Self {
        Self { shard, ..self }
    }

    pub(crate) async fn run(
        mut self,
        mut queue: queue::Receiver<ToMatch>,
        shutdown: CancellationToken,
    ) {
        self.stats.matches.inc();
        info!(parent: &self.span, "match created");
        let rate = self.config.matches.tick_rate.max(1);
        let period = Duration::from_secs_f64(1.0 / f64::from(rate));
        let mut clock = tokio::time::interval(period);
        clock.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
        let started = tokio::time::Instant::now();
        // The shutdown is looked for once a tick, on a token of the match's own: a wait for
        // it polled on every turn would take the wait's lock for every message, and the
        // server-wide token's lock is shared by every shard.
        let shutdown = shutdown.child_token();
        let mut shut = false;
        // The messages taken from the queue at once.
        let mut run = Vec::with_capacity(RUN);
        loop {
            // In a fixed order, which spares drawing a random one every turn. The queue
            // first, so that a clock behind by several ticks (a burst) does not send their
            // frames before the inputs that have already arrived for them; it cannot starve
            // the clock, as each connection is held to the message rate.
            tokio::select! {
                biased;
                n = queue.recv_many(&mut run, RUN) => {
                    if n == 0 {
                        break;
                    }
                    for msg in run.drain(..) {
                        // Inputs and hashes, most of what comes, go by the tick's clock;
                        // the rest (a pong's round trip) reads its own.
                        if !msg.is_routine() {
                            self.state.set_now(started.elapsed());
                        }
                        self.handle(msg).await;
                        // What came after the end is for nobody.
                        if self.state.phase() == crate::Phase::Ended {
                            break;
                        }
                    }
                    run.clear();
                }
                scheduled = clock.tick() => {
                    if !shut && shutdown.is_cancelled() {
                        shut = true;
                        self.shut_down().await;
                    }
                    let now = tokio::time::Instant::now();
                    self.stats.frame_lateness.observe(self.shard, now - scheduled);
                    self.state.set_now(now - started);
                    let out = self.state.tick();
                    if !out.is_empty() {
                        self.stats.frames.inc();
                    }
                    self.carry_out(out).await;
                    self.clock_ticks += 1;
                    if self.upkeep.due(self.clock_ticks) {
                        self.look_after_connections().await;
                    }
                    self.stats.tick_time.observe(self.shard, now.elapsed());
                }
            }
            if self.state.phase() == crate::Phase::Ended {
                break;
            }
        }
        // Dropping the replay file closes it, after everything written.
        self.replay = None;
        self.stats.matches.dec();
        let ticks = self.state.next_tick().0;
        info!(parent: &self.span, ticks, "match over");
    }

    /// Tells the match the server is shutting down, and carries out what it says.
    async fn shut_down(&mut self) {
        let out = self.state.shut_down();
        self.carry_out(out).await;
    }

    async fn handle(&mut self, msg: ToMatch) {
        let out = match msg {
            ToMatch::Join {
                name,
                rejoin,
                role,
                settings,
                expired,
                conn,
                reply,
            } => match self.admit(name, rejoin, role, settings, expired) {
                Ok((player, out)) => {
                    // The welcome and the catch-up that follow are one piece (`carry_out`).
                    let (tx, rx) = queue::channel(self.config.outbox);
                    let allowance = Arc::new(Allowance::new(self.upkeep.burst));
                    if reply.send(Ok((player, rx, allowance.clone()))).is_err() {
                        self.state.drop_player(player);
                        return;
                    }
                    // Its hello counts as heard.
                    let (heard, quiet) = (true, 0);
                    let outbox = Outbox {
                        conn,
                        tx,
                        allowance,
                        heard,
                        quiet,
                        writer: None,
                    };
                    // A connection taken over ends as its outbox closes here.
                    if self.outboxes.insert(player, outbox).is_none() {
                        self.stats.players.inc();
                    }
                    out
                }
                Err(refusal) => {
                    let _ = reply.send(Err(refusal));
                    return;
                }
            },
            ToMatch::Message { player, conn, msg } if self.heard_from(player, conn) => {
                self.state.handle(player, msg)
            }
            ToMatch::Writer {
                player,
                conn,
                writer,
            } => {
                let outbox = self.outboxes.get_mut(&player).filter(|o| o.conn == conn);
                if let Some(outbox) = outbox {
                    writer.hold();
                    outbox.writer = Some(writer);
                }
                return;
            }
            ToMatch::Gone { player, conn } if self.is_current(player, conn) => {
                self.drop_player(player)
            }
            // From a connection the player has since replaced (or that the match closed).
            ToMatch::Message { .. } | ToMatch::Gone { .. } => return,
        };
        self.carry_out(out).await;
    }

    /// Seats a joiner as its role says, if the settings its token binds (if any) are the
    /// match's, and if its token has expired, only into its own slot and only if the token
    /// expired during this match (its player was admitted while it held).
    fn admit(
        &mut self,
        name: String,
        rejoin: Option<PlayerId>,
        role: Role,
        settings: Option<[u8; 32]>,
        expired: Option<std::time::SystemTime>,
    ) -> Result<(PlayerId, Vec<Out>), CloseReason> {
        if settings.is_some_and(|digest| digest != self.settings_digest) {
            return Err(CloseReason::SettingsMismatch);
        }
        if let Some(expired) = expired {
            let own = rejoin.is_some_and(|slot| self.state.is_slot_of(slot, &name));
            if expired < self.began || !own {
                return Err(CloseReason::TokenExpired);
            }
        }
        match role {
            Role::Player => self.state.join(name, rejoin),
            Role::Spectator => self.state.watch(name),
        }
    }

    /// Whether `conn` is the connection `player` is in the match through.
    fn is_current(&self, player: PlayerId, conn: ConnectionId) -> bool {
        self.outboxes.get(&player).is_some_and(|o| o.conn == conn)
    }

    /// Whether `conn` is `player`'s current connection, which has then been heard from.
    fn heard_from(&mut self, player: PlayerId, conn: ConnectionId) -> bool {
        let outbox = self.outboxes.get_mut(&player).filter(|o| o.conn == conn);
        outbox.map(|o| o.heard = true).is_some()
    }

    /// Tops up every connection's allowance, and sends away those that have said nothing
    /// for the idle timeout (a half-open link, a client hung): each is told why, if it still
    /// listens, and its slot waits for a rejoin, as for any lost connection.
    async fn look_after_connections(&mut self) {
        let upkeep = &self.upkeep;
        let idle: Vec<PlayerId> = self
            .outboxes
            .iter_mut()
            .filter_map(|(&p, o)| {
                upkeep
                    .look(&o.allowance, &mut o.heard, &mut o.quiet)
                    .then_some(p)
            })
            .collect();
        let seconds = self
            .config
            .idle_timeout
            .as_secs()
            .try_into()
            .unwrap_or(u32::MAX);
        let mut out = Vec::new();
        for player in idle {
            debug!(parent: &self.span, player = player.0, "nothing heard: dropped as idle");
            let reason = CloseReason::Idle { seconds };
            self.stats.count_closing(&reason);
            out.extend(self.state.send_away(player, reason));
        }
        self.carry_out(out).await;
    }

    fn drop_player(&mut self, player: PlayerId) -> Vec<Out> {
        self.close(player);
        self.state.drop_player(player)
    }

    fn close(&mut self, player: PlayerId) {
        if self.outboxes.remove(&player).is_some() {
            self.stats.players.dec();
        }
    }

    /// Carries out what the match asked; a player whose outbox is full or gone is dropped
    /// (which the match may answer with more to carry out). Records go to the replay in
    /// order; a frame's record is in the file before anything after it is sent.
    async fn carry_out(&mut self, out: Vec<Out>) {
        let mut queue: VecDeque<Out> = out.into();
        let mut records = Vec::new();
        while let Some(o) = queue.pop_front() {
            if !matches!(o, Out::Record(_)) {
                self.write_replay(std::mem::take(&mut records)).await;
            }
            match o {
                Out::Send(to, msg) => {
                    let piece = self.encode_run(&to, msg, &mut queue);
                    let (mut behind, mut written) = (Vec::new(), 0);
                    for (&p, outbox) in &self.outboxes {
                        if !to.includes(p) {
                            continue;
                        }
                        match outbox.send(piece.clone()) {
                            Ok(n) => written += n,
                            Err(TrySendError::Full(_)) => {
                                warn!(
                                    parent: &self.span,
                                    player = p.0,
                                    "dropping a player that does not keep up"
                                );
                                self.stats.count_closed("too_slow");
                                behind.push(p);
                            }
                            // The connection has ended; its goodbye is on the way.
                            Err(TrySendError::Closed(_)) => behind.push(p),
                        }
                    }
                    if written > 0 {
                        self.stats.bytes_out.inc_by(written);
                    }
                    for p in behind {
                        queue.extend(self.drop_player(p));
                    }
                }
                Out::Record(record) => records.push(record),
                Out::Close(p) => self.close(p),
                Out::Silent(p) => {
                    warn!(parent: &self.span, player = p.0, "no hash reports: no longer waited for");
                    self.stats.silent_players.inc();
                }
            }
        }
        self.write_replay(records).await;
    }

    /// `first` and the run of messages after it in `queue` for the same recipients (a
    /// joiner's catch-up: its welcome, a checkpoint's parts, hundreds of frames; a dump's
    /// parts for its watchers), encoded once for all of them: one run of bytes, or, with
    /// parts in it, chunks in which each part's bytes are a view of the payload the match
    /// holds, never a copy.
    fn encode_run(&mut self, to: &To, first: ServerMsg, queue: &mut VecDeque<Out>) -> Piece {
        let mut chunks = Vec::new();
        let mut next = Some(first);
        while let Some(msg) = next.take() {
            match springlock_net::framed_part(&msg) {
                Some((head, bytes)) => {
                    if !self.encoded.is_empty() {
                        chunks.push(self.encoded.split().freeze());
                    }
                    chunks.extend([head, bytes]);
                }
                None => self.encode(msg),
            }
            if matches!(queue.front(), Some(Out::Send(t, _)) if t == to)
                && let Some(Out::Send(_, msg)) = queue.pop_front()
            {
                next = Some(msg);
            }
        }
        let rest = self.encoded.split().freeze();
        if chunks.is_empty() {
            return Piece::One(rest);
        }
        if !rest.is_empty() {
            chunks.push(rest);
        }
        Piece::Chunks(chunks.into())
    }

    /// Appends `msg`, framed as on the wire, to the bytes being prepared for its recipients
    /// (encoded once, shared by all); drops it (logged) if it cannot be encoded, which no
    /// message of the relay's own should be.
    fn encode(&mut self, msg: ServerMsg) {
        match msg {
            ServerMsg::Desync(_) => self.stats.desyncs.inc(),
            ServerMsg::Rejected(Rejection::NoRoom { tick, total }) => {
                let held = self.stats.payload_bytes.get();
                warn!(parent: &self.span, %tick, total, held, "an upload refused: no room");
                self.stats.uploads_rejected.inc()
            }
            _ => 0,
        };
        if self.encoded.capacity() - self.encoded.len() < 4096 {
            self.encoded.reserve(64 << 10);
        }
        let start = self.encoded.len();
        if let Err(e) = self.codec.encode(msg, &mut self.encoded) {
            warn!(parent: &self.span, cause = %e, "a message could not be encoded");
            self.encoded.truncate(start);
        }
    }

    /// Hands records to the replay thread: waits for them to be in the file if a frame is
    /// among them (it is about to be sent), else goes on at once. A replay that takes longer
    /// than [`REPLAY_WAIT`] (a slow disk, a thread behind) stops, logged: the match goes on
    /// without it rather than holding its frames, and the records it queues stay bounded.
    async fn write_replay(&mut self, records: Vec<Record>) {
        let Some(replay) = &self.replay else {
            return;
        };
        if records.is_empty() {
            return;
        }
        if !records.iter().any(|r| matches!(r, Record::Frame(..))) {
            replay.append(records);
            return;
        }
        if tokio::time::timeout(REPLAY_WAIT, replay.write(records))
            .await
            .is_err()
        {
            warn!(parent: &self.span, "the replay fell behind: this match's recording stops");
            self.stats.replays_stopped.inc();
            self.replay = None;
            self.state.set_recording(false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::to_match::Admission;
    use bytes::Bytes;
    use springlock_net::{ClientCodec, ClientMsg};
    use tokio::sync::oneshot;

    /// Found by review: every frame waited for its record to be written, for as long as
    /// that took; a disk that hangs held the match (and, behind the one replay thread,
    /// every match) for ever.
    #[tokio::test]
    async fn a_replay_that_falls_behind_stops_and_the_match_plays_on() {
        let mut config = ServerConfig::new(b"a secret of at least thirty-two bytes".to_vec());
        config.matches.start_players = 1;
        let stats = Arc::new(Stats::default());
        let (file, _queue) = ReplayFile::stalled();
        let task = MatchTask::new(
            "m".into(),
            Vec::new(),
            Arc::new(config),
            stats.clone(),
            |_| Some(file),
        );
        let (tx, rx) = queue::channel(16);
        let run = tokio::spawn(task.run(rx, CancellationToken::new()));
        let (reply, answer) = oneshot::channel();
        let join = ToMatch::Join {
            name: "a".into(),
            rejoin: None,
            role: Role::Player,
            settings: None,
            expired: None,
            conn: ConnectionId(1),
            reply,
        };
        tx.send(join).await.unwrap();
        let (_, mut outbox, _) = answer.await.unwrap().unwrap();
        let mut frames = 0;
        let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
        while frames < 30 {
            let piece = tokio::time::timeout_at(deadline, outbox.recv())
                .await
                .expect("frames within 5 s")
                .expect("the match runs");
            let msgs = messages(&piece);
            frames += msgs
                .iter()
                .filter(|m| matches!(m, ServerMsg::Frame { .. }))
                .count();
        }
        assert_eq!(stats.replays_stopped.get(), 1);
        drop(tx);
        run.await.unwrap();
    }

    /// The messages of one piece of an outbox.
    fn messages(piece: &Piece) -> Vec<ServerMsg> {
        let (mut codec, mut bytes) = (ClientCodec::default(), BytesMut::new());
        piece
            .chunks()
            .iter()
            .for_each(|c| bytes.extend_from_slice(c));
        std::iter::from_fn(|| codec.decode(&mut bytes).unwrap()).collect()
    }

    /// Joins `name` to the match behind `tx`, with connection number `conn`.
    async fn join(tx: &queue::Sender<ToMatch>, name: &str, conn: u64) -> Admission {
        let (reply, answer) = oneshot::channel();
        let join = ToMatch::Join {
            name: name.into(),
            rejoin: None,
            role: Role::Player,
            settings: None,
            expired: None,
            conn: ConnectionId(conn),
            reply,
        };
        tx.send(join).await.unwrap();
        answer.await.unwrap().unwrap()
    }

    /// Found by review: every joiner's catch-up encoded the checkpoint anew, so joiners at
    /// once held a copy each; now every joiner's parts are views of the one checkpoint.
    #[tokio::test]
    async fn joiners_at_once_share_the_checkpoints_bytes() {
        let mut config = ServerConfig::new(b"a secret of at least thirty-two bytes".to_vec());
        config.matches.checkpoint_every = 4;
        config.stats_every = None;
        let stats = Arc::new(Stats::default());
        let task = MatchTask::new("m".into(), Vec::new(), Arc::new(config), stats, |_| None);
        let (tx, rx) = queue::channel(64);
        let run = tokio::spawn(task.run(rx, CancellationToken::new()));
        let players = [join(&tx, "a", 1).await, join(&tx, "b", 2).await];
        // Whoever is asked uploads a snapshot of two parts; both vouch for its hash.
        let snapshot = vec![3u8; springlock_net::MAX_PART + 10];
        let (mut outboxes, mut asked) = (Vec::new(), None);
        for (player, outbox, _) in players {
            outboxes.push((player, outbox));
        }
        while asked.is_none() {
            for (player, outbox) in &mut outboxes {
                while let Some(piece) = outbox.try_recv() {
                    for msg in messages(&piece) {
                        if let ServerMsg::CheckpointRequest { tick } = msg {
                            asked = Some((*player, tick));
                        }
                    }
                }
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let (uploader, tick) = asked.unwrap();
        let say = |player, conn, msg| ToMatch::Message {
            player,
            conn: ConnectionId(conn),
            msg,
        };
        for part in springlock_net::split(Bytes::from(snapshot.clone())) {
            let upload = ClientMsg::Checkpoint {
                tick,
                hash: 5,
                part,
            };
            tx.send(say(uploader, 1 + u64::from(uploader.0), upload))
                .await
                .unwrap();
        }
        for (conn, (player, _)) in (1..).zip(&outboxes) {
            let hashes = ClientMsg::Hashes {
                first: tick,
                hashes: vec![5],
            };
            tx.send(say(*player, conn, hashes)).await.unwrap();
        }
        // Two joiners, one after the other: their parts are views of the same bytes.
        let mut pieces = Vec::new();
        for (conn, name) in [(3, "c"), (4, "d")] {
            let (_, mut outbox, _) = join(&tx, name, conn).await;
            let mut checkpoint = None;
            while checkpoint.is_none() {
                let piece = outbox.recv().await.expect("the catch-up");
                let parts = messages(&piece);
                if parts
                    .iter()
                    .any(|m| matches!(m, ServerMsg::Checkpoint { .. }))
                {
                    let count = |m: &&ServerMsg| matches!(m, ServerMsg::Checkpoint { .. });
                    assert_eq!(parts.iter().filter(count).count(), 2, "both parts");
                    checkpoint = Some(piece);
                }
            }
            pieces.push(checkpoint.unwrap());
        }
        let payload = |piece: &Piece| {
            let mut chunks = piece.chunks().iter();
            let first_part = chunks.find(|c| c.len() == springlock_net::MAX_PART);
            first_part.expect("the first part, as it is").as_ptr()
        };
        assert_eq!(
            payload(&pieces[0]),
            payload(&pieces[1]),
            "one payload, shared"
        );
        drop(tx);
        run.await.unwrap();
    }
}
