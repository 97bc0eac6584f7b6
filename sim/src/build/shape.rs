//! "Fixing" a structure in its current shape.

use crate::{Error, Scalar, StructureId, World};

impl<S: Scalar> World<S> {
    /// Makes the current shape of a structure its rest shape: every spring's rest length
    /// becomes its current length (a spring whose ends coincide keeps its old rest length).
    pub fn fix_shape(&mut self, structure: StructureId) -> Result<(), Error> {
        self.structure_row(structure)?;
        let n = &self.nodes;
        let springs = self.springs.make_mut();
        let ends = springs.ends.clone();
        for (&[a, b], rest) in ends.iter().zip(springs.rest_mut()) {
            let (a, b) = (a as usize, b as usize);
            if n.structure[a] == structure {
                let len = (n.pos[b] - n.pos[a]).length();
                if len > S::ZERO {
                    *rest = len;
                }
            }
        }
        Ok(())
    }
}
