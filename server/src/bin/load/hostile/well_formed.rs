//! The hostile kinds that hold valid tokens and send well-formed messages in a hostile order:
//! each sets its situation up in a match of its own and says what became of it.

use super::*;

/// [`Hostile::Disputer`].
pub(super) async fn disputer(at: &Scene<'_>) -> String {
    let mut tasks = JoinSet::new();
    let keep = Play::default();
    let a = at.player(&mut tasks, "keeper-a", Role::Player, keep).await;
    let b = at.player(&mut tasks, "keeper-b", Role::Player, keep).await;
    let (a, b) = match (a, b) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => return not_admitted(e),
    };
    // The keepers start the match, then agree on every hash and upload what is asked.
    a.start();
    // Two checkpoints asked for, and a few ticks for their hashes to confirm them.
    let requests = || {
        let mut all = a.requests();
        all.extend(b.requests());
        all.sort();
        all
    };
    let confirmed = wait_for(Duration::from_secs(20), || {
        let asked = requests();
        let tick = a.tick().min(b.tick());
        asked.len() >= 2 && asked.last().is_some_and(|t| tick >= t.0 + 5) || a.end().is_some()
    })
    .await;
    if let Some(end) = a.end().or(b.end()) {
        return if end == "match over" {
            end
        } else {
            "stalled".to_owned()
        };
    }
    if !confirmed {
        return "no checkpoint".to_owned();
    }
    let (mut c, welcome) = match at.join("disputer", Role::Player, None, None).await {
        Ok(joined) => joined,
        Err(e) => return not_admitted(e),
    };
    let slot = welcome.player;
    let Some(sent) = welcome.checkpoint else {
        return "no checkpoint".to_owned();
    };
    // One it was not sent: the older checkpoint (or, failing one, tick 0).
    let older = requests()
        .into_iter()
        .rev()
        .find(|&t| t < sent)
        .unwrap_or(Tick(0));
    let mut answers = Vec::new();
    let _ = c.send(ClientMsg::BadCheckpoint { tick: older }).await;
    answers.push((true, answer(&mut c).await));
    drop(c);
    // Back into its slot, and the same again.
    match at.join("disputer", Role::Player, Some(slot), None).await {
        Ok((mut c, _)) => {
            let _ = c.send(ClientMsg::BadCheckpoint { tick: older }).await;
            answers.push((true, answer(&mut c).await));
        }
        Err(e) => return not_admitted(e),
    }
    // Back again: the checkpoint it was sent (its one dispute), then the fallback's.
    let again = at.join("disputer", Role::Player, Some(slot), None).await;
    if let Err(e) = &again {
        return not_admitted(e.clone());
    }
    if let Ok((mut c, welcome)) = again
        && let Some(sent) = welcome.checkpoint
    {
        let _ = c.send(ClientMsg::BadCheckpoint { tick: sent }).await;
        let first = answer(&mut c).await;
        let fallback = match first {
            Answer::Fallback(Some(tick)) => Some(tick),
            _ => None,
        };
        answers.push((false, first));
        if let Some(tick) = fallback {
            let _ = c.send(ClientMsg::BadCheckpoint { tick }).await;
            answers.push((true, answer(&mut c).await));
        }
    }
    if let Err(outcome) = goes_on(&[&a, &b], Duration::from_millis(1500)).await {
        return outcome;
    }
    // A dispute that should have been refused and was not: tolerated.
    let refusable = answers.iter().filter(|(refuse, _)| *refuse);
    if refusable
        .clone()
        .any(|(_, a)| matches!(a, Answer::Fallback(_) | Answer::Open))
    {
        return "tolerated".to_owned();
    }
    for (_, a) in &answers {
        match a {
            Answer::Refused(r) if r != "Unavailable" => return format!("refused {r}"),
            Answer::Closed => return "closed".to_owned(),
            _ => {}
        }
    }
    "refused Unavailable".to_owned()
}

/// The outcome of an attempt whose situation could not be set up: a connection it needed
/// was refused (or closed) as it joined.
pub(super) fn not_admitted(outcome: String) -> String {
    format!("not admitted: {outcome}")
}

/// [`Hostile::DumpFanout`]; counts each watcher under `DumpFanout/watcher`.
pub(super) async fn dump_fanout(at: &Scene<'_>, tally: &Tally) -> String {
    let mut tasks = JoinSet::new();
    let dumper = Play {
        dumps: true,
        ..Play::default()
    };
    let a = at
        .player(&mut tasks, "dumper-a", Role::Player, dumper)
        .await;
    let wrong = Play {
        hashes: Hashing::WrongAt(DESYNC_AT),
        ..dumper
    };
    let b = at.player(&mut tasks, "dumper-b", Role::Player, wrong).await;
    let (a, b) = match (a, b) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => return not_admitted(e),
    };
    // Watchers: spectators while the match admits them, then players.
    let watch = Play {
        fetch: Some(WATCH_DUMP),
        ..Play::default()
    };
    let mut watchers = Vec::new();
    let mut role = Role::Spectator;
    while watchers.len() < WATCHERS {
        let name = format!("watcher-{}", watchers.len());
        match at.player(&mut tasks, &name, role, watch).await {
            Ok(seen) => watchers.push(seen),
            Err(e) if role == Role::Spectator && e == "refused SpectatorsFull" => {
                role = Role::Player
            }
            Err(_) => break,
        }
    }
    // Everyone is in: the match starts.
    a.start();
    let desynced = wait_for(Duration::from_secs(10), || {
        a.desync().is_some() || a.end().is_some()
    })
    .await;
    if let Some(end) = a.end().or(b.end()) {
        return if end == "match over" {
            end
        } else {
            "closed".to_owned()
        };
    }
    if !desynced {
        return "no desync".to_owned();
    }
    let expected = 2;
    let uploaded = || a.uploaded.load(Ordering::Relaxed) + b.uploaded.load(Ordering::Relaxed);
    let _ = wait_for(Duration::from_secs(30), || {
        let ended = |s: &Arc<Seen>| s.end().is_some();
        let done = |s: &Arc<Seen>| ended(s) || s.dumps.load(Ordering::Relaxed) >= expected;
        (watchers.iter().all(done) && uploaded() >= expected) || ended(&a) || ended(&b)
    })
    .await;
    for w in &watchers {
        let outcome = if w.dumps.load(Ordering::Relaxed) >= expected {
            "fed".to_owned()
        } else {
            w.end().unwrap_or_else(|| "starved".to_owned())
        };
        tally.hostile("DumpFanout/watcher", &outcome);
    }
    let uploaded = uploaded();
    let rejected: Vec<String> = [&a, &b]
        .iter()
        .flat_map(|s| s.rejected.lock().expect("not poisoned").clone())
        .collect();
    match a.end().or(b.end()) {
        Some(end) => end,
        None if !rejected.is_empty() => format!("rejected {}", rejected.join(" ")),
        None if uploaded < expected => "no upload".to_owned(),
        None => "tolerated".to_owned(),
    }
}

/// [`Hostile::SilentHashes`], [`Hostile::HashSpam`] and [`Hostile::SlowPongs`]: the hostile
/// player and an honest companion in a match of their own, for [`HOLD`].
pub(super) async fn beside_a_companion(which: Hostile, at: &Scene<'_>, tally: &Tally) -> String {
    let hostile = match which {
        Hostile::SilentHashes => Play {
            hashes: Hashing::Never,
            ..Play::default()
        },
        Hostile::HashSpam => Play {
            spam: true,
            ..Play::default()
        },
        _ => Play {
            pong_after: Duration::from_secs(1),
            ..Play::default()
        },
    };
    let mut tasks = JoinSet::new();
    let companion = Play::default();
    let h = at
        .player(&mut tasks, "hostile", Role::Player, hostile)
        .await;
    let h = match h {
        Ok(h) => h,
        Err(e) => return not_admitted(e),
    };
    let k = match at
        .player(&mut tasks, "companion", Role::Player, companion)
        .await
    {
        Ok(k) => k,
        Err(e) => return not_admitted(e),
    };
    k.start();
    // It plays for HOLD, the last 2 s of which show whether the match goes on.
    let watch = Duration::from_secs(2);
    let _ = wait_for(HOLD - watch, || h.end().is_some() || k.end().is_some()).await;
    let going = goes_on(&[&k], watch).await;
    if which == Hostile::SlowPongs {
        for (whose, seen) in [("companion's", &k), ("own", &h)] {
            let delay = seen.max_delay.load(Ordering::Relaxed);
            tally.hostile(
                &format!("SlowPongs/{whose} input delay"),
                &delay.to_string(),
            );
        }
    }
    if which == Hostile::SilentHashes {
        let checkpoint = match at.join("late-watcher", Role::Spectator, None, None).await {
            Ok((_, welcome)) => match welcome.checkpoint {
                Some(_) => "some",
                None => "none",
            },
            Err(_) => "not admitted",
        };
        tally.hostile("SilentHashes/checkpoint", checkpoint);
    }
    if let Err(outcome) = going {
        return outcome;
    }
    if k.desync().is_some() || h.desync().is_some() {
        return "desync".to_owned();
    }
    h.end().unwrap_or_else(|| "tolerated".to_owned())
}

/// [`Hostile::NameThief`].
pub(super) async fn name_thief(at: &Scene<'_>) -> String {
    let mut tasks = JoinSet::new();
    // A player keeps the match alive (a spectator alone does not).
    let k = match at
        .player(&mut tasks, "keeper", Role::Player, Play::default())
        .await
    {
        Ok(k) => k,
        Err(e) => return not_admitted(e),
    };
    let (mut thief, _) = match at.join("victim", Role::Spectator, None, None).await {
        Ok(joined) => joined,
        Err(e) => return not_admitted(e),
    };
    let victim = at
        .player(&mut tasks, "victim", Role::Player, Play::default())
        .await;
    let thief_answer = answer(&mut thief).await;
    let victim = match victim {
        Ok(v) => v,
        Err(e) if e == "refused NameTaken" => return "locked out".to_owned(),
        Err(e) => return not_admitted(e),
    };
    // The name is the player's now: a spectator under it is refused at once.
    let again = at.join("victim", Role::Spectator, None, None).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    if victim.end().is_some() || k.end().is_some() {
        return "locked out".to_owned();
    }
    match (thief_answer, again) {
        (Answer::Open | Answer::Fallback(_), _) | (_, Ok(_)) => "tolerated".to_owned(),
        (Answer::Closed, _) => "closed".to_owned(),
        (Answer::Refused(r), _) if r != "NameTaken" => format!("refused {r}"),
        (_, Err(e)) => e,
    }
}
