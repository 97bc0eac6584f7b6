//! Hostile clients, each in a loop until the run stops: it misbehaves in one way, then counts
//! what the relay did about it, and moves on to the next way (every kind in turn, from its
//! own), each attempt in a match of its own.
//!
//! The first kinds break the protocol (garbage, oversized lengths, silence, floods, a reader
//! that stops): the outcome is whether the relay closed the connection ("closed", or "refused
//! KIND" with the refusal it sent) or let it be ("tolerated") within a time limit. The others
//! hold valid tokens and send well-formed messages in a hostile order, opening a few
//! connections of their own to one match to set the situation up (players that keep the
//! match going, agree on hashes and upload checkpoints, since the relay cannot read
//! snapshots). Their outcome is what became of the hostile connection ("tolerated": it played
//! its part to the end, or "closed", "refused KIND"), or what went wrong in its match:
//! "stalled" (its other players stopped getting frames), "desync" (a desync nobody caused),
//! "locked out" (a player refused its own name), "match over" (the match ended first:
//! inconclusive), "not admitted: ...", "no checkpoint", "no desync" or "no upload" (the
//! situation could not be set up: a connection it needed was refused, the relay asked for no
//! checkpoint or dump), "hung" (the attempt did not end in time). Some add counts of their
//! own under `KIND/...`.

use crate::tally::{Tally, kind};
use bytes::Bytes;
use futures_util::{SinkExt, StreamExt};
use springlock_net::{
    ClientCodec, ClientMsg, Force, MAX_HASHES_PER_MESSAGE, MAX_PART, NodeId, PROTOCOL_VERSION,
    Part, PartError, PlayerId, Rejection, Role, ServerMsg, Tick, Token, Welcome, split,
};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio::task::JoinSet;
use tokio::time::Instant;
use tokio_util::codec::Framed;
use tokio_util::sync::CancellationToken;

mod scene;
mod well_formed;

use scene::*;
use well_formed::*;

/// The ways a client misbehaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hostile {
    /// Bytes that are not messages.
    Garbage,
    /// A length prefix claiming a message far over the limit.
    Oversized,
    /// Connects and says nothing.
    Silent,
    /// Joins, then sends messages as fast as it can.
    Flood,
    /// Joins, pushes every tick, and never reads what the relay sends.
    StalledReader,
    /// Once two players have had checkpoints accepted, joins and disputes a checkpoint it was
    /// not sent; rejoins and does it again; rejoins, disputes the one it was sent (its one
    /// dispute in the match), then that one's fallback. Expected: refused `Unavailable` each
    /// time but the third (sent a fallback), and the match goes on.
    Disputer,
    /// Two players report different hashes of a tick; both upload the largest dump the relay
    /// accepts (learnt from its refusal of a larger one) while about twenty others of the
    /// match (spectators, then players) ask for the dumps and read them slowly (each over
    /// 4 s). Each watcher is counted under `DumpFanout/watcher`: "fed" (got both dumps) or
    /// how it ended.
    DumpFanout,
    /// Plays beside a companion, sending inputs but never a hash. A spectator joining at the
    /// end counts whether the match had a checkpoint to send it, under
    /// `SilentHashes/checkpoint`.
    SilentHashes,
    /// Plays beside a companion and reports the hashes of every old tick again and again
    /// (every other round wrong ones), as many per message as allowed, within the message
    /// rate. Expected: repeats are ignored, no desync.
    HashSpam,
    /// Plays beside a companion and answers each ping a second late. The largest input delay
    /// the relay set for each is counted under `SlowPongs/own input delay` and
    /// `SlowPongs/companion's input delay` (in ticks; each player's is its own).
    SlowPongs,
    /// Watches, with a spectator token, under the name a player then joins with. Expected: the
    /// player is admitted, the spectator sent away (`NameTaken`), and refused that name again.
    NameThief,
}

impl Hostile {
    /// Every kind, in turn.
    pub const ALL: [Hostile; 11] = [
        Hostile::Garbage,
        Hostile::Oversized,
        Hostile::Silent,
        Hostile::Flood,
        Hostile::StalledReader,
        Hostile::Disputer,
        Hostile::DumpFanout,
        Hostile::SilentHashes,
        Hostile::HashSpam,
        Hostile::SlowPongs,
        Hostile::NameThief,
    ];

    /// Misbehaves until `stop`, one attempt after another, taking every kind in turn from
    /// this one.
    pub async fn run(
        self,
        addr: SocketAddr,
        secret: Arc<[u8]>,
        id: String,
        tally: Arc<Tally>,
        stop: CancellationToken,
    ) {
        self.run_among(&Hostile::ALL, addr, secret, id, tally, stop)
            .await;
    }

    /// Misbehaves until `stop`, one attempt after another, taking the kinds of `kinds` in
    /// turn from this one (or from the first, if this one is not among them).
    pub async fn run_among(
        self,
        kinds: &[Hostile],
        addr: SocketAddr,
        secret: Arc<[u8]>,
        id: String,
        tally: Arc<Tally>,
        stop: CancellationToken,
    ) {
        let from = kinds.iter().position(|&k| k == self).unwrap_or(0);
        let mut attempt = 0u64;
        while !stop.is_cancelled() && !kinds.is_empty() {
            let which = kinds[(from + attempt as usize) % kinds.len()];
            attempt += 1;
            let match_id = format!("hostile-{id}-{attempt}");
            let outcome = tokio::select! {
                outcome = which.once(addr, &secret, &match_id, &tally) => outcome,
                () = stop.cancelled() => return,
            };
            tally.hostile(&kind(&which), &outcome);
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
    }

    /// One attempt in the match `match_id`: its outcome (other counts go to `tally`).
    pub async fn once(
        self,
        addr: SocketAddr,
        secret: &[u8],
        match_id: &str,
        tally: &Tally,
    ) -> String {
        let (limit, timed_out) = match self {
            Hostile::Garbage
            | Hostile::Oversized
            | Hostile::Silent
            | Hostile::Flood
            | Hostile::StalledReader => (LIMIT, "tolerated"),
            _ => (SCENARIO_LIMIT, "hung"),
        };
        let attempt = async {
            let at = Scene {
                addr,
                secret,
                match_id,
            };
            match self {
                Hostile::Disputer => disputer(&at).await,
                Hostile::DumpFanout => dump_fanout(&at, tally).await,
                Hostile::SilentHashes | Hostile::HashSpam | Hostile::SlowPongs => {
                    beside_a_companion(self, &at, tally).await
                }
                Hostile::NameThief => name_thief(&at).await,
                _ => match self.attempt(addr, secret, match_id).await {
                    Ok(Some(refusal)) => format!("refused {refusal}"),
                    Ok(None) | Err(_) => "closed".to_owned(),
                },
            }
        };
        tokio::time::timeout(limit, attempt)
            .await
            .unwrap_or_else(|_| timed_out.to_owned())
    }

    /// One connection of a kind that breaks the protocol, until the relay ends it: the kind
    /// of refusal it sent, if any.
    async fn attempt(
        self,
        addr: SocketAddr,
        secret: &[u8],
        match_id: &str,
    ) -> std::io::Result<Option<String>> {
        let stream = match self {
            Hostile::StalledReader => {
                // A small receive buffer, so the relay's side fills soon.
                let socket = tokio::net::TcpSocket::new_v4()?;
                socket.set_recv_buffer_size(4096)?;
                socket.connect(addr).await?
            }
            _ => TcpStream::connect(addr).await?,
        };
        let mut wire = Framed::new(stream, ClientCodec::default());
        match self {
            Hostile::Garbage => {
                wire.get_mut()
                    .write_all(&[0xde, 0xad, 0xbe, 0xef, 0, 9])
                    .await?
            }
            Hostile::Oversized => {
                wire.get_mut()
                    .write_all(&[0xff, 0xff, 0xff, 0x7f, 1])
                    .await?
            }
            Hostile::Flood => {
                wire.send(hello(secret, match_id))
                    .await
                    .map_err(std::io::Error::other)?;
                let (mut sink, mut stream) = wire.split();
                let flood =
                    async { while sink.send(ClientMsg::Pong { nonce: 1 }).await.is_ok() {} };
                return tokio::select! {
                    refusal = refusal(&mut stream) => Ok(refusal),
                    () = flood => Ok(None),
                };
            }
            Hostile::StalledReader => {
                wire.send(hello(secret, match_id))
                    .await
                    .map_err(std::io::Error::other)?;
                wire.send(ClientMsg::Start)
                    .await
                    .map_err(std::io::Error::other)?;
                let push = Force {
                    node: NodeId(0),
                    bits: [999_999 << 32; 3],
                };
                // Pushes until a write fails: the relay has closed it. Reads nothing.
                for t in 1.. {
                    let input = ClientMsg::Input {
                        tick: Tick(t),
                        forces: vec![push; 64],
                        command: Vec::new(),
                        hash: None,
                    };
                    if wire.send(input).await.is_err() {
                        break;
                    }
                    tokio::time::sleep(Duration::from_millis(30)).await;
                }
                return Ok(None);
            }
            // Silent, and the kinds that play their part by the protocol (not here).
            _ => {}
        }
        Ok(refusal(&mut wire).await)
    }
}

/// How long a hostile connection may last before it counts as tolerated.
const LIMIT: Duration = Duration::from_secs(180);

/// How long an attempt of a kind that plays by the protocol may take before it counts as
/// hung: each ends on its own well before.
const SCENARIO_LIMIT: Duration = Duration::from_secs(60);

/// How long the kinds that play beside a companion play.
const HOLD: Duration = Duration::from_secs(8);

/// Connections that ask for the dumps of a desync.
const WATCHERS: usize = 20;

/// How long a dump's watcher takes to read each dump: slowly, whatever its size.
const WATCH_DUMP: Duration = Duration::from_secs(4);

/// The tick whose hash the second dumper gets wrong.
const DESYNC_AT: Tick = Tick(2);

/// Reads until the stream ends: the kind of the refusal the relay sent before, if any.
async fn refusal<S>(stream: &mut S) -> Option<String>
where
    S: futures_util::Stream<Item = Result<ServerMsg, springlock_net::Error>> + Unpin,
{
    let mut refused = None;
    while let Some(Ok(msg)) = stream.next().await {
        if let ServerMsg::Closing(r) = msg {
            refused = Some(kind(&r));
        }
    }
    refused
}

fn hello(secret: &[u8], match_id: &str) -> ClientMsg {
    ClientMsg::Hello {
        protocol: PROTOCOL_VERSION,
        token: Token::mint_for(secret, match_id, "hostile", Duration::from_secs(3600)),
        match_id: match_id.to_owned(),
        settings: Vec::new(),
        rejoin: None,
    }
}

pub(super) type Wire = Framed<TcpStream, ClientCodec>;
