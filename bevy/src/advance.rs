//! Each fixed step: the welcome awaited and the world built, then the lockstep updated and
//! what it did written as [`MatchEvent`]s.

use crate::springlock::Phase;
use crate::{MatchEvent, MatchStatus, Springlock, SpringlockPlugin};
use bevy::ecs::change_detection::DetectChanges;
use bevy::ecs::message::MessageWriter;
use bevy::ecs::system::{Res, ResMut};
use bevy::time::{Fixed, Time};
use springlock_net::{Event, Lockstep, Tick};

/// Advances the match one fixed step.
pub(crate) fn advance(
    mut springlock: Option<ResMut<Springlock>>,
    options: Res<SpringlockPlugin>,
    mut status: ResMut<MatchStatus>,
    mut time: ResMut<Time<Fixed>>,
    mut events: MessageWriter<MatchEvent>,
) {
    let Some(springlock) = springlock.as_mut() else {
        return;
    };
    if springlock.is_added() {
        // A new match (a rejoin, say): nothing of the last one's status stands.
        *status = MatchStatus::default();
    }
    let phase = springlock.phase();
    if let Phase::Joining(session, _) = phase {
        let polled = session.poll();
        let mut welcomed = false;
        for event in polled {
            match event {
                Event::Welcome(_) => welcomed = true,
                other => note(MatchEvent::from_lockstep(other), &mut status, &mut events),
            }
        }
        if !welcomed {
            return;
        }
        let Phase::Joining(session, build) = std::mem::replace(phase, Phase::Failed) else {
            unreachable!("joining");
        };
        let welcome = session.welcome().expect("welcomed").clone();
        match build(*session, &welcome) {
            Ok(lockstep) => {
                *phase = Phase::Playing(Box::new(lockstep));
                events.write(MatchEvent::Welcomed(welcome));
            }
            Err(why) => {
                status.over = true;
                events.write(MatchEvent::BuildFailed(format!("{why:#}")));
                return;
            }
        }
    }
    let Phase::Playing(lockstep) = phase else {
        return;
    };
    if status.player.is_none() {
        welcomed(lockstep, &mut status, &mut time);
    }
    let before = lockstep.next_tick();
    let mut last = Vec::new();
    for event in lockstep.update(options.max_steps) {
        match MatchEvent::from_lockstep(event) {
            Some(end) if end.is_final() => last.push(end),
            other => note(other, &mut status, &mut events),
        }
    }
    confirmed(lockstep, before, &mut events);
    for end in last {
        status.over = true;
        events.write(end);
    }
    status.refresh(lockstep);
}

/// The match's first step: what the welcome says, and the fixed timestep at its tick rate.
fn welcomed(lockstep: &Lockstep, status: &mut MatchStatus, time: &mut Time<Fixed>) {
    let Some(welcome) = lockstep.session().welcome() else {
        return;
    };
    status.player = Some(welcome.player);
    status.role = Some(welcome.role);
    status.tick_rate = Some(welcome.tick_rate);
    status.players = welcome.roster.iter().map(|(p, _)| *p).collect();
    time.set_timestep_hz(f64::from(welcome.tick_rate.max(1)));
}

/// One [`MatchEvent::TickConfirmed`] for each tick from `before` to the lockstep's next.
fn confirmed(lockstep: &Lockstep, before: Tick, events: &mut MessageWriter<MatchEvent>) {
    let ticks = (before.0..lockstep.next_tick().0).map(Tick);
    let hashes = ticks.filter_map(|tick| Some((tick, lockstep.hash_of(tick)?)));
    events.write_batch(hashes.map(|(tick, hash)| MatchEvent::TickConfirmed { tick, hash }));
}

/// Writes `event`, and keeps the roster and desync the status shows.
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
