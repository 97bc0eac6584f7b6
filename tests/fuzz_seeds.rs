//! The fuzz targets' seed corpora (`fuzz/corpus/<target>/seed-*`) are real traffic of the
//! current protocol and formats: every kind of message a match exchanges, a replay, a
//! snapshot and a dump. This test regenerates them and fails if a committed seed is stale;
//! `SPRINGLOCK_WRITE_SEEDS=1 cargo test --test fuzz_seeds` writes them anew.

use client_demo::arena::{self, Settings};
use springlock::net::{
    ClientCodec, ClientMsg, Dump, Force, NodeId, PROTOCOL_VERSION, PlayerId, ServerCodec,
    ServerMsg, Tick, Token, split,
};
use springlock_server::{Header, Match, MatchConfig, Out, ReplayWriter};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

/// Seeds by target, then by name.
type Seeds = BTreeMap<&'static str, BTreeMap<String, Vec<u8>>>;

fn framed_client(msg: ClientMsg) -> Vec<u8> {
    let mut bytes = bytes::BytesMut::new();
    ClientCodec::default()
        .encode(msg, &mut bytes)
        .expect("encodes");
    bytes.to_vec()
}

fn framed_server(msg: ServerMsg) -> Vec<u8> {
    let mut bytes = bytes::BytesMut::new();
    ServerCodec::default()
        .encode(msg, &mut bytes)
        .expect("encodes");
    bytes.to_vec()
}

/// A variant's name, from its debug form.
fn variant(msg: &impl std::fmt::Debug) -> String {
    let text = format!("{msg:?}");
    let end = text.find([' ', '(', '{']).unwrap_or(text.len());
    text[..end].to_lowercase()
}

fn client_messages() -> Vec<ClientMsg> {
    let expires = SystemTime::UNIX_EPOCH + Duration::from_secs(2_000_000_000);
    let token = Token::mint(b"secret", "seed-match", "alice", expires);
    let part = split(bytes::Bytes::from_static(b"a small snapshot")).remove(0);
    let push = Force {
        node: NodeId(3),
        bits: [1 << 32, -(1 << 31), 0],
    };
    vec![
        ClientMsg::Hello {
            protocol: PROTOCOL_VERSION,
            match_id: "seed-match".into(),
            token,
            settings: Settings { seed: 1, ships: 2 }.to_bytes(),
            rejoin: Some(PlayerId(1)),
        },
        ClientMsg::Input {
            tick: Tick(40),
            forces: vec![push],
            command: Vec::new(),
            hash: Some((Tick(37), 0x1234_5678_9abc_def0)),
        },
        ClientMsg::Hashes {
            first: Tick(10),
            hashes: vec![1, 2, 3, u64::MAX],
        },
        ClientMsg::Start,
        ClientMsg::Dump {
            tick: Tick(12),
            part: part.clone(),
        },
        ClientMsg::Checkpoint {
            tick: Tick(16),
            hash: 99,
            part,
        },
        ClientMsg::BadCheckpoint { tick: Tick(16) },
        ClientMsg::FetchDumps { tick: Tick(12) },
        ClientMsg::Pong { nonce: 7 },
        ClientMsg::Leave,
    ]
}

/// A short match played on the relay's state machine: joins, inputs (one late), slow pongs
/// that raise the input delay, a checkpoint, a desync and its dumps, a drop and a rejoin, a
/// late joiner disputing the checkpoint, the end. Returns what it sent and recorded.
fn played() -> (Vec<ServerMsg>, Vec<springlock_server::Record>) {
    let config = MatchConfig {
        start_players: 2,
        checkpoint_every: 4,
        ..MatchConfig::default()
    };
    let mut state = Match::new(config, b"settings".to_vec());
    let mut out = Vec::new();
    let (a, o) = state.join("a".into(), None).expect("joins");
    out.extend(o);
    let (b, o) = state.join("b".into(), None).expect("joins");
    out.extend(o);
    let push = vec![Force::new(
        NodeId(1),
        springlock::sim::Vec3::from_int(1, 0, 0),
    )];
    let mut now = Duration::ZERO;
    let mut pings = Vec::new();
    for t in 0..16u64 {
        for (p, forces) in [(a, push.clone()), (b, vec![])] {
            // b's hash of tick 9 differs; a's input for tick 3 comes late.
            let hash = t
                .checked_sub(1)
                .map(|h| (Tick(h), h + u64::from(p == b && h == 9)));
            let tick = Tick(if p == a && t == 3 { 1 } else { t + 1 });
            out.extend(state.handle(
                p,
                ClientMsg::Input {
                    tick,
                    forces,
                    command: Vec::new(),
                    hash,
                },
            ));
        }
        now += Duration::from_millis(100);
        state.set_now(now);
        let o = state.tick();
        for msg in &o {
            if let Out::Send(springlock_server::To::One(p), ServerMsg::Ping { nonce, .. }) = msg {
                pings.push((*p, *nonce));
            }
        }
        out.extend(o);
        // Pongs a tick later: a round trip of 100 ms, more than the delay allows.
        for (p, nonce) in pings.drain(..) {
            out.extend(state.handle(p, ClientMsg::Pong { nonce }));
        }
        let asked = out.iter().find_map(|o| match o {
            Out::Send(_, ServerMsg::CheckpointRequest { tick }) => Some(*tick),
            _ => None,
        });
        if let Some(tick) = asked.filter(|_| state.checkpoint().is_none()) {
            for part in split(bytes::Bytes::from_static(b"checkpoint bytes")) {
                let msg = ClientMsg::Checkpoint {
                    tick,
                    hash: tick.0,
                    part,
                };
                out.extend(state.handle(a, msg));
                out.extend(state.handle(
                    b,
                    ClientMsg::Hashes {
                        first: tick,
                        hashes: vec![tick.0],
                    },
                ));
            }
        }
        let dumps = out.iter().filter_map(|o| match o {
            Out::Send(springlock_server::To::One(p), ServerMsg::DumpRequest { tick }) => {
                Some((*p, *tick))
            }
            _ => None,
        });
        let dumps: Vec<_> = dumps.collect();
        for (p, tick) in dumps {
            if state.dumps(tick).all(|(q, _)| q != p) {
                for part in split(bytes::Bytes::from_static(b"dump bytes")) {
                    out.extend(state.handle(p, ClientMsg::Dump { tick, part }));
                }
            }
        }
    }
    out.extend(state.handle(a, ClientMsg::FetchDumps { tick: Tick(9) }));
    out.extend(state.drop_player(b));
    out.extend(state.join("b".into(), Some(b)).expect("rejoins").1);
    let (c, o) = state.join("c".into(), None).expect("joins late");
    out.extend(o);
    if let Some(tick) = state.checkpoint() {
        out.extend(state.handle(c, ClientMsg::BadCheckpoint { tick }));
    }
    out.extend(state.shut_down());
    // What this short match does not happen to send.
    let mut sent = vec![
        ServerMsg::Closing(springlock::net::CloseReason::MatchFull),
        ServerMsg::InputDelay {
            from: Tick(20),
            delay: 9,
        },
        ServerMsg::Fallback {
            checkpoint: Some(Tick(4)),
        },
        ServerMsg::Rejected(springlock::net::Rejection::NoDumpRequested { tick: Tick(3) }),
    ];
    let mut records = Vec::new();
    for o in out {
        match o {
            Out::Send(_, msg) => sent.push(msg),
            Out::Record(r) => records.push(r),
            Out::Close(_) | Out::Silent(_) => {}
        }
    }
    (sent, records)
}

fn seeds() -> Seeds {
    let mut seeds = Seeds::new();
    // client_msg reads its first byte as where the stream is cut in two reads.
    let clients = seeds.entry("client_msg").or_default();
    for msg in client_messages() {
        let mut seed = vec![2];
        let name = format!("seed-{}", variant(&msg));
        seed.extend(framed_client(msg));
        clients.insert(name, seed);
    }
    let (sent, records) = played();
    let servers = seeds.entry("server_msg").or_default();
    for msg in sent {
        servers
            .entry(format!("seed-{}", variant(&msg)))
            .or_insert_with(|| framed_server(msg));
    }
    let header = Header {
        protocol: PROTOCOL_VERSION,
        match_id: "seed-match".into(),
        settings: b"settings".to_vec(),
        tick_rate: 30,
        input_delay: 3,
    };
    let mut replay = Vec::new();
    let mut writer = ReplayWriter::new(&mut replay, header).expect("writes");
    for r in records {
        writer.append(r).expect("writes");
    }
    drop(writer);
    seeds
        .entry("replay")
        .or_default()
        .insert("seed-match".into(), replay);

    let mut sim = arena::build(&Settings { seed: 3, ships: 1 }, 30)
        .expect("builds")
        .sim;
    sim.step();
    let mut snapshot = vec![0];
    snapshot.extend(sim.snapshot().to_bytes());
    let trace = sim.step_traced();
    let mut dump = vec![1];
    dump.extend(
        Dump {
            snapshot: sim.snapshot(),
            trace,
        }
        .to_bytes(),
    );
    let engine = seeds.entry("snapshot").or_default();
    engine.insert("seed-arena".into(), snapshot);
    engine.insert("seed-dump".into(), dump);
    seeds
}

#[test]
fn the_committed_seed_corpora_are_current() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let write = std::env::var_os("SPRINGLOCK_WRITE_SEEDS").is_some();
    let seeds = seeds();
    assert_eq!(
        seeds["server_msg"].len(),
        18,
        "one seed per server message: {:?}",
        seeds["server_msg"].keys()
    );
    for (target, files) in &seeds {
        let dir = root.join(target);
        if write {
            std::fs::create_dir_all(&dir).expect("creates the corpus");
            for entry in std::fs::read_dir(&dir).expect("lists the corpus") {
                let path = entry.expect("an entry").path();
                let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
                if name.starts_with("seed-") {
                    std::fs::remove_file(&path).expect("removes a stale seed");
                }
            }
        }
        for (name, bytes) in files {
            let path = dir.join(name);
            if write {
                std::fs::write(&path, bytes).expect("writes the seed");
            }
            let committed = std::fs::read(&path).unwrap_or_default();
            assert!(
                committed == *bytes,
                "{} is stale or missing: run SPRINGLOCK_WRITE_SEEDS=1 cargo test --test fuzz_seeds",
                path.display()
            );
        }
        let committed = std::fs::read_dir(&dir)
            .expect("the corpus exists")
            .filter(|e| {
                let name = e.as_ref().map(|e| e.file_name()).unwrap_or_default();
                name.to_string_lossy().starts_with("seed-")
            });
        assert_eq!(
            committed.count(),
            files.len(),
            "{} holds stale seeds",
            dir.display()
        );
    }
}
