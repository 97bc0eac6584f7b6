//! Replay files read back exactly, and a file cut anywhere (a crash mid-write) reads up to
//! its last whole record.

use springlock_net::{Force, Input, NodeId, PlayerId, Tick};
use springlock_server::{
    Header, REPLAY_FORMAT, REPLAY_MAGIC, Record, Replay, ReplayError, ReplayWriter,
    replay_file_name,
};

fn header() -> Header {
    Header {
        protocol: 1,
        match_id: "m".into(),
        settings: vec![1, 2, 3],
        tick_rate: 30,
        input_delay: 3,
    }
}

fn records() -> Vec<Record> {
    let push = Force {
        node: NodeId(4),
        bits: [1 << 32, -5, 0],
    };
    vec![
        Record::Joined(PlayerId(0), "a".into()),
        Record::Frame(Tick(0), vec![]),
        Record::Frame(Tick(1), vec![(PlayerId(0), vec![push].into())]),
        Record::Frame(
            Tick(2),
            vec![(
                PlayerId(1),
                Input {
                    forces: vec![],
                    command: b"brace".to_vec(),
                },
            )],
        ),
        Record::Hash(Tick(0), PlayerId(0), 0xfeed),
        Record::Desync(Tick(0), vec![PlayerId(1)]),
        Record::Left(PlayerId(0)),
    ]
}

fn written() -> Vec<u8> {
    // Tests run in parallel: each call writes its own file.
    static CALLS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path =
        std::env::temp_dir().join(format!("springlock-replay-test-{}-{n}", std::process::id()));
    let (mut w, path) = ReplayWriter::create(&path, header()).unwrap();
    for r in records() {
        w.append(r).unwrap();
    }
    w.flush().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(path);
    bytes
}

/// Found by the `replay` fuzz target: a 45-byte file whose header claimed a 3.5 GB string
/// made the reader reserve it (an abort of `springlock-demo replay`). Now it is corrupt.
#[test]
fn a_hostile_length_inside_a_replay_does_not_allocate() {
    let mut file = b"SPRINGLOCK-RPLY\n".to_vec();
    file.extend_from_slice(&REPLAY_FORMAT.to_le_bytes());
    file.extend_from_slice(&[
        0x0f, 0x01, 0x00, 0x00, 0xfc, 0x00, 0xcf, 0xcf, 0xcf, 0xcf, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x29, 0x37, 0x37, 0xc3, 0x35, 0x00, 0x00, 0x00, 0x0a,
    ]);
    assert!(matches!(Replay::parse(&file), Err(ReplayError::Corrupt(_))));
}

/// A match id used again once its end is forgotten starts a new replay beside the old one.
#[test]
fn a_replay_never_overwrites_another() {
    let dir = std::env::temp_dir().join(format!("springlock-replays-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(replay_file_name("again"));
    let (mut first, at) = ReplayWriter::create(&path, header()).unwrap();
    assert_eq!(at, path);
    first.append(Record::Left(PlayerId(3))).unwrap();
    first.flush().unwrap();
    let before = std::fs::read(&path).unwrap();
    let (mut second, numbered) = ReplayWriter::create(&path, header()).unwrap();
    second.flush().unwrap();
    let (_, third) = ReplayWriter::create(&path, header()).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "the first replay is intact"
    );
    let name = |p: &std::path::Path| p.file_name().unwrap().to_string_lossy().into_owned();
    let stem = name(&path).trim_end_matches(".replay").to_owned();
    assert_eq!(name(&numbered), format!("{stem}.1.replay"));
    assert_eq!(name(&third), format!("{stem}.2.replay"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_replay_reads_back_exactly() {
    let bytes = written();
    assert!(bytes.starts_with(REPLAY_MAGIC));
    assert_eq!(bytes[16..20], REPLAY_FORMAT.to_le_bytes());
    let replay = Replay::parse(&bytes).unwrap();
    assert_eq!(
        (replay.header, replay.records, replay.truncated),
        (header(), records(), false)
    );
}

#[test]
fn a_file_cut_anywhere_reads_up_to_its_last_whole_record() {
    let bytes = written();
    let all = records();
    let mut seen_partial = false;
    for cut in 0..bytes.len() {
        match Replay::parse(&bytes[..cut]) {
            Ok(replay) => {
                assert_eq!(
                    replay.records[..],
                    all[..replay.records.len()],
                    "cut at {cut}"
                );
                seen_partial |= replay.truncated;
            }
            Err(ReplayError::NotAReplay | ReplayError::NoHeader) => {
                assert!(cut < 40, "cut at {cut} lost the header")
            }
            Err(e) => panic!("cut at {cut}: {e}"),
        }
    }
    assert!(seen_partial);
}

#[test]
fn other_files_are_not_replays() {
    assert!(matches!(
        Replay::parse(b"hello"),
        Err(ReplayError::NotAReplay)
    ));
    let mut wrong = written();
    wrong[16] = 9;
    assert!(matches!(
        Replay::parse(&wrong),
        Err(ReplayError::Format { found: 9 })
    ));
    let mut garbled = written();
    let last = garbled.len() - 3;
    garbled[last] = 0xff;
    garbled[last - 1] = 0xff;
    assert!(
        Replay::parse(&garbled).is_err() || Replay::parse(&garbled).unwrap().records != records()
    );
}

#[test]
fn replay_file_names_are_safe_and_tell_ids_apart() {
    let a = replay_file_name("../../etc/passwd");
    assert!(
        a.ends_with(".replay") && !a.contains('/') && !a.contains(".."),
        "{a}"
    );
    assert!(a.starts_with("______etc_passwd-"), "{a}");
    assert_ne!(replay_file_name("a/b"), replay_file_name("a_b"));
    assert_eq!(replay_file_name("arena-42"), replay_file_name("arena-42"));
}
