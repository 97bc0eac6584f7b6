//! The floor: about the least a relay of this protocol can do over TCP, so that the bench can
//! show what the system calls and the kernel's loopback TCP cost on their own. One thread, one
//! epoll loop (mio), no tasks, no channels, no timers but the loop's own: a readable socket is
//! read until a short read, and every tick of a match its frame is encoded once and written to
//! each player with one `send`. Only framing is checked. Not part of the product.

use bytes::BytesMut;
use mio::net::{TcpListener, TcpStream};
use mio::{Events, Interest, Poll, Token};
use springlock_net::{ClientMsg, Input, PlayerId, ServerCodec, ServerMsg, Tick};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

const LISTENER: Token = Token(usize::MAX);

/// One client: its socket, what it sent and is not yet decoded, what it was sent and the
/// socket did not yet take, and its seat.
struct Conn {
    stream: TcpStream,
    read: BytesMut,
    unsent: Vec<u8>,
    seat: Option<(usize, PlayerId)>,
}

/// One match: its players' connections, the inputs of the coming tick, the tick.
#[derive(Default)]
struct Match {
    players: Vec<usize>,
    inputs: Vec<(PlayerId, Input)>,
    tick: u64,
}

/// Serves matches of `players` at `tick_rate` on `addr` until the process is killed.
pub fn serve(addr: &str, tick_rate: u16, players: u8) -> std::io::Result<()> {
    let period = Duration::from_secs(1) / u32::from(tick_rate);
    let mut poll = Poll::new()?;
    let mut listener = TcpListener::bind(addr.parse().map_err(std::io::Error::other)?)?;
    poll.registry()
        .register(&mut listener, LISTENER, Interest::READABLE)?;
    let mut conns: HashMap<usize, Conn> = HashMap::new();
    let mut next_conn = 0;
    let mut ids: HashMap<String, usize> = HashMap::new();
    let mut matches: Vec<Match> = Vec::new();
    // The matches' next ticks, earliest first.
    let mut due: BinaryHeap<Reverse<(Instant, usize)>> = BinaryHeap::new();
    let mut codec = ServerCodec::default();
    let mut events = Events::with_capacity(1024);
    let mut scratch = vec![0u8; 64 << 10];
    let mut frame = BytesMut::new();
    loop {
        let timeout = due
            .peek()
            .map(|Reverse((at, _))| at.saturating_duration_since(Instant::now()));
        match poll.poll(&mut events, timeout) {
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            polled => polled?,
        }
        for event in &events {
            if event.token() == LISTENER {
                // Until it would block; on another error (out of descriptors), until the next
                // arrival.
                while let Ok((stream, _)) = listener.accept() {
                    if stream.set_nodelay(true).is_err() {
                        continue;
                    }
                    let mut conn = Conn {
                        stream,
                        read: BytesMut::new(),
                        unsent: Vec::new(),
                        seat: None,
                    };
                    let interest = Interest::READABLE | Interest::WRITABLE;
                    poll.registry()
                        .register(&mut conn.stream, Token(next_conn), interest)?;
                    conns.insert(next_conn, conn);
                    next_conn += 1;
                }
                continue;
            }
            let id = event.token().0;
            let Some(conn) = conns.get_mut(&id) else {
                continue;
            };
            let mut open = flush(conn);
            if event.is_readable() {
                open &= read(conn, &mut scratch);
            }
            while open {
                match codec.decode(&mut conn.read) {
                    Ok(Some(ClientMsg::Hello { match_id, .. })) if conn.seat.is_none() => {
                        let m = *ids.entry(match_id).or_insert_with(|| {
                            matches.push(Match::default());
                            matches.len() - 1
                        });
                        let at = &mut matches[m];
                        let player = PlayerId(at.players.len() as u8);
                        at.players.push(id);
                        conn.seat = Some((m, player));
                        let welcome = crate::plain::welcome(player, tick_rate, Tick(at.tick));
                        frame.clear();
                        codec
                            .encode(welcome, &mut frame)
                            .map_err(std::io::Error::other)?;
                        open = send(conn, &frame);
                        if at.players.len() == usize::from(players) {
                            due.push(Reverse((Instant::now(), m)));
                        }
                    }
                    Ok(Some(ClientMsg::Input {
                        forces, command, ..
                    })) => {
                        let input = Input { forces, command };
                        if let Some((m, player)) = conn.seat
                            && !input.is_empty()
                        {
                            matches[m].inputs.push((player, input));
                        }
                    }
                    Ok(Some(_)) => {}
                    Ok(None) => break,
                    Err(_) => open = false,
                }
            }
            if !open {
                conns.remove(&id);
            }
        }
        let now = Instant::now();
        while let Some(&Reverse((at, m))) = due.peek().filter(|Reverse((at, _))| *at <= now) {
            due.pop();
            let game = &mut matches[m];
            game.inputs.sort_by_key(|(p, _)| *p);
            let inputs = std::mem::take(&mut game.inputs);
            let tick = Tick(game.tick);
            game.tick += 1;
            frame.clear();
            let msg = ServerMsg::Frame { tick, inputs };
            codec
                .encode(msg, &mut frame)
                .map_err(std::io::Error::other)?;
            game.players.retain(|id| {
                let open = conns.get_mut(id).is_some_and(|conn| send(conn, &frame));
                if !open {
                    conns.remove(id);
                }
                open
            });
            if !game.players.is_empty() {
                due.push(Reverse((at + period, m)));
            }
        }
    }
}

/// Reads what the socket holds; false once the client has gone.
fn read(conn: &mut Conn, scratch: &mut [u8]) -> bool {
    loop {
        match conn.stream.read(scratch) {
            Ok(0) => return false,
            Ok(n) => {
                conn.read.extend_from_slice(&scratch[..n]);
                // A short read emptied the socket: edge-triggered epoll reports what comes next.
                if n < scratch.len() {
                    return true;
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => return true,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return false,
        }
    }
}

/// Writes `bytes` behind whatever the socket has not yet taken; false once the client has gone.
fn send(conn: &mut Conn, bytes: &[u8]) -> bool {
    if !conn.unsent.is_empty() {
        conn.unsent.extend_from_slice(bytes);
        return flush(conn);
    }
    match conn.stream.write(bytes) {
        Ok(n) => {
            conn.unsent.extend_from_slice(&bytes[n..]);
            true
        }
        Err(e) if e.kind() == ErrorKind::WouldBlock => {
            conn.unsent.extend_from_slice(bytes);
            true
        }
        Err(_) => false,
    }
}

/// Writes what the socket did not take before, as far as it takes it now.
fn flush(conn: &mut Conn) -> bool {
    while !conn.unsent.is_empty() {
        match conn.stream.write(&conn.unsent) {
            Ok(n) => {
                conn.unsent.drain(..n);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => return true,
            Err(_) => return false,
        }
    }
    true
}
