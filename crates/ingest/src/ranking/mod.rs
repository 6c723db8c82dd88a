//! How bags are compared at search time: the normalization applied to a
//! stored BoF / SS-BoF before it enters the L1 index, and average query
//! expansion. Both are ranking choices, not part of a vocabulary version:
//! the store keeps the raw bags of eq. 6 and eq. 8, so changing them needs
//! no re-encoding (only a restart).
//!
//! Why (the retrieval-quality study, docs/studies/2026-12-13-retrieval-study.md):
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
//!   (docs/studies/2026-12-17-retrieval-round2.md): "All" EER 10.8% → 6.4% and
//!   FPR at FNR = 1% 71% → 19% (SS-BoF), where the geometric mean gave 9.3%
//!   and 36% and made the partiality row worse.

//!
//! All of ranking is here: `params.rs` (the settings, the bag map),
//! `contextual.rs` (the scaled distance and the exact merged top k),
//! `expansion.rs` (query expansion) and `rank.rs` (one ranked list of an
//! index); the index keeps each shape's neighbourhood radius
//! ([`heatseek_index::Index::keep_neighbourhoods`]).

mod contextual;
mod expansion;
mod params;
mod rank;

pub use contextual::scaled_distance;
pub use expansion::expand_query;
pub use params::{normalize_bag, BagNormalization, RadiiBuild, RankingParams};
pub(crate) use rank::rank;

#[cfg(test)]
mod tests {
    use super::contextual::merged_top;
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
