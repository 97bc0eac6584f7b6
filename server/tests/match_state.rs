//! The match state machine, driven directly: frames, late inputs, desyncs, rejoins, limits.

use bytes::Bytes;
use springlock_net::{
    ClientMsg, CloseReason, Desync, EndReason, Force, Input, NodeId, PlayerId, Rejection,
    ServerMsg, Tick,
};
use springlock_server::{Match, MatchConfig, Out, Phase, Record, To};

fn config(start_players: u8) -> MatchConfig {
    MatchConfig {
        start_players,
        rejoin_grace: 10,
        tick_limit: Some(1000),
        ..MatchConfig::default()
    }
}

fn push(node: u32, x: i64) -> Force {
    Force {
        node: NodeId(node),
        bits: [x, 0, 0],
    }
}

/// The messages in `out` for `to`.
fn sent(out: &[Out], to: To) -> Vec<ServerMsg> {
    out.iter()
        .filter_map(|o| match o {
            Out::Send(t, m) if *t == to => Some(m.clone()),
            _ => None,
        })
        .collect()
}

fn frame(out: &[Out]) -> (Tick, Vec<(PlayerId, Input)>) {
    match &sent(out, To::All)[..] {
        [ServerMsg::Frame { tick, inputs }, ..] => (*tick, inputs.clone()),
        other => panic!("no frame in {other:?}"),
    }
}

/// A whole dump of `tick` in one part.
fn dump(tick: Tick, bytes: &[u8]) -> ClientMsg {
    let part = springlock_net::split(Bytes::copy_from_slice(bytes)).remove(0);
    ClientMsg::Dump { tick, part }
}

fn input(
    state: &mut Match,
    player: PlayerId,
    tick: Tick,
    forces: Vec<Force>,
    hash: Option<(Tick, u64)>,
) -> Vec<Out> {
    state.handle(
        player,
        ClientMsg::Input {
            tick,
            forces,
            command: Vec::new(),
            hash,
        },
    )
}

fn match_of(n: u8) -> (Match, Vec<PlayerId>) {
    let mut state = Match::new(config(n), b"scenario".to_vec());
    let ids = (0..n)
        .map(|i| state.join(format!("p{i}"), None).unwrap().0)
        .collect();
    (state, ids)
}

#[test]
fn the_match_starts_when_enough_players_join_and_frames_carry_sorted_inputs() {
    let mut state = Match::new(config(2), vec![]);
    let (a, _) = state.join("a".into(), None).unwrap();
    assert!(state.tick().is_empty(), "no frames before the match starts");
    let (b, out) = state.join("b".into(), None).unwrap();
    assert!(
        matches!(&sent(&out, To::One(b))[0], ServerMsg::Welcome(w) if w.roster.len() == 2 && w.player == b)
    );
    assert_eq!(
        sent(&out, To::AllBut(b)),
        [ServerMsg::PlayerJoined(b, "b".into())]
    );
    assert!(state.phase() == Phase::Running);
    input(&mut state, b, Tick(1), vec![push(7, 5)], None);
    input(&mut state, a, Tick(1), vec![push(3, -5)], None);
    assert_eq!(frame(&state.tick()), (Tick(0), vec![]));
    assert_eq!(
        frame(&state.tick()),
        (
            Tick(1),
            vec![(a, vec![push(3, -5)].into()), (b, vec![push(7, 5)].into())]
        )
    );
}

#[test]
fn a_late_input_moves_to_the_next_open_tick_and_the_sender_is_told() {
    let (mut state, p) = match_of(2);
    for _ in 0..5 {
        state.tick();
    }
    let out = input(&mut state, p[1], Tick(2), vec![push(1, 1)], None);
    assert_eq!(
        sent(&out, To::One(p[1])),
        [ServerMsg::InputMoved {
            requested: Tick(2),
            scheduled: Tick(5)
        }]
    );
    assert_eq!(
        frame(&state.tick()),
        (Tick(5), vec![(p[1], vec![push(1, 1)].into())])
    );
}

/// A player's command travels in the frame beside its forces, one per player per tick: a
/// second one moved onto a tick that holds one is rejected, and so is one over the limit.
#[test]
fn commands_ride_in_frames_one_per_player_per_tick_within_the_limit() {
    let (mut state, p) = match_of(2);
    let command = |player, tick, bytes: &[u8], forces| {
        let command = bytes.to_vec();
        let msg = ClientMsg::Input {
            tick,
            forces,
            command,
            hash: None,
        };
        (player, msg)
    };
    for _ in 0..5 {
        state.tick();
    }
    // A command alone is an input; a late one moves like forces do.
    let (who, msg) = command(p[0], Tick(6), b"fire", vec![]);
    assert!(state.handle(who, msg).is_empty());
    let (who, msg) = command(p[1], Tick(3), b"brace", vec![push(1, 1)]);
    let moved = state.handle(who, msg);
    assert!(matches!(
        &sent(&moved, To::One(p[1]))[..],
        [ServerMsg::InputMoved { .. }]
    ));
    // p1's second command for tick 5 is refused whole; forces alone still add up.
    let (who, msg) = command(p[1], Tick(2), b"again", vec![push(2, 2)]);
    let taken = state.handle(who, msg);
    let tick = Tick(5);
    assert_eq!(
        sent(&taken, To::One(p[1])),
        [ServerMsg::Rejected(Rejection::CommandTaken { tick })]
    );
    let (who, msg) = command(p[1], Tick(5), b"", vec![push(3, 3)]);
    assert!(state.handle(who, msg).is_empty());
    let long = vec![0; 65];
    let (who, msg) = command(p[0], Tick(7), &long, vec![]);
    let refused = state.handle(who, msg);
    let (len, max, tick) = (65, 64, Tick(7));
    assert_eq!(
        sent(&refused, To::One(p[0])),
        [ServerMsg::Rejected(Rejection::CommandTooLong {
            tick,
            len,
            max
        })]
    );
    let brace = Input {
        forces: vec![push(1, 1), push(3, 3)],
        command: b"brace".to_vec(),
    };
    assert_eq!(frame(&state.tick()), (Tick(5), vec![(p[1], brace)]));
    let fire = Input {
        forces: vec![],
        command: b"fire".to_vec(),
    };
    assert_eq!(frame(&state.tick()), (Tick(6), vec![(p[0], fire)]));
    assert_eq!(
        frame(&state.tick()),
        (Tick(7), vec![]),
        "the long one dropped"
    );
}

/// A match of `n` players at tick 4 in which each has reported its hash of tick 2, p1's
/// unlike the others'; with what each report returned, in player order.
fn desync_at_tick_2(n: u8) -> (Match, Vec<PlayerId>, Vec<Vec<Out>>) {
    let (mut state, p) = match_of(n);
    for _ in 0..4 {
        state.tick();
    }
    let outs = p
        .iter()
        .enumerate()
        .map(|(i, &player)| {
            let hash = if i == 1 { 0xbad } else { 0x600d };
            input(&mut state, player, Tick(4), vec![], Some((Tick(2), hash)))
        })
        .collect();
    (state, p, outs)
}

#[test]
fn the_minority_is_named_on_a_desync_and_both_sides_are_asked_for_dumps() {
    let (mut state, p, outs) = desync_at_tick_2(3);
    for (i, out) in outs.into_iter().enumerate() {
        if i < 2 {
            assert!(sent(&out, To::All).is_empty(), "not every hash is in yet");
        } else {
            assert_eq!(
                sent(&out, To::All),
                [ServerMsg::Desync(Desync {
                    tick: Tick(2),
                    groups: vec![vec![p[0], p[2]], vec![p[1]]],
                })]
            );
            assert_eq!(
                sent(&out, To::One(p[0])),
                [ServerMsg::DumpRequest { tick: Tick(2) }]
            );
            assert_eq!(
                sent(&out, To::One(p[1])),
                [ServerMsg::DumpRequest { tick: Tick(2) }]
            );
        }
    }
    assert_eq!(state.desync(), Some(Tick(2)));
    state.handle(p[0], dump(Tick(2), &[1, 2]));
    state.handle(p[1], dump(Tick(2), &[3]));
    let fetched = sent(
        &state.handle(p[2], ClientMsg::FetchDumps { tick: Tick(2) }),
        To::One(p[2]),
    );
    assert_eq!(fetched.len(), 2);
    assert!(matches!(
        &state.handle(p[0], dump(Tick(3), &[]))[..],
        [Out::Send(
            To::One(_),
            ServerMsg::Rejected(Rejection::NoDumpRequested { tick: Tick(3) })
        )]
    ));
}

#[test]
fn only_the_players_asked_upload_dumps_and_each_name_fetches_them_once() {
    let (mut state, p, _) = desync_at_tick_2(4);
    // Dumps are asked of p0 (for the majority) and p1; p2 is in the majority too.
    assert_eq!(state.desync(), Some(Tick(2)));
    assert_eq!(
        sent(&state.handle(p[2], dump(Tick(2), &[9])), To::One(p[2])),
        [ServerMsg::Rejected(Rejection::NoDumpRequested {
            tick: Tick(2)
        })]
    );
    state.handle(p[0], dump(Tick(2), &[1, 2]));
    state.handle(p[1], dump(Tick(2), &[3]));
    let held: Vec<PlayerId> = state.dumps(Tick(2)).map(|(from, _)| from).collect();
    assert_eq!(held, [p[0], p[1]], "p2's dump was not kept");
    let fetch = || ClientMsg::FetchDumps { tick: Tick(2) };
    assert_eq!(sent(&state.handle(p[3], fetch()), To::One(p[3])).len(), 2);
    assert!(
        sent(&state.handle(p[3], fetch()), To::One(p[3])).is_empty(),
        "asking again queues no copies"
    );
    state.drop_player(p[3]);
    state.join("p3".into(), Some(p[3])).unwrap();
    assert!(
        sent(&state.handle(p[3], fetch()), To::One(p[3])).is_empty(),
        "rejoining buys no copies either"
    );
    // An asked player who leaves for good frees its slot; a newcomer in it was asked nothing.
    let (mut state, p) = match_of(2);
    state.tick();
    input(&mut state, p[0], Tick(1), vec![], Some((Tick(0), 1)));
    input(&mut state, p[1], Tick(1), vec![], Some((Tick(0), 2)));
    assert_eq!(state.desync(), Some(Tick(0)));
    state.handle(p[1], ClientMsg::Leave);
    let (newcomer, _) = state.join("later".into(), None).unwrap();
    assert_eq!(newcomer, p[1], "the slot is reused");
    assert_eq!(
        sent(
            &state.handle(newcomer, dump(Tick(0), &[7])),
            To::One(newcomer)
        ),
        [ServerMsg::Rejected(Rejection::NoDumpRequested {
            tick: Tick(0)
        })]
    );
}

#[test]
fn agreeing_hashes_raise_nothing() {
    let (mut state, p) = match_of(3);
    state.tick();
    for &player in &p {
        let out = input(&mut state, player, Tick(1), vec![], Some((Tick(0), 42)));
        assert!(
            out.iter()
                .all(|o| matches!(o, Out::Record(Record::Hash(..))))
        );
    }
    assert_eq!(state.desync(), None);
}

#[test]
fn a_match_told_to_keep_no_records_makes_none_and_plays_the_same() {
    let play = |recording: bool| {
        let mut state = Match::new(config(2), vec![]);
        state.set_recording(recording);
        let mut out = Vec::new();
        let mut p = Vec::new();
        for name in ["a", "b"] {
            let (id, joined) = state.join(name.into(), None).unwrap();
            p.push(id);
            out.extend(joined);
        }
        out.extend(state.tick());
        out.extend(input(
            &mut state,
            p[0],
            Tick(2),
            vec![push(1, 2)],
            Some((Tick(0), 5)),
        ));
        out.extend(input(&mut state, p[1], Tick(2), vec![], Some((Tick(0), 6))));
        out.extend(state.tick());
        out.extend(state.tick());
        out.extend(state.handle(p[1], ClientMsg::Leave));
        out
    };
    let (kept, spared) = (play(true), play(false));
    let is_record = |o: &Out| matches!(o, Out::Record(_));
    assert_eq!(
        kept.iter().filter(|o| is_record(o)).count(),
        2 + 3 + 2 + 1 + 1,
        "joins, frames, hashes, the desync and the departure: {kept:?}"
    );
    assert!(!spared.iter().any(is_record), "{spared:?}");
    let sends: Vec<&Out> = kept.iter().filter(|o| !is_record(o)).collect();
    assert_eq!(sends, spared.iter().collect::<Vec<_>>());
}

#[test]
fn a_dropped_player_rejoins_its_slot_within_the_grace_period_and_catches_up() {
    let (mut state, p) = match_of(2);
    state.tick();
    let out = state.drop_player(p[1]);
    assert_eq!(sent(&out, To::AllBut(p[1])), [ServerMsg::PlayerLeft(p[1])]);
    for _ in 0..3 {
        state.tick();
    }
    assert_eq!(
        state.join("p0".into(), None).unwrap_err(),
        CloseReason::NameTaken,
        "p0 never left"
    );
    assert_eq!(
        state.join("x".into(), Some(p[1])).unwrap_err(),
        CloseReason::NotYourSlot,
        "p1's slot is p1's"
    );
    let (back, out) = state.join("p1".into(), Some(p[1])).unwrap();
    assert_eq!(back, p[1]);
    let to_him = sent(&out, To::One(back));
    assert!(matches!(to_him[0], ServerMsg::Welcome(ref w) if w.next_tick == Tick(4)));
    assert_eq!(
        to_him.len(),
        1 + 4,
        "the welcome, then every frame since tick 0"
    );
    assert_eq!(
        sent(&out, To::AllBut(back)),
        [ServerMsg::PlayerRejoined(back)]
    );
}

#[test]
fn after_the_grace_period_the_slot_is_gone() {
    let (mut state, p) = match_of(3);
    state.drop_player(p[2]);
    for _ in 0..12 {
        state.tick();
    }
    assert_eq!(
        state.join("p2".into(), Some(p[2])).unwrap_err(),
        CloseReason::NoSuchSlot
    );
}

#[test]
fn a_late_joiner_receives_every_frame_so_far() {
    let (mut state, _) = match_of(2);
    for _ in 0..7 {
        state.tick();
    }
    let (late, out) = state.join("late".into(), None).unwrap();
    let frames = sent(&out, To::One(late))
        .into_iter()
        .filter(|m| matches!(m, ServerMsg::Frame { .. }))
        .count();
    assert_eq!(frames, 7);
}

#[test]
fn hostile_inputs_are_refused_and_the_match_goes_on() {
    let (mut state, p) = match_of(2);
    let too_strong = push(1, MatchConfig::default().max_force_bits + 1);
    let rejections = |out: Vec<Out>| -> Vec<Rejection> {
        sent(&out, To::One(p[0]))
            .into_iter()
            .filter_map(|m| match m {
                ServerMsg::Rejected(r) => Some(r),
                _ => None,
            })
            .collect()
    };
    let max_bits = MatchConfig::default().max_force_bits;
    assert_eq!(
        rejections(input(&mut state, p[0], Tick(1), vec![too_strong], None)),
        [Rejection::ForceTooLarge {
            node: NodeId(1),
            max_bits
        }]
    );
    assert_eq!(
        rejections(input(&mut state, p[0], Tick(1), vec![push(1, 1); 65], None)),
        [Rejection::TooManyForces {
            tick: Tick(1),
            max: 64
        }]
    );
    assert_eq!(
        rejections(input(
            &mut state,
            p[0],
            Tick(1_000_000),
            vec![push(1, 1)],
            None
        )),
        [Rejection::BeyondWindow {
            tick: Tick(1_000_000),
            next_tick: Tick(0),
            window: 300
        }]
    );
    let future_hash = Some((Tick(u64::MAX), 1));
    assert_eq!(
        rejections(input(&mut state, p[0], Tick(u64::MAX), vec![], future_hash)),
        [],
        "a hash of the future is ignored"
    );
    assert_eq!(
        rejections(state.handle(
            p[0],
            springlock_net::ClientMsg::Hello {
                protocol: 2,
                match_id: "m".into(),
                token: springlock_net::Token::mint_for(b"s", "m", "p0", Default::default()),
                settings: vec![],
                rejoin: None,
            }
        )),
        [Rejection::AlreadyJoined]
    );
    input(&mut state, p[1], Tick(0), vec![push(2, 2)], None);
    assert_eq!(
        frame(&state.tick()),
        (Tick(0), vec![(p[1], vec![push(2, 2)].into())]),
        "only the valid input"
    );
}

#[test]
fn the_match_ends_at_its_tick_limit_or_when_everyone_leaves() {
    let mut state = Match::new(
        MatchConfig {
            tick_limit: Some(3),
            start_players: 1,
            ..MatchConfig::default()
        },
        vec![],
    );
    let (p, _) = state.join("solo".into(), None).unwrap();
    state.tick();
    state.tick();
    let out = state.tick();
    assert!(sent(&out, To::All).contains(&ServerMsg::MatchEnded(EndReason::TickLimit)));
    assert!(out.contains(&Out::Close(p)));
    assert!(state.phase() == Phase::Ended && state.tick().is_empty());
    assert_eq!(
        state.join("late".into(), None).unwrap_err(),
        CloseReason::MatchOver
    );

    let (mut state, ids) = match_of(2);
    state.handle(ids[0], ClientMsg::Leave);
    let out = state.handle(ids[1], ClientMsg::Leave);
    assert!(state.phase() == Phase::Ended && out.contains(&Out::Close(ids[1])));
}

#[test]
fn a_full_match_refuses_newcomers() {
    let mut state = Match::new(
        MatchConfig {
            max_players: 2,
            ..config(2)
        },
        vec![],
    );
    state.join("a".into(), None).unwrap();
    state.join("b".into(), None).unwrap();
    assert_eq!(
        state.join("c".into(), None).unwrap_err(),
        CloseReason::MatchFull
    );
}

/// Runs the clock of `state` (at `now`) for `ticks` ticks; what it said.
fn ticks(state: &mut Match, ticks: u64) -> Vec<Out> {
    (0..ticks).flat_map(|_| state.tick()).collect()
}

/// The pings in `out` for `player`: `(nonce, rtt_us)`.
fn pings(out: &[Out], player: PlayerId) -> Vec<(u64, Option<u32>)> {
    let sent = sent(out, To::One(player)).into_iter();
    let pings = sent.filter_map(|m| match m {
        ServerMsg::Ping { nonce, rtt_us } => Some((nonce, rtt_us)),
        _ => None,
    });
    pings.collect()
}

#[test]
fn pings_measure_round_trips_and_tell_each_player_its_own() {
    let (mut state, p) = match_of(2);
    let ms = std::time::Duration::from_millis;
    state.set_now(ms(1000));
    let out = ticks(&mut state, 15);
    let first = pings(&out, p[0]);
    assert_eq!(
        first,
        [(0, None)],
        "one ping per half second (15 ticks at 30 Hz)"
    );
    assert_eq!(pings(&out, p[1]), first);
    state.set_now(ms(1080));
    assert!(state.handle(p[0], ClientMsg::Pong { nonce: 0 }).is_empty());
    state.set_now(ms(1020));
    state.handle(p[1], ClientMsg::Pong { nonce: 0 });
    state.handle(p[1], ClientMsg::Pong { nonce: 77 });
    let out = ticks(&mut state, 15);
    assert_eq!(pings(&out, p[0]), [(1, Some(80_000))]);
    assert_eq!(
        pings(&out, p[1]),
        [(1, Some(80_000))],
        "time never goes back; an unknown nonce is ignored"
    );
}

#[test]
fn each_players_auto_delay_follows_its_own_round_trip_announced_ahead_and_recorded() {
    let (mut state, p) = match_of(2);
    let ms = std::time::Duration::from_millis;
    assert_eq!(state.input_delay(p[1], Tick(0)), 3);
    let mut now = ms(0);
    let mut announced = Vec::new();
    for round in 0..6u64 {
        state.set_now(now);
        let out = ticks(&mut state, 15);
        assert!(
            !sent(&out, To::All)
                .iter()
                .any(|m| matches!(m, ServerMsg::InputDelay { .. })),
            "a player's delay is its own"
        );
        let said: Vec<(Tick, u16)> = sent(&out, To::One(p[1]))
            .into_iter()
            .filter_map(|m| match m {
                ServerMsg::InputDelay { from, delay } => Some((from, delay)),
                _ => None,
            })
            .collect();
        let recorded: Vec<(Tick, u16)> = out
            .iter()
            .filter_map(|o| match o {
                Out::Record(Record::InputDelay(who, from, delay)) if *who == p[1] => {
                    Some((*from, *delay))
                }
                _ => None,
            })
            .collect();
        assert_eq!(said, recorded, "every change is recorded for the replay");
        announced.extend(said);
        // Player 0 answers after 20 ms, player 1 after 300 ms.
        for (player, trip) in [(p[0], 20), (p[1], 300)] {
            state.set_now(now + ms(trip));
            state.handle(player, ClientMsg::Pong { nonce: round });
        }
        now += ms(500);
    }
    // 300 ms at 30 Hz is 9 ticks, plus the deviation of the first sample.
    let (from, delay) = *announced.last().expect("a change was announced");
    assert!((9..=30).contains(&delay), "{announced:?}");
    assert!(from > Tick(15), "announced for a later tick: {announced:?}");
    assert_eq!(state.input_delay(p[1], from), delay);
    let fast = state.input_delay(p[0], from);
    assert!(fast <= 3, "the fast player is not held back: {fast}");
    assert!(
        announced.windows(2).all(|w| w[0].0 < w[1].0),
        "{announced:?}"
    );
}

#[test]
fn a_player_who_left_is_not_listened_to() {
    let (mut state, p) = match_of(3);
    let out = state.handle(p[2], ClientMsg::Leave);
    assert!(out.contains(&Out::Close(p[2])));
    assert_eq!(sent(&out, To::AllBut(p[2])), [ServerMsg::PlayerLeft(p[2])]);
    assert!(state.handle(p[2], ClientMsg::Pong { nonce: 0 }).is_empty());
    assert!(
        input(&mut state, p[2], Tick(1), vec![push(1, 1)], None).is_empty(),
        "no input from a player who left"
    );
    assert_eq!(
        state.join("p2".into(), Some(p[2])).unwrap_err(),
        CloseReason::NoSuchSlot,
        "leaving is for good"
    );
    state.tick();
    assert_eq!(frame(&state.tick()), (Tick(1), vec![]));
}

#[test]
fn start_begins_a_waiting_match_and_the_recipients_of_a_message_are_whom_it_names() {
    let mut state = Match::new(config(3), vec![]);
    let (a, _) = state.join("a".into(), None).unwrap();
    assert_eq!(state.phase(), Phase::Waiting);
    assert!(state.handle(a, ClientMsg::Start).is_empty());
    assert_eq!(state.phase(), Phase::Running);
    assert_eq!(frame(&state.tick()).0, Tick(0));
    let (b, c) = (PlayerId(1), PlayerId(2));
    assert!(To::All.includes(a) && To::All.includes(b));
    assert!(To::One(b).includes(b) && !To::One(b).includes(c));
    assert!(To::AllBut(b).includes(c) && !To::AllBut(b).includes(b));
}

#[test]
fn two_players_who_disagree_are_both_named_with_no_majority() {
    let (mut state, p) = match_of(2);
    state.tick();
    state.tick();
    input(&mut state, p[0], Tick(3), vec![], Some((Tick(1), 0xa)));
    let out = input(&mut state, p[1], Tick(3), vec![], Some((Tick(1), 0xb)));
    let [ServerMsg::Desync(desync)] = &sent(&out, To::All)[..] else {
        panic!("one desync announced: {out:?}");
    };
    assert!(!desync.has_majority());
    assert_eq!(desync.disagreeing(), [p[0], p[1]], "both named");
    assert!(out.contains(&Out::Record(Record::Desync(Tick(1), vec![p[0], p[1]]))));
    for &player in &p {
        let asked = sent(&out, To::One(player));
        assert_eq!(asked, [ServerMsg::DumpRequest { tick: Tick(1) }]);
    }
}

#[test]
fn a_run_of_hashes_is_judged_tick_by_tick_and_hostile_runs_are_harmless() {
    let (mut state, p) = match_of(2);
    for _ in 0..10 {
        state.tick();
    }
    let run = |first: u64, hashes: Vec<u64>| ClientMsg::Hashes {
        first: Tick(first),
        hashes,
    };
    state.handle(p[0], run(2, vec![7, 7, 7, 7]));
    let out = state.handle(p[1], run(2, vec![7, 7, 9, 7]));
    let [ServerMsg::Desync(desync)] = &sent(&out, To::All)[..] else {
        panic!("the third tick of the run differs: {out:?}");
    };
    assert_eq!(desync.tick, Tick(4));
    let too_many = state.handle(p[0], run(0, vec![0; 513]));
    assert_eq!(
        sent(&too_many, To::One(p[0])),
        [ServerMsg::Rejected(Rejection::TooManyHashes { max: 512 })]
    );
    let near_the_end = state.handle(p[0], run(u64::MAX - 2, vec![1; 512]));
    assert!(
        near_the_end.is_empty(),
        "hashes of ticks to come are ignored"
    );
}

#[test]
fn spectators_watch_from_their_own_seats_send_nothing_and_are_capped() {
    let mut state = Match::new(
        MatchConfig {
            max_players: 2,
            max_spectators: 2,
            ..config(2)
        },
        vec![],
    );
    let (a, _) = state.join("a".into(), None).unwrap();
    let (s, out) = state.watch("watcher".into()).unwrap();
    assert_eq!(s, PlayerId(2), "after the players' slots");
    let welcome = sent(&out, To::One(s));
    assert!(
        matches!(&welcome[0], ServerMsg::Welcome(w) if w.role == springlock_net::Role::Spectator && w.roster.len() == 1)
    );
    assert!(
        sent(&out, To::AllBut(s)).is_empty(),
        "players are not told of spectators"
    );
    assert_eq!(
        state.phase(),
        Phase::Waiting,
        "a spectator does not start the match"
    );
    assert_eq!(
        state.watch("a".into()).unwrap_err(),
        CloseReason::NameTaken,
        "names are unique across roles"
    );
    state.watch("w2".into()).unwrap();
    assert_eq!(
        state.watch("w3".into()).unwrap_err(),
        CloseReason::SpectatorsFull
    );
    let (b, _) = state.join("b".into(), None).unwrap();
    assert_eq!(state.phase(), Phase::Running);
    assert_eq!((state.connected(), state.spectators()), (2, 2));
    let out = input(&mut state, s, Tick(3), vec![push(1, 1)], None);
    assert_eq!(
        sent(&out, To::One(s)),
        [ServerMsg::Rejected(Rejection::Spectating)]
    );
    let frame_out = state.tick();
    assert_eq!(
        frame(&frame_out).1,
        vec![],
        "no spectator input reached a frame"
    );
    for msg in [ClientMsg::Start, dump(Tick(0), b"x")] {
        let out = state.handle(s, msg);
        assert_eq!(
            sent(&out, To::One(s)),
            [ServerMsg::Rejected(Rejection::Spectating)]
        );
    }
    // A spectator's hash never decides a tick: only the players' do.
    let hashes = |first, hashes| ClientMsg::Hashes { first, hashes };
    assert!(state.handle(s, hashes(Tick(0), vec![5])).is_empty());
    state.handle(a, hashes(Tick(0), vec![7]));
    let out = state.handle(b, hashes(Tick(0), vec![7]));
    assert_eq!(
        sent(&out, To::One(s)),
        [ServerMsg::Desync(Desync {
            tick: Tick(0),
            groups: vec![vec![a, b], vec![s]]
        })],
        "the spectator alone is told"
    );
    assert!(sent(&out, To::All).is_empty() && state.desync().is_none());
    // A spectator whose checkpoint does not restore is sent away; its seat is free again.
    let out = state.handle(s, ClientMsg::BadCheckpoint { tick: Tick(0) });
    assert!(out.contains(&Out::Close(s)));
    assert_eq!(state.spectators(), 1);
    assert_eq!(state.watch("w4".into()).unwrap().0, s);
    // A dropped spectator leaves at once: no slot is kept, nobody is told.
    let out = state.drop_player(s);
    assert!(out.is_empty());
    assert_eq!(state.spectators(), 1);
}

/// Found by the soak: a match whose players all left before it started (or whose only join
/// was refused) waited, and was held, for ever. It now ends after the rejoin grace.
#[test]
fn a_match_nobody_is_in_before_it_starts_ends_after_the_rejoin_grace() {
    let mut state = Match::new(config(2), vec![]);
    let (a, _) = state.join("a".into(), None).unwrap();
    state.drop_player(a);
    // The grace is 10 ticks at 30 Hz: the one-second minimum applies.
    let at = |state: &mut Match, ms: u64| {
        state.set_now(std::time::Duration::from_millis(ms));
        state.tick()
    };
    assert!(at(&mut state, 0).is_empty());
    assert!(at(&mut state, 900).is_empty());
    state.join("a".into(), None).unwrap();
    assert!(at(&mut state, 1500).is_empty(), "back in time: it waits on");
    state.drop_player(a);
    assert!(at(&mut state, 2000).is_empty());
    assert!(at(&mut state, 2900).is_empty());
    let out = at(&mut state, 3000);
    assert_eq!(
        sent(&out, To::All),
        [ServerMsg::MatchEnded(EndReason::EveryoneLeft)]
    );
    assert_eq!(state.phase(), Phase::Ended);
}

/// Found by the `match_state` fuzz target: an input refused for too many forces still left an
/// empty entry for its player in the tick's frame.
#[test]
fn an_input_refused_for_too_many_forces_leaves_nothing_in_the_frame() {
    let (mut state, ids) = match_of(2);
    let many: Vec<Force> = (0..65).map(|n| push(n, 1)).collect();
    let out = input(&mut state, ids[0], Tick(0), many, None);
    assert!(matches!(
        &sent(&out, To::One(ids[0]))[..],
        [ServerMsg::Rejected(Rejection::TooManyForces { .. })]
    ));
    input(&mut state, ids[1], Tick(0), vec![push(1, 1)], None);
    assert_eq!(
        frame(&state.tick()),
        (Tick(0), vec![(ids[1], vec![push(1, 1)].into())])
    );
}

/// A match of `n` players that takes a checkpoint every 10 ticks.
fn checkpointing_match_of(n: u8) -> (Match, Vec<PlayerId>) {
    let config = MatchConfig {
        checkpoint_every: 10,
        ..config(n)
    };
    let mut state = Match::new(config, b"scenario".to_vec());
    let ids = (0..n)
        .map(|i| state.join(format!("p{i}"), None).unwrap().0)
        .collect();
    (state, ids)
}

/// Ticks to the next due checkpoint, has its uploader send it, and `voters` report its hash:
/// the checkpoint is then kept (with the hash the tick's number gives it).
fn take_checkpoint(state: &mut Match, voters: &[PlayerId]) -> Tick {
    let (tick, uploader) = loop {
        let out = state.tick();
        let asked = out.iter().find_map(|o| match o {
            Out::Send(To::One(p), ServerMsg::CheckpointRequest { tick }) => Some((*tick, *p)),
            _ => None,
        });
        if let Some(asked) = asked {
            break asked;
        }
    };
    let hash = 1000 + tick.0;
    let part = springlock_net::split(Bytes::from_static(b"snapshot")).remove(0);
    state.handle(uploader, ClientMsg::Checkpoint { tick, hash, part });
    for &p in voters {
        state.handle(
            p,
            ClientMsg::Hashes {
                first: tick,
                hashes: vec![hash],
            },
        );
    }
    assert_eq!(state.checkpoint(), Some(tick), "the checkpoint was kept");
    tick
}

/// The tick of the checkpoint sent in `out` to `player`, if any.
fn checkpoint_sent(out: &[Out], player: PlayerId) -> Option<Tick> {
    sent(out, To::One(player)).iter().find_map(|m| match m {
        ServerMsg::Checkpoint { tick, .. } => Some(*tick),
        _ => None,
    })
}

fn refused_and_closed(out: &[Out], player: PlayerId) -> bool {
    let refused =
        sent(out, To::One(player)).contains(&ServerMsg::Closing(CloseReason::Unavailable));
    refused && out.contains(&Out::Close(player))
}

#[test]
fn a_dispute_of_a_checkpoint_never_sent_sends_the_reporter_away_and_discards_nothing() {
    let (mut state, p) = checkpointing_match_of(2);
    take_checkpoint(&mut state, &p);
    let newest = take_checkpoint(&mut state, &p);
    let (hostile, out) = state.join("hostile".into(), None).unwrap();
    assert_eq!(checkpoint_sent(&out, hostile), Some(newest));
    // It names the older checkpoint, which it was never sent.
    let out = state.handle(hostile, ClientMsg::BadCheckpoint { tick: Tick(9) });
    assert!(refused_and_closed(&out, hostile), "{out:?}");
    assert!(
        !out.iter()
            .any(|o| matches!(o, Out::Send(To::All, ServerMsg::CheckpointDisputed { .. }))),
        "nothing was discarded: {out:?}"
    );
    assert_eq!(
        sent(&out, To::AllBut(hostile)),
        [ServerMsg::PlayerLeft(hostile)]
    );
    assert!(
        !state.is_connected(hostile),
        "it left the match, not only its connection"
    );
    assert_eq!(state.checkpoint(), Some(newest));
    // No ghost: an honest joiner is admitted, and the next checkpoint needs only the
    // players who are there.
    let (honest, out) = state.join("honest".into(), None).unwrap();
    assert_eq!(checkpoint_sent(&out, honest), Some(newest));
    let next = take_checkpoint(&mut state, &[p[0], p[1], honest]);
    assert!(next > newest);
}

#[test]
fn a_name_disputes_once_per_match_and_only_the_checkpoint_it_was_sent() {
    let (mut state, p) = checkpointing_match_of(2);
    let older = take_checkpoint(&mut state, &p);
    let newest = take_checkpoint(&mut state, &p);
    let (joiner, _) = state.join("joiner".into(), None).unwrap();
    let out = state.handle(joiner, ClientMsg::BadCheckpoint { tick: newest });
    let to_joiner = sent(&out, To::One(joiner));
    assert_eq!(
        to_joiner[0],
        ServerMsg::Fallback {
            checkpoint: Some(older)
        }
    );
    assert_eq!(checkpoint_sent(&out, joiner), Some(older));
    assert_eq!(state.checkpoint(), Some(older));
    // Rejoining does not buy another dispute.
    state.drop_player(joiner);
    let (again, out) = state.join("joiner".into(), Some(joiner)).unwrap();
    assert_eq!(checkpoint_sent(&out, again), Some(older));
    let out = state.handle(again, ClientMsg::BadCheckpoint { tick: older });
    assert!(refused_and_closed(&out, again), "{out:?}");
    assert_eq!(
        state.checkpoint(),
        Some(older),
        "the older checkpoint stays"
    );
}

#[test]
fn a_disputed_only_checkpoint_falls_back_to_tick_zero() {
    let (mut state, p) = checkpointing_match_of(2);
    let first = take_checkpoint(&mut state, &p);
    let (joiner, _) = state.join("joiner".into(), None).unwrap();
    let out = state.handle(joiner, ClientMsg::BadCheckpoint { tick: first });
    let to_joiner = sent(&out, To::One(joiner));
    assert_eq!(to_joiner[0], ServerMsg::Fallback { checkpoint: None });
    let frames = to_joiner
        .iter()
        .filter(|m| matches!(m, ServerMsg::Frame { .. }))
        .count();
    assert_eq!(
        frames as u64,
        state.next_tick().0,
        "every frame from tick 0"
    );
    assert!(state.is_connected(joiner));
}

#[test]
fn judging_and_checkpoints_go_on_after_a_desync_without_the_minority() {
    let (mut state, p) = checkpointing_match_of(3);
    for _ in 0..4 {
        state.tick();
    }
    for (i, &player) in p.iter().enumerate() {
        let hash = if i == 1 { 0xbad } else { 0x600d };
        state.handle(
            player,
            ClientMsg::Hashes {
                first: Tick(2),
                hashes: vec![hash],
            },
        );
    }
    assert_eq!(state.desync(), Some(Tick(2)));
    // p1's hashes no longer count: the majority confirms the next checkpoint alone.
    let tick = take_checkpoint(&mut state, &[p[0], p[2]]);
    assert_eq!(tick, Tick(9));
    let out = state.handle(
        p[1],
        ClientMsg::Hashes {
            first: Tick(9),
            hashes: vec![1],
        },
    );
    assert!(
        out.is_empty(),
        "a desynced player's reports are not judged: {out:?}"
    );
}

#[test]
fn a_player_who_reports_no_hashes_stops_being_waited_for_and_is_named() {
    let config = MatchConfig {
        checkpoint_every: 10,
        hash_silence: 20,
        ..config(2)
    };
    let mut state = Match::new(config, vec![]);
    let (a, _) = state.join("a".into(), None).unwrap();
    let (quiet, _) = state.join("quiet".into(), None).unwrap();
    let mut silent = Vec::new();
    for _ in 0..35 {
        let out = state.tick();
        silent.extend(out.iter().filter_map(|o| match o {
            Out::Silent(p) => Some(*p),
            _ => None,
        }));
        let last = Tick(state.next_tick().0 - 1);
        state.handle(
            a,
            ClientMsg::Hashes {
                first: last,
                hashes: vec![7],
            },
        );
    }
    assert_eq!(silent, [quiet], "named once, and only the silent one");
    take_checkpoint(&mut state, &[a]);
}

#[test]
fn a_spectator_locks_no_player_out_and_keeps_no_unstarted_match_alive() {
    let mut state = Match::new(config(2), vec![]);
    let (watcher, _) = state.watch("alice".into()).unwrap();
    let (alice, out) = state
        .join("alice".into(), None)
        .expect("a player's name is hers");
    assert_eq!(
        sent(&out, To::One(watcher)),
        [ServerMsg::Closing(CloseReason::NameTaken)],
        "the spectator under her name is sent away"
    );
    assert!(out.contains(&Out::Close(watcher)) && !state.is_connected(watcher));
    assert!(state.is_connected(alice));
    assert_eq!(
        state.watch("alice".into()).unwrap_err(),
        CloseReason::NameTaken
    );
    state.watch("bob".into()).unwrap();
    state.handle(alice, ClientMsg::Leave);
    // Only a spectator is left: the match still ends after the grace (one second here).
    state.set_now(std::time::Duration::ZERO);
    assert!(state.tick().is_empty());
    state.set_now(std::time::Duration::from_millis(1000));
    let out = state.tick();
    assert_eq!(
        sent(&out, To::All),
        [ServerMsg::MatchEnded(EndReason::EveryoneLeft)]
    );
}

#[test]
fn a_dump_goes_to_all_its_watchers_as_one_message_per_part() {
    let (mut state, p, _) = desync_at_tick_2(4);
    let fetch = ClientMsg::FetchDumps { tick: Tick(2) };
    for &watcher in &p[1..] {
        assert!(
            state.handle(watcher, fetch.clone()).is_empty(),
            "no dump yet"
        );
    }
    let big = vec![5u8; 3 * springlock_net::MAX_PART];
    let mut out = Vec::new();
    for part in springlock_net::split(Bytes::from(big)) {
        out.extend(state.handle(
            p[0],
            ClientMsg::Dump {
                tick: Tick(2),
                part,
            },
        ));
    }
    let watchers = To::Some(p[1..].to_vec());
    assert_eq!(out.len(), 3, "{out:?}");
    assert!(
        out.iter()
            .all(|o| matches!(o, Out::Send(to, ServerMsg::Dump { .. }) if *to == watchers))
    );
    assert!(watchers.includes(p[2]) && !watchers.includes(p[0]));
}

/// Found by review: a join that sent away the spectator under its name and was then refused
/// (the match full) left the spectator's connection open with no seat behind it.
#[test]
fn a_refused_join_leaves_the_spectator_under_its_name_watching() {
    let (mut state, _) = match_of(2);
    let (watcher, _) = state.watch("late".into()).unwrap();
    for i in 2..8 {
        state.join(format!("p{i}"), None).unwrap();
    }
    assert_eq!(
        state.join("late".into(), None).unwrap_err(),
        CloseReason::MatchFull
    );
    assert!(state.is_connected(watcher), "the spectator still watches");
}

#[test]
fn a_tie_after_the_first_desync_is_not_recorded_again_every_tick() {
    let (mut state, p) = match_of(2);
    for _ in 0..6 {
        state.tick();
    }
    let mut desyncs = 0;
    for tick in 0..5 {
        for (i, &player) in p.iter().enumerate() {
            let hashes = vec![i as u64];
            let out = state.handle(
                player,
                ClientMsg::Hashes {
                    first: Tick(tick),
                    hashes,
                },
            );
            let recorded = out
                .iter()
                .filter(|o| matches!(o, Out::Record(Record::Desync(..))));
            desyncs += recorded.count();
        }
    }
    assert_eq!(state.desync(), Some(Tick(0)));
    assert_eq!(desyncs, 1, "the tie recorded once");
}

/// A rejoin naming its own slot while the relay still holds that player's connection (a
/// half-open link the player gave up on) takes the slot over: welcomed again, the others
/// told of a rejoin, and the match goes on, even when that player is the only one.
#[test]
fn a_rejoin_naming_its_own_held_slot_takes_it_over() {
    let (mut state, p) = match_of(1);
    state.tick();
    state.tick();
    let (id, out) = state.join("p0".into(), Some(p[0])).unwrap();
    assert_eq!(id, p[0]);
    let to_it = sent(&out, To::One(p[0]));
    assert!(
        matches!(to_it.first(), Some(ServerMsg::Welcome(_))),
        "{to_it:?}"
    );
    assert_eq!(
        sent(&out, To::AllBut(p[0])),
        [ServerMsg::PlayerRejoined(p[0])]
    );
    assert_eq!(state.phase(), Phase::Running);
    assert_eq!(frame(&state.tick()).0, Tick(2));
    assert_eq!(
        state.join("p0".into(), None).unwrap_err(),
        CloseReason::NameTaken,
        "without naming its slot, a second connection is refused"
    );
}

/// While a match waits for its players, the relay pings those present twice a second, as
/// it does once the match runs: what keeps their silence timers quiet.
#[test]
fn players_waiting_for_the_start_are_pinged() {
    let mut state = Match::new(config(3), b"scenario".to_vec());
    let (a, _) = state.join("a".into(), None).unwrap();
    let pings = (0..30)
        .flat_map(|_| state.tick())
        .filter(|o| matches!(o, Out::Send(To::One(p), ServerMsg::Ping { .. }) if *p == a))
        .count();
    assert_eq!(state.phase(), Phase::Waiting);
    assert_eq!(pings, 2, "30 ticks at 30 Hz: a second");
}

/// Only a player the match found in a desync's minority may resync, and only once.
#[test]
fn a_resync_is_for_the_minority_once() {
    let (mut state, p) = match_of(2);
    state.tick();
    let refused = |out: &[Out], who| {
        sent(out, To::One(who)) == [ServerMsg::Rejected(Rejection::CannotResync)]
    };
    let out = state.handle(p[0], ClientMsg::Resync);
    assert!(refused(&out, p[0]), "not desynced: {out:?}");
}
