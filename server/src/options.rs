//! The server's options as a host writes them: a TOML file, `SPRINGLOCK_*` environment
//! variables and command-line flags, combined in that order (each overrides the one before,
//! and all override the defaults), checked, and turned into a [`ServerConfig`].
//!
//! Every option has the same name in all three places: `tick_rate` in the file is
//! `SPRINGLOCK_TICK_RATE` and `--tick-rate`. The secret is never needed on the command line:
//! `SPRINGLOCK_SECRET`, or `secret_file` naming a file that holds it. It never appears in
//! [`ServerOptions::to_toml`] or in logs.

use crate::{DelayPolicy, MatchConfig, Redacted, ServerConfig, Tls, TlsConfigError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The shortest secret accepted, in bytes: tokens are HMACs under it, and a short one can be
/// guessed offline from any one token.
pub const MIN_SECRET_LEN: usize = 32;
/// Why options were not accepted; each names the option (and the file, for what is wrong
/// in the file).
#[derive(Debug, thiserror::Error)]
pub enum OptionsError {
    /// The configuration file could not be read.
    #[error("reading {path}: {cause}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why not.
        cause: std::io::Error,
    },
    /// The file is not TOML, or names an unknown option or a bad value.
    #[error("{source_name}: {cause}")]
    Parse {
        /// The file, or "the flags and environment".
        source_name: String,
        /// What the TOML reader says (it names the key and the line).
        cause: Box<toml::de::Error>,
    },
    /// An option's value is out of its range or inconsistent with another.
    #[error("{name}: {problem}")]
    Invalid {
        /// The option.
        name: &'static str,
        /// What is wrong with it.
        problem: String,
    },
}

/// Every option of a server; the file's keys. Defaults are [`ServerOptions::default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerOptions {
    /// Address the relay listens on.
    pub bind: String,
    /// Address of the admin HTTP endpoint (`/metrics`, `/healthz`, `/readyz`); off if unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub admin_bind: Option<String>,
    /// Address of the WebSocket endpoint (browser players, the same protocol in binary
    /// messages); off if unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ws_bind: Option<String>,
    /// The secret join tokens are minted from (better: `SPRINGLOCK_SECRET`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub secret: Option<Redacted<String>>,
    /// A file holding the secret (its content, without a final newline).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub secret_file: Option<PathBuf>,
    /// TLS on the TCP listener and the WebSocket endpoint (`wss://`): with `cert` and `key`
    /// the relay's certificate from them, without, a self-signed one made at start (its
    /// fingerprint logged, for clients to pin; browsers cannot pin, so they need `cert`).
    pub tls: bool,
    /// Address of the QUIC endpoint (UDP; players over QUIC, TLS 1.3 with the relay's
    /// certificate: `cert` and `key`, or a self-signed one); off if unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quic_bind: Option<String>,
    /// QUIC players' inputs and frames as datagrams beside their stream; false keeps
    /// everything on the stream.
    pub quic_datagrams: bool,
    /// How many earlier unacknowledged frames each frame datagram repeats (0 to 16).
    pub quic_redundancy: u8,
    /// The relay's certificate chain, PEM (with `tls` or `quic_bind`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cert: Option<PathBuf>,
    /// The certificate's private key, PEM (with `tls` or `quic_bind`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key: Option<PathBuf>,
    /// Ticks per second (1 to 1000).
    pub tick_rate: u16,
    /// `"auto"` (chosen from the players' round trips, within the two bounds below, and
    /// changed mid-match) or a fixed number of ticks, as a string: `"4"`.
    pub input_delay: String,
    /// The least delay `auto` chooses, in ticks.
    pub min_input_delay: u16,
    /// The most delay `auto` chooses, in ticks.
    pub max_input_delay: u16,
    /// Slots per match (at least 1).
    pub max_players: u8,
    /// Spectators a match admits at once (at most 256 minus `max_players`).
    pub max_spectators: u8,
    /// Players whose joining starts a match (1 to `max_players`).
    pub start_players: u8,
    /// Largest force component accepted, in whole newtons (1 to 2 000 000 000).
    pub max_force: u32,
    /// The most forces one player may send for one tick (at most what keeps a frame of
    /// `max_players` within what clients read: with 64-byte commands, 4 093 with 8 players,
    /// 125 with 255).
    pub max_forces_per_tick: u32,
    /// The longest command one player may send for one tick, in bytes (0 to 1 024; 0: the
    /// match takes none). A frame holds every player's command, beside its forces.
    pub max_command_bytes: u16,
    /// How far ahead of the next frame an input may be, in ticks (from the longest input
    /// delay to 65 535).
    pub input_window: u64,
    /// End every match at this tick; never if unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_limit: Option<u64>,
    /// How long a dropped player may take to rejoin its slot.
    #[serde(with = "humantime_serde")]
    pub rejoin_grace: Duration,
    /// Ticks between checkpoints (0: none, and every frame is held for joiners).
    pub checkpoint_every: u64,
    /// Largest checkpoint or dump accepted, in MiB (1 to 256).
    pub max_snapshot_mib: u32,
    /// MiB the relay may hold in checkpoints and dumps across all its matches, dumps in at
    /// most half of it; an upload beyond it is refused (at least twice `max_snapshot_mib`).
    pub payload_budget_mib: u32,
    /// Largest message accepted from a client, in KiB (257, a checkpoint's part, to 262 144).
    pub max_message_kib: u32,
    /// Messages a client may send per tick on average, beyond `messages_per_second`.
    pub messages_per_tick: u32,
    /// Messages a second a client may send beyond its per-tick share.
    pub messages_per_second: u32,
    /// Seconds of that rate a client may send at once.
    pub message_burst_seconds: u32,
    /// Messages queued for a client before it is dropped as too slow (at least 16).
    pub outbox: u32,
    /// How long the relay's writes to a client may stay blocked before it is dropped.
    #[serde(with = "humantime_serde")]
    pub write_timeout: Duration,
    /// How long a new connection has to send its hello.
    #[serde(with = "humantime_serde")]
    pub handshake_timeout: Duration,
    /// How long a joined connection may send nothing before it counts as dropped (1 s to
    /// 1 h): a client answers the relay's pings twice a second.
    #[serde(with = "humantime_serde")]
    pub idle_timeout: Duration,
    /// Directory for replay files, one per match; none kept if unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay_dir: Option<PathBuf>,
    /// Connections held at once.
    pub max_connections: u32,
    /// Connections one address may have in their handshake at once (0: no limit; behind a
    /// proxy every client has the proxy's address).
    pub handshakes_per_address: u32,
    /// Time between statistics lines in the log (0s: never).
    #[serde(with = "humantime_serde")]
    pub stats_every: Duration,
    /// Worker threads running matches (0: one per core).
    pub threads: u16,
    /// How long an ended match's id is remembered (a join for it is refused as over).
    #[serde(with = "humantime_serde")]
    pub ended_kept: Duration,
    /// On SIGTERM or Ctrl-C, how long running matches may go on to their end before they are
    /// ended (a second signal ends them at once).
    #[serde(with = "humantime_serde")]
    pub drain_timeout: Duration,
    /// `text` or `json` (one object a line).
    pub log_format: LogFormat,
    /// Run as an Agones game server: `Ready`, `Health`, labels, `Shutdown` after the drain,
    /// through the SDK sidecar on port `AGONES_SDK_GRPC_PORT` (default 9357). Needs a build
    /// with the `agones` feature.
    pub agones: bool,
}

/// How log lines are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// For people.
    Text,
    /// One JSON object a line, for log collectors.
    Json,
}

impl Default for ServerOptions {
    fn default() -> Self {
        let server = ServerConfig::new(Vec::new());
        let m = MatchConfig::default();
        let DelayPolicy::Auto { min, max } = m.input_delay else {
            unreachable!("the default delay is auto")
        };
        Self {
            bind: "127.0.0.1:7777".into(),
            admin_bind: None,
            ws_bind: None,
            secret: None,
            secret_file: None,
            tls: false,
            quic_bind: None,
            quic_datagrams: true,
            quic_redundancy: springlock_net::datagram::DEFAULT_REDUNDANCY,
            cert: None,
            key: None,
            tick_rate: m.tick_rate,
            input_delay: "auto".into(),
            min_input_delay: min,
            max_input_delay: max,
            max_players: m.max_players,
            max_spectators: m.max_spectators,
            start_players: m.start_players,
            max_force: (m.max_force_bits >> 32) as u32,
            max_forces_per_tick: m.max_forces_per_tick,
            max_command_bytes: m.max_command_bytes,
            input_window: m.input_window,
            tick_limit: m.tick_limit,
            rejoin_grace: Duration::from_secs(m.rejoin_grace / u64::from(m.tick_rate)),
            checkpoint_every: m.checkpoint_every,
            max_snapshot_mib: (m.max_snapshot_bytes >> 20) as u32,
            payload_budget_mib: u32::try_from(server.payload_budget >> 20).unwrap_or(u32::MAX),
            max_message_kib: (server.max_message >> 10) as u32,
            messages_per_tick: server.messages_per_tick,
            messages_per_second: server.messages_per_second,
            message_burst_seconds: server.message_burst_seconds,
            outbox: server.outbox as u32,
            write_timeout: server.write_timeout,
            handshake_timeout: server.handshake_timeout,
            idle_timeout: server.idle_timeout,
            replay_dir: None,
            max_connections: u32::try_from(server.max_connections).unwrap_or(u32::MAX),
            handshakes_per_address: server.handshakes_per_address as u32,
            stats_every: server.stats_every.unwrap_or_default(),
            threads: 0,
            ended_kept: server.ended_kept,
            drain_timeout: Duration::from_secs(30),
            log_format: LogFormat::Text,
            agones: false,
        }
    }
}

impl ServerOptions {
    /// The defaults, overridden by the file at `file` (if any), then by `overrides` (the
    /// environment and the flags, which clap has already combined).
    pub fn load(file: Option<&Path>, overrides: &Overrides) -> Result<Self, OptionsError> {
        let mut table = toml::Table::try_from(ServerOptions::default()).expect("options are TOML");
        if let Some(path) = file {
            let text = std::fs::read_to_string(path).map_err(|cause| OptionsError::Read {
                path: path.to_owned(),
                cause,
            })?;
            let from_file: toml::Table = Self::parse(&text, &path.display().to_string())?;
            // Parsed once as options, so that unknown keys and bad values name the file.
            Self::parse::<ServerOptions>(&text, &path.display().to_string())?;
            table.extend(from_file);
        }
        let overrides = toml::Table::try_from(overrides).map_err(|e| OptionsError::Invalid {
            name: "a flag or variable",
            problem: e.to_string(),
        })?;
        // The secret given the later way wins, however it is given.
        for (given, other) in [("secret", "secret_file"), ("secret_file", "secret")] {
            if overrides.contains_key(given) {
                table.remove(other);
            }
        }
        table.extend(overrides);
        let merged = toml::to_string(&table).expect("a table is TOML");
        Self::parse(&merged, "the flags and environment")
    }

    fn parse<T: serde::de::DeserializeOwned>(text: &str, name: &str) -> Result<T, OptionsError> {
        toml::from_str(text).map_err(|cause| OptionsError::Parse {
            source_name: name.to_owned(),
            cause: Box::new(cause),
        })
    }

    /// The options as a configuration file, the secret left out (a comment says whether
    /// one is set).
    pub fn to_toml(&self) -> String {
        let shown = ServerOptions {
            secret: None,
            ..self.clone()
        };
        let file = toml::to_string(&shown).expect("options are TOML");
        match self.secret {
            Some(_) => format!("# secret: set, not shown\n{file}"),
            None => file,
        }
    }

    /// The secret: given directly, or read from `secret_file`; at least [`MIN_SECRET_LEN`]
    /// bytes.
    fn secret(&self) -> Result<Vec<u8>, OptionsError> {
        let secret = match (&self.secret, &self.secret_file) {
            (Some(secret), _) => secret.0.clone().into_bytes(),
            (None, Some(path)) => {
                let mut bytes = std::fs::read(path).map_err(|cause| OptionsError::Read {
                    path: path.clone(),
                    cause,
                })?;
                while bytes.last().is_some_and(|b| *b == b'\n' || *b == b'\r') {
                    bytes.pop();
                }
                bytes
            }
            (None, None) => {
                return invalid("secret", "none given: set SPRINGLOCK_SECRET or secret_file");
            }
        };
        if secret.len() < MIN_SECRET_LEN {
            let len = secret.len();
            let problem = format!(
                "it is {len} bytes, and must be at least {MIN_SECRET_LEN} (guessable tokens \
                 are anyone's): `openssl rand -hex 32` makes one"
            );
            return invalid("secret", problem);
        }
        Ok(secret)
    }

    /// The server configuration these options describe, once every value is checked.
    pub fn to_config(&self) -> Result<ServerConfig, OptionsError> {
        in_range("tick_rate", self.tick_rate, 1..=1000)?;
        in_range("max_players", self.max_players, 1..=u8::MAX)?;
        in_range("start_players", self.start_players, 1..=self.max_players)?;
        in_range("max_force", self.max_force, 1..=2_000_000_000)?;
        in_range("max_snapshot_mib", self.max_snapshot_mib, 1..=256)?;
        // Room for a dump of the largest size in its half.
        let smallest = 2 * self.max_snapshot_mib;
        in_range(
            "payload_budget_mib",
            self.payload_budget_mib,
            smallest..=u32::MAX,
        )?;
        // A checkpoint's or a dump's part is MAX_PART bytes and a little more.
        let smallest_kib = (springlock_net::MAX_PART >> 10) as u32 + 1;
        in_range(
            "max_message_kib",
            self.max_message_kib,
            smallest_kib..=256 << 10,
        )?;
        // Every client reads messages of up to DEFAULT_MAX_MESSAGE, and a frame holds every
        // player's forces and command of its tick.
        in_range("max_command_bytes", self.max_command_bytes, 0..=1024)?;
        in_range(
            "max_forces_per_tick",
            self.max_forces_per_tick,
            1..=most_forces_per_tick(self.max_players, self.max_command_bytes),
        )?;
        in_range("outbox", self.outbox, 16..=u32::MAX)?;
        in_range("idle_timeout (s)", self.idle_timeout.as_secs(), 1..=3600)?;
        in_range("max_connections", self.max_connections, 1..=u32::MAX)?;
        in_range("threads", self.threads, 0..=1024)?;
        let redundancy = springlock_net::datagram::MAX_REDUNDANCY;
        in_range("quic_redundancy", self.quic_redundancy, 0..=redundancy)?;
        in_range(
            "min_input_delay",
            self.min_input_delay,
            0..=self.max_input_delay,
        )?;
        if usize::from(self.max_players) + usize::from(self.max_spectators) > 256 {
            return invalid("max_spectators", "with max_players, more than 256 seats");
        }
        let input_delay = match self.input_delay.parse::<DelayPolicy>() {
            Ok(DelayPolicy::Auto { .. }) => DelayPolicy::Auto {
                min: self.min_input_delay,
                max: self.max_input_delay,
            },
            Ok(fixed) => fixed,
            Err(problem) => return invalid("input_delay", problem),
        };
        // Inputs come for the tick `delay` ahead, so the window must reach that far; inputs
        // held for ticks ahead are memory, so it reaches no further than a delay can.
        in_range(
            "input_window",
            self.input_window,
            u64::from(input_delay.longest())..=u64::from(u16::MAX),
        )?;
        let tick_rate = u64::from(self.tick_rate);
        let mut config = ServerConfig::new(self.secret()?);
        config.matches = MatchConfig {
            tick_rate: self.tick_rate,
            input_delay,
            max_players: self.max_players,
            max_spectators: self.max_spectators,
            start_players: self.start_players,
            max_force_bits: i64::from(self.max_force) << 32,
            max_forces_per_tick: self.max_forces_per_tick,
            max_command_bytes: self.max_command_bytes,
            input_window: self.input_window,
            tick_limit: self.tick_limit,
            rejoin_grace: (self.rejoin_grace.as_millis() as u64).saturating_mul(tick_rate) / 1000,
            checkpoint_every: self.checkpoint_every,
            max_snapshot_bytes: (self.max_snapshot_mib as usize) << 20,
            // Ten seconds: far longer than a catching-up joiner goes between reports.
            hash_silence: 10 * tick_rate,
        };
        config.max_message = (self.max_message_kib as usize) << 10;
        config.messages_per_tick = self.messages_per_tick;
        config.messages_per_second = self.messages_per_second;
        config.message_burst_seconds = self.message_burst_seconds;
        config.outbox = self.outbox as usize;
        config.write_timeout = self.write_timeout;
        config.handshake_timeout = self.handshake_timeout;
        config.idle_timeout = self.idle_timeout;
        config.replay_dir = self.replay_dir.clone();
        config.max_connections = self.max_connections as usize;
        config.handshakes_per_address = self.handshakes_per_address as usize;
        config.payload_budget = (self.payload_budget_mib as usize) << 20;
        config.stats_every = (!self.stats_every.is_zero()).then_some(self.stats_every);
        config.threads = usize::from(self.threads);
        config.ended_kept = self.ended_kept;
        config.drain_timeout = self.drain_timeout;
        config.tls = self.tls()?;
        Ok(config)
    }

    /// The relay's TLS, if asked for. QUIC alone makes its certificate as it starts, but
    /// its files are read now, so that `config` finds what serving would.
    fn tls(&self) -> Result<Option<Tls>, OptionsError> {
        let used = self.tls || self.quic_bind.is_some();
        match (used, &self.cert, &self.key) {
            (false, Some(_), _) => {
                invalid("cert", "a certificate is used only with tls or quic_bind")
            }
            (false, None, Some(_)) => invalid("key", "a key is used only with tls or quic_bind"),
            (_, None, None) if !self.tls => Ok(None),
            _ if !self.tls => self.certificate().map(|_| None),
            _ => self.certificate().map(Some),
        }
    }

    /// The relay's certificate, for TLS and QUIC: from `cert` and `key`, or self-signed,
    /// made now for `localhost` and the bind address's host.
    pub fn certificate(&self) -> Result<Tls, OptionsError> {
        let made = match (&self.cert, &self.key) {
            (Some(cert), Some(key)) => Tls::from_files(cert, key),
            (None, None) => {
                let host = springlock_net::certificate_host(&self.bind);
                let mut names = vec!["localhost".to_owned()];
                if !host.is_empty() && host != "localhost" {
                    names.push(host.to_owned());
                }
                Tls::self_signed(names)
            }
            (Some(_), None) => return invalid("key", "cert is given without key"),
            (None, Some(_)) => return invalid("cert", "key is given without cert"),
        };
        made.map_err(|e| OptionsError::Invalid {
            name: if matches!(e, TlsConfigError::Key(_)) {
                "key"
            } else {
                "cert"
            },
            problem: e.to_string(),
        })
    }
}

/// A count of ticks as a flag: at most `i64::MAX`, what a TOML integer holds.
fn ticks() -> clap::builder::RangedU64ValueParser<u64> {
    clap::value_parser!(u64).range(..=i64::MAX as u64)
}

fn invalid<T>(name: &'static str, problem: impl Into<String>) -> Result<T, OptionsError> {
    Err(OptionsError::Invalid {
        name,
        problem: problem.into(),
    })
}

/// The most forces a player may send a tick, beside a command of `command_bytes`, such that
/// the largest frame `max_players` can make still fits in what every client reads
/// (`DEFAULT_MAX_MESSAGE`).
fn most_forces_per_tick(max_players: u8, command_bytes: u16) -> u32 {
    use springlock_net::{DEFAULT_MAX_MESSAGE, encoded_len};
    // What one more force adds (over a thousand, so that a length prefix growing by a byte
    // is not counted as a force's), and what a player's entry and the frame cost besides
    // (the length prefixes of the message and of a player's forces grow by at most 8 bytes).
    let frame = |forces| largest_frame(1, forces, command_bytes);
    let per_force = (encoded_len(&frame(1001)) - encoded_len(&frame(1))) / 1000;
    let per_player = encoded_len(&frame(0)) + 8;
    let room = DEFAULT_MAX_MESSAGE / usize::from(max_players.max(1));
    (room.saturating_sub(per_player) / per_force) as u32
}

/// The largest frame `players` players sending `forces` forces and a command of
/// `command_bytes` each can make.
fn largest_frame(players: u8, forces: usize, command_bytes: u16) -> springlock_net::ServerMsg {
    use springlock_net::{Force, Input, NodeId, PlayerId, ServerMsg, Tick};
    let worst = Force {
        node: NodeId(u32::MAX),
        bits: [i64::MIN; 3],
    };
    ServerMsg::Frame {
        tick: Tick(u64::MAX),
        inputs: (0..players)
            .map(|p| {
                let input = Input {
                    forces: vec![worst; forces],
                    command: vec![u8::MAX; usize::from(command_bytes)],
                };
                (PlayerId(p), input)
            })
            .collect(),
    }
}

fn in_range<T: PartialOrd + std::fmt::Display>(
    name: &'static str,
    value: T,
    range: std::ops::RangeInclusive<T>,
) -> Result<(), OptionsError> {
    if range.contains(&value) {
        return Ok(());
    }
    let (lo, hi) = range.into_inner();
    invalid(name, format!("{value} is not within {lo} to {hi}"))
}

/// The options given as flags or `SPRINGLOCK_*` variables (a flag overrides its variable);
/// what is not given comes from the file or the defaults (`springlock-server config --print`
/// shows them). See [`ServerOptions`] for each.
#[derive(Clone, Debug, Default, clap::Args, Serialize)]
pub struct Overrides {
    /// Address the relay listens on.
    #[arg(long, env = "SPRINGLOCK_BIND")]
    #[serde(skip_serializing_if = "Option::is_none")]
    bind: Option<String>,
    /// Address of the admin HTTP endpoint (/metrics, /healthz, /readyz).
    #[arg(long, env = "SPRINGLOCK_ADMIN_BIND")]
    #[serde(skip_serializing_if = "Option::is_none")]
    admin_bind: Option<String>,
    /// Address of the WebSocket endpoint (browser players).
    #[arg(long, env = "SPRINGLOCK_WS_BIND")]
    #[serde(skip_serializing_if = "Option::is_none")]
    ws_bind: Option<String>,
    /// The secret tokens are minted from. Prefer the variable (flags show in `ps`) or
    /// --secret-file.
    #[arg(long, env = "SPRINGLOCK_SECRET", hide_env_values = true)]
    #[serde(skip_serializing_if = "Option::is_none")]
    secret: Option<Redacted<String>>,
    /// A file holding the secret.
    #[arg(long, env = "SPRINGLOCK_SECRET_FILE")]
    #[serde(skip_serializing_if = "Option::is_none")]
    secret_file: Option<PathBuf>,
    /// TLS on the TCP listener and the WebSocket endpoint (a self-signed certificate unless
    /// --cert and --key).
    #[arg(long, env = "SPRINGLOCK_TLS", num_args = 0..=1, default_missing_value = "true")]
    #[serde(skip_serializing_if = "Option::is_none")]
    tls: Option<bool>,
    /// Address of the QUIC endpoint (UDP).
    #[arg(long, env = "SPRINGLOCK_QUIC_BIND")]
    #[serde(skip_serializing_if = "Option::is_none")]
    quic_bind: Option<String>,
    /// QUIC players' inputs and frames as datagrams (true or false).
    #[arg(long, env = "SPRINGLOCK_QUIC_DATAGRAMS", num_args = 0..=1, default_missing_value = "true")]
    #[serde(skip_serializing_if = "Option::is_none")]
    quic_datagrams: Option<bool>,
    /// Earlier unacknowledged frames each frame datagram repeats.
    #[arg(long, env = "SPRINGLOCK_QUIC_REDUNDANCY")]
    #[serde(skip_serializing_if = "Option::is_none")]
    quic_redundancy: Option<u8>,
    /// The relay's certificate chain, PEM.
    #[arg(long, env = "SPRINGLOCK_CERT")]
    #[serde(skip_serializing_if = "Option::is_none")]
    cert: Option<PathBuf>,
    /// The certificate's private key, PEM.
    #[arg(long, env = "SPRINGLOCK_KEY")]
    #[serde(skip_serializing_if = "Option::is_none")]
    key: Option<PathBuf>,
    /// Ticks per second.
    #[arg(long, env = "SPRINGLOCK_TICK_RATE")]
    #[serde(skip_serializing_if = "Option::is_none")]
    tick_rate: Option<u16>,
    /// `auto` (from the players' round trips) or a number of ticks.
    #[arg(long, env = "SPRINGLOCK_INPUT_DELAY")]
    #[serde(skip_serializing_if = "Option::is_none")]
    input_delay: Option<String>,
    /// The least delay `auto` chooses, in ticks.
    #[arg(long, env = "SPRINGLOCK_MIN_INPUT_DELAY")]
    #[serde(skip_serializing_if = "Option::is_none")]
    min_input_delay: Option<u16>,
    /// The most delay `auto` chooses, in ticks.
    #[arg(long, env = "SPRINGLOCK_MAX_INPUT_DELAY")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_input_delay: Option<u16>,
    /// Slots per match.
    #[arg(long, env = "SPRINGLOCK_MAX_PLAYERS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_players: Option<u8>,
    /// Spectators a match admits at once.
    #[arg(long, env = "SPRINGLOCK_MAX_SPECTATORS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_spectators: Option<u8>,
    /// Players whose joining starts a match.
    #[arg(long, env = "SPRINGLOCK_START_PLAYERS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    start_players: Option<u8>,
    /// Largest force component accepted, in whole newtons.
    #[arg(long, env = "SPRINGLOCK_MAX_FORCE")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_force: Option<u32>,
    /// The most forces one player may send for one tick.
    #[arg(long, env = "SPRINGLOCK_MAX_FORCES_PER_TICK")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_forces_per_tick: Option<u32>,
    /// The longest command one player may send for one tick, in bytes.
    #[arg(long, env = "SPRINGLOCK_MAX_COMMAND_BYTES")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_command_bytes: Option<u16>,
    /// How far ahead of the next frame an input may be, in ticks.
    #[arg(long, env = "SPRINGLOCK_INPUT_WINDOW", value_parser = ticks())]
    #[serde(skip_serializing_if = "Option::is_none")]
    input_window: Option<u64>,
    /// End every match at this tick.
    #[arg(long, env = "SPRINGLOCK_TICK_LIMIT", value_parser = ticks())]
    #[serde(skip_serializing_if = "Option::is_none")]
    tick_limit: Option<u64>,
    /// How long a dropped player may take to rejoin its slot, e.g. 30s.
    #[arg(long, env = "SPRINGLOCK_REJOIN_GRACE", value_parser = humantime::parse_duration)]
    #[serde(skip_serializing_if = "Option::is_none", with = "humantime_serde")]
    rejoin_grace: Option<Duration>,
    /// Ticks between checkpoints; 0: none.
    #[arg(long, env = "SPRINGLOCK_CHECKPOINT_EVERY", value_parser = ticks())]
    #[serde(skip_serializing_if = "Option::is_none")]
    checkpoint_every: Option<u64>,
    /// Largest checkpoint or dump accepted, in MiB.
    #[arg(long, env = "SPRINGLOCK_MAX_SNAPSHOT_MIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_snapshot_mib: Option<u32>,
    /// MiB held in checkpoints and dumps across all matches.
    #[arg(long, env = "SPRINGLOCK_PAYLOAD_BUDGET_MIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    payload_budget_mib: Option<u32>,
    /// Largest message accepted from a client, in KiB.
    #[arg(long, env = "SPRINGLOCK_MAX_MESSAGE_KIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_message_kib: Option<u32>,
    /// Messages a client may send per tick on average.
    #[arg(long, env = "SPRINGLOCK_MESSAGES_PER_TICK")]
    #[serde(skip_serializing_if = "Option::is_none")]
    messages_per_tick: Option<u32>,
    /// Messages a second a client may send beyond that.
    #[arg(long, env = "SPRINGLOCK_MESSAGES_PER_SECOND")]
    #[serde(skip_serializing_if = "Option::is_none")]
    messages_per_second: Option<u32>,
    /// Seconds of that rate a client may send at once.
    #[arg(long, env = "SPRINGLOCK_MESSAGE_BURST_SECONDS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    message_burst_seconds: Option<u32>,
    /// Messages queued for a client before it is dropped as too slow.
    #[arg(long, env = "SPRINGLOCK_OUTBOX")]
    #[serde(skip_serializing_if = "Option::is_none")]
    outbox: Option<u32>,
    /// How long writes to a client may stay blocked before it is dropped.
    #[arg(long, env = "SPRINGLOCK_WRITE_TIMEOUT", value_parser = humantime::parse_duration)]
    #[serde(skip_serializing_if = "Option::is_none", with = "humantime_serde")]
    write_timeout: Option<Duration>,
    /// How long a new connection has to send its hello.
    #[arg(long, env = "SPRINGLOCK_HANDSHAKE_TIMEOUT", value_parser = humantime::parse_duration)]
    #[serde(skip_serializing_if = "Option::is_none", with = "humantime_serde")]
    handshake_timeout: Option<Duration>,
    /// How long a joined connection may send nothing before it counts as dropped, e.g. 10s.
    #[arg(long, env = "SPRINGLOCK_IDLE_TIMEOUT", value_parser = humantime::parse_duration)]
    #[serde(skip_serializing_if = "Option::is_none", with = "humantime_serde")]
    idle_timeout: Option<Duration>,
    /// Directory for replay files, one per match.
    #[arg(long, env = "SPRINGLOCK_REPLAY_DIR")]
    #[serde(skip_serializing_if = "Option::is_none")]
    replay_dir: Option<PathBuf>,
    /// Connections held at once.
    #[arg(long, env = "SPRINGLOCK_MAX_CONNECTIONS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    max_connections: Option<u32>,
    /// Connections one address may have in their handshake at once; 0: no limit.
    #[arg(long, env = "SPRINGLOCK_HANDSHAKES_PER_ADDRESS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    handshakes_per_address: Option<u32>,
    /// Time between statistics lines in the log; 0s: never.
    #[arg(long, env = "SPRINGLOCK_STATS_EVERY", value_parser = humantime::parse_duration)]
    #[serde(skip_serializing_if = "Option::is_none", with = "humantime_serde")]
    stats_every: Option<Duration>,
    /// Worker threads running matches; 0: one per core.
    #[arg(long, env = "SPRINGLOCK_THREADS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    threads: Option<u16>,
    /// How long an ended match's id is remembered.
    #[arg(long, env = "SPRINGLOCK_ENDED_KEPT", value_parser = humantime::parse_duration)]
    #[serde(skip_serializing_if = "Option::is_none", with = "humantime_serde")]
    ended_kept: Option<Duration>,
    /// How long running matches may go on after SIGTERM or Ctrl-C.
    #[arg(long, env = "SPRINGLOCK_DRAIN_TIMEOUT", value_parser = humantime::parse_duration)]
    #[serde(skip_serializing_if = "Option::is_none", with = "humantime_serde")]
    drain_timeout: Option<Duration>,
    /// `text` or `json`.
    #[arg(long, env = "SPRINGLOCK_LOG_FORMAT")]
    #[serde(skip_serializing_if = "Option::is_none")]
    log_format: Option<LogFormat>,
    /// Run as an Agones game server (the SDK sidecar's port from AGONES_SDK_GRPC_PORT).
    #[arg(long, env = "SPRINGLOCK_AGONES", num_args = 0..=1, default_missing_value = "true")]
    #[serde(skip_serializing_if = "Option::is_none")]
    agones: Option<bool>,
}

#[cfg(test)]
mod tests {
    use super::{largest_frame, most_forces_per_tick};
    use springlock_net::DEFAULT_MAX_MESSAGE;

    #[test]
    fn the_largest_frame_the_force_limit_allows_is_one_clients_read() {
        for (players, command) in [(1u8, 0), (8, 64), (8, 1024), (255, 0), (255, 1024)] {
            let most = most_forces_per_tick(players, command) as usize;
            let size = springlock_net::encoded_len(&largest_frame(players, most, command));
            assert!(size <= DEFAULT_MAX_MESSAGE, "{players} players: {size}");
            // And not far below it: the bound is not needlessly tight.
            assert!(
                size > DEFAULT_MAX_MESSAGE * 9 / 10,
                "{players} players: {size}"
            );
        }
    }
}
