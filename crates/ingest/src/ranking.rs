//! How bags are compared at search time: the normalization applied to a
//! stored BoF / SS-BoF before it enters the L1 index, and average query
//! expansion. Both are ranking choices, not part of a vocabulary version:
//! the store keeps the raw bags of eq. 6 and eq. 8, so changing them needs
//! no re-encoding (only a restart).
//!
//! Why (the retrieval-quality study in README):
//! - Raw bags compared by L1 are dominated by the few words that cover most
//!   of a shape's area. The Hellinger map √(f/‖f‖₁), the lesson of image
//!   retrieval ("RootSIFT", Arandjelović and Zisserman 2012), gives the rare
//!   words — limbs, tips — a say; with L1 on the result it is a monotone
//!   variant of the Hellinger kernel.
//! - Average query expansion ("Total Recall", Chum et al. 2007, the paper's
//!   reference [6] analogy): the query's vector is averaged with those of its
//!   `query_expansion` nearest shapes, and the library is ranked again by the
//!   distance to that average. A partial or welded query is pulled toward
//!   the complete members of its class, which is where the paper's pipeline
//!   loses most.
//! - Neighbourhood scaling, after the contextual dissimilarity measure of
//!   Jégou, Harzallah and Schmid (CVPR 2007): the distance d(q, x) is
//!   divided by max(r_q, r_x), r_x the mean distance (of the normalized
//!   bags, without expansion) of x to its `neighbourhood` nearest shapes.
//!   The paper ranks with one threshold for every query (its ROC, Sec. 5);
//!   but the members of a strongly articulated class, or a shape with holes
//!   and its complete relatives, lie farther apart than the members of a
//!   rigid class, so a threshold that accepts the first pairs accepts most
//!   strangers of the second. Measured in neighbourhood radii, pairs of
//!   every class are on one scale. Jégou et al. divide by √(r_q · r_x); the
//!   larger radius ranked better on the benchmark of `../shared/data`
//!   (README, retrieval quality, second round): "All" EER 10.8% → 6.4% and
//!   FPR at FNR = 1% 71% → 19% (SS-BoF), where the geometric mean gave 9.3%
//!   and 36% and made the partiality row worse.

use serde::{Deserialize, Serialize};

/// The map applied to a bag (BoF, or the upper triangle of SS-BoF) before
/// L1 comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BagNormalization {
    /// The bag as eq. 6 / eq. 8 define it (the paper).
    None,
    /// f / ‖f‖₁.
    L1,
    /// √(f / ‖f‖₁) (negative round-off entries count as 0).
    #[default]
    Hellinger,
}

/// `[ranking]` in the configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RankingParams {
    pub bag_normalization: BagNormalization,
    /// Nearest shapes averaged into the query (0: no query expansion), at
    /// most a quarter of the library. Not applied to Shape DNA, the paper's
    /// baseline. 4 rather than the study's half-1 best of 8 (10.17% against
    /// 10.03% EER, within the vocabulary-seed spread): a class smaller than
    /// the expansion pulls strangers in.
    pub query_expansion: usize,
    /// k of the neighbourhood scaling (0: off, the paper): BoF and SS-BoF
    /// distances are divided by max(r_q, r_x). Reported distances are then
    /// these scaled values, about 1 at a shape's typical neighbour. 25 by the
    /// study (about one benchmark class: 15 to 40 were all better than none).
    pub neighbourhood: usize,
    /// Libraries of more shapes than this rank without the scaling: keeping
    /// every shape's k nearest distances exact costs a pass over the library
    /// per insert and N passes to build (O(N²) at start), which is what
    /// bounds it.
    pub neighbourhood_max_shapes: usize,
}

impl Default for RankingParams {
    fn default() -> Self {
        RankingParams {
            bag_normalization: BagNormalization::Hellinger,
            query_expansion: 4,
            neighbourhood: 25,
            neighbourhood_max_shapes: 20_000,
        }
    }
}

impl RankingParams {
    /// The paper's comparison: raw bags, no expansion, no neighbourhood
    /// scaling.
    pub fn paper() -> Self {
        RankingParams {
            bag_normalization: BagNormalization::None,
            query_expansion: 0,
            neighbourhood: 0,
            ..RankingParams::default()
        }
    }
}

/// The vector the index compares for `bag` (length unchanged).
pub fn normalize_bag(bag: &[f32], normalization: BagNormalization) -> Vec<f32> {
    match normalization {
        BagNormalization::None => bag.to_vec(),
        BagNormalization::L1 | BagNormalization::Hellinger => {
            let total: f64 = bag.iter().map(|&v| v.max(0.0) as f64).sum();
            if total <= 0.0 {
                return vec![0.0; bag.len()];
            }
            bag.iter()
                .map(|&v| {
                    let p = v.max(0.0) as f64 / total;
                    if normalization == BagNormalization::Hellinger {
                        p.sqrt() as f32
                    } else {
                        p as f32
                    }
                })
                .collect()
        }
    }
}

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

/// Average query expansion: (q + Σ neighbours) / (1 + #neighbours).
pub fn expand_query<'a>(
    query: &[f32],
    neighbours: impl IntoIterator<Item = &'a [f32]>,
) -> Vec<f32> {
    let mut sum: Vec<f64> = query.iter().map(|&v| v as f64).collect();
    let mut count = 1usize;
    for n in neighbours {
        for (s, &v) in sum.iter_mut().zip(n) {
            *s += v as f64;
        }
        count += 1;
    }
    sum.iter().map(|&s| (s / count as f64) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hellinger_is_the_root_of_the_distribution() {
        let v = normalize_bag(&[1.0, 3.0, 0.0, -1e-9], BagNormalization::Hellinger);
        assert!((v[0] - 0.5).abs() < 1e-6);
        assert!((v[1] - 0.75f32.sqrt()).abs() < 1e-6);
        assert_eq!(v[2], 0.0);
        assert_eq!(v[3], 0.0);
        // Unit L2 norm: the Hellinger map lands on the sphere.
        let n: f32 = v.iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-6);
        // Invariant to the bag's total (a shape's area normalization).
        assert_eq!(
            normalize_bag(&[2.0, 6.0, 0.0, 0.0], BagNormalization::Hellinger),
            v
        );
    }

    #[test]
    fn none_keeps_the_bag_and_empty_bags_stay_zero() {
        assert_eq!(
            normalize_bag(&[2.0, 1.0], BagNormalization::None),
            vec![2.0, 1.0]
        );
        assert_eq!(
            normalize_bag(&[0.0, 0.0], BagNormalization::L1),
            vec![0.0, 0.0]
        );
        let l1 = normalize_bag(&[2.0, 6.0], BagNormalization::L1);
        assert_eq!(l1, vec![0.25, 0.75]);
    }

    #[test]
    fn scaled_distances_divide_by_the_larger_scale() {
        assert_eq!(scaled_distance(6.0, 4.0, 3.0), 1.5);
        assert_eq!(scaled_distance(6.0, 3.0, 4.0), 1.5);
        assert_eq!(scaled_distance(0.0, 0.0, 3.0), 0.0);
        assert_eq!(scaled_distance(1.0, 0.0, 2.0), 0.5);
        assert!(scaled_distance(1.0, 0.0, 0.0).is_finite());
        assert!(scaled_distance(1.0, 0.0, 0.0) > 1e9);
    }

    #[test]
    fn the_scaled_top_k_is_exact_from_a_growing_pool() {
        use heatseek_index::{Filter, Index, Metric};
        // 600 vectors in clusters of very different spread, so that scales
        // differ and the scaled order reaches deep into the unscaled one.
        let mut state = 7u64;
        let mut unit = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let d = 16;
        let mut index = Index::new(Metric::L1, d).unwrap();
        let mut vectors = Vec::new();
        for id in 0..600u64 {
            let spread = if id % 3 == 0 { 2.0 } else { 0.05 };
            let centre = (id % 7) as f32;
            let v: Vec<f32> = (0..d).map(|_| centre + spread * unit()).collect();
            index.insert(id, &v).unwrap();
            vectors.push(v);
        }
        index.keep_neighbourhoods(5);
        let r_max = index.max_neighbourhood_scale().unwrap();
        for q in [0u64, 1, 2, 301] {
            let query = &vectors[q as usize];
            let other: Vec<f32> = query.iter().map(|x| x + 0.01).collect();
            let r_q = index
                .query_neighbourhood_scale(query, Some(q))
                .unwrap()
                .unwrap();
            let mut calls = Vec::new();
            let got = merged_top(
                11,
                index.len(),
                Some((r_q, r_max)),
                |pool| {
                    calls.push(pool);
                    Ok::<_, heatseek_index::IndexError>(vec![
                        index.search(query, pool, Filter::All)?,
                        index.search(&other, pool, Filter::All)?,
                    ])
                },
                |id| index.neighbourhood_scale(id),
            )
            .unwrap();
            let mut want: Vec<(u64, f32)> = vectors
                .iter()
                .enumerate()
                .map(|(id, v)| {
                    let dist = Metric::L1
                        .distance(query, v)
                        .unwrap()
                        .min(Metric::L1.distance(&other, v).unwrap());
                    let r = index.neighbourhood_scale(id as u64).unwrap();
                    (id as u64, scaled_distance(dist, r_q, r))
                })
                .collect();
            want.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            want.truncate(11);
            assert_eq!(got, want, "query {q}, pools {calls:?}");
            assert_eq!(calls[0], 64);
            if q == 1 {
                // a tight query: strangers of the wide clusters come first,
                // from beyond the first pool
                assert!(calls.len() > 1, "{calls:?}");
            }
        }
    }

    #[test]
    fn expansion_averages() {
        let q = [0.0f32, 3.0];
        let a = [3.0f32, 0.0];
        let b = [0.0f32, 0.0];
        assert_eq!(expand_query(&q, [&a[..], &b[..]]), vec![1.0, 1.0]);
        assert_eq!(expand_query(&q, std::iter::empty()), vec![0.0, 3.0]);
    }
}
