//! `client-demo`: a local match of bots (the default), or one peer against a real relay,
//! or checking a replay, or comparing two state dumps.
#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use client_demo::arena::Settings;
use client_demo::bots::BotKind;
use client_demo::local::{self, LocalOptions};
use client_demo::peer::{self, PeerOptions};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Bots flying lattice ships in lockstep over the springlock relay.
#[derive(Parser)]
#[command(version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    mode: Option<Mode>,
    #[command(flatten)]
    local: Local,
    /// Print one JSON object at the end.
    #[arg(long, global = true)]
    json: bool,
}

#[derive(clap::Args)]
struct Local {
    /// Bot peers in the local match.
    #[arg(long, default_value_t = local::DEMO.peers, value_parser = clap::value_parser!(u8).range(1..=8))]
    peers: u8,
    /// Ticks to play.
    #[arg(long, default_value_t = local::DEMO.ticks)]
    ticks: u64,
    /// Ticks per second.
    #[arg(long, default_value_t = local::DEMO.tick_rate, value_parser = clap::value_parser!(u16).range(1..=1000))]
    tick_rate: u16,
    /// The arena's seed.
    #[arg(long, default_value_t = local::DEMO.seed)]
    seed: u64,
    /// Where the relay writes the match's replay.
    #[arg(long)]
    replay_dir: Option<PathBuf>,
    /// Write PNG images of the arena (top view, a colour per structure) into this folder.
    #[arg(long)]
    render: Option<PathBuf>,
    /// Ticks between images.
    #[arg(long, default_value_t = 20)]
    render_every: u64,
    /// Corrupt peer P at tick T (one node nudged by one ulp): `P:T`.
    #[arg(long, value_parser = peer_tick)]
    corrupt: Option<(u8, u64)>,
    /// Write both sides' dumps of a desync into this folder (`client-demo diff A B` reads
    /// them).
    #[arg(long)]
    dump_dir: Option<PathBuf>,
    /// Spectators that watch the local match (joining one a second from the newest
    /// checkpoint), checking their hashes against the players'.
    #[arg(long, default_value_t = 0)]
    spectators: u8,
    /// How the bots reach the relay: plain TCP, TLS or QUIC (with a certificate made for
    /// the match, which the bots pin).
    #[arg(long, value_enum, default_value = "tcp")]
    over: local::Over,
    /// How every bot flies (default: chasers and drifters in turn); `pirate` pushes other
    /// players' ships, which ownership stops (`--json` counts the drops per peer).
    #[arg(long, value_enum)]
    bot: Option<BotKind>,
    #[command(flatten)]
    predict: Predict,
}

/// Whether the bots predict: on unless `--no-predict`.
#[derive(clap::Args)]
struct Predict {
    /// Predict (the default): each bot's ship answers its input at once, the others'
    /// inputs guessed and corrected when their frames come.
    #[arg(long, overrides_with = "no_predict")]
    predict: bool,
    /// Play in plain lockstep: an input shows once its frame comes back from the relay.
    #[arg(long)]
    no_predict: bool,
}

impl Predict {
    fn on(&self) -> bool {
        !self.no_predict
    }
}

/// Where a peer of a real relay's match goes, and for how long.
#[derive(clap::Args)]
struct Remote {
    /// The relay's address.
    #[arg(long)]
    server: String,
    /// The match id (default: the token's).
    #[arg(long = "match")]
    match_id: Option<String>,
    /// The join token from `springlock-server token` (`--spectator` for `watch`) or the
    /// game's backend; the peer plays or watches under the name it names.
    #[arg(long)]
    token: String,
    /// Ticks to play or watch.
    #[arg(long, default_value_t = 2000)]
    ticks: u64,
    /// Connect over TLS, trusting only the relay certificate with this SHA-256 fingerprint
    /// (a relay started with `--tls` and no certificate logs it).
    #[arg(long, conflicts_with = "ca")]
    pin: Option<springlock_net::Fingerprint>,
    /// Connect over TLS, trusting certificates for the host of --server issued by the
    /// authorities in this PEM file.
    #[arg(long)]
    ca: Option<PathBuf>,
    /// Connect over QUIC to the relay's --quic-bind address (with --pin or --ca).
    #[arg(long)]
    quic: bool,
}

impl Remote {
    /// How to reach the relay.
    fn link(&self) -> anyhow::Result<client_demo::peer::Link> {
        use client_demo::peer::Link;
        match (self.tls()?, self.quic) {
            (None, false) => Ok(Link::Tcp),
            (Some(tls), false) => Ok(Link::Tls(tls)),
            (Some(tls), true) => Ok(Link::Quic(tls)),
            (None, true) => anyhow::bail!("--quic needs --pin or --ca: QUIC is always TLS"),
        }
    }

    /// How to trust the relay over TLS, if at all.
    fn tls(&self) -> anyhow::Result<Option<springlock_net::TlsClient>> {
        use anyhow::Context;
        use springlock_net::TlsClient;
        if let Some(pin) = self.pin {
            return Ok(Some(TlsClient::pinned(pin)));
        }
        let Some(ca) = &self.ca else {
            return Ok(None);
        };
        let roots = std::fs::read(ca).with_context(|| format!("reading {}", ca.display()))?;
        let host = springlock_net::certificate_host(&self.server);
        Ok(Some(TlsClient::with_roots(host, &roots)?))
    }
}

#[derive(Subcommand)]
enum Mode {
    /// Join a real relay as one peer.
    Play {
        #[command(flatten)]
        remote: Remote,
        /// How the bot flies.
        #[arg(long, value_enum, default_value = "chaser")]
        bot: BotKind,
        /// Ships and seed if this join creates the match.
        #[arg(long, default_value_t = 4)]
        ships: u8,
        /// The arena's seed if this join creates the match.
        #[arg(long, default_value_t = 7)]
        seed: u64,
        #[command(flatten)]
        predict: Predict,
    },
    /// Watch a match on a real relay as a spectator (a spectator's token): every frame
    /// applied and hash-checked, no input sent.
    Watch {
        #[command(flatten)]
        remote: Remote,
        /// Write PNG images of the arena into this folder.
        #[arg(long)]
        render: Option<PathBuf>,
        /// Ticks between images.
        #[arg(long, default_value_t = 20)]
        render_every: u64,
    },
    /// Play a ship in a browser: a local relay that also takes WebSocket connections, bots,
    /// and the page (built by `web/build.sh`) on a local HTTP port. Prints the URL to open.
    Web {
        /// Bots beside the browser's player.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(1..=7))]
        bots: u8,
        /// Ticks the bots play (the match ends a few seconds later); 10 minutes at 60 Hz.
        #[arg(long, default_value_t = 36_000)]
        ticks: u64,
        /// Ticks per second.
        #[arg(long, default_value_t = local::DEMO.tick_rate, value_parser = clap::value_parser!(u16).range(1..=1000))]
        tick_rate: u16,
        /// The arena's seed.
        #[arg(long, default_value_t = local::DEMO.seed)]
        seed: u64,
        /// The built page.
        #[arg(long, default_value = "web/pkg")]
        page: PathBuf,
        /// Where the page is served (a loopback address).
        #[arg(long, default_value = "127.0.0.1:8080")]
        http: std::net::SocketAddr,
        /// Where the relay takes the browser's WebSocket (a loopback address).
        #[arg(long, default_value = "127.0.0.1:8081")]
        ws: std::net::SocketAddr,
        /// Where the relay writes the match's replay.
        #[arg(long)]
        replay_dir: Option<PathBuf>,
    },
    /// Re-simulate a replay and verify every recorded hash.
    Replay {
        /// The replay file.
        file: PathBuf,
    },
    /// Compare two state dumps.
    Diff {
        /// The first dump.
        a: PathBuf,
        /// The second dump.
        b: PathBuf,
    },
}

fn peer_tick(s: &str) -> Result<(u8, u64), String> {
    let (p, t) = s.split_once(':').ok_or("expected PEER:TICK")?;
    Ok((
        p.parse().map_err(|e| format!("{e}"))?,
        t.parse().map_err(|e| format!("{e}"))?,
    ))
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.mode {
        None => run_local(cli.local, cli.json),
        Some(Mode::Play {
            remote,
            bot,
            ships,
            seed,
            predict,
        }) => {
            let settings = Settings { seed, ships };
            run_remote(remote, bot, settings, None, predict.on(), cli.json)
        }
        Some(Mode::Watch {
            remote,
            render,
            render_every,
        }) => {
            let token: springlock_net::Token = remote.token.parse()?;
            anyhow::ensure!(
                token.role() == springlock_net::Role::Spectator,
                "`watch` needs a spectator's token (springlock-server token --spectator)"
            );
            // The settings and the bot are unused: a spectator builds the match's world and
            // sends nothing.
            let settings = Settings { seed: 0, ships: 1 };
            let render = render.map(|dir| (dir, render_every));
            run_remote(remote, BotKind::Drifter, settings, render, false, cli.json)
        }
        Some(Mode::Web {
            bots,
            ticks,
            tick_rate,
            seed,
            page,
            http,
            ws,
            replay_dir,
        }) => {
            // The local match's tokens come from a secret in public source: loopback only.
            anyhow::ensure!(
                http.ip().is_loopback() && ws.ip().is_loopback(),
                "--http and --ws must be loopback addresses: the local match's secret is public"
            );
            let page = client_demo::web::Page::load(&page)?;
            let http = std::net::TcpListener::bind(http)?;
            let ws = std::net::TcpListener::bind(ws)?;
            let (http_addr, ws_addr) = (http.local_addr()?, ws.local_addr()?);
            let stop_page = tokio_util::sync::CancellationToken::new();
            let page = client_demo::web::serve(http, page, stop_page.clone())?;
            let url = |role, name| {
                let token = local::token(role, name).to_text();
                format!("http://{http_addr}/#ws=ws://{ws_addr}/&token={token}")
            };
            let options = LocalOptions {
                peers: bots,
                ticks,
                tick_rate,
                seed,
                replay_dir,
                guests: 1,
                websocket: Some(Arc::new(ws)),
                ..LocalOptions::new()
            };
            if !cli.json {
                println!(
                    "springlock in a browser: {bots} bots wait for you.\n  play:  {}\n  watch: {}",
                    url(springlock_net::Role::Player, "browser"),
                    url(springlock_net::Role::Spectator, "browser-watcher"),
                );
            }
            let played = play_local(options, cli.json);
            stop_page.cancel();
            let _ = page.join();
            played
        }
        Some(Mode::Replay { file }) => verify_replay(&file, cli.json),
        Some(Mode::Diff { a, b }) => {
            let c = springlock_net::diff_dumps(&std::fs::read(&a)?, &std::fs::read(&b)?)?;
            if cli.json {
                let state = c.state.as_ref();
                println!(
                    "{}",
                    serde_json::json!({"mode": "diff", "difference": state.map(|d| d.to_string()), "node": state.and_then(|d| d.node).map(|n| n.0), "effect": c.effect.as_ref().map(|e| e.to_string())})
                );
            } else {
                println!("{c}");
            }
            Ok(())
        }
    }
}

/// Runs one peer of a real relay's match until its ticks are done or Ctrl-C, and says how
/// it went: a player or a spectator, as its token says.
fn run_remote(
    remote: Remote,
    bot: BotKind,
    settings: Settings,
    render: Option<(PathBuf, u64)>,
    predict: bool,
    json: bool,
) -> anyhow::Result<()> {
    let token: springlock_net::Token = remote.token.parse()?;
    let link = remote.link()?;
    let match_id = remote
        .match_id
        .unwrap_or_else(|| token.match_id().to_owned());
    let options = PeerOptions {
        link,
        server: remote.server,
        match_id,
        token,
        bot,
        ticks: remote.ticks,
        settings,
        corrupt_at: None,
        drop_at: None,
        render,
        dump_dir: None,
        predict,
    };
    let stop = Arc::new(AtomicBool::new(false));
    ctrlc_flag(stop.clone())?;
    let report = peer::run(options, None, stop)?;
    let (mode, who, did) = match report.spectator {
        false => ("play", "player", "played"),
        true => ("watch", "spectator", "watched"),
    };
    if json {
        println!("{}", serde_json::json!({"mode": mode, "report": report}));
    } else {
        println!(
            "{who} {} {did} {} ticks, final hash {}, desyncs {:?}",
            report.player, report.final_tick, report.final_hash, report.desyncs
        );
    }
    Ok(())
}

/// Sets `flag` on Ctrl-C, so a peer leaves its match cleanly.
fn ctrlc_flag(flag: Arc<AtomicBool>) -> anyhow::Result<()> {
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
    Ok(())
}

fn run_local(l: Local, json: bool) -> anyhow::Result<()> {
    let options = LocalOptions {
        peers: l.peers,
        ticks: l.ticks,
        tick_rate: l.tick_rate,
        seed: l.seed,
        replay_dir: l.replay_dir,
        corrupt: l.corrupt,
        render: l.render.map(|dir| (dir, l.render_every)),
        dump_dir: l.dump_dir,
        spectators: l.spectators,
        over: l.over,
        bot: l.bot,
        predict: l.predict.on(),
        ..LocalOptions::new()
    };
    if !json {
        println!(
            "springlock local match: embedded relay on loopback, {} bot peers, {} ticks at {} Hz",
            l.peers, l.ticks, l.tick_rate
        );
    }
    play_local(options, json)
}

/// Plays a local match, showing its progress every second, and reports how it ended.
fn play_local(options: LocalOptions, json: bool) -> anyhow::Result<()> {
    ctrlc_flag(options.stop.clone())?;
    let started = Instant::now();
    let mut last = Instant::now();
    let reports = local::run(&options, |status| {
        if json || last.elapsed().as_millis() < 1000 {
            return;
        }
        last = Instant::now();
        let ticks: Vec<u64> = status.peers.values().map(|p| p.next_tick.0).collect();
        let agree = match local::agreement(status) {
            Some((tick, true)) => format!("all hashes agree at {tick}"),
            Some((tick, false)) => format!("HASHES DIFFER at {tick}"),
            None => "waiting for peers".into(),
        };
        println!(
            "  tick {:>5}  peers {}  {agree}  ships {:?}",
            ticks.iter().max().unwrap_or(&0),
            ticks.len(),
            status.pieces
        );
    })?;
    let hashes: Vec<&str> = reports.iter().map(|r| r.final_hash.as_str()).collect();
    let all_equal = hashes.windows(2).all(|w| w[0] == w[1]);
    if json {
        let ticks = reports
            .iter()
            .map(|r| r.final_tick)
            .max()
            .unwrap_or(0)
            .max(1);
        println!(
            "{}",
            serde_json::json!({
                "mode": "local",
                "players": reports.iter().map(|r| r.player).collect::<Vec<_>>(),
                "final_tick": reports.iter().map(|r| r.final_tick).min(),
                "final_hash": reports.iter().map(|r| (r.player.to_string(), r.final_hash.clone())).collect::<std::collections::BTreeMap<_, _>>(),
                "all_hashes_equal": all_equal,
                "desyncs": reports.iter().flat_map(|r| r.desyncs.clone()).collect::<std::collections::BTreeSet<_>>(),
                "diff": reports.iter().find_map(|r| r.diff.clone()),
                "bytes_per_tick": reports.iter().map(|r| (r.player.to_string(), (r.bytes.0 as f64 / ticks as f64, r.bytes.1 as f64 / ticks as f64))).collect::<std::collections::BTreeMap<_, _>>(),
                "peers": reports,
            })
        );
    } else {
        println!("done in {:.1} s", started.elapsed().as_secs_f64());
        for r in &reports {
            println!(
                "  {} {}: {} ticks, final hash {}, {:.1} B/tick sent, {:.1} B/tick received, desyncs {:?}",
                if r.spectator { "spectator" } else { "player" },
                r.player,
                r.final_tick,
                r.final_hash,
                r.bytes.0 as f64 / r.final_tick.max(1) as f64,
                r.bytes.1 as f64 / r.final_tick.max(1) as f64,
                r.desyncs
            );
        }
        if let Some(d) = reports.iter().find_map(|r| r.diff.clone()) {
            println!("  dump diff: {d}");
        }
        if let Some(e) = reports.iter().find_map(|r| r.diff_effect.clone()) {
            println!("  first differing effect: {e}");
        }
        for f in reports.iter().flat_map(|r| &r.dump_files) {
            println!("  dump written: {}", f.display());
        }
        println!(
            "  ships (the nodes in each piece of each ship): {:?}",
            reports
                .first()
                .map(|r| r.pieces.clone())
                .unwrap_or_default()
        );
        println!(
            "{}",
            if all_equal {
                "every peer ended with the same hash"
            } else {
                "PEERS DISAGREE"
            }
        );
    }
    Ok(())
}

/// Re-simulates a replay and reports the first mismatching hash.
fn verify_replay(path: &std::path::Path, json: bool) -> anyhow::Result<()> {
    let v = client_demo::replay::verify(path)?;
    if json {
        println!("{}", serde_json::json!({"mode": "replay", "report": v}));
    } else {
        let cut = if v.truncated { " (file cut short)" } else { "" };
        println!(
            "{} frames re-simulated, {} recorded hashes checked{cut}",
            v.frames, v.hashes_checked
        );
        match &v.first_mismatch {
            None => println!("every recorded hash matches"),
            Some(m) => println!(
                "first mismatch: tick {}, player {}: recorded {}, re-simulated {}",
                m.tick, m.player, m.recorded, m.computed
            ),
        }
    }
    anyhow::ensure!(v.first_mismatch.is_none(), "the replay does not verify");
    Ok(())
}
