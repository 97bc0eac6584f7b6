//! `springlock-load`: N matches × P players at R Hz against an in-process server on loopback.
//!
//! Prints the matches and clients held, messages per second, bytes per player per tick, the
//! delay from a tick's scheduled time to its frame's arrival (p50, p99, max), frames lost,
//! and the server's CPU use. The server runs on its own runtime threads (named
//! `relay-worker`), so its CPU time is read apart from the clients' (Linux only).
//!
//! A tick's scheduled time is estimated per client as the earliest arrival minus its ticks'
//! periods: the delay reported is how much later than the best case a frame arrived.

use anyhow::Context;
use clap::Parser;
use futures_util::{SinkExt, StreamExt};
use hdrhistogram::Histogram;
use springlock_net::{
    ClientCodec, ClientMsg, PROTOCOL_VERSION, ServerMsg, Tick, Token, encoded_len,
};
use springlock_server::{MatchConfig, ServerConfig, Stats};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio_util::codec::Framed;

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
}

const SECRET: &[u8] = b"load";

/// What one client saw.
#[derive(Default)]
struct Seen {
    /// `(tick, arrival)` of every frame while measuring.
    arrivals: Vec<(u64, Instant)>,
    lost: u64,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(args.server_threads)
        .thread_name("relay-worker")
        .enable_all()
        .build()?;
    let client_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(args.client_threads)
        .thread_name("load-client")
        .enable_all()
        .build()?;
    let mut config = ServerConfig::new(SECRET);
    config.matches = MatchConfig {
        tick_rate: args.rate,
        start_players: args.players,
        ..MatchConfig::default()
    };
    config.stats_every = None;
    config.max_connections = args.matches * usize::from(args.players) + 16;
    let listener = server_rt.block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))?;
    let addr = listener.local_addr()?;
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = server_rt.spawn(springlock_server::run(listener, config, async {
        let _ = stopped.await;
    }));

    let measuring = Arc::new(AtomicU64::new(0));
    let started = Arc::new(AtomicU64::new(0));
    let sent = Arc::new(AtomicU64::new(0));
    let clients: Vec<_> = (0..args.matches)
        .flat_map(|m| (0..args.players).map(move |p| (m, p)))
        .map(|(m, p)| {
            let (measuring, started, sent) = (measuring.clone(), started.clone(), sent.clone());
            client_rt.spawn(async move { client(addr, m, p, measuring, started, sent).await })
        })
        .collect();
    let total = (args.matches * usize::from(args.players)) as u64;
    let ramp = Instant::now();
    while started.load(Ordering::Relaxed) < total {
        anyhow::ensure!(
            ramp.elapsed() < Duration::from_secs(120),
            "clients did not all start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    println!(
        "{} matches x {} players at {} Hz: all {total} clients in frames after {:.1} s",
        args.matches,
        args.players,
        args.rate,
        ramp.elapsed().as_secs_f64()
    );
    let cpu0 = server_cpu()?;
    let t0 = Instant::now();
    let sent0 = sent.load(Ordering::Relaxed);
    measuring.store(1, Ordering::Relaxed);
    std::thread::sleep(Duration::from_secs(args.seconds));
    measuring.store(2, Ordering::Relaxed);
    let elapsed = t0.elapsed().as_secs_f64();
    let cpu = server_cpu()? - cpu0;
    let sent = sent.load(Ordering::Relaxed) - sent0;
    let _ = stop.send(());
    let stats: Arc<Stats> = server_rt.block_on(server)??;

    let period = Duration::from_secs_f64(1.0 / f64::from(args.rate));
    // Delays in microseconds, up to a minute, to three significant digits.
    let mut delays = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)?;
    let (mut frames, mut lost) = (0u64, 0u64);
    for c in clients {
        let seen = client_rt.block_on(c)?.context("a client failed")?;
        lost += seen.lost;
        frames += seen.arrivals.len() as u64;
        let since_start = |t: u64| period.mul_f64(t as f64);
        let base = seen
            .arrivals
            .iter()
            .map(|&(t, at)| at - since_start(t))
            .min();
        if let Some(base) = base {
            for &(t, at) in &seen.arrivals {
                let delay = at.duration_since(base + since_start(t)).as_micros() as u64;
                delays.saturating_record(delay.max(1));
            }
        }
    }
    let ms = |us: u64| us as f64 / 1e3;
    let idle_up = encoded_len(&ClientMsg::Input {
        tick: Tick(1000),
        forces: vec![],
        hash: Some((Tick(997), u64::MAX)),
    });
    let idle_down = encoded_len(&ServerMsg::Frame {
        tick: Tick(1000),
        inputs: vec![],
    });
    println!(
        "messages/s: {:.0} client->server, {:.0} server->client",
        sent as f64 / elapsed,
        frames as f64 / elapsed
    );
    println!(
        "bytes per player per tick (idle): {idle_up} up, {idle_down} down; server totals in {} B, out {} B",
        Stats::get(&stats.bytes_in),
        Stats::get(&stats.bytes_out)
    );
    println!(
        "frame delay after its scheduled time: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} frames; lost frames: {lost}",
        ms(delays.value_at_quantile(0.50)),
        ms(delays.value_at_quantile(0.99)),
        ms(delays.max()),
        delays.len(),
    );
    println!(
        "server CPU: {:.0}% of one core ({:.2} s over {elapsed:.1} s)",
        100.0 * cpu / elapsed,
        cpu
    );
    Ok(())
}

/// One player: joins, answers every frame with an empty input and a hash, records arrivals.
async fn client(
    addr: std::net::SocketAddr,
    m: usize,
    p: u8,
    measuring: Arc<AtomicU64>,
    started: Arc<AtomicU64>,
    sent: Arc<AtomicU64>,
) -> anyhow::Result<Seen> {
    let match_id = format!("load-{m}");
    let stream = tokio::net::TcpStream::connect(addr).await?;
    stream.set_nodelay(true)?;
    let mut wire = Framed::new(stream, ClientCodec::default());
    let hello = ClientMsg::Hello {
        protocol: PROTOCOL_VERSION,
        token: Token::mint_for(
            SECRET,
            &match_id,
            &format!("bot-{p}"),
            Duration::from_secs(3600),
        ),
        match_id,
        settings: Vec::new(),
        rejoin: None,
    };
    wire.send(hello).await?;
    let mut seen = Seen::default();
    let mut expected = 0u64;
    let mut first = true;
    while let Some(msg) = wire.next().await {
        let ServerMsg::Frame { tick, .. } = msg? else {
            continue;
        };
        let now = Instant::now();
        if first {
            started.fetch_add(1, Ordering::Relaxed);
            first = false;
        }
        match measuring.load(Ordering::Relaxed) {
            1 => {
                seen.lost += tick.0 - expected;
                seen.arrivals.push((tick.0, now));
            }
            2 => break,
            _ => {}
        }
        expected = tick.0 + 1;
        let input = ClientMsg::Input {
            tick: tick.plus(3),
            forces: vec![],
            hash: Some((tick, tick.0)),
        };
        wire.send(input).await?;
        sent.fetch_add(1, Ordering::Relaxed);
    }
    Ok(seen)
}

/// CPU seconds used so far by the server's worker threads.
#[cfg(target_os = "linux")]
fn server_cpu() -> anyhow::Result<f64> {
    let ticks_per_second = procfs::ticks_per_second() as f64;
    let mut total = 0.0;
    for task in procfs::process::Process::myself()?.tasks()? {
        let stat = task?.stat()?;
        if stat.comm.starts_with("relay-worker") {
            total += (stat.utime + stat.stime) as f64 / ticks_per_second;
        }
    }
    Ok(total)
}

/// Per-thread CPU time is read from Linux's /proc only.
#[cfg(not(target_os = "linux"))]
fn server_cpu() -> anyhow::Result<f64> {
    anyhow::bail!("the server's CPU time is measured on Linux only")
}
