//! Typed data that effects attach to nodes or structures (the thesis's per-module storage).
//!
//! A column is one value per node (or structure), stored by row beside the built-in arrays
//! and moved with them on every removal and reordering, so it never falls out of line. Its
//! values are part of the state: they enter the state hash and snapshots, through a fixed
//! little-endian bincode encoding.

use crate::hash::StateHasher;
use crate::nodes::permute;
use crate::shared::Shared;
use crate::{Error, SnapshotError};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::any::Any;
use std::marker::PhantomData;

/// What a column can hold: plain data with a platform-independent encoding.
pub trait ColumnValue: Clone + Send + Sync + Serialize + DeserializeOwned + 'static {}
impl<T: Clone + Send + Sync + Serialize + DeserializeOwned + 'static> ColumnValue for T {}

/// The typed key of a column, returned when it is attached; cheap to copy into an effect.
pub struct Column<T> {
    index: usize,
    _type: PhantomData<fn() -> T>,
}

impl<T> Clone for Column<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Column<T> {}
impl<T> std::fmt::Debug for Column<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Column({})", self.index)
    }
}

/// The fixed encoding of column values, snapshots and hash input.
pub(crate) fn encoding()
-> bincode::config::Configuration<bincode::config::LittleEndian, bincode::config::Fixint> {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
}

/// A column with its type erased, so the world can move rows without knowing what they hold.
trait AnyColumn: Send + Sync {
    fn name(&self) -> &str;
    fn push_default(&mut self);
    fn push_copy_of(&mut self, row: usize);
    fn swap_remove(&mut self, row: usize);
    fn permute(&mut self, order: &[usize]);
    fn hash_row(&self, row: usize, h: &mut StateHasher);
    fn encode(&self) -> Vec<u8>;
    /// Replaces the values from `bytes`, which must hold exactly `rows` of them.
    fn decode(
        &mut self,
        kind: &'static str,
        bytes: &[u8],
        rows: usize,
    ) -> Result<(), SnapshotError>;
    fn clone_box(&self) -> Box<dyn AnyColumn>;
    /// Where the values live and their heap bytes (inline bytes only: a `String` in a value
    /// counts its pointer, not its text).
    fn part(&self) -> (usize, usize);
    fn as_any(&self) -> &dyn Any;
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

#[derive(Clone)]
struct Typed<T> {
    name: String,
    default: T,
    /// Shared with the saves until written: a save copies only the columns that changed.
    values: Shared<Vec<T>>,
}

impl<T: ColumnValue> AnyColumn for Typed<T> {
    fn name(&self) -> &str {
        &self.name
    }
    fn push_default(&mut self) {
        self.values.make_mut().push(self.default.clone());
    }
    fn push_copy_of(&mut self, row: usize) {
        let copy = self.values[row].clone();
        self.values.make_mut().push(copy);
    }
    fn swap_remove(&mut self, row: usize) {
        self.values.make_mut().swap_remove(row);
    }
    fn permute(&mut self, order: &[usize]) {
        permute(self.values.make_mut(), order);
    }
    fn hash_row(&self, row: usize, h: &mut StateHasher) {
        // Encoding plain data into memory cannot fail; a value whose Serialize impl reports
        // an error contributes nothing rather than aborting the hash.
        let _ = bincode::serde::encode_into_std_write(&self.values[row], h, encoding());
    }
    fn encode(&self) -> Vec<u8> {
        bincode::serde::encode_to_vec(&*self.values, encoding()).unwrap_or_default()
    }
    fn decode(
        &mut self,
        kind: &'static str,
        bytes: &[u8],
        rows: usize,
    ) -> Result<(), SnapshotError> {
        let name = || self.name.clone();
        let (values, used): (Vec<T>, usize) =
            crate::decode_bounded(bytes, encoding()).map_err(|e| {
                SnapshotError::UndecodableColumn {
                    kind,
                    name: name(),
                    reason: e.to_string(),
                }
            })?;
        if values.len() != rows {
            return Err(SnapshotError::ColumnLength {
                kind,
                name: name(),
                values: values.len(),
                rows,
            });
        }
        if used != bytes.len() {
            return Err(SnapshotError::ColumnTrailingBytes {
                kind,
                name: name(),
                count: bytes.len() - used,
            });
        }
        self.values = Shared::new(values);
        Ok(())
    }
    fn clone_box(&self) -> Box<dyn AnyColumn> {
        Box::new(self.clone())
    }
    fn part(&self) -> (usize, usize) {
        let bytes = self.values.capacity() * std::mem::size_of::<T>();
        (self.values.addr(), bytes)
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// The columns attached to one kind of row (nodes or structures).
#[derive(Default)]
pub(crate) struct Columns {
    list: Vec<Box<dyn AnyColumn>>,
}

impl Clone for Columns {
    fn clone(&self) -> Self {
        Self {
            list: self.list.iter().map(|c| c.clone_box()).collect(),
        }
    }
}

impl std::fmt::Debug for Columns {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list()
            .entries(self.list.iter().map(|c| c.name()))
            .finish()
    }
}

impl Columns {
    /// Attaches a column with `rows` default values; its name must be new.
    pub(crate) fn attach<T: ColumnValue>(
        &mut self,
        kind: &'static str,
        name: &str,
        default: T,
        rows: usize,
    ) -> Result<Column<T>, Error> {
        if self.list.iter().any(|c| c.name() == name) {
            return Err(Error::ColumnExists {
                kind,
                name: name.to_owned(),
            });
        }
        let values = vec![default.clone(); rows];
        self.list.push(Box::new(Typed {
            name: name.to_owned(),
            default,
            values: Shared::new(values),
        }));
        Ok(Column {
            index: self.list.len() - 1,
            _type: PhantomData,
        })
    }

    /// The column `name` if it is attached with type `T`.
    pub(crate) fn find<T: ColumnValue>(&self, name: &str) -> Option<Column<T>> {
        let index = self.list.iter().position(|c| c.name() == name)?;
        self.list[index]
            .as_any()
            .is::<Typed<T>>()
            .then_some(Column {
                index,
                _type: PhantomData,
            })
    }

    pub(crate) fn get<T: ColumnValue>(&self, key: Column<T>) -> Result<&[T], Error> {
        self.list
            .get(key.index)
            .and_then(|c| c.as_any().downcast_ref::<Typed<T>>())
            .map(|t| t.values.as_slice())
            .ok_or_else(|| Error::ForeignColumn(format!("#{}", key.index)))
    }

    pub(crate) fn get_mut<T: ColumnValue>(&mut self, key: Column<T>) -> Result<&mut [T], Error> {
        self.list
            .get_mut(key.index)
            .and_then(|c| c.as_any_mut().downcast_mut::<Typed<T>>())
            .map(|t| t.values.make_mut().as_mut_slice())
            .ok_or_else(|| Error::ForeignColumn(format!("#{}", key.index)))
    }

    /// Whether `other` has the same columns, by name and type, in the same order: a key of
    /// one is then a key of the other.
    pub(crate) fn same_layout(&self, other: &Columns) -> bool {
        let alike = |a: &dyn AnyColumn, b: &dyn AnyColumn| {
            a.name() == b.name() && a.as_any().type_id() == b.as_any().type_id()
        };
        self.list.len() == other.list.len()
            && (self.list.iter().zip(&other.list)).all(|(a, b)| alike(a.as_ref(), b.as_ref()))
    }

    /// Each column's values: where they live and their heap bytes.
    pub(crate) fn parts(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.list.iter().map(|c| c.part())
    }

    pub(crate) fn push_default(&mut self) {
        self.list.iter_mut().for_each(|c| c.push_default());
    }
    /// Appends a row copying row `row`: a structure's pieces inherit its values.
    pub(crate) fn push_copy_of(&mut self, row: usize) {
        self.list.iter_mut().for_each(|c| c.push_copy_of(row));
    }
    pub(crate) fn swap_remove(&mut self, row: usize) {
        self.list.iter_mut().for_each(|c| c.swap_remove(row));
    }
    pub(crate) fn permute(&mut self, order: &[usize]) {
        self.list.iter_mut().for_each(|c| c.permute(order));
    }
    pub(crate) fn hash_row(&self, row: usize, h: &mut StateHasher) {
        self.list.iter().for_each(|c| c.hash_row(row, h));
    }

    /// Every column as `(name, encoded values in row order)`.
    pub(crate) fn encode(&self) -> Vec<(String, Vec<u8>)> {
        self.list
            .iter()
            .map(|c| (c.name().to_owned(), c.encode()))
            .collect()
    }

    /// Replaces every column's values from `encoded`, which must name exactly these columns;
    /// `kind` (`"node"` or `"structure"`) is for the errors.
    pub(crate) fn decode(
        &mut self,
        kind: &'static str,
        encoded: &[(String, Vec<u8>)],
        rows: usize,
    ) -> Result<(), SnapshotError> {
        if encoded.len() != self.list.len() {
            return Err(SnapshotError::ColumnCount {
                kind,
                found: encoded.len(),
                attached: self.list.len(),
            });
        }
        for (i, (name, bytes)) in encoded.iter().enumerate() {
            if encoded[..i].iter().any(|(other, _)| other == name) {
                return Err(SnapshotError::DuplicateColumn {
                    kind,
                    name: name.clone(),
                });
            }
            let column = self
                .list
                .iter_mut()
                .find(|c| c.name() == name)
                .ok_or_else(|| SnapshotError::UnknownColumn {
                    kind,
                    name: name.clone(),
                })?;
            column.decode(kind, bytes, rows)?;
        }
        Ok(())
    }
}
