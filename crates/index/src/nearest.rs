//! The k nearest rows of a few queries among many rows: the kernel under
//! the neighbourhood lists ([`crate::neighbourhood`]) and the clusters of a
//! partitioned build ([`crate::partition`]).

use rayon::prelude::*;

use crate::{kernel, Metric};

/// Rows per tile of the neighbourhood build and of [`k_nearest`]: 16 rows
/// of D = 1176 f32 (75 KB) stay in the L2 cache while every other row streams
/// past them once, so the N²·D/2 distances of a build are compute-bound
/// instead of reading the whole matrix once per row.
pub(crate) const TILE: usize = 16;

/// One entry of a row's list: the distance to another row, and that row's
/// id (so that a list restored from a checkpoint can tell whether a shape
/// deleted since was among its nearest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Near {
    pub distance: f32,
    pub id: u64,
}

/// For each query (a vector  #dim and the id it leaves out, its own), the
/// `k` smallest distances to the rows of `data`  #N by `dim` (ids  #N),
/// among the rows `among` only when given, as lists ascending by distance.
///
/// Queries go in tiles of [`TILE`] (over threads when `parallel`); each
/// tile streams the rows past in blocks that stay in L2, and measures each
/// of its queries against a block with the block kernel (one call a block,
/// not a call a pair: at small D the call dominated). Rows picked by
/// `among` are copied a block at a time into a buffer of the tile's own, so
/// the memory used stays one block a thread whatever the number of rows.
#[allow(clippy::too_many_arguments)]
pub(crate) fn k_nearest(
    metric: Metric,
    dim: usize,
    data: &[f32],
    ids: &[u64],
    among: Option<&[usize]>,
    queries: &[(&[f32], Option<u64>)],
    k: usize,
    parallel: bool,
) -> Vec<Vec<Near>> {
    let k = k.max(1);
    let block = (256 * 1024 / (4 * dim.max(1))).clamp(1, 1024);
    let tile = |own: &[(&[f32], Option<u64>)]| {
        let mut lists = vec![Vec::with_capacity(k + 1); own.len()];
        let mut out = vec![0f32; block];
        let mut measure = |rows_b: &[f32], ids_b: &[u64]| {
            let n = ids_b.len();
            for (list, &(q, skip)) in lists.iter_mut().zip(own) {
                kernel::block_f32(metric, rows_b, q, &mut out[..n]);
                for (&d, &id) in out[..n].iter().zip(ids_b) {
                    if Some(id) != skip {
                        offer(list, k, d, id);
                    }
                }
            }
        };
        match among {
            None => {
                for (rows_b, ids_b) in data.chunks(block * dim).zip(ids.chunks(block)) {
                    measure(rows_b, ids_b);
                }
            }
            Some(among) => {
                let mut buf = Vec::with_capacity(block * dim);
                let mut buf_ids = Vec::with_capacity(block);
                for chunk in among.chunks(block) {
                    buf.clear();
                    buf_ids.clear();
                    for &j in chunk {
                        buf.extend_from_slice(&data[j * dim..(j + 1) * dim]);
                        buf_ids.push(ids[j]);
                    }
                    measure(&buf, &buf_ids);
                }
            }
        }
        lists
    };
    if parallel {
        queries.par_chunks(TILE).flat_map_iter(tile).collect()
    } else {
        queries.chunks(TILE).flat_map(tile).collect()
    }
}

/// Inserts distance `d` (to row `id`) into the ascending `list` of at most
/// `k` entries if it is among the k smallest; returns whether the list
/// changed.
pub(crate) fn offer(list: &mut Vec<Near>, k: usize, d: f32, id: u64) -> bool {
    if list.len() == k && list.last().is_some_and(|last| d >= last.distance) {
        return false;
    }
    let at = list.partition_point(|x| x.distance <= d);
    list.insert(at, Near { distance: d, id });
    list.truncate(k);
    true
}
