//! The lattice generator: a regular grid of nodes joined by edge and diagonal springs.

use crate::error::{Error, check};
use crate::{Mobility, Node, NodeId, Scalar, SpringParams, StructureId, Vec3, World};

/// Which structural springs brace each cube of a lattice, besides its edges (the thesis offers
/// face or body diagonals; both together give 13 springs per inner node).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Bracing {
    /// Edges only: the lattice shears freely.
    None,
    /// Two diagonals across every cube face.
    FaceDiagonals,
    /// Four diagonals through every cube.
    BodyDiagonals,
    /// Face and body diagonals.
    Both,
}

/// A box of `nx × ny × nz` nodes `spacing` apart, as one new structure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice<S> {
    /// Nodes along x, y and z; each at least 1.
    pub dims: [u32; 3],
    /// Distance between neighbouring nodes.
    pub spacing: S,
    /// Position of node (0, 0, 0); the lattice extends toward +x, +y, +z.
    pub origin: Vec3<S>,
    /// Mass of every node.
    pub node_mass: S,
    /// Collision radius of every node.
    pub node_radius: S,
    /// Every spring's parameters.
    pub springs: SpringParams<S>,
    /// The structural springs.
    pub bracing: Bracing,
    /// How every node moves.
    pub mobility: Mobility,
}

impl<S: Scalar> Lattice<S> {
    /// A dynamic lattice at the origin, face-braced, radius zero.
    pub fn new(dims: [u32; 3], spacing: S, node_mass: S, springs: SpringParams<S>) -> Self {
        Self {
            dims,
            spacing,
            origin: Vec3::ZERO,
            node_mass,
            node_radius: S::ZERO,
            springs,
            bracing: Bracing::FaceDiagonals,
            mobility: Mobility::Dynamic,
        }
    }
    /// The same lattice starting at `origin`.
    pub fn at(self, origin: Vec3<S>) -> Self {
        Self { origin, ..self }
    }
    /// The same lattice with other bracing.
    pub fn braced(self, bracing: Bracing) -> Self {
        Self { bracing, ..self }
    }
    /// The same lattice with node radius `radius`.
    pub fn radius(self, node_radius: S) -> Self {
        Self {
            node_radius,
            ..self
        }
    }
    /// The same lattice moving as `mobility` says: [`Mobility::Static`] for ground.
    pub fn mobility(self, mobility: Mobility) -> Self {
        Self { mobility, ..self }
    }
}

/// The nodes a lattice was built with, addressable by grid coordinate.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LatticeNodes {
    /// The new structure.
    pub structure: StructureId,
    dims: [u32; 3],
    nodes: Vec<NodeId>,
}

impl LatticeNodes {
    /// The node at grid coordinate `(x, y, z)`, if inside the lattice.
    pub fn at(&self, x: u32, y: u32, z: u32) -> Option<NodeId> {
        let [nx, ny, nz] = self.dims;
        (x < nx && y < ny && z < nz).then(|| self.nodes[(x + nx * (y + ny * z)) as usize])
    }
    /// Every node, x fastest, then y, then z.
    pub fn nodes(&self) -> &[NodeId] {
        &self.nodes
    }
    /// The grid size.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }
}

/// A spring as the grid offsets of its two ends from a cell's corner.
type Offsets = ([u32; 3], [u32; 3]);

impl Bracing {
    /// The kinds of spring this bracing builds, edges first.
    fn offsets(self) -> &'static [&'static [Offsets]] {
        match self {
            Bracing::None => &[&EDGES],
            Bracing::FaceDiagonals => &[&EDGES, &FACE_DIAGONALS],
            Bracing::BodyDiagonals => &[&EDGES, &BODY_DIAGONALS],
            Bracing::Both => &[&EDGES, &FACE_DIAGONALS, &BODY_DIAGONALS],
        }
    }
}

const EDGES: [Offsets; 3] = [
    ([0, 0, 0], [1, 0, 0]),
    ([0, 0, 0], [0, 1, 0]),
    ([0, 0, 0], [0, 0, 1]),
];
const FACE_DIAGONALS: [Offsets; 6] = [
    ([0, 0, 0], [1, 1, 0]),
    ([1, 0, 0], [0, 1, 0]),
    ([0, 0, 0], [1, 0, 1]),
    ([1, 0, 0], [0, 0, 1]),
    ([0, 0, 0], [0, 1, 1]),
    ([0, 1, 0], [0, 0, 1]),
];
const BODY_DIAGONALS: [Offsets; 4] = [
    ([0, 0, 0], [1, 1, 1]),
    ([1, 0, 0], [0, 1, 1]),
    ([0, 1, 0], [1, 0, 1]),
    ([0, 0, 1], [1, 1, 0]),
];

impl<S: Scalar> World<S> {
    /// Builds a lattice as a new structure; on error nothing is added.
    pub fn add_lattice(&mut self, lattice: &Lattice<S>) -> Result<LatticeNodes, Error> {
        let [nx, ny, nz] = lattice.dims;
        let dims_text = format!("{nx}x{ny}x{nz}");
        let count = u64::from(nx) * u64::from(ny) * u64::from(nz);
        check(
            nx > 0 && ny > 0 && nz > 0,
            "lattice size",
            &dims_text,
            "each side at least 1",
        )?;
        check(
            count <= 1 << 26,
            "lattice size",
            &dims_text,
            "at most 2^26 nodes",
        )?;
        check(
            lattice.spacing > S::ZERO,
            "spacing",
            lattice.spacing,
            "must be greater than 0",
        )?;
        crate::world::check_node_attributes(lattice.node_mass, lattice.node_radius)?;
        lattice.springs.validate()?;

        let structure = self.add_structure()?;
        let mut nodes = Vec::with_capacity(count as usize);
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let offset = Vec3::new(grid(x), grid(y), grid(z)) * lattice.spacing;
                    let node = Node {
                        radius: lattice.node_radius,
                        mobility: lattice.mobility,
                        ..Node::new(lattice.origin + offset, lattice.node_mass)
                    };
                    nodes.push(self.add_node(structure, node)?);
                }
            }
        }
        let built = LatticeNodes {
            structure,
            dims: lattice.dims,
            nodes,
        };
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    for &(p, q) in lattice.bracing.offsets().iter().flat_map(|k| k.iter()) {
                        let a = built.at(x + p[0], y + p[1], z + p[2]);
                        let b = built.at(x + q[0], y + q[1], z + q[2]);
                        if let (Some(a), Some(b)) = (a, b) {
                            self.add_spring(a, b, lattice.springs)?;
                        }
                    }
                }
            }
        }
        Ok(built)
    }
}

fn grid<S: Scalar>(i: u32) -> S {
    S::from_ratio(i64::from(i), 1)
}
