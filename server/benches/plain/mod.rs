//! The reference: a deliberately plain tokio relay speaking the same protocol, written the
//! way one would at first. Per connection a reader task and a writer task; per match a task
//! that collects inputs and, every tick, encodes one frame and hands the same shared bytes to
//! every player's writer, which writes each message on its own. No tokens, limits, hashes,
//! checkpoints or replays: only framing is checked. Not part of the product.

use bytes::{Bytes, BytesMut};
use futures_util::StreamExt;
use springlock_net::{ClientMsg, Input, PlayerId, Role, ServerCodec, ServerMsg, Tick, Welcome};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::mpsc;
use tokio_util::codec::FramedRead;

/// What a connection's reader tells its match.
enum Said {
    Joined(PlayerId, mpsc::UnboundedSender<Bytes>),
    Input(PlayerId, Input),
}

/// Serves matches of `players` at `tick_rate` on `addr` until the process is killed.
pub fn serve(addr: &str, tick_rate: u16, players: u8) -> std::io::Result<()> {
    let runtime = tokio::runtime::Runtime::new()?;
    runtime.block_on(async move {
        let listener = TcpListener::bind(addr).await?;
        let matches: Arc<Mutex<HashMap<String, mpsc::UnboundedSender<Said>>>> = Arc::default();
        loop {
            let (stream, _) = listener.accept().await?;
            stream.set_nodelay(true)?;
            let matches = matches.clone();
            tokio::spawn(async move {
                let (read, mut write) = stream.into_split();
                let mut reader = FramedRead::new(read, ServerCodec::default());
                let Some(Ok(ClientMsg::Hello { match_id, .. })) = reader.next().await else {
                    return;
                };
                let to_match = matches
                    .lock()
                    .expect("not poisoned")
                    .entry(match_id)
                    .or_insert_with(|| start_match(tick_rate, players))
                    .clone();
                let (tx, mut rx) = mpsc::unbounded_channel::<Bytes>();
                let player = PlayerId(rand_slot());
                let _ = to_match.send(Said::Joined(player, tx));
                tokio::spawn(async move {
                    while let Some(bytes) = rx.recv().await {
                        if write.write_all(&bytes).await.is_err() {
                            return;
                        }
                    }
                });
                while let Some(Ok(msg)) = reader.next().await {
                    if let ClientMsg::Input {
                        forces, command, ..
                    } = msg
                    {
                        let input = Input { forces, command };
                        let _ = to_match.send(Said::Input(player, input));
                    }
                }
            });
        }
    })
}

/// The welcome of a bench relay: no settings, no roster, no checkpoint, a delay of 3 ticks.
pub fn welcome(player: PlayerId, tick_rate: u16, next_tick: Tick) -> ServerMsg {
    ServerMsg::Welcome(Welcome {
        player,
        role: Role::Player,
        tick_rate,
        input_delay: 3,
        settings: Vec::new(),
        limits: springlock_net::InputLimits {
            max_forces_per_tick: 64,
            max_force_bits: i64::MAX,
            max_command_bytes: 64,
        },
        roster: Vec::new(),
        next_tick,
        checkpoint: None,
    })
}

/// A player id: unique enough for a benchmark's matches of a few players.
fn rand_slot() -> u8 {
    use std::sync::atomic::{AtomicU8, Ordering};
    static NEXT: AtomicU8 = AtomicU8::new(0);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// A match's task: joins, inputs, and a frame every tick once `players` have joined.
fn start_match(tick_rate: u16, players: u8) -> mpsc::UnboundedSender<Said> {
    let (tx, mut rx) = mpsc::unbounded_channel();
    tokio::spawn(async move {
        let mut codec = ServerCodec::default();
        let encode = |codec: &mut ServerCodec, msg: ServerMsg| {
            let mut buf = BytesMut::new();
            tokio_util::codec::Encoder::encode(codec, msg, &mut buf).expect("encodes");
            buf.freeze()
        };
        let mut outboxes: Vec<mpsc::UnboundedSender<Bytes>> = Vec::new();
        let mut inputs: Vec<(PlayerId, Input)> = Vec::new();
        let mut clock = tokio::time::interval(Duration::from_secs(1) / u32::from(tick_rate));
        let mut tick = 0u64;
        loop {
            tokio::select! {
                said = rx.recv() => match said {
                    Some(Said::Joined(player, out)) => {
                        let welcome = welcome(player, tick_rate, Tick(tick));
                        let _ = out.send(encode(&mut codec, welcome));
                        outboxes.push(out);
                    }
                    Some(Said::Input(player, input)) => {
                        if !input.is_empty() {
                            inputs.push((player, input));
                        }
                    }
                    None => return,
                },
                _ = clock.tick(), if outboxes.len() >= usize::from(players) => {
                    inputs.sort_by_key(|(p, _)| *p);
                    let inputs = std::mem::take(&mut inputs);
                    let frame = encode(&mut codec, ServerMsg::Frame { tick: Tick(tick), inputs });
                    tick += 1;
                    outboxes.retain(|out| out.send(frame.clone()).is_ok());
                }
            }
        }
    });
    tx
}
