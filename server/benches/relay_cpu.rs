//! CPU per player-tick of `springlock-server` against a plain reference relay and against a
//! floor (about the least a TCP relay of this protocol can do), each in its own process,
//! driven by `springlock-load --server` in another, at 250, 500 and 750 matches of 4 players
//! at 30 Hz, the three taking turns in one sweep: every figure is a ratio measured in the
//! same run on the same machine. CPU is split into user space and the kernel's share.
//!
//! `cargo bench -p springlock-server --bench relay_cpu [-- SECONDS [MATCHES...]]`
//! (default 15 s windows). Linux: CPU time is read from /proc.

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
    Springlock,
    Plain,
    Floor,
}

impl Relay {
    const ALL: [Relay; 3] = [Relay::Springlock, Relay::Plain, Relay::Floor];

    fn name(self) -> &'static str {
        match self {
            Relay::Springlock => "springlock",
            Relay::Plain => "plain",
            Relay::Floor => "floor",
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
        _ => vec![250, 500, 750],
    };
    println!("matches x {PLAYERS} @ {TICK_RATE} Hz, {seconds} s windows, relays taking turns");
    println!(
        "| load | relay | CPU | us/player-tick | user | system | x plain | p99 | lost frames |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (i, &matches) in loads.iter().enumerate() {
        let runs = Relay::ALL.map(|relay| {
            let port = 7600 + (Relay::ALL.len() * i) as u16 + relay as u16;
            (relay, measure(relay, port, matches, seconds))
        });
        let plain = runs[Relay::Plain as usize].1.server_us_per_player_tick;
        for (relay, run) in &runs {
            println!(
                "| {matches} | {} | {:.0}% | {:.2} | {:.2} | {:.2} | {:.2}x | {:.2} ms | {} |",
                relay.name(),
                run.server_cpu_percent,
                run.server_us_per_player_tick,
                run.user_us,
                run.system_us,
                run.server_us_per_player_tick / plain,
                run.p99_ms,
                run.lost,
            );
        }
    }
}

/// Starts `relay` on `port`, loads it with `matches` matches, stops it.
fn measure(relay: Relay, port: u16, matches: u64, seconds: u64) -> Run {
    let addr = format!("127.0.0.1:{port}");
    let mut server = start(relay, &addr);
    std::thread::sleep(Duration::from_millis(500));
    let out = Command::new(env!("CARGO_BIN_EXE_springlock-load"))
        .args(["--server", &addr, "--server-pid", &server.id().to_string()])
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

fn start(relay: Relay, addr: &str) -> Child {
    let mut command = match relay {
        Relay::Springlock => {
            let mut c = Command::new(env!("CARGO_BIN_EXE_springlock-server"));
            c.args(["--bind", addr, "--stats-every", "0"])
                .env("SPRINGLOCK_SECRET", SECRET)
                .args(["--tick-rate", &TICK_RATE.to_string()])
                .args(["--start-players", &PLAYERS.to_string()])
                .args(["--max-players", &PLAYERS.to_string()])
                .args(["--max-connections", "100000", "--input-delay", "3"])
                // Every client here has the one loopback address, as behind a proxy.
                .args(["--handshakes-per-address", "0"]);
            c
        }
        Relay::Plain | Relay::Floor => {
            let mut c = Command::new(std::env::current_exe().expect("this bench's path"));
            let flag = match relay {
                Relay::Plain => "--plain-relay",
                _ => "--floor-relay",
            };
            c.args([flag, addr]);
            c
        }
    };
    command
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the relay starts")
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
