//! The relay's memory, and its bystanders' frame delay, under hostile clients that hold valid
//! tokens and send well-formed messages in a hostile order (the load generator's kinds from
//! `Disputer` on), against `springlock-server` in its own process, on loopback.
//!
//! 1. One `DumpFanout` attempt: two players of a match report different hashes of a tick and
//!    both upload the largest dump the relay accepts (64 MiB by default) while 20 spectators
//!    of the match ask for the dumps and read each over 4 s. The relay's resident memory
//!    (VmRSS, sampled every 50 ms) before, at its peak, and 3 s after the attempt ended.
//! 2. `MATCHES` honest matches of 4 players at 30 Hz from `springlock-load` (a process of its
//!    own) for `SECONDS`: alone, beside 10 hostile clients of those kinds but `DumpFanout`,
//!    and beside 10 of all six (run from this process, each taking the kinds in turn): the
//!    relay's memory (mean and peak, sampled every 250 ms, the first 2 s left out), the CPU of
//!    the relay, the load generator and the hostile clients, and the bystanders' frame delay
//!    and lost frames, side by side. On a small machine the hostile clients' own work (64 MiB
//!    dumps read by 20 watchers) competes for the same cores.
//!
//! `cargo bench -p springlock-server --bench hostile_memory [-- SECONDS [MATCHES]]` (default
//! 20 s and 100 matches; each run takes well under a minute, all about 1.5). Linux: memory and
//! CPU are read from /proc. The relay admits 20 spectators a match, checkpoints every 2 s, and
//! takes any number of handshakes from one address (every client here has the same).

// The load generator's hostile clients and the tally they count in, of which this uses a part.
#[allow(dead_code)]
#[path = "../src/bin/load/tally.rs"]
mod tally;

#[allow(dead_code)]
#[path = "../src/bin/load/hostile/mod.rs"]
mod hostile;

use hostile::Hostile;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tally::Tally;
use tokio_util::sync::CancellationToken;

const SECRET: &str = "the hostile memory bench secret, 32 bytes or more";
const TICK_RATE: u16 = 30;
const PLAYERS: u8 = 4;

/// The kinds that play by the protocol: those after the five that break it.
const WELL_FORMED: &[Hostile] = Hostile::ALL.split_at(5).1;

/// Hostile clients beside the honest matches.
const HOSTILE_CLIENTS: usize = 10;

fn main() {
    // `cargo bench` passes `--bench`; numbers are ours.
    let numbers: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let seconds = numbers.first().copied().unwrap_or(20).min(50);
    let matches = numbers.get(1).copied().unwrap_or(100);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("a runtime");
    dump_fanout(&runtime);
    beside_honest_matches(&runtime, seconds, matches);
}

/// Figure 1: one maximal dump fanned out to 20 watchers.
fn dump_fanout(runtime: &tokio::runtime::Runtime) {
    let relay = Relay::start();
    std::thread::sleep(Duration::from_millis(500));
    let before = rss_mib(relay.pid()).unwrap_or(f64::NAN);
    let sampler = Sampler::start(relay.pid(), Duration::from_millis(50));
    let tally = Tally::default();
    let cpu0 = cpu_seconds(relay.pid());
    let t0 = Instant::now();
    let outcome = runtime.block_on(Hostile::DumpFanout.once(
        relay.addr,
        SECRET.as_bytes(),
        "bench-dump-fanout",
        &tally,
    ));
    let took = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds(relay.pid())
        .zip(cpu0)
        .map_or(f64::NAN, |(b, a)| b - a);
    std::thread::sleep(Duration::from_secs(3));
    let samples = sampler.stop();
    let after = rss_mib(relay.pid()).unwrap_or(f64::NAN);
    let (peak_at, peak) = samples
        .iter()
        .copied()
        .fold((0.0, 0.0), |m, s| if s.1 > m.1 { s } else { m });
    println!(
        "dump fan-out: 2 dumps of the largest size the relay accepts (64 MiB default) to 20 spectators reading each over 4 s"
    );
    println!(
        "| relay RSS before | peak | at | 3 s after the attempt | attempt | relay CPU in it | outcome | watchers |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    println!(
        "| {before:.1} MiB | {peak:.1} MiB | {peak_at:.1} s | {after:.1} MiB | {took:.1} s | {cpu:.2} s | {outcome} | {:?} |",
        watchers(&tally)
    );
    drop(relay);
}

/// How the watchers fared, from the tally.
fn watchers(tally: &Tally) -> Vec<(String, u64)> {
    let all = tally.hostiles().into_iter();
    let watchers =
        all.filter_map(|(k, n)| Some((k.strip_prefix("DumpFanout/watcher ")?.to_owned(), n)));
    watchers.collect()
}

/// Figure 2: honest matches alone, then beside hostile clients.
fn beside_honest_matches(runtime: &tokio::runtime::Runtime, seconds: u64, matches: u64) {
    println!();
    println!(
        "{matches} honest matches x {PLAYERS} at {TICK_RATE} Hz for {seconds} s (springlock-load), alone and beside {HOSTILE_CLIENTS} hostile clients of the well-formed kinds (CPU in % of one core)"
    );
    println!(
        "| hostile clients | relay RSS mean | peak | relay CPU | load generator CPU | hostile clients' CPU | frame delay p50 | p99 | max | lost frames | dropped | refusals | hostile outcomes |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    // None; all but the dump fan-out; all.
    // The clients' tasks borrow their kinds for the bench's whole run.
    let no_dumps: &'static [Hostile] = Vec::leak(
        WELL_FORMED
            .iter()
            .copied()
            .filter(|k| *k != Hostile::DumpFanout)
            .collect(),
    );
    let runs: [(&str, &[Hostile]); 3] = [
        ("none", &[]),
        ("10, all but DumpFanout", no_dumps),
        ("10, all six kinds", WELL_FORMED),
    ];
    for (hostile, kinds) in runs {
        let relay = Relay::start();
        std::thread::sleep(Duration::from_millis(500));
        let tally = Arc::new(Tally::default());
        let stop = CancellationToken::new();
        let secret: Arc<[u8]> = SECRET.as_bytes().into();
        let clients = if kinds.is_empty() { 0 } else { HOSTILE_CLIENTS };
        let own0 = cpu_seconds(std::process::id());
        let t0 = Instant::now();
        let tasks: Vec<_> = (0..clients)
            .map(|i| {
                let kind = kinds[i % kinds.len()];
                let id = format!("bench-{i}");
                let run = kind.run_among(
                    kinds,
                    relay.addr,
                    secret.clone(),
                    id,
                    tally.clone(),
                    stop.clone(),
                );
                runtime.spawn(run)
            })
            .collect();
        let sampler = Sampler::start(relay.pid(), Duration::from_millis(250));
        let out = Command::new(env!("CARGO_BIN_EXE_springlock-load"))
            .args(["--server", &relay.addr.to_string()])
            .args(["--server-pid", &relay.pid().to_string()])
            .args(["--secret", SECRET, "--players", &PLAYERS.to_string()])
            .args(["--rate", &TICK_RATE.to_string()])
            .args(["--matches", &matches.to_string()])
            .args(["--seconds", &seconds.to_string(), "--json"])
            .output()
            .expect("springlock-load runs");
        let samples = sampler.stop();
        let own = cpu_seconds(std::process::id()).zip(own0);
        let own = own.map_or(f64::NAN, |(b, a)| (b - a) / t0.elapsed().as_secs_f64());
        stop.cancel();
        runtime.block_on(async {
            for task in tasks {
                let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
            }
        });
        drop(relay);
        let text = String::from_utf8_lossy(&out.stdout);
        let Some(json) = text
            .lines()
            .find_map(|l| l.strip_prefix("json: "))
            .and_then(|j| serde_json::from_str::<serde_json::Value>(j).ok())
        else {
            println!("| {hostile} | springlock-load printed no report: {text} |");
            continue;
        };
        // The first 2 s (the joins) left out.
        let rss: Vec<f64> = samples.iter().skip(8).map(|s| s.1).collect();
        let mean = rss.iter().sum::<f64>() / rss.len().max(1) as f64;
        let peak = rss.iter().copied().fold(0.0, f64::max);
        let hostiles: Vec<(String, u64)> = tally
            .hostiles()
            .into_iter()
            .filter(|(k, _)| !k.contains('/'))
            .collect();
        let measured = json["seconds"].as_f64().unwrap_or(f64::NAN);
        let of = |key: &str| json[key].as_f64().unwrap_or(f64::NAN);
        let relay_cpu = (of("server_user_s") + of("server_system_s")) / measured;
        let load_cpu = of("load_cpu_s") / measured;
        println!(
            "| {hostile} | {mean:.1} MiB | {peak:.1} MiB | {:.0}% | {:.0}% | {:.0}% | {:.2} ms | {:.2} ms | {:.2} ms | {} | {} | {} | {:?} |",
            100.0 * relay_cpu,
            100.0 * load_cpu,
            100.0 * own,
            json["p50_ms"].as_f64().unwrap_or(f64::NAN),
            json["p99_ms"].as_f64().unwrap_or(f64::NAN),
            json["max_ms"].as_f64().unwrap_or(f64::NAN),
            json["lost"],
            json["drops"],
            json["refusals"],
            hostiles,
        );
    }
}

/// A relay process on a free loopback port, stopped when dropped.
struct Relay {
    child: Child,
    addr: std::net::SocketAddr,
}

impl Relay {
    fn start() -> Self {
        let addr = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port");
        let child = Command::new(env!("CARGO_BIN_EXE_springlock-server"))
            .args(["--bind", &addr.to_string(), "--stats-every", "0s"])
            .env("SPRINGLOCK_SECRET", SECRET)
            .args(["--tick-rate", &TICK_RATE.to_string()])
            .args(["--start-players", &PLAYERS.to_string()])
            .args(["--max-players", &PLAYERS.to_string()])
            // 20 spectators a match, checkpoints every 2 s; snapshots up to the default.
            .args(["--max-spectators", "20", "--checkpoint-every", "60"])
            .args(["--max-connections", "100000", "--drain-timeout", "0s"])
            // Every client of the bench has the same address.
            .args(["--handshakes-per-address", "0"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("the relay starts");
        let started = Instant::now();
        while std::net::TcpStream::connect(addr).is_err() {
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "the relay did not start"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        Self { child, addr }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Samples a process's resident memory on a thread of its own: (seconds, MiB).
struct Sampler {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Vec<(f64, f64)>>,
}

impl Sampler {
    fn start(pid: u32, every: Duration) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = stop.clone();
        let thread = std::thread::spawn(move || {
            let t0 = Instant::now();
            let mut samples = Vec::new();
            while !stopped.load(Ordering::Relaxed) {
                if let Some(mib) = rss_mib(pid) {
                    samples.push((t0.elapsed().as_secs_f64(), mib));
                }
                std::thread::sleep(every);
            }
            samples
        });
        Self { stop, thread }
    }

    fn stop(self) -> Vec<(f64, f64)> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

/// The CPU time process `pid` has used, user and system, in seconds (Linux, at the usual
/// 100 clock ticks a second).
fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command's name (which may hold spaces) in parentheses.
    let fields: Vec<&str> = stat.get(stat.rfind(')')? + 2..)?.split(' ').collect();
    let ticks = |i: usize| fields.get(i)?.parse::<f64>().ok();
    Some((ticks(11)? + ticks(12)?) / 100.0)
}

/// The resident memory of process `pid`, in MiB (Linux).
fn rss_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())?;
    Some(kib / 1024.0)
}
