//! The index: storage, updates and exact top-k search.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use rayon::prelude::*;

use crate::codes::Codes;
use crate::kernel;
use crate::neighbourhood::{self, Near, Neighbourhoods};
use crate::rows::Rows;
use crate::topk::{Scored, TopK};
use crate::{IndexError, Metric};

mod build;
mod scales;

pub use build::{NeighbourhoodBuild, NeighbourhoodStep, DEFAULT_PROBES, EXACT_BUILD_TERMS};
pub use scales::{NeighbourhoodCheckpoint, Restored};

/// Largest supported dimension: the u8 code kernel sums 255² per entry in u32.
const MAX_DIM: usize = 65_536;

/// Bytes of f32 rows per block: a block's distances go to a stack buffer and
/// then to the heap, so the block is sized to keep the rows just read in L2.
const BLOCK_BYTES: usize = 256 * 1024;
/// Rows per block at most (size of the stack distance buffer).
const MAX_BLOCK_ROWS: usize = 1024;

/// Rows re-ranked per step when widening the candidates: large enough to
/// split over threads, small enough that the shrinking threshold stops the
/// walk soon after it can.
const WIDEN_BATCH: usize = 256;

/// Below this many stored f32 entries (4 MiB of rows) a scan is too short for
/// rayon's fork/join to pay off.
const PARALLEL_MIN_ENTRIES: usize = 1 << 20;

/// Fewest blocks per rayon leaf for a scan of `blocks` blocks: each leaf
/// fills its own heap and the heaps are merged, so the leaves are kept to a
/// few per thread (enough for load balance) instead of one per block.
fn min_len(blocks: usize) -> usize {
    (blocks / (4 * rayon::current_num_threads())).max(1)
}

/// One search result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// The caller-given id of the vector.
    pub id: u64,
    /// Its distance to the query in the index's metric.
    pub distance: f32,
    /// 1 for the nearest, 2 for the next, ...
    pub rank: usize,
}

/// Which rows a search considers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Filter {
    /// Every row.
    #[default]
    All,
    /// Only rows inserted with this tag (a collection).
    Tag(u32),
}

impl Filter {
    #[inline]
    fn admits(self, tag: u32) -> bool {
        match self {
            Filter::All => true,
            Filter::Tag(t) => t == tag,
        }
    }
}

/// Whether a scan runs over blocks in parallel (on the current rayon pool).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Parallel {
    /// One thread.
    Sequential,
    /// Parallel over blocks, whatever N.
    Rayon,
    /// Parallel when the index holds at least 2²⁰ f32 entries (4 MiB).
    #[default]
    Auto,
}

/// How [`Index::search_with`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SearchParams {
    pub parallel: Parallel,
    /// Scan the 8-bit codes first when the index has them.
    pub use_codes: bool,
    /// Size of the candidate pool the code scan keeps, max(min_candidates,
    /// 8·k): the rows of smallest lower bound, re-ranked in bound order until
    /// the bound excludes the rest. Only if the whole pool is used up does a
    /// second pass over all bounds widen it, so this trades selection cost
    /// against that pass; it never changes the result. Measured at 1M: a
    /// pool of N/32 was slower than 80 plus the pass (heap upkeep of the
    /// large pool costs more than one sweep of the 4 MB of bounds).
    pub min_candidates: usize,
}

impl Default for SearchParams {
    fn default() -> Self {
        SearchParams {
            parallel: Parallel::Auto,
            use_codes: true,
            min_candidates: 64,
        }
    }
}

/// What one search did (for benchmarks and tuning; the hits do not depend
/// on it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SearchStats {
    /// Whether the 8-bit code scan ran.
    pub used_codes: bool,
    /// Rows whose exact f32 distance was computed (N for the exact scan).
    pub reranked: usize,
    /// Whether the lower bounds forced re-ranking beyond the first candidates.
    pub widened: bool,
}

/// An exact top-k index of N vectors of dimension D.
#[derive(Debug, Clone)]
pub struct Index {
    metric: Metric,
    dim: usize,
    /// ids  #N, row order.
    ids: Vec<u64>,
    /// tags  #N, row order.
    tags: Vec<u32>,
    /// data  #N by D row-major (in memory or in a mapped file).
    data: Rows,
    /// id → row.
    rows: HashMap<u64, usize>,
    codes: Option<Codes>,
    /// Each row's distances to its k nearest other rows, if kept
    /// ([`Index::keep_neighbourhoods`]).
    neighbourhoods: Option<Neighbourhoods>,
    /// How lists still to compute are computed.
    neighbourhood_build: NeighbourhoodBuild,
    /// Inserts and removals so far (see [`Index::neighbourhood_lists_for`]).
    generation: u64,
}

/// Lists computed by [`Index::neighbourhood_lists_for`], for
/// [`Index::set_neighbourhood_lists`].
#[derive(Debug, Clone)]
pub struct NeighbourhoodLists {
    generation: u64,
    k: usize,
    lists: Vec<(u64, Vec<Near>)>,
}

impl Index {
    /// An empty index of vectors of dimension `dim` (≥ 1, ≤ 65536).
    pub fn new(metric: Metric, dim: usize) -> Result<Index, IndexError> {
        Index::with_capacity(metric, dim, 0)
    }

    /// As [`Index::new`], with room for `capacity` vectors.
    pub fn with_capacity(metric: Metric, dim: usize, capacity: usize) -> Result<Index, IndexError> {
        if dim == 0 {
            return Err(IndexError::ZeroDimension);
        }
        if dim > MAX_DIM {
            return Err(IndexError::DimensionTooLarge { dim, max: MAX_DIM });
        }
        Ok(Index {
            metric,
            dim,
            ids: Vec::with_capacity(capacity),
            tags: Vec::with_capacity(capacity),
            data: Rows::with_capacity(capacity.saturating_mul(dim)),
            rows: HashMap::with_capacity(capacity),
            codes: None,
            neighbourhoods: None,
            neighbourhood_build: NeighbourhoodBuild::default(),
            generation: 0,
        })
    }

    pub fn metric(&self) -> Metric {
        self.metric
    }
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Number of stored vectors N.
    pub fn len(&self) -> usize {
        self.ids.len()
    }
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
    pub fn contains(&self, id: u64) -> bool {
        self.rows.contains_key(&id)
    }
    /// The stored vector  #D of `id`.
    pub fn get(&self, id: u64) -> Option<&[f32]> {
        let r = *self.rows.get(&id)?;
        Some(&self.data[r * self.dim..(r + 1) * self.dim])
    }
    /// The tag `id` was inserted with.
    pub fn tag(&self, id: u64) -> Option<u32> {
        self.rows.get(&id).map(|&r| self.tags[r])
    }
    /// All ids, in storage order (which changes on removal).
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }
    /// Whether 8-bit codes are kept (see [`Index::build_codes`]).
    pub fn has_codes(&self) -> bool {
        self.codes.is_some()
    }

    /// Bytes held by the index's buffers (rows, ids, tags, codes, and an
    /// estimate of the id map: 16 B per entry plus control bytes, at its
    /// capacity). Rows kept in a file ([`Index::keep_rows_in`]) are not
    /// counted: see [`Index::rows_file_bytes`].
    pub fn memory_bytes(&self) -> usize {
        self.data.heap_bytes()
            + self.ids.capacity() * 8
            + self.tags.capacity() * 4
            + self.rows.capacity() * 17
            + self.codes.as_ref().map_or(0, Codes::memory_bytes)
            + self
                .neighbourhoods
                .as_ref()
                .map_or(0, Neighbourhoods::memory_bytes)
    }

    /// Insert vector  #D under `id` with tag 0; replaces the vector (and tag)
    /// if `id` is present.
    pub fn insert(&mut self, id: u64, vector: &[f32]) -> Result<(), IndexError> {
        self.insert_tagged(id, 0, vector)
    }

    /// Insert vector  #D under `id` in collection `tag`; replaces the vector
    /// and tag if `id` is present. The codes, if kept, are updated with the
    /// current quantizer (exact for any value; see [`Index::build_codes`]).
    pub fn insert_tagged(&mut self, id: u64, tag: u32, vector: &[f32]) -> Result<(), IndexError> {
        self.check(vector)?;
        // Room for one more row first: the one step that can fail (a rows
        // file that cannot grow), before anything changes.
        self.data.reserve(vector.len())?;
        self.generation += 1;
        let d = self.dim;
        if self.neighbourhoods.is_some() {
            // The new row's list, and the new row offered to every other
            // row's list: one pass over the rows. A replaced vector leaves
            // first, so that the lists it was in are recomputed.
            self.remove(id);
            let distances = self.distances_to(vector);
            if let Some(n) = &mut self.neighbourhoods {
                for (r, &dist) in distances.iter().enumerate() {
                    n.offer_to(r, dist, id);
                }
                let list = n.list_of(&distances, &self.ids, None);
                n.push(list);
                if let Some(p) = &mut n.partition {
                    // (a partitioned build in progress: the new row is a
                    // candidate of the lists still to compute)
                    let near = p.nearest(self.metric, d, &[vector], false);
                    p.push(&near[0]);
                }
            }
        }
        if let Some(&r) = self.rows.get(&id) {
            self.data[r * d..(r + 1) * d].copy_from_slice(vector);
            self.tags[r] = tag;
            if let Some(c) = &mut self.codes {
                c.set(self.metric, r, vector);
            }
        } else {
            self.data.extend_from_slice(vector)?;
            self.rows.insert(id, self.ids.len());
            self.ids.push(id);
            self.tags.push(tag);
            if let Some(c) = &mut self.codes {
                c.push(self.metric, vector);
            }
        }
        Ok(())
    }

    /// Moves stored `id` to collection `tag` (its vector, and so every
    /// distance and neighbourhood, unchanged); returns whether it is stored.
    pub fn set_tag(&mut self, id: u64, tag: u32) -> bool {
        match self.rows.get(&id) {
            Some(&r) => {
                self.tags[r] = tag;
                true
            }
            None => false,
        }
    }

    /// Remove `id`; returns whether it was present. O(D): the last row moves
    /// into the hole (with neighbourhoods, see [`Index::keep_neighbourhoods`]).
    pub fn remove(&mut self, id: u64) -> bool {
        let Some(r) = self.rows.remove(&id) else {
            return false;
        };
        self.generation += 1;
        let d = self.dim;
        // The rows whose lists may hold the removed row: recomputed once it
        // is gone.
        let stale: Vec<u64> = match &self.neighbourhoods {
            None => Vec::new(),
            Some(n) => {
                let distances = self.distances_to(&self.data[r * d..(r + 1) * d]);
                distances
                    .iter()
                    .enumerate()
                    .filter(|&(j, &dist)| j != r && n.holds(j, dist))
                    .map(|(j, _)| self.ids[j])
                    .collect()
            }
        };
        let last = self.ids.len() - 1;
        if r != last {
            self.data.copy_within(last * d..(last + 1) * d, r * d);
            let moved = self.ids[last];
            self.rows.insert(moved, r);
        }
        self.data.truncate(last * d);
        self.ids.swap_remove(r);
        self.tags.swap_remove(r);
        if let Some(c) = &mut self.codes {
            c.swap_remove(r);
        }
        if let Some(mut n) = self.neighbourhoods.take() {
            n.swap_remove(r);
            let stale: Vec<usize> = stale.iter().map(|id| self.rows[id]).collect();
            let parallel = stale.len() > 16 && self.data.len() >= PARALLEL_MIN_ENTRIES / 16;
            let lists = neighbourhood::lists_of(
                self.metric,
                d,
                &self.data,
                &self.ids,
                &stale,
                n.k,
                parallel,
            );
            for (row, list) in stale.into_iter().zip(lists) {
                n.set(row, list);
            }
            self.neighbourhoods = Some(n);
        }
        true
    }

    /// distances  #N of `vector` to every row, in row order (the search
    /// kernel's values).
    fn distances_to(&self, vector: &[f32]) -> Vec<f32> {
        let d = self.dim;
        let block = self.block_rows();
        let mut out = vec![0f32; self.len()];
        let work =
            |(rows, o): (&[f32], &mut [f32])| kernel::block_f32(self.metric, rows, vector, o);
        if self.data.len() >= PARALLEL_MIN_ENTRIES {
            self.data
                .par_chunks(block * d)
                .zip(out.par_chunks_mut(block))
                .for_each(work);
        } else {
            self.data
                .chunks(block * d)
                .zip(out.chunks_mut(block))
                .for_each(work);
        }
        out
    }

    /// Keeps the rows in `file` from now on (its contents replaced by them,
    /// then grown as rows come), mapped into memory instead of held: with
    /// [`Index::build_codes`] a search reads the f32 rows only of the rows
    /// it re-ranks, so the operating system may keep the rest on disk. Give
    /// a file no one else writes (an unlinked temporary file). Searches,
    /// updates and results are the same as in memory.
    pub fn keep_rows_in(&mut self, file: std::fs::File) -> Result<(), IndexError> {
        self.data = self.data.mapped(file, self.data.capacity())?;
        Ok(())
    }

    /// Room for `additional` more vectors (in the rows file, when the rows
    /// are kept in one).
    pub fn reserve(&mut self, additional: usize) -> Result<(), IndexError> {
        self.data.reserve(additional.saturating_mul(self.dim))?;
        self.ids.reserve(additional);
        self.tags.reserve(additional);
        self.rows.reserve(additional);
        Ok(())
    }

    /// Whether the rows are kept in a file ([`Index::keep_rows_in`]).
    pub fn rows_in_file(&self) -> bool {
        self.data.is_mapped()
    }

    /// Bytes of the rows file (0 when the rows are in memory).
    pub fn rows_file_bytes(&self) -> usize {
        self.data.mapped_bytes()
    }

    /// (Re)build the 8-bit codes, fitting the quantizer to the vectors now
    /// stored. Call after a bulk load; later inserts are encoded with this fit
    /// (still exact, but far-out values widen their bound and cost re-ranks).
    /// Costs N·D bytes plus 8 B per vector.
    pub fn build_codes(&mut self) {
        self.codes = Some(Codes::fit(self.metric, self.dim, &self.data));
    }

    /// Drop the 8-bit codes.
    pub fn drop_codes(&mut self) {
        self.codes = None;
    }

    /// The k nearest vectors to query  #D that pass `filter`, nearest first,
    /// ties broken by smaller id; min(k, matching) hits (k = 0 gives none).
    /// Uses the codes if kept, rayon when N is large.
    pub fn search(&self, query: &[f32], k: usize, filter: Filter) -> Result<Vec<Hit>, IndexError> {
        self.search_with(query, k, filter, &SearchParams::default())
    }

    /// As [`Index::search`], with explicit [`SearchParams`]. The result does
    /// not depend on the params (the code path is exact).
    pub fn search_with(
        &self,
        query: &[f32],
        k: usize,
        filter: Filter,
        params: &SearchParams,
    ) -> Result<Vec<Hit>, IndexError> {
        self.search_with_stats(query, k, filter, params)
            .map(|(hits, _)| hits)
    }

    /// As [`Index::search_with`], also saying what the search did.
    pub fn search_with_stats(
        &self,
        query: &[f32],
        k: usize,
        filter: Filter,
        params: &SearchParams,
    ) -> Result<(Vec<Hit>, SearchStats), IndexError> {
        self.check(query)?;
        if k == 0 || self.is_empty() {
            return Ok((Vec::new(), SearchStats::default()));
        }
        let parallel = match params.parallel {
            Parallel::Sequential => false,
            Parallel::Rayon => true,
            Parallel::Auto => self.data.len() >= PARALLEL_MIN_ENTRIES,
        };
        let candidates = params.min_candidates.max(k.saturating_mul(8));
        let (top, stats) = match &self.codes {
            // With C ≥ N every row is a candidate: the plain scan is cheaper.
            Some(codes) if params.use_codes && candidates < self.len() => {
                self.scan_codes(codes, query, k, candidates, filter, parallel)
            }
            _ => (
                self.scan_exact(query, k, filter, parallel),
                SearchStats {
                    used_codes: false,
                    reranked: self.len(),
                    widened: false,
                },
            ),
        };
        let hits = top
            .into_sorted()
            .into_iter()
            .enumerate()
            .map(|(i, s)| Hit {
                id: s.id,
                distance: s.distance,
                rank: i + 1,
            })
            .collect();
        Ok((hits, stats))
    }

    fn check(&self, v: &[f32]) -> Result<(), IndexError> {
        if v.len() != self.dim {
            return Err(IndexError::DimensionMismatch {
                expected: self.dim,
                got: v.len(),
            });
        }
        if let Some(position) = v.iter().position(|x| !x.is_finite()) {
            return Err(IndexError::NonFinite { position });
        }
        Ok(())
    }

    fn block_rows(&self) -> usize {
        (BLOCK_BYTES / (4 * self.dim)).clamp(1, MAX_BLOCK_ROWS)
    }

    /// Exact scan: top-k of (distance, id) over all rows passing `filter`.
    fn scan_exact(&self, query: &[f32], k: usize, filter: Filter, parallel: bool) -> TopK {
        let d = self.dim;
        let block = self.block_rows();
        let work = |mut top: TopK, (b, rows): (usize, &[f32])| {
            let start = b * block;
            let n = rows.len() / d;
            let mut out = [0f32; MAX_BLOCK_ROWS];
            match filter {
                Filter::All => kernel::block_f32(self.metric, rows, query, &mut out[..n]),
                // Skip the arithmetic of rows the filter rejects.
                Filter::Tag(_) => {
                    for (r, o) in out[..n].iter_mut().enumerate() {
                        if filter.admits(self.tags[start + r]) {
                            let row = &rows[r * d..(r + 1) * d];
                            kernel::block_f32(self.metric, row, query, std::slice::from_mut(o));
                        }
                    }
                }
            }
            for (r, &distance) in out[..n].iter().enumerate() {
                if filter.admits(self.tags[start + r]) {
                    top.push(Scored {
                        distance,
                        id: self.ids[start + r],
                    });
                }
            }
            top
        };
        if parallel {
            self.data
                .par_chunks(block * d)
                .enumerate()
                .with_min_len(min_len(self.len().div_ceil(block)))
                .fold(|| TopK::new(k), work)
                .reduce(|| TopK::new(k), TopK::merge)
        } else {
            self.data
                .chunks(block * d)
                .enumerate()
                .fold(TopK::new(k), work)
        }
    }

    /// Code scan + exact re-rank, provably equal to [`Index::scan_exact`].
    ///
    /// 1. Lower bound lb_i ≤ distance_i for every row from its codes; keep
    ///    the pool of `candidates` rows of smallest lb.
    /// 2. Re-rank the pool exactly in increasing lb, stopping at the first
    ///    lb above t, the k-th exact distance so far (every later row has
    ///    distance ≥ lb > t, so it cannot enter).
    /// 3. If the pool runs out with its largest bound lb_C ≤ t, re-rank the
    ///    other rows with lb ≤ t the same way.
    fn scan_codes(
        &self,
        codes: &Codes,
        query: &[f32],
        k: usize,
        candidates: usize,
        filter: Filter,
        parallel: bool,
    ) -> (TopK, SearchStats) {
        let metric = self.metric;
        let mut qcode = vec![0u8; codes.stride];
        let q_err = codes.encode(metric, query, &mut qcode);
        // Code blocks have 4× the rows of f32 blocks for the same bytes.
        let block = (4 * self.block_rows()).min(MAX_BLOCK_ROWS);
        let mut lb = vec![f32::INFINITY; self.len()];

        let work = |mut best: TopK, (b, (rows, lbs)): (usize, (&[u8], &mut [f32]))| {
            let start = b * block;
            let n = lbs.len();
            let mut out = [0u32; MAX_BLOCK_ROWS];
            kernel::block_u8(metric, rows, &qcode, &mut out[..n]);
            for (r, (l, &c)) in lbs.iter_mut().zip(&out[..n]).enumerate() {
                let row = start + r;
                if filter.admits(self.tags[row]) {
                    *l = codes.lower_bound(metric, c, codes.err[row], q_err);
                    // The "id" of a candidate is its row.
                    best.push(Scored {
                        distance: *l,
                        id: row as u64,
                    });
                }
            }
            best
        };
        let best = if parallel {
            codes
                .codes
                .par_chunks(block * codes.stride)
                .zip(lb.par_chunks_mut(block))
                .enumerate()
                .with_min_len(min_len(self.len().div_ceil(block)))
                .fold(|| TopK::new(candidates), work)
                .reduce(|| TopK::new(candidates), TopK::merge)
        } else {
            codes
                .codes
                .chunks(block * codes.stride)
                .zip(lb.chunks_mut(block))
                .enumerate()
                .fold(TopK::new(candidates), work)
        };

        let cand = best.into_sorted();
        let mut top = TopK::new(k);
        let mut stats = SearchStats {
            used_codes: true,
            reranked: 0,
            widened: false,
        };
        // Walk the pool in increasing bound order, in batches (split over
        // threads); stop at the first bound above the k-th exact distance so
        // far: every later row has a larger bound, hence a larger distance.
        let mut stopped = false;
        for batch in cand.chunks(WIDEN_BATCH.max(k)) {
            let t = top.threshold();
            let rows: Vec<usize> = batch
                .iter()
                .take_while(|s| s.distance <= t)
                .map(|s| s.id as usize)
                .collect();
            self.rerank(&rows, query, parallel, &mut top, &mut stats);
            if rows.len() < batch.len() {
                stopped = true;
                break;
            }
        }
        if stopped || cand.len() < candidates {
            // Either the bound excluded the rest, or every admitted row was
            // in the pool.
            return (top, stats);
        }
        let lb_c = cand.last().map_or(f32::INFINITY, |s| s.distance);
        if top.threshold() < lb_c {
            return (top, stats);
        }
        stats.widened = true;
        // Widening (the pool ran out): the bounds do not exclude every other
        // row. Take the rows the threshold t0 now does not exclude, in
        // increasing bound order,
        // so that the threshold shrinks as early as possible and the walk
        // stops at the first bound above it.
        let last = cand.last().copied();
        let t0 = top.threshold();
        let keep = |(row, &l): (usize, &f32)| {
            let s = Scored {
                distance: l,
                id: row as u64,
            };
            // Candidates are exactly the rows at or before `last` in the
            // (bound, row) order the candidate heap used.
            (l <= t0 && last.is_none_or(|c| s > c)).then_some(s)
        };
        let extra: Vec<Scored> = if parallel {
            lb.par_iter().enumerate().filter_map(keep).collect()
        } else {
            lb.iter().enumerate().filter_map(keep).collect()
        };
        // A min-heap (O(n) to build) yields them in bound order; only the
        // few that get re-ranked pay the O(log n) pop, instead of sorting all.
        let mut extra: BinaryHeap<Reverse<Scored>> = extra.into_iter().map(Reverse).collect();
        let mut batch = Vec::with_capacity(WIDEN_BATCH);
        loop {
            let t = top.threshold();
            batch.clear();
            while batch.len() < WIDEN_BATCH {
                match extra.peek() {
                    Some(Reverse(s)) if s.distance <= t => {
                        batch.push(s.id as usize);
                        extra.pop();
                    }
                    _ => break,
                }
            }
            if batch.is_empty() {
                break;
            }
            self.rerank(&batch, query, parallel, &mut top, &mut stats);
        }
        (top, stats)
    }

    /// Exact distances of `rows` into `top`.
    fn rerank(
        &self,
        rows: &[usize],
        query: &[f32],
        parallel: bool,
        top: &mut TopK,
        stats: &mut SearchStats,
    ) {
        let exact = |&row: &usize| self.exact_row(row, query);
        let found: Vec<Scored> = if parallel && rows.len() >= 64 {
            rows.par_iter().map(exact).collect()
        } else {
            rows.iter().map(exact).collect()
        };
        stats.reranked += found.len();
        for f in found {
            top.push(f);
        }
    }

    fn exact_row(&self, row: usize, query: &[f32]) -> Scored {
        let v = &self.data[row * self.dim..(row + 1) * self.dim];
        Scored {
            distance: kernel::distance(self.metric, v, query),
            id: self.ids[row],
        }
    }
}
