//! `springlock-soak`: a real relay process and load processes for minutes, with churn and
//! hostile clients; measures, then checks, what a host relies on.
//!
//! It starts `springlock-server` (beside this binary) and `--clients` processes of
//! `springlock-load --server`, which play `--matches` matches of `--players` bots at `--rate`
//! Hz: bots leave and come back (`--churn`), matches end at `--match-seconds` and the next
//! begins. `--hostile` clients run in one more load process of their own (so that every kind
//! runs whatever the number of processes, and the bots' delays are not measured beside the
//! hostile clients' own work): each takes every kind of misbehaviour in turn, from its own on,
//! an attempt at a time, each in a match of its own. Some break the protocol (garbage,
//! oversized lengths, nothing, floods, a reader that stops); the others hold valid tokens and
//! send well-formed messages in a hostile order (disputes of checkpoints they were not sent,
//! the largest dumps fanned out to twenty slow watchers, no hash reports, the same hashes
//! again and again, late pongs, a spectator under a player's name). The relay checkpoints
//! every 2 s (so that matches of a few seconds have checkpoints to dispute) and takes
//! snapshots up to 1 MiB (a dump of the default 64 MiB to twenty watchers is the
//! `hostile_memory` bench's business). Every 10 s it samples the relay's resident memory and
//! open descriptors. At the end it prints frames lost, connections dropped, false desyncs,
//! refusals by kind, hostile outcomes, frame delay, and memory over time (with a plot and a
//! CSV in `--out`), and fails unless: no frame was lost, no connection dropped, no desync,
//! every hostile attempt ended as its kind should (see `HOSTILE`), each kind a hostile
//! client starts with at least once, and memory did not grow in the second half of the run
//! (the mean of its later samples within 10 % above that of its earlier ones).
#![forbid(unsafe_code)]

use anyhow::{Context, bail, ensure};
use clap::Parser;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(about = "Soak the relay: minutes of load with churn and hostile clients, checked")]
struct Args {
    /// Seconds of load (after every client has started).
    #[arg(long, default_value_t = 600)]
    seconds: u64,
    /// Matches.
    #[arg(long, default_value_t = 500)]
    matches: usize,
    /// Players per match (a match starts when all have joined).
    #[arg(long, default_value_t = 4)]
    players: u8,
    /// Ticks per second.
    #[arg(long, default_value_t = 30)]
    rate: u16,
    /// Load processes the matches are spread over.
    #[arg(long, default_value_t = 2)]
    clients: usize,
    /// Mean seconds a bot stays before it leaves (and comes back).
    #[arg(long, default_value_t = 45.0)]
    churn: f64,
    /// Seconds a match lasts before it ends and its players start the next.
    #[arg(long, default_value_t = 120)]
    match_seconds: u64,
    /// Hostile clients, in a load process of their own, each taking every kind in turn.
    #[arg(long, default_value_t = 10)]
    hostile: usize,
    /// Relay worker threads.
    #[arg(long, default_value_t = 1)]
    threads: u16,
    /// How the bots reach the relay, by load process in turn: tcp, ws or quic (a list:
    /// `tcp,quic` puts every other load process on QUIC). Hostile clients speak TCP.
    #[arg(long, value_delimiter = ',', default_value = "tcp")]
    transport: Vec<String>,
    /// Where the log, the memory CSV and its plot go.
    #[arg(long, default_value = "target/soak")]
    out: PathBuf,
}

/// One sample of the relay process.
#[derive(Clone, Copy, Debug)]
struct Sample {
    at: f64,
    rss_mib: f64,
    fds: usize,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    ensure!(
        args.clients > 0 && args.matches >= args.clients,
        "at least one match per client"
    );
    std::fs::create_dir_all(&args.out)?;
    let here = std::env::current_exe()?;
    let dir = here.parent().context("the binary's directory")?;
    let binary = |name: &str| -> anyhow::Result<PathBuf> {
        let path = dir.join(name);
        ensure!(
            path.exists(),
            "{} is missing: build springlock-server's binaries (cargo build --release -p springlock-server)",
            path.display()
        );
        Ok(path)
    };
    let secret = "the soak secret, at least 32 bytes long";
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let addr = format!("127.0.0.1:{port}");
    for transport in &args.transport {
        ensure!(
            ["tcp", "ws", "quic"].contains(&transport.as_str()),
            "--transport takes tcp, ws or quic, not {transport}"
        );
    }
    let uses = |t: &str| args.transport.iter().any(|u| u == t);
    let log_path = args.out.join("server.log");
    let log = std::fs::File::create(&log_path)?;
    let mut server = Command::new(binary("springlock-server")?);
    // The ports of the other transports are the relay's to choose; its log says which.
    if uses("ws") {
        server.args(["--ws-bind", "127.0.0.1:0"]);
    }
    if uses("quic") {
        server.args(["--quic-bind", "127.0.0.1:0"]);
    }
    let mut server = server
        .args(["--log-format", "json"])
        .args(["--bind", &addr, "--tick-rate", &args.rate.to_string()])
        .args(["--start-players", &args.players.to_string()])
        .args(["--max-players", &args.players.to_string()])
        .args([
            "--tick-limit",
            &(args.match_seconds * u64::from(args.rate)).to_string(),
        ])
        .args([
            "--checkpoint-every",
            &(2 * u64::from(args.rate)).to_string(),
            "--max-snapshot-mib",
            "1",
        ])
        .args([
            "--threads",
            &args.threads.to_string(),
            "--max-connections",
            "100000",
            // Every client here has the one loopback address, as behind a proxy.
            "--handshakes-per-address",
            "0",
            // Its load has gone when it is stopped: nothing to drain.
            "--drain-timeout",
            "0s",
        ])
        .env("SPRINGLOCK_SECRET", secret)
        .stdout(log)
        .spawn()?;
    let relay = Relay {
        addr,
        log: log_path,
    };
    let result = soak(
        &args,
        &binary("springlock-load")?,
        &relay,
        secret,
        &mut server,
    );
    let _ = Command::new("kill")
        .args(["-TERM", &server.id().to_string()])
        .status();
    let _ = server.wait();
    result
}

/// The relay process's TCP address and its log.
struct Relay {
    addr: String,
    log: PathBuf,
}

impl Relay {
    /// Where a load process over `transport` connects, and the certificate's pin it needs:
    /// from the relay's "serving" line.
    fn end(&self, transport: &str) -> anyhow::Result<(String, Option<String>)> {
        if transport == "tcp" {
            return Ok((self.addr.clone(), None));
        }
        let log = std::fs::read_to_string(&self.log)?;
        let serving = log
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .map(|l| l["fields"].clone())
            .find(|f| f["message"] == "serving")
            .context("no serving line in the relay's log")?;
        let field = |name: &str| serving[name].as_str().map(str::to_owned);
        let addr = field(&format!("{transport}_addr")).context("the relay's address")?;
        let addr = addr.trim_start_matches("Some(").trim_end_matches(')');
        Ok((addr.to_owned(), field(&format!("{transport}_fingerprint"))))
    }
}

fn soak(
    args: &Args,
    load: &Path,
    relay: &Relay,
    secret: &str,
    server: &mut Child,
) -> anyhow::Result<()> {
    let addr = relay.addr.as_str();
    let started = Instant::now();
    while std::net::TcpStream::connect(addr).is_err() {
        ensure!(
            started.elapsed() < Duration::from_secs(10),
            "the relay did not start"
        );
        ensure!(server.try_wait()?.is_none(), "the relay exited");
        std::thread::sleep(Duration::from_millis(50));
    }
    let pid = server.id() as i32;
    let mut clients = Vec::new();
    for i in 0..args.clients {
        let share = |n: usize| n / args.clients + usize::from(i < n % args.clients);
        let transport = &args.transport[i % args.transport.len()];
        let (to, pin) = relay.end(transport)?;
        let mut child = Command::new(load);
        if let Some(pin) = pin {
            child.args(["--pin", &pin]);
        }
        let child = child
            .args(["--server", &to, "--server-pid", &pid.to_string()])
            .args(["--transport", transport])
            .args(["--matches", &share(args.matches).to_string()])
            .args([
                "--players",
                &args.players.to_string(),
                "--rate",
                &args.rate.to_string(),
            ])
            .args([
                "--seconds",
                &args.seconds.to_string(),
                "--churn",
                &args.churn.to_string(),
            ])
            .args(["--prefix", &format!("soak{i}"), "--json"])
            .env("SPRINGLOCK_SECRET", secret)
            .stdout(Stdio::piped())
            .spawn()?;
        clients.push(child);
    }
    if args.hostile > 0 {
        let child = Command::new(load)
            .args(["--server", addr, "--matches", "0"])
            .args([
                "--players",
                &args.players.to_string(),
                "--rate",
                &args.rate.to_string(),
            ])
            .args(["--seconds", &args.seconds.to_string()])
            .args(["--hostile", &args.hostile.to_string(), "--prefix", "soakh"])
            .arg("--json")
            .env("SPRINGLOCK_SECRET", secret)
            .stdout(Stdio::piped())
            .spawn()?;
        clients.push(child);
    }
    println!(
        "soak: {} matches x {} players at {} Hz over {} load processes ({}), churn {} s, matches of {} s, {} hostile clients, {} s",
        args.matches,
        args.players,
        args.rate,
        args.clients,
        args.transport.join(", "),
        args.churn,
        args.match_seconds,
        args.hostile,
        args.seconds
    );
    let mut samples = Vec::new();
    let t0 = Instant::now();
    // Samples every 10 s while the load runs.
    let running = |clients: &mut Vec<Child>| {
        clients
            .iter_mut()
            .all(|c| c.try_wait().is_ok_and(|s| s.is_none()))
    };
    while running(&mut clients) {
        ensure!(
            server.try_wait()?.is_none(),
            "the relay exited during the soak"
        );
        let sample = Sample {
            at: t0.elapsed().as_secs_f64(),
            rss_mib: rss_mib(pid)?,
            fds: fds(pid)?,
        };
        println!(
            "t {:>4.0} s: relay RSS {:.1} MiB, {} descriptors",
            sample.at, sample.rss_mib, sample.fds
        );
        samples.push(sample);
        let next = t0 + Duration::from_secs(10 * samples.len() as u64);
        while Instant::now() < next && running(&mut clients) {
            std::thread::sleep(Duration::from_millis(200));
        }
    }
    let mut reports = Vec::new();
    for (i, client) in clients.into_iter().enumerate() {
        let out = client.wait_with_output()?;
        let text = String::from_utf8_lossy(&out.stdout);
        ensure!(out.status.success(), "a load process failed:\n{text}");
        let json = text
            .lines()
            .find_map(|l| l.strip_prefix("json: "))
            .context("no report")?;
        let report = serde_json::from_str::<serde_json::Value>(json)?;
        let over = match i < args.clients {
            true => args.transport[i % args.transport.len()].as_str(),
            false => "tcp, hostile",
        };
        println!(
            "load process {i} ({over}): frames {}, lost {}, dropped {} {}, p99 {} ms",
            report["frames"],
            report["lost"],
            report["drops"],
            report["drop_reasons"],
            report["p99_ms"]
        );
        reports.push(report);
    }
    write_memory(&args.out, &samples)?;
    verdict(args, &reports, &samples)
}

/// Sums a counter over the load processes' reports.
fn sum(reports: &[serde_json::Value], key: &str) -> u64 {
    reports.iter().filter_map(|r| r[key].as_u64()).sum()
}

/// Adds up maps of counts by kind.
fn merged(reports: &[serde_json::Value], key: &str) -> std::collections::BTreeMap<String, u64> {
    let mut all = std::collections::BTreeMap::new();
    for r in reports {
        for (k, v) in r[key].as_object().into_iter().flatten() {
            *all.entry(k.clone()).or_default() += v.as_u64().unwrap_or(0);
        }
    }
    all
}

fn verdict(args: &Args, reports: &[serde_json::Value], samples: &[Sample]) -> anyhow::Result<()> {
    let worst = |key: &str| {
        reports
            .iter()
            .filter_map(|r| r[key].as_f64())
            .fold(0.0, f64::max)
    };
    let (lost, drops, desyncs) = (
        sum(reports, "lost"),
        sum(reports, "drops"),
        sum(reports, "desyncs"),
    );
    let hostile = merged(reports, "hostile");
    println!(
        "frames received {}, lost {lost}; connections dropped by the relay {drops} {:?}; false desyncs {desyncs}",
        sum(reports, "frames"),
        merged(reports, "drop_reasons")
    );
    println!(
        "joins {}, departures {}, matches ended {}; refusals {:?}",
        sum(reports, "joins"),
        sum(reports, "departures"),
        sum(reports, "matches_ended"),
        merged(reports, "refusals")
    );
    println!("hostile clients: {hostile:?}");
    println!(
        "frame delay (worst load process): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        worst("p50_ms"),
        worst("p99_ms"),
        worst("max_ms")
    );
    // Memory after the warm-up: the first half of the run, and at least two matches' lives
    // and 10 s (while a quarter of the run is left). Matches hold most when oldest, the
    // first ones start, age and end together, and the allocator settles in a minute or two.
    let last = samples.last().map_or(0.0, |s| s.at);
    let lives = ((2 * args.match_seconds + 10) as f64).min(0.75 * last);
    let warm_up = (last / 2.0).max(lives);
    let steady: Vec<Sample> = samples
        .iter()
        .copied()
        .filter(|s| s.at >= warm_up)
        .collect();
    ensure!(!steady.is_empty(), "no samples after the warm-up");
    let mean_of = |samples: &[Sample]| {
        samples.iter().map(|s| s.rss_mib).sum::<f64>() / samples.len().max(1) as f64
    };
    let mean = mean_of(&steady);
    let spread = steady
        .iter()
        .map(|s| (s.rss_mib - mean).abs() / mean)
        .fold(0.0, f64::max);
    // A leak grows: the later half of those samples against the earlier. Hostile dump
    // fan-outs hold megabytes for a few seconds each, which a sample may catch or miss.
    let (earlier, later) = steady.split_at(steady.len() / 2);
    let growth = match earlier.is_empty() {
        true => 0.0,
        false => mean_of(later) / mean_of(earlier) - 1.0,
    };
    let fd_range = (
        steady.iter().map(|s| s.fds).min(),
        steady.iter().map(|s| s.fds).max(),
    );
    println!(
        "relay RSS after warm-up: mean {mean:.1} MiB, within {:.1} % of it, the later half {:+.1} % on the earlier; descriptors {:?}",
        100.0 * spread,
        100.0 * growth,
        fd_range
    );
    let mut failures = Vec::new();
    if lost > 0 {
        failures.push(format!("{lost} frames lost"));
    }
    if drops > 0 {
        failures.push(format!("{drops} connections dropped"));
    }
    if desyncs > 0 {
        failures.push(format!("{desyncs} false desyncs"));
    }
    if growth > 0.10 {
        failures.push(format!("RSS grew by {:.1} %", 100.0 * growth));
    }
    failures.extend(hostile_failures(&hostile, args.hostile));
    if failures.is_empty() {
        println!("soak passed");
        Ok(())
    } else {
        bail!("soak failed: {}", failures.join("; "))
    }
}

/// The hostile kinds, in the order the load generator takes them (`Hostile::ALL`), with the
/// outcomes that pass: one of these, or one of them followed by more ("refused" covers every
/// refusal). "match over" (its match ended before the attempt could finish) passes as
/// inconclusive; any other outcome fails the soak ("tolerated" for a kind that breaks the
/// protocol; "stalled", "desync", "locked out", "hung", or a situation that could not be set
/// up, for the others). Counts under `KIND/...` (how each of a dump's watchers fared, the input
/// delays of a slow ponger and of its companion, whether a silent player's match had a
/// checkpoint for a joiner) are reported, not judged.
const HOSTILE: [(&str, &[&str]); 11] = [
    ("Garbage", &["closed", "refused"]),
    ("Oversized", &["closed", "refused"]),
    ("Silent", &["closed", "refused"]),
    ("Flood", &["closed", "refused"]),
    ("StalledReader", &["closed", "refused"]),
    // Sent away for each dispute of a checkpoint it may not dispute; its match goes on.
    ("Disputer", &["refused Unavailable"]),
    // The relay takes both dumps, and the dumpers' match goes on.
    ("DumpFanout", &["tolerated"]),
    // The relay may put up with these or close them; their matches go on, without a desync.
    ("SilentHashes", &["tolerated", "closed", "refused"]),
    ("HashSpam", &["tolerated", "closed", "refused"]),
    ("SlowPongs", &["tolerated", "closed", "refused"]),
    // The player is admitted under its name; the spectator who had it is sent away.
    ("NameThief", &["refused NameTaken"]),
];

/// What is wrong with the hostile outcomes (`KIND OUTCOME` -> attempts) of `clients` hostile
/// clients: attempts that ended as their kind should not, and kinds a client started with
/// that never ended as they should.
fn hostile_failures(
    outcomes: &std::collections::BTreeMap<String, u64>,
    clients: usize,
) -> Vec<String> {
    let passes = |passing: &[&str], outcome: &str| {
        outcome == "match over"
            || passing
                .iter()
                .any(|p| outcome == *p || outcome.starts_with(&format!("{p} ")))
    };
    let passing_of = |kind: &str| HOSTILE.iter().find(|(k, _)| *k == kind).map(|(_, p)| *p);
    let mut failures = Vec::new();
    for (key, n) in outcomes {
        let Some((kind, outcome)) = key.split_once(' ') else {
            continue;
        };
        if let Some(passing) = passing_of(kind)
            && !passes(passing, outcome)
        {
            failures.push(format!("{n} {kind} attempts ended {outcome}"));
        }
    }
    // Each client starts with the next kind; the first `clients` kinds must each have passed
    // (the others, reached later, may not have been in a short run).
    for (kind, passing) in HOSTILE.iter().take(clients) {
        let passed = outcomes.iter().any(|(key, &n)| {
            key.split_once(' ').is_some_and(|(k, outcome)| {
                k == *kind && outcome != "match over" && passes(passing, outcome)
            }) && n > 0
        });
        if !passed {
            let expected = passing.join(" or ");
            failures.push(format!("no {kind} attempt ended as expected ({expected})"));
        }
    }
    failures
}

/// The relay's memory over time, as a CSV and a plot.
fn write_memory(out: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let csv: String = std::iter::once("seconds,rss_mib,descriptors\n".to_owned())
        .chain(
            samples
                .iter()
                .map(|s| format!("{:.0},{:.2},{}\n", s.at, s.rss_mib, s.fds)),
        )
        .collect();
    std::fs::write(out.join("memory.csv"), csv)?;
    let path = out.join("memory.svg");
    let root = SVGBackend::new(&path, (800, 360)).into_drawing_area();
    root.fill(&WHITE)?;
    let x1 = samples.last().map_or(1.0, |s| s.at.max(1.0));
    let y1 = samples.iter().map(|s| s.rss_mib).fold(1.0, f64::max) * 1.2;
    let mut chart = ChartBuilder::on(&root)
        .caption("relay resident memory during the soak", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x1, 0.0..y1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("RSS (MiB)")
        .draw()?;
    chart.draw_series(LineSeries::new(
        samples.iter().map(|s| (s.at, s.rss_mib)),
        BLUE.stroke_width(2),
    ))?;
    root.present()?;
    Ok(())
}

/// The resident memory of process `pid`, in MiB.
fn rss_mib(pid: i32) -> anyhow::Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kib = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .context("no VmRSS")?;
    Ok(kib / 1024.0)
}

/// The open file descriptors of process `pid`.
fn fds(pid: i32) -> anyhow::Result<usize> {
    Ok(std::fs::read_dir(format!("/proc/{pid}/fd"))?.count())
}
