//! Checkpoints: the match's restored when we join or resync from one (its hash checked
//! first), undone when it is disputed, and ours uploaded when the relay asks.

use super::Lockstep;
use crate::Tick;
use springlock_sim::{Fixed, Snapshot};

impl Lockstep {
    /// Waits for the checkpoint of `tick` if restoring it takes us forward.
    pub(super) fn await_checkpoint(&mut self, tick: Option<Tick>) {
        let Some(tick) = tick.filter(|t| t.plus(1) > self.next_tick()) else {
            return;
        };
        self.reset_derived();
        self.awaiting = Some(tick);
        self.built.get_or_insert_with(|| self.sim.save());
    }

    /// Restores the checkpoint of `tick` if it has the confirmed hash; otherwise goes back to
    /// the world as built and tells the relay, which falls back to an older checkpoint.
    pub(super) fn restore(&mut self, tick: Tick, hash: u64, bytes: &[u8]) {
        self.reset_derived();
        let restored = Snapshot::<Fixed>::from_bytes(bytes)
            .and_then(|snap| self.sim.restore(&snap))
            .is_ok()
            && self.next_tick() == tick.plus(1)
            && self.sim.state_hash() == hash;
        self.awaiting = None;
        self.history.clear();
        if restored {
            self.last_hash = Some((tick, hash));
            self.queued.retain(|&t, _| t > tick);
            return;
        }
        self.back_to_built();
        self.session.report_bad_checkpoint(tick);
        // Apply nothing until the relay says where to start instead.
        self.awaiting = Some(tick);
    }

    /// The relay answered a resync: apply nothing until the checkpoint of `tick` is restored,
    /// then the frames after it, which follow it; what this peer had is discarded.
    pub(super) fn rewind_to(&mut self, tick: Tick) {
        self.reset_derived();
        self.awaiting = Some(tick);
        self.queued.clear();
        self.checkpoint_asked = None;
    }

    /// The relay discarded the checkpoint we disputed: wait for another, or start from 0.
    pub(super) fn fall_back(&mut self, checkpoint: Option<Tick>) {
        self.awaiting = None;
        match checkpoint {
            Some(tick) => self.await_checkpoint(Some(tick)),
            None => self.back_to_built(),
        }
    }

    /// Undoes a checkpoint: the world as built from the settings, before any frame.
    pub(super) fn back_to_built(&mut self) {
        self.reset_derived();
        self.history.clear();
        if let Some(built) = &self.built {
            // Fails only if the game attached columns since: the world then stays as it is,
            // and the relay's hash votes say so.
            let _ = self.sim.load(built);
        }
    }

    /// Uploads our snapshot of `tick` now, or once we have applied its frame.
    pub(super) fn answer_checkpoint_request(&mut self, tick: Tick) {
        if tick >= self.next_tick() {
            self.checkpoint_asked = Some(tick);
            return;
        }
        if let (Some(hash), Some(dump)) = (self.history.hash(tick), self.revisit(tick)) {
            let bytes = dump.snapshot.to_bytes();
            self.session.upload_checkpoint(tick, hash, &bytes);
        }
    }
}
