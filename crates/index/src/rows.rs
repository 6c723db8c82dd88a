//! Where an index keeps its f32 rows: in memory, or in a file mapped into
//! memory ([`crate::Index::keep_rows_in`]).
//!
//! A scan with the 8-bit codes reads the f32 rows only of the few hundred
//! candidates it re-ranks, so a mapped file need not be resident: the
//! operating system keeps the pages read and writes back and evicts the
//! others, and the process's own memory holds the codes instead of the
//! rows (at 1M SS-BoF rows of V = 48, 4.7 GB a node need not hold).

use std::fs::File;
use std::ops::{Deref, DerefMut};

use memmap2::MmapMut;

/// N by D row-major f32 values, as a growable slice.
#[derive(Debug)]
pub(crate) enum Rows {
    Heap(Vec<f32>),
    Mapped(Mapped),
}

/// Rows in `file`, mapped: `len` values in use of `capacity`.
#[derive(Debug)]
pub(crate) struct Mapped {
    file: File,
    /// None while the capacity is 0 (a map cannot be empty).
    map: Option<MmapMut>,
    len: usize,
    capacity: usize,
}

impl Rows {
    pub(crate) fn with_capacity(values: usize) -> Rows {
        Rows::Heap(Vec::with_capacity(values))
    }

    /// The same values in `file` (emptied first), mapped; room for
    /// `capacity` values (at least those held).
    pub(crate) fn mapped(&self, file: File, capacity: usize) -> std::io::Result<Rows> {
        let mut m = Mapped {
            file,
            map: None,
            len: 0,
            capacity: 0,
        };
        m.file.set_len(0)?;
        m.reserve(capacity.max(self.len()))?;
        m.extend_from_slice(self)?;
        Ok(Rows::Mapped(m))
    }

    /// Values the rows have room for.
    pub(crate) fn capacity(&self) -> usize {
        match self {
            Rows::Heap(v) => v.capacity(),
            Rows::Mapped(m) => m.capacity,
        }
    }

    pub(crate) fn is_mapped(&self) -> bool {
        matches!(self, Rows::Mapped(_))
    }

    /// Bytes of the process's own memory the rows take (a mapped file's
    /// pages are the operating system's to keep or evict).
    pub(crate) fn heap_bytes(&self) -> usize {
        match self {
            Rows::Heap(v) => v.capacity() * 4,
            Rows::Mapped(_) => 0,
        }
    }

    /// Bytes of the mapped file (0 in memory).
    pub(crate) fn mapped_bytes(&self) -> usize {
        match self {
            Rows::Heap(_) => 0,
            Rows::Mapped(m) => m.capacity * 4,
        }
    }

    /// Appends `values`. A mapped file that cannot grow (a full disk) is an
    /// error and leaves the rows as they were.
    pub(crate) fn extend_from_slice(&mut self, values: &[f32]) -> std::io::Result<()> {
        match self {
            Rows::Heap(v) => {
                v.extend_from_slice(values);
                Ok(())
            }
            Rows::Mapped(m) => m.extend_from_slice(values),
        }
    }

    /// Room for `extra` more values (after which appending them cannot
    /// fail).
    pub(crate) fn reserve(&mut self, extra: usize) -> std::io::Result<()> {
        match self {
            Rows::Heap(v) => {
                v.reserve(extra);
                Ok(())
            }
            Rows::Mapped(m) => m.reserve(m.len + extra),
        }
    }

    pub(crate) fn truncate(&mut self, len: usize) {
        match self {
            Rows::Heap(v) => v.truncate(len),
            Rows::Mapped(m) => m.len = m.len.min(len),
        }
    }
}

impl Mapped {
    /// Grows the file and its map to hold `capacity` values (doubling, so
    /// that appends cost amortized O(1) remaps).
    fn reserve(&mut self, capacity: usize) -> std::io::Result<()> {
        if capacity <= self.capacity {
            return Ok(());
        }
        let capacity = capacity.max(2 * self.capacity).max(1024);
        let bytes = capacity
            .checked_mul(4)
            .ok_or_else(|| std::io::Error::other("mapped rows too large"))?;
        // The file grows under the old map, which stays valid for its own
        // length: if growing or mapping fails, the rows are as they were.
        self.file.set_len(bytes as u64)?;
        // SAFETY: the file is this index's own (an unlinked temporary file
        // or one the caller gave up): no other process or mapping changes
        // it while it is mapped, and its length was just set to `bytes`.
        let map = unsafe { MmapMut::map_mut(&self.file)? };
        // Re-ranking reads scattered rows: no read-around of their
        // neighbours (which would fill the page cache with rows no one asked
        // for). A hint only; its failure changes nothing else.
        #[cfg(unix)]
        let _ = map.advise(memmap2::Advice::Random);
        self.map = Some(map);
        self.capacity = capacity;
        Ok(())
    }

    fn extend_from_slice(&mut self, values: &[f32]) -> std::io::Result<()> {
        let len = self.len + values.len();
        self.reserve(len)?;
        let start = self.len;
        self.len = len;
        self.as_mut_slice()[start..].copy_from_slice(values);
        Ok(())
    }

    fn as_slice(&self) -> &[f32] {
        match &self.map {
            // SAFETY: the map is page-aligned (so aligned for f32) and holds
            // `capacity ≥ len` f32 values; every bit pattern is an f32.
            Some(map) => unsafe {
                std::slice::from_raw_parts(map.as_ptr().cast::<f32>(), self.len)
            },
            None => &[],
        }
    }

    fn as_mut_slice(&mut self) -> &mut [f32] {
        let len = self.len;
        match &mut self.map {
            // SAFETY: as in `as_slice`, through the map's unique borrow.
            Some(map) => unsafe {
                std::slice::from_raw_parts_mut(map.as_mut_ptr().cast::<f32>(), len)
            },
            None => &mut [],
        }
    }
}

impl Deref for Rows {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        match self {
            Rows::Heap(v) => v,
            Rows::Mapped(m) => m.as_slice(),
        }
    }
}

impl DerefMut for Rows {
    fn deref_mut(&mut self) -> &mut [f32] {
        match self {
            Rows::Heap(v) => v,
            Rows::Mapped(m) => m.as_mut_slice(),
        }
    }
}

impl Clone for Rows {
    /// A copy in memory (a mapped file is not shared between indexes).
    fn clone(&self) -> Rows {
        Rows::Heap(self.to_vec())
    }
}
