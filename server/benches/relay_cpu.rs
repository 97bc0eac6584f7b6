//! CPU per player-tick of `springlock-server` over each of its transports (TCP, TLS,
//! WebSocket, QUIC with datagrams, K = 3) against a plain reference relay and against a floor
//! (about the least a TCP relay of this protocol can do), each in its own process, driven by
//! `springlock-load --server` over the same transport in another, at 100, 250 and 500
//! matches of 4 players at 30 Hz, all taking turns in one sweep: every figure is a ratio
//! measured in the same run on the same machine. CPU is split into user space and the
//! kernel's share.
//!
//! `cargo bench -p springlock-server --bench relay_cpu [-- SECONDS [MATCHES...]]`
//! (default 15 s windows). `-- --scaling SECONDS MATCHES...` runs springlock over QUIC with
//! one worker thread and with two, taking turns, at each load. Linux: CPU time is read from
//! /proc.

mod floor;
mod plain;

use std::process::{Child, Command, Stdio};
use std::time::Duration;

const TICK_RATE: u16 = 30;
const PLAYERS: u8 = 4;
const SECRET: &str = "the relay bench secret, 32 bytes or more";

/// One relay under test, started as its own process.
#[derive(Clone, Copy, Debug)]
enum Relay {
    /// springlock-server over a transport, with this many worker threads (0: one per core).
    Springlock(&'static str, u16),
    Plain,
    Floor,
}

impl Relay {
    /// The sweep's relays, in turn.
    const SWEEP: [Relay; 6] = [
        Relay::Springlock("tcp", 0),
        Relay::Springlock("tls", 0),
        Relay::Springlock("ws", 0),
        Relay::Springlock("quic", 0),
        Relay::Plain,
        Relay::Floor,
    ];

    /// One and two workers over QUIC.
    const SCALING: [Relay; 2] = [Relay::Springlock("quic", 1), Relay::Springlock("quic", 2)];

    fn name(self) -> String {
        match self {
            Relay::Springlock(over, 0) => format!("springlock {over}"),
            Relay::Springlock(over, n) => format!("springlock {over}, {n} workers"),
            Relay::Plain => "plain".into(),
            Relay::Floor => "floor".into(),
        }
    }
}

/// What a run measured, as `springlock-load` printed it.
#[derive(Debug, Default)]
struct Run {
    server_cpu_percent: f64,
    server_us_per_player_tick: f64,
    user_us: f64,
    system_us: f64,
    p99_ms: f64,
    lost: u64,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let [flag, addr] = &args[..] {
        let served = match flag.as_str() {
            "--plain-relay" => Some(plain::serve(addr, TICK_RATE, PLAYERS)),
            "--floor-relay" => Some(floor::serve(addr, TICK_RATE, PLAYERS)),
            _ => None,
        };
        if let Some(served) = served {
            served.expect("the relay runs");
            return;
        }
    }
    // `cargo bench` passes `--bench`; numbers are ours.
    let numbers: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let seconds = numbers.first().copied().unwrap_or(15);
    let loads: Vec<u64> = match numbers.get(1..) {
        Some(more) if !more.is_empty() => more.to_vec(),
        _ => vec![100, 250, 500],
    };
    let scaling = args.iter().any(|a| a == "--scaling");
    let relays: &[Relay] = if scaling {
        &Relay::SCALING
    } else {
        &Relay::SWEEP
    };
    println!("matches x {PLAYERS} @ {TICK_RATE} Hz, {seconds} s windows, relays taking turns");
    println!(
        "| load | relay | CPU | us/player-tick | user | system | x first | x plain | p99 | lost frames |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut port = 7600;
    for &matches in &loads {
        let runs: Vec<(Relay, Run)> = relays
            .iter()
            .map(|&relay| {
                port += 2;
                (relay, measure(relay, port, matches, seconds))
            })
            .collect();
        let first = runs[0].1.server_us_per_player_tick;
        let plain = runs.iter().find(|(r, _)| matches!(r, Relay::Plain));
        let plain = plain.map(|(_, run)| run.server_us_per_player_tick);
        for (relay, run) in &runs {
            let us = run.server_us_per_player_tick;
            let x_plain = plain.map_or("".into(), |p| format!("{:.2}x", us / p));
            println!(
                "| {matches} | {} | {:.0}% | {us:.2} | {:.2} | {:.2} | {:.2}x | {x_plain} | {:.2} ms | {} |",
                relay.name(),
                run.server_cpu_percent,
                run.user_us,
                run.system_us,
                us / first,
                run.p99_ms,
                run.lost,
            );
        }
    }
}

/// Starts `relay` on `port` (and the next), loads it with `matches` matches over its
/// transport, stops it.
fn measure(relay: Relay, port: u16, matches: u64, seconds: u64) -> Run {
    let addr = format!("127.0.0.1:{port}");
    let (mut server, load) = start(relay, &addr, port + 1);
    let out = Command::new(env!("CARGO_BIN_EXE_springlock-load"))
        .args(load)
        .args(["--server-pid", &server.id().to_string()])
        .args(["--secret", SECRET, "--players", &PLAYERS.to_string()])
        .args([
            "--rate",
            &TICK_RATE.to_string(),
            "--matches",
            &matches.to_string(),
        ])
        .args(["--seconds", &seconds.to_string()])
        .output()
        .expect("springlock-load runs");
    let _ = server.kill();
    let _ = server.wait();
    let text = String::from_utf8_lossy(&out.stdout);
    parse(&text).unwrap_or_else(|| panic!("{relay:?} at {matches}: unexpected output:\n{text}"))
}

/// Starts `relay` on `addr` (a WebSocket or QUIC port on `other`), and says how the load
/// generator reaches it (`--server`, `--transport` and `--pin`).
fn start(relay: Relay, addr: &str, other: u16) -> (Child, Vec<String>) {
    let Relay::Springlock(over, threads) = relay else {
        let mut c = Command::new(std::env::current_exe().expect("this bench's path"));
        let flag = match relay {
            Relay::Plain => "--plain-relay",
            _ => "--floor-relay",
        };
        let child = c
            .args([flag, addr])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("the relay starts");
        std::thread::sleep(Duration::from_millis(500));
        return (child, vec!["--server".into(), addr.into()]);
    };
    let mut c = Command::new(env!("CARGO_BIN_EXE_springlock-server"));
    c.args(["--bind", addr, "--stats-every", "0", "--log-format", "json"])
        .env("SPRINGLOCK_SECRET", SECRET)
        .args(["--tick-rate", &TICK_RATE.to_string()])
        .args(["--start-players", &PLAYERS.to_string()])
        .args(["--max-players", &PLAYERS.to_string()])
        .args(["--max-connections", "100000", "--input-delay", "3"])
        .args(["--threads", &threads.to_string()])
        // Every client here has the one loopback address, as behind a proxy.
        .args(["--handshakes-per-address", "0"]);
    let other = format!("127.0.0.1:{other}");
    match over {
        "tls" => _ = c.arg("--tls"),
        "ws" => _ = c.args(["--ws-bind", &other]),
        "quic" => _ = c.args(["--quic-bind", &other]),
        _ => {}
    }
    let mut child = c
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("the relay starts");
    // The certificate made for the run is named in the log, before the relay serves.
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(child.stdout.take().unwrap()));
    let mut pin = None;
    for line in lines.by_ref().map_while(Result::ok) {
        let line: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
        let fields = &line["fields"];
        if let Some(fingerprint) = fields["fingerprint"].as_str() {
            pin = Some(fingerprint.to_owned());
        }
        if fields["message"] == "serving" {
            break;
        }
    }
    // The rest of the log is read and dropped, so that the relay never waits on the pipe.
    std::thread::spawn(move || lines.for_each(drop));
    let to = match over {
        "ws" | "quic" => other,
        _ => addr.to_owned(),
    };
    let mut load = vec!["--server".into(), to, "--transport".into(), over.into()];
    load.extend(pin.into_iter().flat_map(|p| ["--pin".into(), p]));
    (child, load)
}

/// The figures from `springlock-load`'s report.
fn parse(text: &str) -> Option<Run> {
    let number_after = |line: &str, key: &str| -> Option<f64> {
        let rest = &line[line.find(key)? + key.len()..];
        let end = rest
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(rest.len());
        rest[..end].parse().ok()
    };
    let cpu = text.lines().find(|l| l.starts_with("server CPU"))?;
    let delay = text.lines().find(|l| l.starts_with("frame delay"))?;
    Some(Run {
        server_cpu_percent: number_after(cpu, "CPU: ")?,
        server_us_per_player_tick: number_after(cpu, "s), ")?,
        user_us: number_after(cpu, "(user ")?,
        system_us: number_after(cpu, "system ")?,
        p99_ms: number_after(delay, "p99 ")?,
        lost: number_after(delay, "lost frames: ")? as u64,
    })
}
