//! Each frame confirmed: found predicted right (it stands as stepped) or applied and
//! stepped, then hashed, reported, kept in the history and checked; and the predicted world
//! stepped ahead of the frames.

use super::Lockstep;
use crate::apply::apply_frame;
use crate::history::Applied;
use crate::{Input, PlayerId, Tick};
use springlock_sim::{Fixed, Save, Snapshot};

impl Lockstep {
    /// The frame of `tick` came: its tick was predicted right (it stands as stepped), or was
    /// not (the predicted ticks are undone), or was not predicted; then it is applied.
    pub(super) fn confirm(&mut self, tick: Tick, inputs: Vec<(PlayerId, Input)>) {
        let me = self.session.player();
        let Some(ahead) = &mut self.ahead else {
            return self.apply(tick, inputs);
        };
        let Some(right) = ahead.confirm(tick, &inputs, me) else {
            ahead.roll_back(&mut self.sim);
            self.apply(tick, inputs);
            if let Some(ahead) = &mut self.ahead {
                ahead.stepped(self.sim.world());
            }
            return;
        };
        // The world after the tick: where the next predicted tick began, or the live one.
        let after = ahead
            .first()
            .map_or(self.sim.world(), |next| next.before.world());
        let hash = after.state_hash();
        let checkpoint = (self.checkpoint_asked == Some(tick)).then(|| after.snapshot());
        let before = self.sync_check.as_ref().map(|_| right.before.clone());
        if self.history.wants_keyframe(tick) {
            self.history.keyframe(right.before);
        } else {
            ahead.recycle(right.before);
        }
        self.inputs.add(right.inputs);
        self.confirmed(tick, inputs, hash, checkpoint, before);
    }

    pub(super) fn apply(&mut self, tick: Tick, inputs: Vec<(PlayerId, Input)>) {
        let before = self.sync_check.as_ref().map(|_| self.sim.save());
        if self.history.wants_keyframe(tick) {
            self.history.keyframe(self.sim.save());
        }
        self.inputs
            .add(apply_frame(self.sim.world_mut(), &inputs, self.commands));
        self.sim.step();
        let hash = self.sim.state_hash();
        let checkpoint = (self.checkpoint_asked == Some(tick)).then(|| self.sim.snapshot());
        self.confirmed(tick, inputs, hash, checkpoint, before);
    }

    /// Tick `tick` is confirmed, hashing to `hash`: reported, answered if its checkpoint was
    /// asked for (`checkpoint` is then the world after it), kept in the history, and handed
    /// to the sync check with the world `before` it.
    pub(super) fn confirmed(
        &mut self,
        tick: Tick,
        inputs: Vec<(PlayerId, Input)>,
        hash: u64,
        checkpoint: Option<Snapshot<Fixed>>,
        before: Option<Save<Fixed>>,
    ) {
        if let (Some(check), Some(before)) = (&mut self.sync_check, before) {
            let failure = check.confirmed(&mut self.sim, self.commands, before, &inputs, hash);
            self.sync_failures.extend(failure);
        }
        self.built = None;
        self.last_hash = Some((tick, hash));
        self.just_confirmed.push((tick, hash));
        self.session.report_hash(tick, hash);
        if let Some(snapshot) = checkpoint {
            self.checkpoint_asked = None;
            self.session
                .upload_checkpoint(tick, hash, &snapshot.to_bytes());
        }
        self.history.push(Applied { tick, inputs, hash });
        self.session.forget_delays_before(tick.plus(1));
    }

    /// Steps the predicted world towards the tick after our newest input, within the
    /// window and the update's steps; returns how many ticks short it stopped. Nothing is
    /// predicted while catching up, by a spectator, once the connection is closed, or while
    /// the frame of the next tick is already here (it is confirmed first).
    pub(super) fn predict(&mut self) -> u64 {
        let confirmed = self.next_tick();
        let idle = self.catching_up()
            || self.spectating()
            || self.session.is_closed()
            || self.queued.contains_key(&confirmed);
        let (Some(until), false) = (self.next_input, idle) else {
            return 0;
        };
        let me = self.session.player();
        let Some(ahead) = &mut self.ahead else {
            return 0;
        };
        ahead.predict(&mut self.sim, me, self.commands, confirmed, until)
    }

    /// Forgets what was derived from the world as it is, as the world is about to be
    /// replaced (or the session is): the predicted ticks (back to the confirmed world) and
    /// the sync check's.
    pub(super) fn reset_derived(&mut self) {
        if let Some(ahead) = &mut self.ahead {
            ahead.discard(&mut self.sim);
        }
        if let Some(check) = &mut self.sync_check {
            check.clear();
        }
    }
}
