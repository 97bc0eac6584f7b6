//! A match's checkpoints: every so many ticks one player is asked for its snapshot, and the
//! upload is kept only once the hash its uploader claims equals the tick's majority hash. The
//! relay cannot read a snapshot (it never simulates), so a joiner checks the restored hash
//! itself and may dispute a checkpoint; the previous one is kept for that fallback. Every
//! upload, kept or arriving, holds its room in the relay's [`PayloadBudget`].

use crate::payload_budget::{PayloadBudget, Reserved, Use};
use bytes::Bytes;
use springlock_net::{Assembly, Part, PlayerId, Rejection, Tick};
use std::collections::{BTreeSet, VecDeque};

/// How many accepted checkpoints are kept: the newest, and the one to fall back to.
const KEPT: usize = 2;

/// A snapshot the majority's hash vouches for.
#[derive(Debug)]
pub(crate) struct Checkpoint {
    /// The snapshot is of the world after this tick's frame.
    pub(crate) tick: Tick,
    /// The majority-confirmed state hash of that tick.
    pub(crate) hash: u64,
    /// The snapshot, as uploaded.
    pub(crate) bytes: Bytes,
    /// Who uploaded it.
    pub(crate) uploader: PlayerId,
    /// Its room in the budget, held while it is kept.
    _room: Reserved,
}

/// The checkpoint being asked for.
#[derive(Debug)]
struct Upload {
    tick: Tick,
    player: PlayerId,
    /// The hash the uploader claims (every part must claim the same).
    claimed: Option<u64>,
    /// The parts received so far.
    receiving: Option<Assembly>,
    /// Its room in the budget, from its first part on.
    room: Option<Reserved>,
    /// The whole snapshot, once every part is in.
    received: Option<Bytes>,
    /// The tick's majority hash, once the hashes are in.
    confirmed: Option<u64>,
}

/// What became of an upload's part or a tick's verdict.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Outcome {
    /// Nothing decided yet.
    Pending,
    /// A new checkpoint is kept; frames up to `keep_after`, if any, are no longer needed.
    Accepted { keep_after: Option<Tick> },
    /// The upload was rejected; tell its uploader.
    Rejected(PlayerId, Rejection),
}

/// The checkpoints of one match.
#[derive(Debug)]
pub(crate) struct Checkpoints {
    every: u64,
    max_bytes: usize,
    budget: PayloadBudget,
    /// Accepted checkpoints, oldest first.
    kept: VecDeque<Checkpoint>,
    upload: Option<Upload>,
    last_uploader: Option<PlayerId>,
    /// Uploaders of disputed checkpoints: asked again only when no one else can be.
    distrusted: BTreeSet<PlayerId>,
}

impl Checkpoints {
    /// Checkpoints every `every` ticks (never if 0), of snapshots up to `max_bytes`, held
    /// within `budget`.
    pub(crate) fn new(every: u64, max_bytes: usize, budget: PayloadBudget) -> Self {
        Self {
            every,
            max_bytes,
            budget,
            kept: VecDeque::new(),
            upload: None,
            last_uploader: None,
            distrusted: BTreeSet::new(),
        }
    }

    /// The newest accepted checkpoint.
    pub(crate) fn newest(&self) -> Option<&Checkpoint> {
        self.kept.back()
    }

    /// Bytes of snapshots held.
    pub(crate) fn bytes(&self) -> usize {
        self.kept.iter().map(|c| c.bytes.len()).sum()
    }

    /// Whether a checkpoint of `tick` is due.
    pub(crate) fn due(&self, tick: Tick) -> bool {
        self.every != 0 && tick.0.saturating_add(1).is_multiple_of(self.every)
    }

    /// After emitting `tick`'s frame: asks the next of `candidates` (round robin, so two
    /// checkpoints in a row come from different players) for its snapshot, if one is due.
    /// The uploader of a disputed checkpoint is passed over while anyone else can be asked.
    pub(crate) fn request(&mut self, tick: Tick, candidates: &[PlayerId]) -> Option<PlayerId> {
        if !self.due(tick) {
            return None;
        }
        let trusted: Vec<PlayerId> = candidates
            .iter()
            .copied()
            .filter(|p| !self.distrusted.contains(p))
            .collect();
        let candidates = if trusted.is_empty() {
            candidates
        } else {
            &trusted
        };
        let after = |p: &&PlayerId| self.last_uploader.is_none_or(|last| **p > last);
        let player = *candidates.iter().find(after).or(candidates.first())?;
        self.last_uploader = Some(player);
        self.upload = Some(Upload {
            tick,
            player,
            claimed: None,
            receiving: None,
            room: None,
            received: None,
            confirmed: None,
        });
        Some(player)
    }

    /// A part of `player`'s upload of `tick`, claiming `hash`.
    pub(crate) fn part(&mut self, player: PlayerId, tick: Tick, hash: u64, part: Part) -> Outcome {
        let max = self.max_bytes;
        let Some(upload) = self
            .upload
            .as_mut()
            .filter(|u| u.player == player && u.tick == tick && u.received.is_none())
        else {
            return Outcome::Rejected(player, Rejection::NoCheckpointRequested { tick });
        };
        if *upload.claimed.get_or_insert(hash) != hash {
            // Parts of one snapshot claiming two hashes.
            self.upload = None;
            return Outcome::Rejected(player, Rejection::WrongCheckpointHash { tick });
        }
        if upload.room.is_none() {
            let total = part.total;
            // Past `max`, the assembly refuses it: no more is reserved.
            match self
                .budget
                .reserve((total as usize).min(max), Use::Checkpoint)
            {
                Some(room) => upload.room = Some(room),
                // The rest of an upload refused at its first part: refused once.
                None if part.offset != 0 => return Outcome::Pending,
                None => return Outcome::Rejected(player, Rejection::NoRoom { tick, total }),
            }
        }
        match Assembly::receive(&mut upload.receiving, part, max) {
            Ok(Some(bytes)) => upload.received = Some(Bytes::from(bytes)),
            Ok(None) => {}
            Err(error) => {
                self.upload = None;
                return Outcome::Rejected(player, Rejection::BadPart { tick, error });
            }
        }
        self.decide()
    }

    /// The majority hash of `tick` is known (`None`: there was no majority).
    pub(crate) fn confirm(&mut self, tick: Tick, majority: Option<u64>) -> Outcome {
        let Some(upload) = self.upload.as_mut().filter(|u| u.tick == tick) else {
            return Outcome::Pending;
        };
        match majority {
            Some(hash) => upload.confirmed = Some(hash),
            None => self.upload = None,
        }
        self.decide()
    }

    /// Keeps the upload once it is whole and its claim is the majority's.
    fn decide(&mut self) -> Outcome {
        let Some(Upload {
            tick,
            player,
            claimed: Some(claimed),
            received: Some(_),
            confirmed: Some(hash),
            ..
        }) = self.upload
        else {
            return Outcome::Pending;
        };
        let upload = self.upload.take().expect("just matched");
        if claimed != hash {
            return Outcome::Rejected(player, Rejection::WrongCheckpointHash { tick });
        }
        let bytes = upload.received.expect("just matched");
        let room = upload.room.expect("reserved with the first part");
        self.kept.push_back(Checkpoint {
            tick,
            hash,
            bytes,
            uploader: player,
            _room: room,
        });
        while self.kept.len() > KEPT {
            self.kept.pop_front();
        }
        // Until two are kept, every frame stays: a joiner who disputes the only checkpoint
        // (a forged first one) can still start from tick 0.
        let keep_after = (self.kept.len() == KEPT).then(|| self.kept[0].tick);
        Outcome::Accepted { keep_after }
    }

    /// A joiner found the checkpoint of `tick` wrong: it alone is discarded, and its
    /// uploader is not asked again while others can be. Returns it, if it was kept.
    pub(crate) fn dispute(&mut self, tick: Tick) -> Option<Checkpoint> {
        let at = self.kept.iter().position(|c| c.tick == tick)?;
        let gone = self.kept.remove(at)?;
        self.distrusted.insert(gone.uploader);
        Some(gone)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use springlock_net::split;

    const P: [PlayerId; 3] = [PlayerId(0), PlayerId(1), PlayerId(2)];

    fn upload(
        c: &mut Checkpoints,
        player: PlayerId,
        tick: Tick,
        hash: u64,
        bytes: &[u8],
    ) -> Outcome {
        let mut last = Outcome::Pending;
        for part in split(Bytes::copy_from_slice(bytes)) {
            last = c.part(player, tick, hash, part);
        }
        last
    }

    #[test]
    fn an_upload_is_kept_once_its_claim_is_the_majoritys_and_two_are_kept() {
        let mut c = Checkpoints::new(10, 1 << 20, PayloadBudget::unlimited());
        assert_eq!(c.request(Tick(4), &P), None, "not due");
        assert_eq!(c.request(Tick(9), &P), Some(P[0]));
        assert_eq!(
            upload(&mut c, P[0], Tick(9), 77, b"snapshot"),
            Outcome::Pending
        );
        let accepted = c.confirm(Tick(9), Some(77));
        let keep_all = Outcome::Accepted { keep_after: None };
        assert_eq!(accepted, keep_all, "every frame stays while one is kept");
        assert_eq!(c.request(Tick(19), &P), Some(P[1]), "round robin");
        assert_eq!(
            c.confirm(Tick(19), Some(5)),
            Outcome::Pending,
            "hash before upload"
        );
        let accepted = upload(&mut c, P[1], Tick(19), 5, &[1; 300_000]);
        assert_eq!(
            accepted,
            Outcome::Accepted {
                keep_after: Some(Tick(9))
            }
        );
        c.request(Tick(29), &P);
        upload(&mut c, P[2], Tick(29), 6, b"x");
        let accepted = c.confirm(Tick(29), Some(6));
        assert_eq!(
            accepted,
            Outcome::Accepted {
                keep_after: Some(Tick(19))
            },
            "the oldest goes"
        );
        assert_eq!(c.newest().map(|n| n.tick), Some(Tick(29)));
        assert_eq!(c.bytes(), 300_001);
    }

    #[test]
    fn wrong_claims_strangers_and_oversized_uploads_are_refused() {
        let mut c = Checkpoints::new(10, 100, PayloadBudget::unlimited());
        c.request(Tick(9), &P);
        let stranger = upload(&mut c, P[1], Tick(9), 1, b"x");
        let refused = Rejection::NoCheckpointRequested { tick: Tick(9) };
        assert_eq!(stranger, Outcome::Rejected(P[1], refused));
        upload(&mut c, P[0], Tick(9), 1, b"x");
        let wrong = Rejection::WrongCheckpointHash { tick: Tick(9) };
        assert_eq!(c.confirm(Tick(9), Some(2)), Outcome::Rejected(P[0], wrong));
        assert!(c.newest().is_none());
        c.request(Tick(19), &P);
        let big = upload(&mut c, P[1], Tick(19), 1, &[0; 101]);
        assert!(matches!(
            big,
            Outcome::Rejected(_, Rejection::BadPart { .. })
        ));
        c.request(Tick(29), &P);
        upload(&mut c, P[2], Tick(29), 1, b"x");
        assert_eq!(
            c.confirm(Tick(29), None),
            Outcome::Pending,
            "no majority: dropped"
        );
        assert!(c.newest().is_none());
    }

    #[test]
    fn uploads_hold_their_room_in_the_budget_while_kept() {
        let budget = PayloadBudget::new(500);
        let mut c = Checkpoints::new(10, 1 << 20, budget.clone());
        c.request(Tick(9), &P);
        upload(&mut c, P[0], Tick(9), 1, &[0; 300]);
        assert_eq!(budget.held(), 300);
        c.confirm(Tick(9), Some(1));
        c.request(Tick(19), &P);
        let full = upload(&mut c, P[1], Tick(19), 2, &[0; 201]);
        let no_room = Rejection::NoRoom {
            tick: Tick(19),
            total: 201,
        };
        assert_eq!(full, Outcome::Rejected(P[1], no_room));
        assert_eq!(budget.held(), 300, "a refused upload holds nothing");
        for (player, tick, hash) in [(P[2], Tick(29), 3), (P[0], Tick(39), 4)] {
            c.request(tick, &P);
            upload(&mut c, player, tick, hash, &[0; 100]);
            c.confirm(tick, Some(hash));
        }
        assert_eq!(budget.held(), 200, "the first checkpoint let go");
        c.dispute(Tick(39));
        assert_eq!(budget.held(), 100, "a disputed one too");
    }

    /// Checkpoints of ticks 9 (by P[0]) and 19 (by P[1]), both kept.
    fn two_kept() -> Checkpoints {
        let mut c = Checkpoints::new(10, 1 << 20, PayloadBudget::unlimited());
        for (i, tick) in [Tick(9), Tick(19)].into_iter().enumerate() {
            let player = c.request(tick, &P).expect("due");
            upload(&mut c, player, tick, i as u64, b"s");
            c.confirm(tick, Some(i as u64));
        }
        c
    }

    #[test]
    fn a_disputed_checkpoint_leaves_the_previous_one() {
        let mut c = two_kept();
        let gone = c.dispute(Tick(19)).expect("kept");
        assert_eq!((gone.tick, gone.uploader), (Tick(19), P[1]));
        assert_eq!(c.newest().map(|n| n.tick), Some(Tick(9)));
        assert!(c.dispute(Tick(19)).is_none(), "only once");
    }

    #[test]
    fn disputing_the_older_checkpoint_keeps_the_newer_and_the_uploader_is_passed_over() {
        let mut c = two_kept();
        let gone = c.dispute(Tick(9)).expect("kept");
        assert_eq!((gone.tick, gone.uploader), (Tick(9), P[0]));
        assert_eq!(
            c.newest().map(|n| n.tick),
            Some(Tick(19)),
            "the newer stays"
        );
        assert_eq!(c.bytes(), 1);
        // Round robin would ask P[2], then P[0]: P[0] is passed over while others can be.
        assert_eq!(c.request(Tick(29), &P), Some(P[2]));
        assert_eq!(c.request(Tick(39), &P), Some(P[1]));
        assert_eq!(
            c.request(Tick(49), &[P[0]]),
            Some(P[0]),
            "if no one else can"
        );
    }
}
