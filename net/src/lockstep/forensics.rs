//! Desync forensics: our dump of a past tick, re-simulated from the history when the relay
//! asks, and the match's desync traced to its cause once a dump from each side is in.

use super::Lockstep;
use crate::apply::apply_frame;
use crate::{DesyncReport, Dump, PlayerId, Tick};
use springlock_sim::StepTrace;
use std::collections::BTreeMap;

/// A desync whose dumps are being collected.
pub(super) struct Investigation {
    desync: crate::Desync,
    dumps: BTreeMap<PlayerId, Vec<u8>>,
    reported: bool,
}

impl Lockstep {
    /// The match desynced: ask for both sides' dumps (the relay sends each as it arrives).
    pub(super) fn investigate(&mut self, desync: &crate::Desync) {
        if self.investigation.is_some() {
            return;
        }
        self.session.fetch_dumps(desync.tick);
        self.investigation = Some(Investigation {
            desync: desync.clone(),
            dumps: BTreeMap::new(),
            reported: false,
        });
    }

    /// A dump of the desynced tick: the report, once one dump of each side is in.
    pub(super) fn evidence(
        &mut self,
        player: PlayerId,
        tick: Tick,
        bytes: &[u8],
    ) -> Option<DesyncReport> {
        let inv = self.investigation.as_mut()?;
        if inv.desync.tick != tick || inv.reported {
            return None;
        }
        inv.dumps.entry(player).or_insert_with(|| bytes.to_vec());
        let side = |g: usize| {
            let group = inv.desync.groups.get(g)?;
            group.iter().copied().find(|p| inv.dumps.contains_key(p))
        };
        let compared = (side(0)?, side(1)?);
        inv.reported = true;
        let comparison = crate::diff_dumps(&inv.dumps[&compared.0], &inv.dumps[&compared.1]);
        // The report takes the dumps: the match's one investigation is over.
        let dumps = std::mem::take(&mut inv.dumps).into_iter().collect();
        Some(DesyncReport {
            desync: inv.desync.clone(),
            compared,
            comparison,
            dumps,
        })
    }

    /// Uploads our dump of `tick`, if it is still in the history.
    pub(super) fn answer_dump_request(&mut self, tick: Tick) {
        if let Some(dump) = self.revisit(tick) {
            self.session.upload_dump(tick, &dump.to_bytes());
        }
    }

    /// Re-simulates the frame of `tick` from the history, tracing its step: the world after
    /// it, and a hash after every effect. The live world is left as it was.
    pub(super) fn revisit(&mut self, tick: Tick) -> Option<Dump> {
        let replay = self.history.replay(tick)?;
        let present = self.sim.save();
        self.sim.load(replay.keyframe).ok()?;
        let (last, before) = replay.frames.split_last()?;
        for applied in before {
            apply_frame(self.sim.world_mut(), &applied.inputs, self.commands);
            self.sim.step();
        }
        apply_frame(self.sim.world_mut(), &last.inputs, self.commands);
        let trace: StepTrace = self.sim.step_traced();
        let snapshot = self.sim.snapshot();
        self.sim
            .load(&present)
            .expect("a save of this simulation loads into it");
        debug_assert_eq!(trace.tick(), tick);
        Some(Dump { snapshot, trace })
    }
}
