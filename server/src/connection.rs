//! One client connection: the handshake, then relaying between its socket and its match.

use crate::auth;
use crate::config::{ServerConfig, Stats};
use crate::room_task::Event;
use crate::server::Registry;
use futures_util::{SinkExt, StreamExt};
use springlock_net::{
    ClientMsg, MAX_NAME_LEN, PROTOCOL_VERSION, PlayerId, Refusal, ServerCodec, ServerMsg,
    encoded_len,
};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::sync::{mpsc, oneshot};
use tokio_util::codec::Framed;
use tokio_util::sync::CancellationToken;
use tracing::{debug, info};

type Wire<T> = Framed<T, ServerCodec>;

/// Serves one connection until it closes, the match ends or the server shuts down.
pub(crate) async fn serve<T: AsyncRead + AsyncWrite + Unpin>(
    stream: T,
    conn: u64,
    registry: Arc<Registry>,
    config: Arc<ServerConfig>,
    stats: Arc<Stats>,
    shutdown: CancellationToken,
) {
    let mut wire = Framed::new(stream, ServerCodec::new(config.max_frame));
    let hello = tokio::select! {
        hello = tokio::time::timeout(config.handshake_timeout, wire.next()) => hello,
        _ = shutdown.cancelled() => return,
    };
    let joined = match hello {
        Ok(Some(Ok(hello))) => admit(hello, conn, &registry, &config).await,
        Ok(Some(Err(e))) => Err(Refusal::BadHello(e.to_string())),
        Ok(None) => return,
        Err(_) => Err(Refusal::BadHello("no hello in time".into())),
    };
    let (player, events, outbox) = match joined {
        Ok(joined) => joined,
        Err(refusal) => {
            debug!(conn, ?refusal, "refused");
            Stats::add(&stats.rejected, 1);
            let _ =
                tokio::time::timeout(config.write_timeout, wire.send(ServerMsg::Refused(refusal)))
                    .await;
            return;
        }
    };
    info!(conn, player = player.0, "joined");
    // From here the match ends the connection, on shutdown too: it says so, then closes.
    let left = relay(&mut wire, player, &events, outbox, &config, &stats).await;
    let _ = events.send(Event::Gone { player, conn, left }).await;
}

/// Checks the hello and joins the match (creating it on its first valid join).
async fn admit(
    hello: ClientMsg,
    conn: u64,
    registry: &Registry,
    config: &ServerConfig,
) -> Result<(PlayerId, mpsc::Sender<Event>, mpsc::Receiver<ServerMsg>), Refusal> {
    let ClientMsg::Hello {
        protocol,
        match_id,
        token,
        name,
        settings,
        rejoin,
    } = hello
    else {
        return Err(Refusal::BadHello(
            "the first message must be a hello".into(),
        ));
    };
    if protocol != PROTOCOL_VERSION {
        return Err(Refusal::Version {
            client: protocol,
            server: PROTOCOL_VERSION,
        });
    }
    if match_id.is_empty() || match_id.len() > MAX_NAME_LEN || name.len() > MAX_NAME_LEN {
        return Err(Refusal::BadHello(format!(
            "match id and name must be 1 to {MAX_NAME_LEN} bytes"
        )));
    }
    if !auth::verify(&config.secret, &match_id, &token) {
        return Err(Refusal::BadToken);
    }
    // A match task that just ended may still be registered: then make a fresh one.
    for _ in 0..2 {
        let events = registry.find_or_create(&match_id, &settings);
        let (reply, answer) = oneshot::channel();
        let join = Event::Join {
            name: name.clone(),
            rejoin,
            conn,
            reply,
        };
        if events.send(join).await.is_err() {
            registry.forget(&match_id, &events);
            continue;
        }
        return match answer.await {
            Ok(Ok((player, outbox))) => Ok((player, events, outbox)),
            Ok(Err(refusal)) => Err(refusal),
            Err(_) => Err(Refusal::MatchOver),
        };
    }
    Err(Refusal::Unavailable)
}

/// Relays until the connection ends; returns whether the player left for good.
async fn relay<T: AsyncRead + AsyncWrite + Unpin>(
    wire: &mut Wire<T>,
    player: PlayerId,
    events: &mpsc::Sender<Event>,
    mut outbox: mpsc::Receiver<ServerMsg>,
    config: &ServerConfig,
    stats: &Stats,
) -> bool {
    let mut window = (Instant::now(), 0u32);
    loop {
        tokio::select! {
            incoming = wire.next() => {
                let msg = match incoming {
                    Some(Ok(msg)) => msg,
                    Some(Err(e)) => {
                        debug!(player = player.0, cause = %e, "unreadable stream");
                        Stats::add(&stats.rejected, 1);
                        let _ = send(wire, ServerMsg::Error(format!("closing: {e}")), config, stats).await;
                        return false;
                    }
                    None => return false,
                };
                Stats::add(&stats.bytes_in, encoded_len(&msg) as u64);
                if window.0.elapsed() >= Duration::from_secs(1) {
                    window = (Instant::now(), 0);
                }
                window.1 += 1;
                if window.1 > config.max_messages_per_second {
                    Stats::add(&stats.rejected, 1);
                    let _ = send(wire, ServerMsg::Error("message rate exceeded; closing".into()), config, stats).await;
                    return false;
                }
                let event = match msg {
                    ClientMsg::Input { tick, forces, hash } => Event::Input { player, tick, forces, hash },
                    ClientMsg::Start => Event::Start,
                    ClientMsg::Dump { tick, bytes } => Event::Dump { player, tick, bytes },
                    ClientMsg::FetchDumps { tick } => Event::FetchDumps { player, tick },
                    ClientMsg::Ping { nonce } => {
                        if !send(wire, ServerMsg::Pong { nonce }, config, stats).await {
                            return false;
                        }
                        continue;
                    }
                    ClientMsg::Leave => return true,
                    ClientMsg::Hello { .. } => {
                        let _ = send(wire, ServerMsg::Error("already joined".into()), config, stats).await;
                        continue;
                    }
                };
                if events.send(event).await.is_err() {
                    return false;
                }
            }
            out = outbox.recv() => match out {
                Some(msg) => {
                    let last = matches!(msg, ServerMsg::MatchEnded(_) | ServerMsg::Refused(_));
                    if !send(wire, msg, config, stats).await || last {
                        return last;
                    }
                }
                None => return false,
            },
        }
    }
}

/// Writes a message, giving up (false) if the client does not take it in time.
async fn send<T: AsyncRead + AsyncWrite + Unpin>(
    wire: &mut Wire<T>,
    msg: ServerMsg,
    config: &ServerConfig,
    stats: &Stats,
) -> bool {
    let len = encoded_len(&msg) as u64;
    match tokio::time::timeout(config.write_timeout, wire.send(msg)).await {
        Ok(Ok(())) => {
            Stats::add(&stats.bytes_out, len);
            true
        }
        _ => false,
    }
}
