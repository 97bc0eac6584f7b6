//! Where two snapshots first differ: the report a developer needs to find a desync's cause.

use crate::snapshot::Snapshot;
use crate::{NodeId, Scalar};
use std::fmt;

/// The first difference between two snapshots, in canonical order (tick, then nodes by id and
/// field, then springs by id, then structures).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Difference {
    /// What differs: `"tick"`, `"node n17"`, `"spring s4"`, `"structures"`, …
    pub subject: String,
    /// Which field of it.
    pub field: &'static str,
    /// The value in the first snapshot.
    pub a: String,
    /// The value in the second.
    pub b: String,
    /// The node, when a node differs.
    pub node: Option<NodeId>,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {}: {} vs {}",
            self.subject, self.field, self.a, self.b
        )
    }
}

fn show<S: Scalar>(v: S) -> String {
    format!("{v} (bits {:#018x})", v.to_hash_bits())
}

impl<S: Scalar> Snapshot<S> {
    /// The first difference from `other`, or `None` if the states are the same.
    pub fn first_difference(&self, other: &Self) -> Option<Difference> {
        let diff = |subject: String, field, a: String, b: String, node| {
            Some(Difference {
                subject,
                field,
                a,
                b,
                node,
            })
        };
        if self.tick != other.tick {
            return diff(
                "tick".into(),
                "number",
                self.tick.0.to_string(),
                other.tick.0.to_string(),
                None,
            );
        }
        let mut a = self.nodes.clone();
        let mut b = other.nodes.clone();
        a.sort_by_key(|n| n.0);
        b.sort_by_key(|n| n.0);
        for i in 0..a.len().max(b.len()) {
            let (na, nb) = (a.get(i), b.get(i));
            match (na, nb) {
                (Some((ia, ra)), Some((ib, rb))) if ia == ib => {
                    let fields = [
                        ("pos.x", ra.pos.x, rb.pos.x),
                        ("pos.y", ra.pos.y, rb.pos.y),
                        ("pos.z", ra.pos.z, rb.pos.z),
                        ("vel.x", ra.vel.x, rb.vel.x),
                        ("vel.y", ra.vel.y, rb.vel.y),
                        ("vel.z", ra.vel.z, rb.vel.z),
                        ("mass", ra.mass, rb.mass),
                        ("radius", ra.radius, rb.radius),
                    ];
                    for (field, x, y) in fields {
                        if x.to_hash_bits() != y.to_hash_bits() {
                            return diff(format!("node {ia}"), field, show(x), show(y), Some(*ia));
                        }
                    }
                    if ra.mobility != rb.mobility {
                        return diff(
                            format!("node {ia}"),
                            "mobility",
                            format!("{:?}", ra.mobility),
                            format!("{:?}", rb.mobility),
                            Some(*ia),
                        );
                    }
                    if ra.structure != rb.structure {
                        return diff(
                            format!("node {ia}"),
                            "structure",
                            ra.structure.to_string(),
                            rb.structure.to_string(),
                            Some(*ia),
                        );
                    }
                }
                _ => {
                    let id =
                        |n: Option<&(NodeId, _)>| n.map_or("none".to_owned(), |n| n.0.to_string());
                    let first = [na, nb].into_iter().flatten().map(|n| n.0).min();
                    return diff("nodes".into(), "id", id(na), id(nb), first);
                }
            }
        }
        let mut sa = self.springs.clone();
        let mut sb = other.springs.clone();
        sa.sort_by_key(|s| s.id);
        sb.sort_by_key(|s| s.id);
        if sa != sb {
            let i = sa
                .iter()
                .zip(&sb)
                .position(|(x, y)| x != y)
                .unwrap_or(sa.len().min(sb.len()));
            let name = |s: Option<&crate::snapshot::SpringRow<S>>| {
                s.map_or("none".to_owned(), |s| format!("{:?}", s))
            };
            let subject = sa
                .get(i)
                .or(sb.get(i))
                .map_or("springs".to_owned(), |s| format!("spring {}", s.id));
            return diff(subject, "record", name(sa.get(i)), name(sb.get(i)), None);
        }
        let mut ta = self.structures.clone();
        let mut tb = other.structures.clone();
        ta.sort();
        tb.sort();
        if ta != tb {
            return diff(
                "structures".into(),
                "ids",
                format!("{ta:?}"),
                format!("{tb:?}"),
                None,
            );
        }
        if self != other {
            return diff(
                "state".into(),
                "other",
                "columns, inputs or counters differ".into(),
                String::new(),
                None,
            );
        }
        None
    }
}
