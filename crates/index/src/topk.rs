//! Bounded top-k selection: a max-heap of the k best (distance, id) pairs.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// One scored item; ordered by distance, then by id, so that ties are broken
/// deterministically (smaller id first).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scored {
    pub(crate) distance: f32,
    pub(crate) id: u64,
}

impl Ord for Scored {
    fn cmp(&self, other: &Self) -> Ordering {
        // total_cmp: distances are finite (inputs are checked), so this is the
        // ordinary order, and it keeps Ord lawful without unwraps.
        self.distance
            .total_cmp(&other.distance)
            .then(self.id.cmp(&other.id))
    }
}
impl PartialOrd for Scored {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl PartialEq for Scored {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Scored {}

/// The k smallest items pushed so far. The heap's top is the worst kept item,
/// so a candidate that does not beat it is rejected with one comparison —
/// the common case in a scan, which keeps the selection off the critical path.
#[derive(Debug, Clone)]
pub(crate) struct TopK {
    k: usize,
    heap: BinaryHeap<Scored>,
}

impl TopK {
    pub(crate) fn new(k: usize) -> Self {
        // Cap the preallocation: k may be "the whole library" or larger.
        TopK {
            k,
            heap: BinaryHeap::with_capacity(k.min(4096)),
        }
    }

    /// The distance an item must beat (or tie with a smaller id) to enter;
    /// +∞ while fewer than k items are kept.
    pub(crate) fn threshold(&self) -> f32 {
        if self.heap.len() < self.k {
            f32::INFINITY
        } else {
            self.heap.peek().map_or(f32::INFINITY, |s| s.distance)
        }
    }

    #[inline]
    pub(crate) fn push(&mut self, item: Scored) {
        if self.k == 0 {
            return;
        }
        if self.heap.len() < self.k {
            self.heap.push(item);
        } else if let Some(mut top) = self.heap.peek_mut() {
            if item < *top {
                *top = item;
            }
        }
    }

    /// Merge another partial result (from another thread's blocks) into this.
    /// Both sides must have the same k.
    pub(crate) fn merge(self, other: TopK) -> TopK {
        let (mut big, small) = if self.heap.len() >= other.heap.len() {
            (self, other)
        } else {
            (other, self)
        };
        for item in small.heap {
            big.push(item);
        }
        big
    }

    /// The kept items, nearest first.
    pub(crate) fn into_sorted(self) -> Vec<Scored> {
        self.heap.into_sorted_vec()
    }
}
