//! `springlock-load`: N matches × P players at R Hz against a relay on loopback: one in this
//! process (the default), or with `--server ADDR` one in another process.
//!
//! Prints the matches and clients held, messages per second, bytes per player per tick, the
//! delay from a tick's scheduled time to its frame's arrival (p50, p99, p99.9, max), frames
//! lost, and CPU: the server's (its `relay-worker` threads in process, or the whole process
//! given by `--server-pid`) and the load generator's own, each also per player-tick (Linux
//! only).
//!
//! A tick's scheduled time is estimated per client as the earliest arrival minus its ticks'
//! periods: the delay reported is how much later than the best case a frame arrived.
#![forbid(unsafe_code)]

mod bot;
mod cpu;
mod hostile;
mod tally;
mod wire;

use bot::Bot;
use clap::Parser;
use cpu::{Cpu, process_cpu, threads_cpu};
use hostile::Hostile;
use springlock_net::{ClientMsg, ServerMsg, Tick, encoded_len};
use springlock_server::{MatchConfig, ServerConfig, Stats};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tally::{Phase, Tally};
use tokio_util::sync::CancellationToken;
use wire::{Dial, Transport};

#[derive(Parser)]
#[command(about = "Load-test the relay on loopback")]
struct Args {
    /// Matches.
    #[arg(long, default_value_t = 1000)]
    matches: usize,
    /// Players per match.
    #[arg(long, default_value_t = 4)]
    players: u8,
    /// Ticks per second.
    #[arg(long, default_value_t = 30)]
    rate: u16,
    /// Seconds measured after every match has started.
    #[arg(long, default_value_t = 10)]
    seconds: u64,
    /// Server worker threads.
    #[arg(long, default_value_t = 1)]
    server_threads: usize,
    /// Client worker threads.
    #[arg(long, default_value_t = 1)]
    client_threads: usize,
    /// Drive the relay at this address (in another process) instead of one in this process:
    /// its port for `--transport` (TCP, WebSocket or QUIC).
    #[arg(long)]
    server: Option<std::net::SocketAddr>,
    /// How the players reach the relay: tcp, tls, ws (WebSocket; wss with `--pin`) or quic.
    #[arg(long, value_enum, default_value_t = Transport::Tcp)]
    transport: Transport,
    /// QUIC: each input datagram repeats this many unacknowledged inputs (the relay's own
    /// choice for frames is its `--quic-redundancy`).
    #[arg(long, default_value_t = springlock_net::datagram::DEFAULT_REDUNDANCY)]
    redundancy: u8,
    /// QUIC: everything on the stream, no datagrams.
    #[arg(long)]
    stream_only: bool,
    /// The secret of the relay at `--server`, to mint the clients' tokens.
    #[arg(long, env = "SPRINGLOCK_SECRET", default_value = "load")]
    secret: String,
    /// The process id of the relay at `--server`, to read its CPU time.
    #[arg(long)]
    server_pid: Option<i32>,
    /// The SHA-256 fingerprint of the certificate of the relay at `--server` (which it
    /// logs), for TLS, QUIC or wss.
    #[arg(long, requires = "server")]
    pin: Option<springlock_net::Fingerprint>,
    /// Find the largest load whose p99 frame delay stays under this many milliseconds:
    /// rounds of `--matches`, twice that, three times, ... until one is over.
    #[arg(long)]
    sweep: Option<f64>,
    /// Churn: each player leaves after a stay of this many seconds on average (half of them
    /// for good, then joining again as a late joiner; half by dropping the connection, then
    /// rejoining their slot), and joins the next match when one ends.
    #[arg(long)]
    churn: Option<f64>,
    /// Hostile clients beside the players, each taking every kind in turn: garbage,
    /// oversized, silent, flooding and stalled-reader connections, then clients with valid
    /// tokens (disputes, dump fan-outs, no hashes, repeated hashes, late pongs, a spectator
    /// under a player's name).
    #[arg(long, default_value_t = 0)]
    hostile: usize,
    /// Match ids start with this (so that several load processes share a relay).
    #[arg(long, default_value = "load")]
    prefix: String,
    /// Also print the figures as one line of JSON.
    #[arg(long)]
    json: bool,
}

/// Where the relay runs, and how its CPU time is read.
enum Relay {
    /// In this process, on its own runtime.
    Here {
        runtime: tokio::runtime::Runtime,
        stop: tokio::sync::oneshot::Sender<()>,
        task: tokio::task::JoinHandle<std::io::Result<Arc<Stats>>>,
    },
    /// Another process, perhaps with a known pid.
    There { pid: Option<i32> },
}

impl Relay {
    /// CPU time the relay has used so far, if it can be read.
    fn cpu(&self) -> Option<Cpu> {
        match self {
            Relay::Here { .. } => threads_cpu("relay-worker").ok(),
            Relay::There { pid } => process_cpu((*pid)?).ok(),
        }
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let client_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(args.client_threads)
        .thread_name("load-client")
        .enable_all()
        .build()?;
    let secret = args.secret.clone().into_bytes();
    let (addr, relay) = match args.server {
        Some(addr) => {
            let tls = args.pin.map(springlock_net::TlsClient::pinned);
            let needs_pin = matches!(args.transport, Transport::Tls | Transport::Quic);
            anyhow::ensure!(
                tls.is_some() || !needs_pin,
                "--transport {:?} needs --pin",
                args.transport
            );
            // Hostile clients speak TCP.
            let tcp = args.transport == Transport::Tcp;
            anyhow::ensure!(args.hostile == 0 || tcp, "--hostile needs --transport tcp");
            let pid = args.server_pid;
            (
                Ends {
                    tcp: addr,
                    dial: dial(&args, addr, tls),
                },
                Relay::There { pid },
            )
        }
        None => start_here(&args, &secret)?,
    };
    match args.sweep {
        None => drop(round(
            &args,
            args.matches,
            0,
            &addr,
            &relay,
            &client_rt,
            &secret,
        )?),
        Some(limit) => {
            let mut passed = None;
            for level in 1..=20 {
                let matches = level * args.matches;
                let p99 = round(&args, matches, level, &addr, &relay, &client_rt, &secret)?;
                if p99 > limit {
                    break;
                }
                passed = Some(matches);
            }
            match passed {
                Some(m) => println!(
                    "largest load with p99 under {limit} ms: {m} matches x {}",
                    args.players
                ),
                None => println!(
                    "even {} matches x {} are over {limit} ms at p99",
                    args.matches, args.players
                ),
            }
        }
    }
    if let Relay::Here {
        runtime,
        stop,
        task,
    } = relay
    {
        let _ = stop.send(());
        let stats = runtime.block_on(task)??;
        let (i, o) = (stats.bytes_in.get(), stats.bytes_out.get());
        println!("server totals: in {i} B, out {o} B");
    }
    Ok(())
}

/// One measured round of `matches` matches (ids unique to `level`): prints what it saw;
/// returns its p99 frame delay, in milliseconds.
fn round(
    args: &Args,
    matches: usize,
    level: usize,
    ends: &Ends,
    relay: &Relay,
    client_rt: &tokio::runtime::Runtime,
    secret: &[u8],
) -> anyhow::Result<f64> {
    let tally = Arc::new(Tally::default());
    let stop = CancellationToken::new();
    let secret: Arc<[u8]> = secret.into();
    let mut tasks = Vec::new();
    for m in 0..matches {
        for p in 0..args.players {
            let bot = Bot {
                dial: ends.dial.clone(),
                secret: secret.clone(),
                series: format!("{}-{level}-{m}", args.prefix),
                player: p,
                rate: args.rate,
                churn: args.churn,
            };
            let seed = (m as u64) << 8 | u64::from(p);
            tasks.push(client_rt.spawn(bot.run(tally.clone(), stop.clone(), seed)));
        }
    }
    for (i, kind) in Hostile::ALL.iter().cycle().take(args.hostile).enumerate() {
        let id = format!("{}-{level}-{i}", args.prefix);
        let run = kind.run(ends.tcp, secret.clone(), id, tally.clone(), stop.clone());
        tasks.push(client_rt.spawn(run));
    }
    let total = (matches * usize::from(args.players)) as u64;
    let ramp = Instant::now();
    while Tally::get(&tally.started) < total {
        anyhow::ensure!(
            ramp.elapsed() < Duration::from_secs(120),
            "clients did not all start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    println!(
        "{} matches x {} players at {} Hz: all {total} clients in frames after {:.1} s",
        matches,
        args.players,
        args.rate,
        ramp.elapsed().as_secs_f64()
    );
    let cpu0 = relay.cpu();
    let own0 = process_cpu(std::process::id() as i32).ok();
    let t0 = Instant::now();
    tally.set_phase(Phase::Measuring);
    std::thread::sleep(Duration::from_secs(args.seconds));
    tally.set_phase(Phase::Done);
    let elapsed = t0.elapsed().as_secs_f64();
    let cpu = relay.cpu().zip(cpu0).map(|(b, a)| b - a);
    let own = process_cpu(std::process::id() as i32)
        .ok()
        .zip(own0)
        .map(|(b, a)| b - a);
    stop.cancel();
    for task in tasks {
        client_rt.block_on(task)?;
    }
    report(args, &tally, elapsed, cpu, own);
    Ok(tally.delay_ms(0.99))
}

/// Prints what a round saw (and, with `--json`, the same as one line of JSON).
fn report(args: &Args, tally: &Tally, elapsed: f64, cpu: Option<Cpu>, own: Option<Cpu>) {
    let get = Tally::get;
    let frames = get(&tally.frames);
    let idle_up = encoded_len(&ClientMsg::Input {
        tick: Tick(1000),
        forces: vec![],
        command: Vec::new(),
        hash: Some((Tick(997), u64::MAX)),
    });
    let idle_down = encoded_len(&ServerMsg::Frame {
        tick: Tick(1000),
        inputs: vec![],
    });
    println!(
        "messages/s: {:.0} client->server, {:.0} server->client",
        get(&tally.sent) as f64 / elapsed,
        frames as f64 / elapsed
    );
    println!("bytes per player per tick (idle): {idle_up} up, {idle_down} down");
    let (delays, max) = tally.delays_seen();
    println!(
        "frame delay after its scheduled time: p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {max:.2} ms over {delays} live frames; lost frames: {}",
        tally.delay_ms(0.50),
        tally.delay_ms(0.99),
        tally.delay_ms(0.999),
        get(&tally.lost),
    );
    println!(
        "joins {}, departures {}, matches ended {}, dropped by the relay {} {:?}, desyncs {}, refusals {:?}",
        get(&tally.joins),
        get(&tally.departures),
        get(&tally.matches_ended),
        get(&tally.drops),
        tally.drop_reasons(),
        get(&tally.desyncs),
        tally.refusals(),
    );
    if args.hostile > 0 {
        println!("hostile clients: {:?}", tally.hostiles());
    }
    // One frame received is one player-tick.
    let per_player_tick = |cpu: f64| cpu * 1e6 / frames.max(1) as f64;
    for (who, cpu) in [("server", cpu), ("load generator", own)] {
        match cpu {
            Some(cpu) => println!(
                "{who} CPU: {:.0}% of one core ({:.2} s over {elapsed:.1} s), {:.2} us per player-tick (user {:.2}, system {:.2})",
                100.0 * cpu.total() / elapsed,
                cpu.total(),
                per_player_tick(cpu.total()),
                per_player_tick(cpu.user),
                per_player_tick(cpu.system),
            ),
            None => {
                println!("{who} CPU: not measured (Linux, and --server-pid for a server elsewhere)")
            }
        }
    }
    if args.json {
        let json = serde_json::json!({
            "seconds": elapsed,
            "frames": frames,
            "sent": get(&tally.sent),
            "lost": get(&tally.lost),
            "drops": get(&tally.drops),
            "drop_reasons": tally.drop_reasons(),
            "desyncs": get(&tally.desyncs),
            "joins": get(&tally.joins),
            "departures": get(&tally.departures),
            "matches_ended": get(&tally.matches_ended),
            "refusals": tally.refusals(),
            "hostile": tally.hostiles(),
            "p50_ms": tally.delay_ms(0.50),
            "p99_ms": tally.delay_ms(0.99),
            "max_ms": max,
            "load_cpu_s": own.map(Cpu::total),
            "server_user_s": cpu.map(|c| c.user),
            "server_system_s": cpu.map(|c| c.system),
        });
        println!("json: {json}");
    }
}

/// Where the bots and the hostile clients connect.
struct Ends {
    /// The relay's TCP port, for hostile clients.
    tcp: std::net::SocketAddr,
    dial: Dial,
}

fn dial(args: &Args, addr: std::net::SocketAddr, tls: Option<springlock_net::TlsClient>) -> Dial {
    Dial {
        addr,
        transport: args.transport,
        tls,
        redundancy: (!args.stream_only).then_some(args.redundancy),
    }
}

/// Starts a relay on its own runtime in this process, listening for `--transport` too.
fn start_here(args: &Args, secret: &[u8]) -> anyhow::Result<(Ends, Relay)> {
    // The listener's runtime; the matches run on `server_threads` workers of their own.
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("relay-worker-listener")
        .enable_all()
        .build()?;
    let mut config = ServerConfig::new(secret);
    config.threads = args.server_threads;
    config.matches = MatchConfig {
        tick_rate: args.rate,
        start_players: args.players,
        ..MatchConfig::default()
    };
    config.stats_every = None;
    config.max_connections = args.matches * usize::from(args.players) + 16;
    // Every client here has the one loopback address, as behind a proxy.
    config.handshakes_per_address = 0;
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))?;
    let tcp = listener.local_addr()?;
    let made = springlock_server::Tls::self_signed(vec!["localhost".into()])?;
    let pin = springlock_net::TlsClient::pinned(made.fingerprint());
    let (addr, tls) = match args.transport {
        Transport::Tcp => (tcp, None),
        Transport::Tls => {
            config.tls = Some(made);
            (tcp, Some(pin))
        }
        Transport::Ws => {
            let ws = std::net::TcpListener::bind("127.0.0.1:0")?;
            let addr = ws.local_addr()?;
            config.websocket = Some(Arc::new(ws));
            (addr, None)
        }
        Transport::Quic => {
            let socket = springlock_server::Quic::bind(([127, 0, 0, 1], 0).into())?;
            let addr = socket.local_addr()?;
            let datagrams = (!args.stream_only).then_some(args.redundancy);
            config.quic = Some(springlock_server::Quic {
                socket,
                tls: made,
                datagrams,
            });
            (addr, Some(pin))
        }
    };
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let task = runtime.spawn(springlock_server::run(listener, config, async {
        let _ = stopped.await;
    }));
    Ok((
        Ends {
            tcp,
            dial: dial(args, addr, tls),
        },
        Relay::Here {
            runtime,
            stop,
            task,
        },
    ))
}
