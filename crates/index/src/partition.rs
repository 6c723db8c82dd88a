//! A partition of an index's rows into clusters, for the approximate
//! neighbourhood build ([`crate::NeighbourhoodBuild`]).
//!
//! The exact build measures every pair, O(N²·D): about 15 hours at N = 1M,
//! D = 1176 on two cores. The partitioned build is an inverted file (Jégou,
//! Douze and Schmid, "Product quantization for nearest neighbor search",
//! PAMI 2011, Sec. IV-A) used to find neighbours of the stored rows
//! themselves: C ≈ 2√N centroids trained by k-means (Lloyd's iterations in
//! the index's metric) on a sample of the rows, every row assigned to its
//! nearest centroid, and each row's list computed exactly against the rows
//! of the clusters nearest to it only. Its cost is O(N·C·D) for the
//! assignment and O(N·(N/C)·probes·D) for the lists, about N^1.5.
//!
//! Every distance a list holds is the exact kernel's, so the lists differ
//! from the exact build's only by neighbours that lie in clusters not
//! probed (a list's entries are then a little farther, its radius a little
//! larger). Everything here is deterministic for a given set of rows: the
//! sample is chosen by a hash of the ids, not by the row order, so two
//! nodes holding the same shapes train the same centroids.

use crate::codes::Codes;
use crate::nearest::k_nearest;
use crate::Metric;

/// A row not yet assigned to a cluster.
pub(crate) const UNASSIGNED: u32 = u32::MAX;

/// Rows sampled to train the centroids, per centroid.
const SAMPLE_PER_CLUSTER: usize = 32;

/// Lloyd's iterations of the training.
const ITERATIONS: usize = 6;

/// The clusters and the rows' assignment of a build in progress.
#[derive(Debug, Clone)]
pub(crate) struct Partition {
    /// Clusters probed per row: min(probes, C) ≥ 1.
    pub width: usize,
    /// centroids  #C by D.
    pub centroids: Vec<f32>,
    /// near  #N by width, row order: each row's nearest centroids, nearest
    /// first (the first is the row's own cluster), or [`UNASSIGNED`]
    /// throughout. Moves with the rows on a swap-remove.
    pub near: Vec<u32>,
    /// Rows still [`UNASSIGNED`].
    pub unassigned: usize,
}

impl Partition {
    /// Row r's cluster (or [`UNASSIGNED`]).
    #[inline]
    pub(crate) fn cluster(&self, r: usize) -> u32 {
        self.near[r * self.width]
    }

    /// Row r's probed clusters, nearest first.
    pub(crate) fn probed(&self, r: usize) -> &[u32] {
        &self.near[r * self.width..(r + 1) * self.width]
    }

    /// Rows held.
    pub(crate) fn rows(&self) -> usize {
        self.near.len() / self.width
    }

    /// Assigns row r (if unassigned) its probed clusters `near`  #width.
    pub(crate) fn assign(&mut self, r: usize, near: &[u32]) {
        if self.cluster(r) == UNASSIGNED {
            self.near[r * self.width..(r + 1) * self.width].copy_from_slice(near);
            self.unassigned -= 1;
        }
    }

    /// Appends an assigned row.
    pub(crate) fn push(&mut self, near: &[u32]) {
        self.near.extend_from_slice(near);
    }

    /// Moves the last row into row r and drops the last (mirrors the rows).
    pub(crate) fn swap_remove(&mut self, r: usize) {
        if self.cluster(r) == UNASSIGNED {
            self.unassigned -= 1;
        }
        let (w, last) = (self.width, self.rows() - 1);
        if r != last {
            self.near.copy_within(last * w..(last + 1) * w, r * w);
        }
        self.near.truncate(last * w);
    }

    /// Centroids for a partition of `rows` rows: 2√N (at least 1), so that
    /// the assignment (N·C) and the lists (N·N/C per probed cluster) cost
    /// about the same.
    pub(crate) fn clusters_for(rows: usize) -> usize {
        ((2.0 * (rows as f64).sqrt()).ceil() as usize).max(1)
    }

    /// Trains the centroids of a partition of data  #N by `dim` (ids  #N),
    /// every row left unassigned.
    /// With `codes` (the rows' 8-bit codes), the sampled rows are assigned
    /// at each iteration by their codes (see [`nearest_by_codes`]).
    pub(crate) fn train(
        metric: Metric,
        dim: usize,
        data: &[f32],
        ids: &[u64],
        codes: Option<&Codes>,
        probes: usize,
        parallel: bool,
    ) -> Partition {
        let n = ids.len();
        let clusters = Partition::clusters_for(n).min(n.max(1));
        let picked = sample_rows(ids, SAMPLE_PER_CLUSTER * clusters);
        let sample: Vec<f32> = picked
            .iter()
            .flat_map(|&r| data[r * dim..(r + 1) * dim].iter().copied())
            .collect();
        let rows: Vec<&[f32]> = sample.chunks_exact(dim.max(1)).collect();
        let assign = |centroids: &[f32]| -> Vec<u32> {
            let nearest = match codes {
                Some(codes) => {
                    nearest_by_codes(metric, dim, centroids, 1, codes, &picked, parallel)
                }
                None => nearest_centroids(metric, dim, centroids, &rows, 1, parallel),
            };
            nearest.into_iter().map(|l| l[0]).collect()
        };
        let centroids = k_means(dim, &sample, clusters, ITERATIONS, &assign);
        let width = probes.clamp(1, centroids.len() / dim.max(1));
        Partition {
            width,
            centroids,
            near: vec![UNASSIGNED; n * width],
            unassigned: n,
        }
    }

    /// The number of centroids C.
    pub(crate) fn clusters(&self, dim: usize) -> usize {
        self.centroids.len() / dim.max(1)
    }

    /// For each of `queries` (vectors  #dim), the `width` nearest
    /// centroids, nearest first.
    pub(crate) fn nearest(
        &self,
        metric: Metric,
        dim: usize,
        queries: &[&[f32]],
        parallel: bool,
    ) -> Vec<Vec<u32>> {
        nearest_centroids(metric, dim, &self.centroids, queries, self.width, parallel)
    }

    /// As [`Partition::nearest`] for stored rows `rows`, by their 8-bit
    /// codes: the centroids quantized alike and compared by the code
    /// distance (the integer kernel reads a quarter of the bytes and is
    /// several times faster; the assignment only picks which rows a list
    /// is computed against, exactly, so its own rounding costs no
    /// exactness). 16 rows a tile against blocks of centroid codes that
    /// stay in L2.
    pub(crate) fn nearest_by_codes(
        &self,
        metric: Metric,
        dim: usize,
        codes: &Codes,
        rows: &[usize],
        parallel: bool,
    ) -> Vec<Vec<u32>> {
        nearest_by_codes(
            metric,
            dim,
            &self.centroids,
            self.width,
            codes,
            rows,
            parallel,
        )
    }

    /// Every centroid, nearest to `query`  #dim first.
    pub(crate) fn ranked(&self, metric: Metric, dim: usize, query: &[f32]) -> Vec<u32> {
        let c = self.clusters(dim);
        nearest_centroids(metric, dim, &self.centroids, &[query], c, false)
            .pop()
            .unwrap_or_default()
    }

    /// Bytes held.
    pub(crate) fn memory_bytes(&self) -> usize {
        self.centroids.capacity() * 4 + self.near.capacity() * 4
    }
}

/// The `m` rows (or all, if fewer) of smallest hash of their id, in that
/// order: a uniform sample that depends on the set of ids only.
pub(crate) fn sample_rows(ids: &[u64], m: usize) -> Vec<usize> {
    let mut keyed: Vec<(u64, usize)> = ids
        .iter()
        .enumerate()
        .map(|(r, &id)| (mix(id), r))
        .collect();
    if m < keyed.len() {
        keyed.select_nth_unstable(m);
        keyed.truncate(m);
    }
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, r)| r).collect()
}

/// SplitMix64's finalizer: a bijective hash of a u64.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `clusters` centroids  #C by `dim` of `sample`  #M by `dim` (in random
/// order: its first C rows start the centroids) by `iterations` of Lloyd's
/// algorithm, rows assigned by `assign` (each row's nearest of the
/// centroids given, by the index's metric) and centroids moved to
/// their members' mean (summed in f64, in sample order). A cluster left
/// empty keeps its centroid.
pub(crate) fn k_means(
    dim: usize,
    sample: &[f32],
    clusters: usize,
    iterations: usize,
    assign: &dyn Fn(&[f32]) -> Vec<u32>,
) -> Vec<f32> {
    let m = sample.len() / dim.max(1);
    let c = clusters.min(m).max(1);
    if m == 0 {
        return vec![0.0; dim];
    }
    let mut centroids = sample[..c * dim].to_vec();
    let rows: Vec<&[f32]> = sample.chunks_exact(dim).collect();
    for _ in 0..iterations {
        let assigned = assign(&centroids);
        let mut sums = vec![0f64; c * dim];
        let mut counts = vec![0usize; c];
        for (row, &a) in rows.iter().zip(&assigned) {
            let a = a as usize;
            counts[a] += 1;
            for (s, &x) in sums[a * dim..(a + 1) * dim].iter_mut().zip(*row) {
                *s += x as f64;
            }
        }
        for (j, &count) in counts.iter().enumerate() {
            if count > 0 {
                for (x, s) in centroids[j * dim..(j + 1) * dim]
                    .iter_mut()
                    .zip(&sums[j * dim..(j + 1) * dim])
                {
                    *x = (s / count as f64) as f32;
                }
            }
        }
    }
    centroids
}

/// For stored rows `rows` of the index whose 8-bit codes are `codes`, the
/// `width` nearest of `centroids`  #C by `dim`, by the code distance: the
/// centroids quantized alike, the integer kernel reading a quarter of the
/// bytes of f32 and several times faster. The assignment only picks which
/// rows a list is computed against (exactly), so its own rounding costs no
/// exactness. 16 rows a tile, against blocks of centroid codes that stay
/// in L2.
fn nearest_by_codes(
    metric: Metric,
    dim: usize,
    centroids: &[f32],
    width: usize,
    codes: &Codes,
    rows: &[usize],
    parallel: bool,
) -> Vec<Vec<u32>> {
    use rayon::prelude::*;
    let (c, w, stride) = (centroids.len() / dim.max(1), width, codes.stride);
    let mut centroid_codes = vec![0u8; c * stride];
    for (out, v) in centroid_codes
        .chunks_exact_mut(stride)
        .zip(centroids.chunks_exact(dim))
    {
        codes.encode(metric, v, out);
    }
    let block = (256 * 1024 / stride).clamp(1, c.max(1));
    let tile = |own: &[usize]| -> Vec<Vec<u32>> {
        let mut best: Vec<Vec<(u32, u32)>> = vec![Vec::with_capacity(w + 1); own.len()];
        let mut out = vec![0u32; block];
        for (b, cb) in centroid_codes.chunks(block * stride).enumerate() {
            let m = cb.len() / stride;
            for (top, &r) in best.iter_mut().zip(own) {
                let q = &codes.codes[r * stride..(r + 1) * stride];
                crate::kernel::block_u8(metric, cb, q, &mut out[..m]);
                for (j, &dist) in out[..m].iter().enumerate() {
                    if top.len() == w && top.last().is_some_and(|l| dist >= l.0) {
                        continue;
                    }
                    let at = top.partition_point(|x| x.0 <= dist);
                    top.insert(at, (dist, (b * block + j) as u32));
                    top.truncate(w);
                }
            }
        }
        best.into_iter()
            .map(|t| t.into_iter().map(|(_, j)| j).collect())
            .collect()
    };
    if parallel {
        rows.par_chunks(16).flat_map_iter(tile).collect()
    } else {
        rows.chunks(16).flat_map(tile).collect()
    }
}

/// For each query, the `p` nearest of `centroids`  #C by `dim`, nearest
/// first (ties to the smaller index).
fn nearest_centroids(
    metric: Metric,
    dim: usize,
    centroids: &[f32],
    queries: &[&[f32]],
    p: usize,
    parallel: bool,
) -> Vec<Vec<u32>> {
    let c = centroids.len() / dim.max(1);
    let ids: Vec<u64> = (0..c as u64).collect();
    let queries: Vec<(&[f32], Option<u64>)> = queries.iter().map(|&q| (q, None)).collect();
    k_nearest(
        metric,
        dim,
        centroids,
        &ids,
        None,
        &queries,
        p.min(c).max(1),
        parallel,
    )
    .into_iter()
    .map(|l| l.into_iter().map(|e| e.id as u32).collect())
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_means_finds_separated_clusters() {
        // Three tight groups far apart, interleaved in the sample.
        let centres = [[0.0f32, 0.0], [10.0, 0.0], [0.0, 10.0]];
        let mut sample = Vec::new();
        for i in 0..30 {
            let c = centres[i % 3];
            let e = (i / 3) as f32 * 0.01;
            sample.extend_from_slice(&[c[0] + e, c[1] - e]);
        }
        let rows: Vec<&[f32]> = sample.chunks_exact(2).collect();
        let assign = |c: &[f32]| -> Vec<u32> {
            nearest_centroids(Metric::L1, 2, c, &rows, 1, false)
                .into_iter()
                .map(|l| l[0])
                .collect()
        };
        let got = k_means(2, &sample, 3, 5, &assign);
        let mut found: Vec<[i32; 2]> = got
            .chunks_exact(2)
            .map(|c| [c[0].round() as i32, c[1].round() as i32])
            .collect();
        found.sort();
        assert_eq!(found, vec![[0, 0], [0, 10], [10, 0]]);
    }

    #[test]
    fn the_sample_depends_on_the_ids_not_their_order() {
        let ids: Vec<u64> = (1..=1000).collect();
        let mut reversed = ids.clone();
        reversed.reverse();
        let a: Vec<u64> = sample_rows(&ids, 50).into_iter().map(|r| ids[r]).collect();
        let b: Vec<u64> = sample_rows(&reversed, 50)
            .into_iter()
            .map(|r| reversed[r])
            .collect();
        assert_eq!(a, b);
        assert_eq!(a.len(), 50);
        assert_eq!(sample_rows(&ids, 5000).len(), 1000);
    }
}
