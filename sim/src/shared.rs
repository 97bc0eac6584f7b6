//! A part of a world shared with its saves until one of them writes it (copy on write), so
//! that a save costs only what changed since the last one.

use std::ops::Deref;
use std::sync::Arc;

/// A value shared between a world and its saves. Reading is a plain deref; writing goes
/// through [`Shared::make_mut`], which copies the value first if a save still holds it. There
/// is deliberately no `DerefMut`: every write must say so.
#[derive(Clone, Default)]
pub(crate) struct Shared<T>(Arc<T>);

impl<T: Clone> Shared<T> {
    pub(crate) fn new(value: T) -> Self {
        Self(Arc::new(value))
    }

    /// The value to write, copied first if anything else holds it.
    #[inline]
    pub(crate) fn make_mut(&mut self) -> &mut T {
        Arc::make_mut(&mut self.0)
    }

    /// Where the value lives: one address per copy, for counting shared bytes once.
    pub(crate) fn addr(&self) -> usize {
        Arc::as_ptr(&self.0) as *const () as usize
    }
}

impl<T> Deref for Shared<T> {
    type Target = T;
    #[inline]
    fn deref(&self) -> &T {
        &self.0
    }
}

impl<'a, T> IntoIterator for &'a Shared<Vec<T>> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl<T: std::fmt::Debug> std::fmt::Debug for Shared<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

#[cfg(test)]
mod tests {
    use super::Shared;

    #[test]
    fn a_write_copies_only_what_is_shared() {
        let mut live = Shared::new(vec![1, 2, 3]);
        let saved = live.clone();
        assert_eq!(live.addr(), saved.addr());
        live.make_mut().push(4);
        assert_ne!(live.addr(), saved.addr());
        assert_eq!(*saved, [1, 2, 3]);
        assert_eq!(*live, [1, 2, 3, 4]);
        let before = live.addr();
        live.make_mut().push(5);
        assert_eq!(
            live.addr(),
            before,
            "a value nothing else holds is written in place"
        );
    }
}
