//! Neighbourhood scales: for every row, the distances to its k nearest other
//! rows, kept exact under inserts and removals.
//!
//! They serve the contextual dissimilarity measure of Jégou, Harzallah and
//! Schmid ("A contextual dissimilarity measure for accurate and efficient
//! image search", CVPR 2007), the bag-of-features counterpart of the
//! paper's ranking: a distance d(q, x) divided by √(r_q · r_x), where r_x is
//! the mean distance of x to its k nearest neighbours. Shapes of a class
//! whose members lie far apart (a strongly articulated animal) and shapes in
//! a crowded region of descriptor space are then judged on the same scale,
//! which is what a single threshold (the paper's ROC, Sec. 5) needs. The
//! ranking (`heatseek_ingest::ranking::scaled_distance`) divides by
//! max(r_q, r_x) instead of the geometric mean: on the benchmark it was
//! chosen on, the far tail (FPR at FNR = 1%) was half the geometric mean's.
//!
//! Rows are kept in the index's row order: `lists[r]` belongs to row r and
//! moves with it on a swap-remove.
//!
//! A build can be done all at once ([`Neighbourhoods::build`]) or planned
//! and filled a few rows at a time ([`Neighbourhoods::planned`],
//! [`lists_of`]): a row not yet built takes no part in the upkeep (its list
//! is computed later against every row then present), so the lists end the
//! same either way.

use rayon::prelude::*;

pub(crate) use crate::nearest::{k_nearest, offer, Near, TILE};
use crate::partition::Partition;
use crate::{kernel, Metric};

/// The k smallest distances of every row to the other rows.
#[derive(Debug, Clone)]
pub(crate) struct Neighbourhoods {
    /// k, the neighbours per row (≥ 1).
    pub k: usize,
    /// lists  #N, each ascending by distance, of min(k, N − 1) entries.
    pub lists: Vec<Vec<Near>>,
    /// scales  #N: the mean of each list (0 for an empty list).
    pub scales: Vec<f32>,
    /// built  #N: whether row r's list has been computed.
    pub built: Vec<bool>,
    /// Rows whose list is still to be computed.
    pub pending: usize,
    /// The clusters of a partitioned build in progress (dropped once no
    /// list is pending).
    pub partition: Option<Partition>,
    /// Whether some list was computed by a partitioned build (among the
    /// rows of the clusters nearest to it, not every row).
    pub approximate: bool,
}

impl Neighbourhoods {
    pub fn new(k: usize) -> Self {
        Neighbourhoods {
            k: k.max(1),
            lists: Vec::new(),
            scales: Vec::new(),
            built: Vec::new(),
            pending: 0,
            partition: None,
            approximate: false,
        }
    }

    /// Lists for `rows` rows, none of them computed yet.
    pub fn planned(k: usize, rows: usize) -> Self {
        Neighbourhoods {
            k: k.max(1),
            lists: vec![Vec::new(); rows],
            scales: vec![0.0; rows],
            built: vec![false; rows],
            pending: rows,
            partition: None,
            approximate: false,
        }
    }

    /// The list of the k smallest of `distances` (to the rows of `ids`),
    /// leaving out position `skip` (the row itself).
    pub fn list_of(&self, distances: &[f32], ids: &[u64], skip: Option<usize>) -> Vec<Near> {
        let mut list = Vec::with_capacity(self.k + 1);
        for (j, (&d, &id)) in distances.iter().zip(ids).enumerate() {
            if Some(j) != skip {
                offer(&mut list, self.k, d, id);
            }
        }
        list
    }

    /// The lists of every row of `data`  #N by `dim` (row-major; `ids`  #N),
    /// by the index's distance kernel. Each pair is measured once (the kernel is
    /// symmetric, bit for bit) and offered to both rows; a list is the k
    /// smallest values whatever order they come in, so the result is the
    /// same as N single passes, on any number of threads.
    pub fn build(
        metric: Metric,
        dim: usize,
        data: &[f32],
        ids: &[u64],
        k: usize,
        parallel: bool,
    ) -> Self {
        let mut n = Neighbourhoods::new(k);
        let k = n.k;
        let rows = data.len() / dim.max(1);
        let row = |i: usize| &data[i * dim..(i + 1) * dim];
        // Tile `a` against every row from the tile on: pair (i, j), i < j,
        // is measured in the tile of i only.
        let tile = |mut lists: Vec<Vec<Near>>, a: usize| {
            if lists.is_empty() {
                lists = vec![Vec::new(); rows];
            }
            let own = a * TILE..((a + 1) * TILE).min(rows);
            for j in own.start..rows {
                let rj = row(j);
                for i in own.clone().take_while(|&i| i < j) {
                    let d = kernel::distance(metric, row(i), rj);
                    offer(&mut lists[i], k, d, ids[j]);
                    offer(&mut lists[j], k, d, ids[i]);
                }
            }
            lists
        };
        let merge = |mut a: Vec<Vec<Near>>, b: Vec<Vec<Near>>| {
            if a.is_empty() {
                return b;
            }
            for (la, lb) in a.iter_mut().zip(b) {
                for e in lb {
                    offer(la, k, e.distance, e.id);
                }
            }
            a
        };
        let tiles = rows.div_ceil(TILE);
        let mut lists = if parallel {
            (0..tiles)
                .into_par_iter()
                .fold(Vec::new, tile)
                .reduce(Vec::new, merge)
        } else {
            (0..tiles).fold(Vec::new(), tile)
        };
        lists.resize(rows, Vec::new());
        for l in lists {
            n.push(l);
        }
        n
    }

    /// Appends a row's list (computed).
    pub fn push(&mut self, list: Vec<Near>) {
        self.scales.push(mean(&list));
        self.lists.push(list);
        self.built.push(true);
    }

    /// Offers distance `d` to row `id` to row `r`'s list (if computed);
    /// keeps its scale current.
    pub fn offer_to(&mut self, r: usize, d: f32, id: u64) {
        if self.built[r] && offer(&mut self.lists[r], self.k, d, id) {
            self.scales[r] = mean(&self.lists[r]);
        }
    }

    /// Replaces row `r`'s list; the row counts as computed from now on.
    pub fn set(&mut self, r: usize, list: Vec<Near>) {
        self.scales[r] = mean(&list);
        self.lists[r] = list;
        if !self.built[r] {
            self.built[r] = true;
            self.pending -= 1;
            if self.pending == 0 {
                self.partition = None;
            }
        }
    }

    /// Whether a row at distance `d` from row `r` may be in its list (so
    /// that removing that row changes the list); never for a row not yet
    /// computed.
    pub fn holds(&self, r: usize, d: f32) -> bool {
        let list = &self.lists[r];
        self.built[r] && (list.len() < self.k || list.last().is_some_and(|last| d <= last.distance))
    }

    pub fn swap_remove(&mut self, r: usize) {
        if let Some(p) = &mut self.partition {
            p.swap_remove(r);
        }
        if !self.built[r] {
            self.pending -= 1;
            if self.pending == 0 {
                self.partition = None;
            }
        }
        self.lists.swap_remove(r);
        self.scales.swap_remove(r);
        self.built.swap_remove(r);
    }

    pub fn memory_bytes(&self) -> usize {
        self.lists.capacity() * std::mem::size_of::<Vec<f32>>()
            + self
                .lists
                .iter()
                .map(|l| l.capacity() * std::mem::size_of::<Near>())
                .sum::<usize>()
            + self.scales.capacity() * 4
            + self.built.capacity()
            + self.partition.as_ref().map_or(0, Partition::memory_bytes)
    }
}

/// The lists of `targets` (rows of `data`  #N by `dim`, `ids`  #N), each
/// against every other row: one pass over `data` per [`TILE`] targets, tiles
/// over threads when `parallel`. The same lists as [`Neighbourhoods::build`]
/// gives.
pub(crate) fn lists_of(
    metric: Metric,
    dim: usize,
    data: &[f32],
    ids: &[u64],
    targets: &[usize],
    k: usize,
    parallel: bool,
) -> Vec<Vec<Near>> {
    let row = |i: usize| &data[i * dim..(i + 1) * dim];
    let queries: Vec<(&[f32], Option<u64>)> =
        targets.iter().map(|&i| (row(i), Some(ids[i]))).collect();
    k_nearest(metric, dim, data, ids, None, &queries, k, parallel)
}

/// The mean distance of `list` (0 when empty), summed in f64.
pub(crate) fn mean(list: &[Near]) -> f32 {
    if list.is_empty() {
        return 0.0;
    }
    (list.iter().map(|e| e.distance as f64).sum::<f64>() / list.len() as f64) as f32
}

/// The mean of plain distances (0 when empty), summed in f64.
pub(crate) fn mean_of(distances: &[f32]) -> f32 {
    if distances.is_empty() {
        return 0.0;
    }
    (distances.iter().map(|&d| d as f64).sum::<f64>() / distances.len() as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offer_keeps_the_k_smallest_in_order() {
        let mut l = Vec::new();
        for (i, d) in [5.0, 1.0, 4.0, 2.0, 3.0, 0.5].into_iter().enumerate() {
            offer(&mut l, 3, d, i as u64);
        }
        let d = |l: &[Near]| l.iter().map(|e| e.distance).collect::<Vec<_>>();
        assert_eq!(d(&l), vec![0.5, 1.0, 2.0]);
        assert_eq!(l.iter().map(|e| e.id).collect::<Vec<_>>(), vec![5, 1, 3]);
        assert!(
            !offer(&mut l, 3, 2.0, 9),
            "a tie with the last changes nothing"
        );
        assert!(offer(&mut l, 3, 1.5, 9));
        assert_eq!(d(&l), vec![0.5, 1.0, 1.5]);
        assert_eq!(mean(&l), 1.0);
        assert_eq!(mean(&[]), 0.0);
        assert_eq!(mean_of(&[1.0, 2.0]), 1.5);
    }
}
