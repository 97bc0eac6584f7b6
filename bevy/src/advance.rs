//! Each fixed step: the welcome awaited and the world built, then the lockstep updated and
//! what it did written as [`MatchEvent`]s.

use crate::springlock::Phase;
use crate::{MatchEvent, MatchStatus, Springlock, SpringlockPlugin, TickInput};
use bevy::ecs::message::MessageWriter;
use bevy::ecs::system::{Local, Res, ResMut};
use bevy::time::{Fixed, Time};
use springlock_net::{Event, Lockstep};

/// What the advance keeps between steps, for the match it is advancing.
#[derive(Default)]
pub(crate) struct Progress {
    /// The match ([`Springlock::generation`]): another one starts afresh.
    generation: Option<u64>,
    /// Whether its welcome has been reported.
    welcomed: bool,
    /// Its end, held until no frame is left to confirm.
    ends: Vec<MatchEvent>,
}

/// Advances the match one fixed step.
pub(crate) fn advance(
    mut springlock: Option<ResMut<Springlock>>,
    options: Res<SpringlockPlugin>,
    mut status: ResMut<MatchStatus>,
    mut input: ResMut<TickInput>,
    mut time: ResMut<Time<Fixed>>,
    mut events: MessageWriter<MatchEvent>,
    mut progress: Local<Progress>,
) {
    let Some(springlock) = springlock.as_mut() else {
        return;
    };
    if progress.generation != Some(springlock.generation()) {
        // A new match (a rejoin, say): nothing of the last one's stands.
        *progress = Progress {
            generation: Some(springlock.generation()),
            ..Progress::default()
        };
        *status = MatchStatus::default();
        *input = TickInput::default();
    }
    let phase = springlock.phase();
    if let Phase::Joining(session, _) = phase {
        let mut arrived = false;
        for event in session.poll() {
            match event {
                Event::Welcome(_) => arrived = true,
                other => note(MatchEvent::from_lockstep(other), &mut status, &mut events),
            }
        }
        if !arrived {
            return;
        }
        let Phase::Joining(session, build) = std::mem::replace(phase, Phase::Failed) else {
            unreachable!("joining");
        };
        let welcome = session.welcome().expect("welcomed").clone();
        match build(*session, &welcome) {
            Ok(lockstep) => *phase = Phase::Playing(Box::new(lockstep)),
            Err(why) => {
                let failed = MatchEvent::BuildFailed(format!("{why:#}"));
                return note(Some(failed), &mut status, &mut events);
            }
        }
    }
    let Phase::Playing(lockstep) = phase else {
        return;
    };
    if !progress.welcomed {
        progress.welcomed = true;
        welcomed(lockstep, &mut status, &mut time, &mut events);
    }
    for event in lockstep.update(options.max_steps) {
        match MatchEvent::from_lockstep(event) {
            Some(end) if end.is_final() => progress.ends.push(end),
            other => note(other, &mut status, &mut events),
        }
    }
    let confirmed = lockstep.confirmed_hashes();
    let idle = confirmed.is_empty();
    events.write_batch(
        confirmed
            .iter()
            .map(|&(tick, hash)| MatchEvent::TickConfirmed { tick, hash }),
    );
    // The end comes once no frame is left to confirm: a lost connection's too (the lockstep
    // holds back only the match's end).
    if idle {
        for end in std::mem::take(&mut progress.ends) {
            note(Some(end), &mut status, &mut events);
        }
    }
    status.refresh(lockstep);
}

/// The match's first step: [`MatchEvent::Welcomed`], what the welcome says, and the fixed
/// timestep at its tick rate.
fn welcomed(
    lockstep: &Lockstep,
    status: &mut MatchStatus,
    time: &mut Time<Fixed>,
    events: &mut MessageWriter<MatchEvent>,
) {
    let Some(welcome) = lockstep.session().welcome() else {
        return;
    };
    status.player = Some(welcome.player);
    status.role = Some(welcome.role);
    status.tick_rate = Some(welcome.tick_rate);
    status.players = welcome.roster.iter().map(|(p, _)| *p).collect();
    time.set_timestep_hz(f64::from(welcome.tick_rate.max(1)));
    events.write(MatchEvent::Welcomed(welcome.clone()));
}

/// Writes `event`, and keeps the roster, desync and end the status shows.
fn note(
    event: Option<MatchEvent>,
    status: &mut MatchStatus,
    events: &mut MessageWriter<MatchEvent>,
) {
    let Some(event) = event else {
        return;
    };
    match &event {
        MatchEvent::Other(Event::PlayerJoined(p, _) | Event::PlayerRejoined(p)) => {
            status.players.insert(*p);
        }
        MatchEvent::Other(Event::PlayerLeft(p)) => {
            status.players.remove(p);
        }
        MatchEvent::Desync(desync) => {
            status.desync.get_or_insert(desync.tick);
        }
        _ => {}
    }
    if event.is_final() {
        status.over = true;
    }
    events.write(event);
}
