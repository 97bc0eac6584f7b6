//! `springlock-server`: run the relay, or mint a join token.
#![forbid(unsafe_code)]

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use springlock_net::{MAX_NAME_LEN, MAX_SETTINGS_LEN, Token};
use springlock_server::{LogFormat, Overrides, ServerOptions};
use std::path::PathBuf;
use std::time::Duration;
use tracing_subscriber::EnvFilter;

/// The springlock relay: forwards each tick's player inputs and compares state hashes.
#[derive(Parser)]
#[command(version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    serve: Serve,
}

#[derive(Subcommand)]
enum Command {
    /// Print a player's join token for a match, as the game's backend would mint it.
    Token {
        /// The server's secret.
        #[arg(long, env = "SPRINGLOCK_SECRET", hide_env_values = true)]
        secret: String,
        /// The match id.
        #[arg(long = "match")]
        match_id: String,
        /// The player's name (what it plays under; its slot is bound to it).
        #[arg(long)]
        player: String,
        /// How long the token admits, e.g. 90s, 30m, 1h, 2days.
        #[arg(long, default_value = "1h", value_parser = humantime::parse_duration)]
        ttl: Duration,
        /// A spectator's token: it watches, sends no inputs and is never counted.
        #[arg(long)]
        spectator: bool,
        /// Bind the token to the match settings in this file: the relay then admits it only
        /// to a match with exactly these settings.
        #[arg(long)]
        settings_file: Option<std::path::PathBuf>,
    },
    /// Ask a server's admin endpoint whether it is healthy (for container health checks):
    /// exits 0 if `/healthz` answers 200 within two seconds.
    Health {
        /// The admin endpoint's address.
        #[arg(default_value = "127.0.0.1:9090")]
        admin: String,
    },
    /// Show the options the server would run with (the secret redacted), or check them.
    Config {
        /// Print them as a configuration file.
        #[arg(long)]
        print: bool,
        #[command(flatten)]
        serve: Box<Serve>,
    },
}

/// Where the server's options come from: a file, then `SPRINGLOCK_*` variables and flags.
#[derive(Args)]
struct Serve {
    /// A TOML file of options (keys as the flags, with `_` for `-`).
    #[arg(long, env = "SPRINGLOCK_CONFIG")]
    config: Option<PathBuf>,
    #[command(flatten)]
    overrides: Overrides,
}

impl Serve {
    fn options(&self) -> anyhow::Result<ServerOptions> {
        Ok(ServerOptions::load(
            self.config.as_deref(),
            &self.overrides,
        )?)
    }
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let serve = match cli.command {
        Some(Command::Token {
            secret,
            match_id,
            player,
            ttl,
            spectator,
            settings_file,
        }) => {
            let settings = match settings_file {
                Some(path) => Some(
                    std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?,
                ),
                None => None,
            };
            let settings = settings.as_deref();
            return print_token(&secret, &match_id, &player, ttl, spectator, settings);
        }
        Some(Command::Health { admin }) => return health(&admin),
        Some(Command::Config { print, serve }) => {
            let options = serve.options()?;
            if print {
                print!("{}", options.to_toml());
            }
            options.to_config()?;
            return Ok(());
        }
        None => cli.serve,
    };
    let options = serve.options()?;
    let mut config = options.to_config()?;
    logging(options.log_format);
    if let Some(addr) = &options.quic_bind {
        let socket = std::net::ToSocketAddrs::to_socket_addrs(addr)
            .with_context(|| format!("resolving the QUIC address {addr}"))?
            .next()
            .with_context(|| format!("no address for {addr}"))?;
        let socket = springlock_server::Quic::bind(socket)
            .with_context(|| format!("binding the QUIC endpoint to {addr}"))?;
        let tls = match &config.tls {
            Some(tls) => tls.clone(),
            None => options.certificate()?,
        };
        let datagrams = options.quic_datagrams.then_some(options.quic_redundancy);
        config.quic = Some(springlock_server::Quic {
            socket,
            tls,
            datagrams,
        });
    }
    let made = [config.tls.as_ref(), config.quic.as_ref().map(|q| &q.tls)];
    let mut logged = None;
    for tls in made.into_iter().flatten().filter(|t| t.is_self_signed()) {
        if logged != Some(tls.fingerprint()) {
            logged = Some(tls.fingerprint());
            tracing::info!(
                fingerprint = %tls.fingerprint(),
                "TLS with a certificate made for this run: clients pin its fingerprint"
            );
        }
    }
    if let Some(addr) = &options.admin_bind {
        let admin = std::net::TcpListener::bind(addr)
            .with_context(|| format!("binding the admin endpoint to {addr}"))?;
        config.admin = Some(std::sync::Arc::new(admin));
    }
    if let Some(addr) = &options.ws_bind {
        let ws = std::net::TcpListener::bind(addr)
            .with_context(|| format!("binding the WebSocket endpoint to {addr}"))?;
        config.websocket = Some(std::sync::Arc::new(ws));
    }
    if options.agones {
        let port = std::env::var("AGONES_SDK_GRPC_PORT").unwrap_or_else(|_| "9357".into());
        let port = port
            .parse()
            .with_context(|| format!("AGONES_SDK_GRPC_PORT is not a port: {port}"))?;
        config.agones = Some(port);
    }
    if let Some(dir) = &config.replay_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    // The listener and the handshakes; matches run on their own worker threads.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(&options.bind)
            .await
            .with_context(|| format!("binding {}", options.bind))?;
        springlock_server::run_signalled(listener, config, shutdown_signals()).await?;
        Ok(())
    })
}

fn logging(format: LogFormat) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let logs = tracing_subscriber::fmt().with_env_filter(filter);
    match format {
        LogFormat::Text => logs.init(),
        LogFormat::Json => logs.json().init(),
    }
}

/// A GET of `/healthz` over plain TCP, so that a container needs no HTTP client.
fn health(admin: &str) -> anyhow::Result<()> {
    use std::io::{Read, Write};
    use std::net::ToSocketAddrs;
    let limit = Duration::from_secs(2);
    let addr = admin
        .to_socket_addrs()?
        .next()
        .with_context(|| format!("{admin} names no address"))?;
    let mut stream = std::net::TcpStream::connect_timeout(&addr, limit)
        .with_context(|| format!("connecting to {admin}"))?;
    stream.set_read_timeout(Some(limit))?;
    stream.set_write_timeout(Some(limit))?;
    stream.write_all(b"GET /healthz HTTP/1.1\r\nHost: health\r\nConnection: close\r\n\r\n")?;
    let mut status = [0u8; 12];
    stream.read_exact(&mut status)?;
    anyhow::ensure!(
        status.starts_with(b"HTTP/1.1 200"),
        "unhealthy: {}",
        String::from_utf8_lossy(&status)
    );
    println!("healthy");
    Ok(())
}

/// Prints a join token, bound to `settings` if given.
fn print_token(
    secret: &str,
    match_id: &str,
    player: &str,
    ttl: Duration,
    spectator: bool,
    settings: Option<&[u8]>,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        !match_id.is_empty() && match_id.len() <= MAX_NAME_LEN && player.len() <= MAX_NAME_LEN,
        "--match must be 1 to {MAX_NAME_LEN} bytes, --player at most {MAX_NAME_LEN}"
    );
    anyhow::ensure!(
        settings.is_none_or(|s| s.len() <= MAX_SETTINGS_LEN),
        "the settings must be at most {MAX_SETTINGS_LEN} bytes"
    );
    let secret = secret.as_bytes();
    let mut token = if spectator {
        Token::spectator_for(secret, match_id, player, ttl)
    } else {
        Token::mint_for(secret, match_id, player, ttl)
    };
    if let Some(settings) = settings {
        token = token.with_settings(secret, settings);
    }
    println!("{}", token.to_text());
    Ok(())
}

/// Each Ctrl-C or SIGTERM: the first drains, the second ends every match.
fn shutdown_signals() -> impl futures_util::Stream<Item = ()> {
    #[cfg(unix)]
    let term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
    #[cfg(not(unix))]
    let term = None::<()>;
    futures_util::stream::unfold(term, |mut term| async move {
        #[cfg(unix)]
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            Some(()) = async { term.as_mut()?.recv().await } => {}
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
        Some(((), term))
    })
}
