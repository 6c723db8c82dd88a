//! The contextual distance: d(q, x) / max(r_q, r_x), r_x the mean distance
//! of x to its nearest shapes, and the merged top k that stays exact under
//! it.

/// The neighbourhood-scaled distance d / max(r_q, r_x) (0 stays 0, so an
/// exact copy keeps rank 1; two scales of 0, shapes with k exact copies,
/// count as 1e-20).
pub fn scaled_distance(d: f32, r_query: f32, r_shape: f32) -> f32 {
    if d <= 0.0 {
        return 0.0;
    }
    (d as f64 / (r_query.max(r_shape) as f64).max(1e-20)) as f32
}

/// The pool of [`merged_top`]'s first call of `lists`.
pub(crate) fn first_pool(want: usize, len: usize, scaled: bool) -> usize {
    if scaled {
        want.saturating_mul(4).max(64).min(len)
    } else {
        want
    }
}

/// The top `want` of a library of `len` shapes by the smaller of a shape's
/// distances in `lists(pool)` (each the top `pool` of one query vector, the
/// query and its expansion), divided per [`scaled_distance`] by
/// max(r_q, r_x) when `scales` = (r_q, r_max) is given (`scale_of`: r_x).
/// Without scales one call with `pool` = `want` is exact. With them a shape
/// outside every list has an unscaled distance of at least d_P, the smallest
/// of the lists' last distances, hence a scaled one of at least d_P /
/// max(r_q, r_max): the pool grows (×4 from max(4·want, 64)) until the k-th
/// score is within that bound or the lists hold everything.
pub(crate) fn merged_top<E>(
    want: usize,
    len: usize,
    scales: Option<(f32, f32)>,
    mut lists: impl FnMut(usize) -> Result<Vec<Vec<heatseek_index::Hit>>, E>,
    scale_of: impl Fn(u64) -> Option<f32>,
) -> Result<Vec<(u64, f32)>, E> {
    let mut pool = first_pool(want, len, scales.is_some());
    loop {
        let lists = lists(pool)?;
        // The smallest unscaled distance a shape outside every list can
        // have (infinite once a list holds every admitted shape).
        let floor = lists
            .iter()
            .map(|l| match l.last() {
                Some(h) if l.len() == pool => h.distance,
                _ => f32::INFINITY,
            })
            .fold(f32::INFINITY, f32::min);
        let mut best: std::collections::HashMap<u64, f32> =
            std::collections::HashMap::with_capacity(2 * pool);
        for h in lists.into_iter().flatten() {
            let d = best.entry(h.id).or_insert(h.distance);
            *d = d.min(h.distance);
        }
        let mut hits: Vec<(u64, f32)> = match scales {
            None => best.into_iter().collect(),
            Some((r_q, _)) => best
                .into_iter()
                .map(|(id, d)| (id, scaled_distance(d, r_q, scale_of(id).unwrap_or(r_q))))
                .collect(),
        };
        hits.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let complete = match scales {
            None => true,
            Some((r_q, r_max)) => {
                floor.is_infinite()
                    || pool >= len
                    || (hits.len() >= want
                        && hits[want - 1].1 <= scaled_distance(floor, r_q, r_max))
            }
        };
        if complete {
            hits.truncate(want);
            return Ok(hits);
        }
        pool = pool.saturating_mul(4).min(len);
    }
}
