//! The neighbourhood radii an [`Index`] keeps (see
//! [`crate::neighbourhood`]): built at once or in steps, and read.

use std::collections::HashSet;

use super::{Hit, Index, NeighbourhoodLists, PARALLEL_MIN_ENTRIES};
use crate::neighbourhood::{self, Near, Neighbourhoods};
use crate::{Filter, IndexError};

/// Complete neighbourhood lists as they stood, to persist and restore
/// ([`Index::neighbourhood_checkpoint`], [`Index::restore_neighbourhoods`]).
#[derive(Debug, Clone, PartialEq)]
pub struct NeighbourhoodCheckpoint {
    pub k: usize,
    /// Whether some list came from a partitioned build
    /// ([`Index::neighbourhoods_approximate`]).
    pub approximate: bool,
    /// (id, its list: ascending distances to the ids of its nearest).
    pub rows: Vec<(u64, Vec<Near>)>,
}

/// What [`Index::restore_neighbourhoods`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Restored {
    /// Lists taken as they were.
    pub kept: usize,
    /// Lists left to compute: their rows had a shape deleted since among
    /// their nearest, or were added since.
    pub pending: usize,
    /// Rows added since the checkpoint (offered to the kept lists).
    pub added: usize,
}

impl Index {
    /// Keeps, from now on, every row's distances to its `k` nearest other
    /// rows (all tags), exact under [`Index::insert`] and [`Index::remove`]:
    /// an insert then costs one pass over the rows (as a search does), a
    /// removal one pass plus one per 16 rows that had the removed row among
    /// their k nearest. Building them measures each of the N²/2 pairs once,
    /// in tiles of rows that stay in cache (O(N²·D), over threads for large
    /// N; 15 s at N = 20,000, D = 1176 on two cores); rows a planned build
    /// ([`Index::plan_neighbourhoods`]) has already computed are kept. `k` =
    /// 0 drops them. See [`Index::neighbourhood_scale`].
    pub fn keep_neighbourhoods(&mut self, k: usize) {
        if k == 0 {
            self.neighbourhoods = None;
            return;
        }
        let parallel = self.data.len() >= PARALLEL_MIN_ENTRIES / 16;
        match &self.neighbourhoods {
            Some(n) if n.k == k && n.pending == 0 => {}
            Some(n) if n.k == k && n.pending < self.len() => self.complete_pending_neighbourhoods(),
            _ if self.partitioned_probes(self.len()).is_some() => {
                self.neighbourhoods = Some(Neighbourhoods::planned(k, self.len()));
                self.complete_pending_neighbourhoods();
            }
            _ => {
                self.neighbourhoods = Some(Neighbourhoods::build(
                    self.metric,
                    self.dim,
                    &self.data,
                    &self.ids,
                    k,
                    parallel,
                ));
            }
        }
    }

    /// As [`Index::keep_neighbourhoods`], but computes nothing now: every
    /// row's list is pending until [`Index::set_neighbourhood_lists`] gives
    /// it (a build in steps, while searches go on). Inserts and removals
    /// keep the computed lists exact meanwhile; the scales are reported
    /// only once no list is pending. Keeps lists already kept for `k`.
    pub fn plan_neighbourhoods(&mut self, k: usize) {
        if k == 0 {
            self.neighbourhoods = None;
        } else if self.neighbourhoods.as_ref().is_none_or(|n| n.k != k) {
            self.neighbourhoods = Some(Neighbourhoods::planned(k, self.len()));
        }
    }

    /// (k, rows whose list is pending) of the kept neighbourhoods.
    pub fn neighbourhood_progress(&self) -> Option<(usize, usize)> {
        self.neighbourhoods.as_ref().map(|n| (n.k, n.pending))
    }

    /// Up to `max` ids whose neighbourhood list is pending, in row order.
    pub fn pending_neighbourhood_ids(&self, max: usize) -> Vec<u64> {
        match &self.neighbourhoods {
            Some(n) if n.pending > 0 => n
                .built
                .iter()
                .enumerate()
                .filter(|(_, &b)| !b)
                .map(|(r, _)| self.ids[r])
                .take(max)
                .collect(),
            _ => Vec::new(),
        }
    }

    /// The lists of stored `ids` against every row now stored (unknown ids
    /// left out): one pass over the rows per 16 ids, over threads when the
    /// index is large. Reads only, so that searches go on meanwhile.
    pub fn neighbourhood_lists_for(&self, ids: &[u64]) -> NeighbourhoodLists {
        let k = self.neighbourhoods.as_ref().map_or(1, |n| n.k);
        let (ids, rows): (Vec<u64>, Vec<usize>) = ids
            .iter()
            .filter_map(|id| self.rows.get(id).map(|&r| (*id, r)))
            .unzip();
        let parallel = self.data.len() >= PARALLEL_MIN_ENTRIES / 16;
        let lists = neighbourhood::lists_of(
            self.metric,
            self.dim,
            &self.data,
            &self.ids,
            &rows,
            k,
            parallel,
        );
        NeighbourhoodLists {
            generation: self.generation,
            k,
            lists: ids.into_iter().zip(lists).collect(),
        }
    }

    /// Takes lists from [`Index::neighbourhood_lists_for`] for the rows
    /// still pending; returns false (and takes none) if a row was inserted
    /// or removed since they were computed or the k differs, so that a list
    /// never misses a row.
    pub fn set_neighbourhood_lists(&mut self, lists: NeighbourhoodLists) -> bool {
        let Some(n) = &mut self.neighbourhoods else {
            return false;
        };
        if lists.generation != self.generation || lists.k != n.k {
            return false;
        }
        for (id, list) in lists.lists {
            if let Some(&r) = self.rows.get(&id) {
                if !n.built[r] {
                    n.set(r, list);
                }
            }
        }
        true
    }

    /// The k of [`Index::keep_neighbourhoods`], once every list is
    /// computed (None while a planned build is pending).
    pub fn neighbourhood_k(&self) -> Option<usize> {
        self.complete_neighbourhoods().map(|n| n.k)
    }

    pub(super) fn complete_neighbourhoods(&self) -> Option<&Neighbourhoods> {
        self.neighbourhoods.as_ref().filter(|n| n.pending == 0)
    }

    /// r_x of stored `id`: the mean distance to its k nearest other rows
    /// (fewer when the index holds k or fewer others; 0 when it holds no
    /// other). None without complete neighbourhoods or for an unknown id.
    pub fn neighbourhood_scale(&self, id: u64) -> Option<f32> {
        let n = self.complete_neighbourhoods()?;
        Some(n.scales[*self.rows.get(&id)?])
    }

    /// The largest r_x of the rows (None without complete neighbourhoods
    /// or rows): the bound that makes a scaled top-k exact from a finite
    /// pool.
    pub fn max_neighbourhood_scale(&self) -> Option<f32> {
        let n = self.complete_neighbourhoods()?;
        n.scales.iter().copied().reduce(f32::max)
    }

    /// r_q of `query`  #D: its mean distance to its k nearest rows, `exclude`
    /// left out (the query's own row, for a stored query). As
    /// [`Index::neighbourhood_scale`] for a stored vector. None without
    /// neighbourhoods.
    pub fn query_neighbourhood_scale(
        &self,
        query: &[f32],
        exclude: Option<u64>,
    ) -> Result<Option<f32>, IndexError> {
        let Some(k) = self.neighbourhood_k() else {
            return Ok(None);
        };
        let hits = self.search(query, k + 1, Filter::All)?;
        Ok(self.neighbourhood_scale_of_hits(&hits, exclude))
    }

    /// r_q from `hits`, the head of a search of the query over every row
    /// (`Filter::All`) holding at least k + 1 hits or every row: the value
    /// of [`Index::query_neighbourhood_scale`] without its scan. None
    /// without neighbourhoods.
    pub fn neighbourhood_scale_of_hits(&self, hits: &[Hit], exclude: Option<u64>) -> Option<f32> {
        let k = self.neighbourhood_k()?;
        let list: Vec<f32> = hits
            .iter()
            .filter(|h| Some(h.id) != exclude)
            .take(k)
            .map(|h| h.distance)
            .collect();
        Some(neighbourhood::mean_of(&list))
    }

    /// The complete lists (None while a build is pending or without
    /// neighbourhoods), in row order.
    pub fn neighbourhood_checkpoint(&self) -> Option<NeighbourhoodCheckpoint> {
        let n = self.complete_neighbourhoods()?;
        Some(NeighbourhoodCheckpoint {
            k: n.k,
            approximate: n.approximate,
            rows: self
                .ids
                .iter()
                .copied()
                .zip(n.lists.iter().cloned())
                .collect(),
        })
    }

    /// Keeps neighbourhoods of `checkpoint.k` from a checkpoint of this
    /// index's vectors taken earlier (the same vectors per id): a list is
    /// kept as it was unless a shape deleted since is in it (then it is
    /// pending, as is every row added since); each row added since is
    /// offered to the kept lists now (one pass over the rows each). The
    /// pending lists are computed as after [`Index::plan_neighbourhoods`];
    /// once they are, every list is the one an exact build would give,
    /// unless the checkpoint's came from a partitioned build (its lists are
    /// then kept as they were, see [`crate::NeighbourhoodBuild`]).
    pub fn restore_neighbourhoods(&mut self, checkpoint: NeighbourhoodCheckpoint) -> Restored {
        let k = checkpoint.k.max(1);
        let mut n = Neighbourhoods::planned(k, self.len());
        n.approximate = checkpoint.approximate;
        let mut report = Restored::default();
        let mut seen = HashSet::with_capacity(checkpoint.rows.len());
        for (id, list) in checkpoint.rows {
            seen.insert(id);
            let Some(&r) = self.rows.get(&id) else {
                continue;
            };
            let intact = list.len() <= k
                && list
                    .iter()
                    .all(|e| e.id != id && self.rows.contains_key(&e.id))
                && list.windows(2).all(|w| w[0].distance <= w[1].distance);
            if intact && !n.built[r] {
                n.set(r, list);
                report.kept += 1;
            }
        }
        let added: Vec<usize> = (0..self.len())
            .filter(|&r| !seen.contains(&self.ids[r]))
            .collect();
        report.added = added.len();
        let kept: Vec<usize> = (0..self.len()).filter(|&r| n.built[r]).collect();
        if added.len() <= kept.len() {
            for r in added {
                // (added rows stay pending, so this reaches kept lists only)
                let distances = self.distances_to(&self.data[r * self.dim..(r + 1) * self.dim]);
                for (j, &d) in distances.iter().enumerate() {
                    if j != r {
                        n.offer_to(j, d, self.ids[r]);
                    }
                }
            }
        } else if !kept.is_empty() {
            // More rows added than kept (a small checkpoint of a library
            // that grew): each kept list against the added rows only, not
            // each added row against every row.
            let d = self.dim;
            let queries: Vec<(&[f32], Option<u64>)> = kept
                .iter()
                .map(|&r| (&self.data[r * d..(r + 1) * d], Some(self.ids[r])))
                .collect();
            let parallel = self.data.len() >= PARALLEL_MIN_ENTRIES / 16;
            let lists = neighbourhood::k_nearest(
                self.metric,
                d,
                &self.data,
                &self.ids,
                Some(&added),
                &queries,
                k,
                parallel,
            );
            for (&r, list) in kept.iter().zip(lists) {
                for e in list {
                    n.offer_to(r, e.distance, e.id);
                }
            }
        }
        report.pending = n.pending;
        self.neighbourhoods = Some(n);
        report
    }
}
