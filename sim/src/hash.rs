//! The per-tick state hash: 64 bits over the canonical state, so peers can compare worlds.
//!
//! Canonical means: everything that decides the future, in stable-id order, as explicit
//! little-endian bytes of the exact values. Storage order, the platform's endianness and the
//! history of removals do not enter it, so two worlds hash alike exactly when they hold the
//! same state. The bytes are fed to XXH3-64, a specified hash with the same output everywhere.

use crate::{Nodes, Scalar, Springs, Vec3, World};
use xxhash_rust::xxh3::Xxh3;

/// Feeds values to XXH3 as little-endian bytes, batched so small writes stay cheap.
pub(crate) struct StateHasher {
    inner: Xxh3,
    buf: [u8; 1024],
    len: usize,
}

impl StateHasher {
    pub(crate) fn new() -> Self {
        Self {
            inner: Xxh3::new(),
            buf: [0; 1024],
            len: 0,
        }
    }

    #[inline]
    pub(crate) fn bytes(&mut self, bytes: &[u8]) {
        if self.len + bytes.len() > self.buf.len() {
            self.inner.update(&self.buf[..self.len]);
            self.len = 0;
            if bytes.len() > self.buf.len() {
                self.inner.update(bytes);
                return;
            }
        }
        self.buf[self.len..self.len + bytes.len()].copy_from_slice(bytes);
        self.len += bytes.len();
    }

    #[inline]
    pub(crate) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    #[inline]
    pub(crate) fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    #[inline]
    pub(crate) fn scalar<S: Scalar>(&mut self, v: S) {
        self.u64(v.to_hash_bits());
    }

    #[inline]
    pub(crate) fn vec3<S: Scalar>(&mut self, v: Vec3<S>) {
        self.scalar(v.x);
        self.scalar(v.y);
        self.scalar(v.z);
    }

    pub(crate) fn finish(mut self) -> u64 {
        self.inner.update(&self.buf[..self.len]);
        self.inner.digest()
    }
}

impl std::io::Write for StateHasher {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        self.bytes(bytes);
        Ok(bytes.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl<S: Scalar> World<S> {
    /// The 64-bit hash of the canonical state; equal on every peer that holds the same state.
    ///
    /// Covers the tick, the time step, every node (id, position, velocity, mass, radius,
    /// mobility, structure), every spring (id, end ids, rest length, parameters), every
    /// structure, the attached columns, the pending external forces and the id counters.
    /// The force accumulator is not state: every step recomputes it from scratch.
    pub fn state_hash(&self) -> u64 {
        let mut h = StateHasher::new();
        h.bytes(b"springlock-state-v1");
        h.u64(self.tick.0);
        h.scalar(self.dt);
        let n = &self.nodes;
        h.u32(n.ids.issued());
        h.u64(n.len() as u64);
        for row in n.ids.live_rows() {
            h.bytes(&node_record(n, row));
            self.node_columns.hash_row(row, &mut h);
        }
        h.u64(
            *self
                .springs
                .digest
                .get_or_init(|| spring_digest(n, &self.springs)),
        );
        let b = &self.structures;
        h.u32(b.ids.issued());
        h.u64(b.len() as u64);
        for row in b.ids.live_rows() {
            h.u32(b.id[row].0);
            self.structure_columns.hash_row(row, &mut h);
        }
        let mut pending = self.external.clone();
        pending.sort_by_key(|&(id, f)| {
            (
                id,
                f.x.to_hash_bits(),
                f.y.to_hash_bits(),
                f.z.to_hash_bits(),
            )
        });
        h.u64(pending.len() as u64);
        for (id, f) in pending {
            h.u32(id.0);
            h.vec3(f);
        }
        h.finish()
    }
}

/// One node as bytes: id, position, velocity, mass, radius, structure, mobility.
fn node_record<S: Scalar>(n: &Nodes<S>, row: usize) -> [u8; 77] {
    let mut r = [0; 77];
    let words = [
        n.pos[row].x,
        n.pos[row].y,
        n.pos[row].z,
        n.vel[row].x,
        n.vel[row].y,
        n.vel[row].z,
        n.mass[row],
        n.radius[row],
    ];
    r[..4].copy_from_slice(&n.id[row].0.to_le_bytes());
    for (chunk, w) in r[4..68].chunks_exact_mut(8).zip(words) {
        chunk.copy_from_slice(&w.to_hash_bits().to_le_bytes());
    }
    r[68..72].copy_from_slice(&n.structure[row].0.to_le_bytes());
    r[72] = n.mobility[row].to_byte();
    r[73..].copy_from_slice(b"node");
    r
}

/// The springs' share of the hash: every spring in id order.
fn spring_digest<S: Scalar>(n: &Nodes<S>, s: &Springs<S>) -> u64 {
    let mut h = StateHasher::new();
    h.u32(s.ids.issued());
    h.u64(s.len() as u64);
    for row in s.ids.live_rows() {
        let [a, b] = s.ends[row];
        let p = &s.params[row];
        h.u32(s.id[row].0);
        h.u32(n.id[a as usize].0);
        h.u32(n.id[b as usize].0);
        h.scalar(s.rest[row]);
        h.scalar(p.stiffness);
        h.scalar(p.damping);
        h.scalar(p.break_ratio.unwrap_or(S::ZERO));
    }
    h.finish()
}
