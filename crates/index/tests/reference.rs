//! The index against a naive reference scan: every k, sequential and rayon,
//! with and without the 8-bit codes, through removals and re-inserts.

use std::collections::BTreeMap;

use heatseek_index::{Filter, Hit, Index, IndexError, Metric, Parallel, SearchParams};

mod common;
use common::Rng;

/// Naive reference: every admitted vector, sorted by (distance, id).
fn reference(
    model: &BTreeMap<u64, (u32, Vec<f32>)>,
    metric: Metric,
    q: &[f32],
    k: usize,
    filter: Filter,
) -> Vec<(u64, f32)> {
    let mut all: Vec<(u64, f32)> = model
        .iter()
        .filter(|(_, (tag, _))| match filter {
            Filter::All => true,
            Filter::Tag(t) => *tag == t,
        })
        .map(|(&id, (_, v))| (id, metric.distance(v, q).unwrap()))
        .collect();
    all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    all.truncate(k);
    all
}

fn plain(metric: Metric, a: &[f32], b: &[f32]) -> f64 {
    let it = a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).abs());
    match metric {
        Metric::L1 => it.sum(),
        Metric::L2 => it.map(|e| e * e).sum::<f64>().sqrt(),
    }
}

fn all_params() -> Vec<SearchParams> {
    let mut out = Vec::new();
    for parallel in [Parallel::Sequential, Parallel::Rayon, Parallel::Auto] {
        for use_codes in [false, true] {
            out.push(SearchParams {
                parallel,
                use_codes,
                // Small so that the code path (C < N) and its widening run.
                min_candidates: 4,
            });
        }
    }
    out
}

fn check_all(
    index: &Index,
    model: &BTreeMap<u64, (u32, Vec<f32>)>,
    rng: &mut Rng,
    filters: &[Filter],
) {
    let n = model.len();
    for _ in 0..3 {
        let q = rng.vector(index.dim());
        for &k in &[1, 2, 10, n.saturating_sub(1), n, n + 7] {
            for &filter in filters {
                let want = reference(model, index.metric(), &q, k, filter);
                for p in all_params() {
                    let got = index.search_with(&q, k, filter, &p).unwrap();
                    let got_pairs: Vec<(u64, f32)> =
                        got.iter().map(|h| (h.id, h.distance)).collect();
                    assert_eq!(got_pairs, want, "k={k} filter={filter:?} params={p:?}");
                    for (i, h) in got.iter().enumerate() {
                        assert_eq!(h.rank, i + 1);
                    }
                }
            }
        }
        // The kernel's f32 distance agrees with an f64 sum.
        for (id, (_, v)) in model.iter().take(20) {
            let h = index.search(&q, n, Filter::All).unwrap();
            let hit = h.iter().find(|h| h.id == *id).unwrap();
            let exact = plain(index.metric(), v, &q);
            assert!((hit.distance as f64 - exact).abs() <= 1e-5 * exact.max(1.0));
        }
    }
}

fn run_reference(metric: Metric, d: usize, seed: u64) {
    let mut rng = Rng(seed);
    let mut index = Index::new(metric, d).unwrap();
    let mut model = BTreeMap::new();
    let filters = [Filter::All, Filter::Tag(1), Filter::Tag(2), Filter::Tag(9)];
    for id in 0..300u64 {
        let v = rng.vector(d);
        let tag = (rng.below(3)) as u32;
        index.insert_tagged(id * 3 + 1, tag, &v).unwrap();
        model.insert(id * 3 + 1, (tag, v));
    }
    check_all(&index, &model, &mut rng, &filters);
    index.build_codes();
    check_all(&index, &model, &mut rng, &filters);

    // Interleave removals, replacements and new inserts (the codes are
    // updated with the old fit; values beyond its range are clamped).
    for round in 0..3 {
        for _ in 0..60 {
            let ids: Vec<u64> = model.keys().copied().collect();
            let id = ids[rng.below(ids.len())];
            assert!(index.remove(id));
            assert!(!index.remove(id));
            model.remove(&id);
        }
        for _ in 0..40 {
            let ids: Vec<u64> = model.keys().copied().collect();
            let id = ids[rng.below(ids.len())];
            let v: Vec<f32> = rng.vector(d).iter().map(|x| x * 1.5).collect();
            index.insert_tagged(id, 2, &v).unwrap();
            model.insert(id, (2, v));
        }
        for j in 0..50u64 {
            let id = 10_000 + round * 100 + j;
            let v = rng.vector(d);
            index.insert_tagged(id, 1, &v).unwrap();
            model.insert(id, (1, v));
        }
        assert_eq!(index.len(), model.len());
        for (id, (tag, v)) in &model {
            assert_eq!(index.get(*id), Some(v.as_slice()));
            assert_eq!(index.tag(*id), Some(*tag));
        }
        check_all(&index, &model, &mut rng, &filters);
    }
}

#[test]
fn l1_matches_reference_with_updates() {
    run_reference(Metric::L1, 37, 1);
    run_reference(Metric::L1, 64, 2);
}

#[test]
fn l2_matches_reference_with_updates() {
    run_reference(Metric::L2, 37, 3);
    run_reference(Metric::L2, 100, 4);
}

/// Large enough (N·D ≥ 2²⁰) that `Parallel::Auto` takes the rayon path.
#[test]
fn large_parallel_matches_sequential() {
    let mut rng = Rng(7);
    let d = 300;
    let mut index = Index::new(Metric::L1, d).unwrap();
    for id in 0..4000u64 {
        index.insert(id, &rng.vector(d)).unwrap();
    }
    let seq = SearchParams {
        parallel: Parallel::Sequential,
        use_codes: false,
        ..Default::default()
    };
    let qs: Vec<Vec<f32>> = (0..5).map(|_| rng.vector(d)).collect();
    let want: Vec<Vec<Hit>> = qs
        .iter()
        .map(|q| index.search_with(q, 4000, Filter::All, &seq).unwrap())
        .collect();
    index.build_codes();
    for (q, want) in qs.iter().zip(&want) {
        for k in [1, 10, 100, 4000, 5000] {
            let got = index.search(q, k, Filter::All).unwrap();
            assert_eq!(&got[..], &want[..k.min(4000)]);
        }
    }
}

/// SS-BoF-like data: non-negative, skewed, in clusters (many near ties), at
/// the real dimension. The code path's top-10 equals the exact top-10.
fn codes_exact_on(data: &[Vec<f32>], queries: &[Vec<f32>], metric: Metric, expect_widening: bool) {
    let d = data[0].len();
    let mut index = Index::new(metric, d).unwrap();
    for (i, v) in data.iter().enumerate() {
        index.insert(i as u64 * 7, v).unwrap();
    }
    let exact = SearchParams {
        use_codes: false,
        ..Default::default()
    };
    let want: Vec<Vec<Hit>> = queries
        .iter()
        .map(|q| index.search_with(q, 10, Filter::All, &exact).unwrap())
        .collect();
    index.build_codes();
    for min_candidates in [1, 16, 64] {
        let p = SearchParams {
            min_candidates,
            ..Default::default()
        };
        let mut widened = 0;
        for (q, want) in queries.iter().zip(&want) {
            let (got, stats) = index.search_with_stats(q, 10, Filter::All, &p).unwrap();
            assert!(stats.used_codes);
            widened += stats.widened as usize;
            assert_eq!(&got, want);
        }
        // On clustered data C = 8k = 80 is too few for some queries, so the
        // bound's widening is exercised, not just the first candidates.
        if expect_widening && min_candidates == 1 {
            assert!(widened > 0, "the widening path never ran");
        }
    }
}

fn skewed(rng: &mut Rng, d: usize) -> Vec<f32> {
    (0..d)
        .map(|i| rng.unit().powi(4) * (1.0 + (i % 49) as f32))
        .collect()
}

#[test]
fn codes_rerank_equals_exact_random() {
    let mut rng = Rng(11);
    let d = 1176;
    let data: Vec<Vec<f32>> = (0..1500).map(|_| skewed(&mut rng, d)).collect();
    let queries: Vec<Vec<f32>> = (0..20).map(|_| skewed(&mut rng, d)).collect();
    codes_exact_on(&data, &queries, Metric::L1, false);
    codes_exact_on(&data, &queries, Metric::L2, false);
}

#[test]
fn codes_rerank_equals_exact_clustered() {
    let mut rng = Rng(12);
    let d = 1176;
    let centres: Vec<Vec<f32>> = (0..10).map(|_| skewed(&mut rng, d)).collect();
    let near = |rng: &mut Rng, c: &[f32]| -> Vec<f32> {
        c.iter()
            .map(|x| (x + 0.01 * (rng.unit() - 0.5)).max(0.0))
            .collect()
    };
    let data: Vec<Vec<f32>> = (0..1500)
        .map(|i| near(&mut rng, &centres[i % 10]))
        .collect();
    // Queries in the clusters (hard: hundreds of near neighbours) and exact
    // duplicates of stored vectors (ties at distance 0).
    let mut queries: Vec<Vec<f32>> = (0..15).map(|i| near(&mut rng, &centres[i % 10])).collect();
    queries.extend(data.iter().step_by(300).cloned());
    codes_exact_on(&data, &queries, Metric::L1, true);
    codes_exact_on(&data, &queries, Metric::L2, true);
}

#[test]
fn ties_break_by_id() {
    let mut index = Index::new(Metric::L1, 3).unwrap();
    for id in [9u64, 3, 5, 1] {
        index.insert(id, &[1.0, 2.0, 3.0]).unwrap();
    }
    index.insert(4, &[0.0, 0.0, 0.0]).unwrap();
    let hits = index.search(&[1.0, 2.0, 3.0], 10, Filter::All).unwrap();
    let ids: Vec<u64> = hits.iter().map(|h| h.id).collect();
    assert_eq!(ids, vec![1, 3, 5, 9, 4]);
    assert_eq!(hits[4].distance, 6.0);
}

#[test]
fn bad_input_is_a_typed_error() {
    assert_eq!(
        Index::new(Metric::L1, 0).unwrap_err(),
        IndexError::ZeroDimension
    );
    assert!(matches!(
        Index::new(Metric::L1, 1 << 20),
        Err(IndexError::DimensionTooLarge { .. })
    ));
    let mut index = Index::new(Metric::L2, 4).unwrap();
    let e = index.insert(1, &[1.0, 2.0, 3.0]).unwrap_err();
    assert_eq!(
        e,
        IndexError::DimensionMismatch {
            expected: 4,
            got: 3
        }
    );
    assert_eq!(e.code(), "index.dimension_mismatch");
    assert_eq!(
        index.insert(1, &[1.0, f32::NAN, 0.0, 0.0]).unwrap_err(),
        IndexError::NonFinite { position: 1 }
    );
    assert!(index.is_empty());
    // Empty index and k = 0 are fine.
    assert!(index.search(&[0.0; 4], 5, Filter::All).unwrap().is_empty());
    index.insert(1, &[0.0; 4]).unwrap();
    assert!(index.search(&[0.0; 4], 0, Filter::All).unwrap().is_empty());
    assert!(matches!(
        index.search(&[0.0; 5], 1, Filter::All),
        Err(IndexError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        index.search(&[f32::INFINITY, 0.0, 0.0, 0.0], 1, Filter::All),
        Err(IndexError::NonFinite { position: 0 })
    ));
    assert!(Metric::L1.distance(&[1.0], &[1.0, 2.0]).is_err());
}

#[test]
fn l2_is_euclidean() {
    let mut index = Index::new(Metric::L2, 2).unwrap();
    index.insert(1, &[3.0, 4.0]).unwrap();
    index.insert(2, &[1.0, 1.0]).unwrap();
    let hits = index.search(&[0.0, 0.0], 2, Filter::All).unwrap();
    assert_eq!(hits[0].id, 2);
    assert!((hits[0].distance - 2f32.sqrt()).abs() < 1e-6);
    assert_eq!(hits[1].distance, 5.0);
}

/// Codes fitted on an empty index (a poor fit: every later vector is
/// clamped) still give the exact result; only the speed suffers.
#[test]
fn codes_fitted_before_inserts_stay_exact() {
    let mut rng = Rng(21);
    let d = 50;
    let mut index = Index::new(Metric::L1, d).unwrap();
    index.build_codes();
    assert!(index.has_codes());
    let mut model = BTreeMap::new();
    for id in 0..400u64 {
        let v: Vec<f32> = rng.vector(d).iter().map(|x| x * 300.0 - 100.0).collect();
        index.insert(id, &v).unwrap();
        model.insert(id, (0, v));
    }
    for _ in 0..5 {
        let q: Vec<f32> = rng.vector(d).iter().map(|x| x * 300.0 - 100.0).collect();
        let want = reference(&model, Metric::L1, &q, 10, Filter::All);
        let got: Vec<(u64, f32)> = index
            .search(&q, 10, Filter::All)
            .unwrap()
            .iter()
            .map(|h| (h.id, h.distance))
            .collect();
        assert_eq!(got, want);
    }
    index.drop_codes();
    assert!(!index.has_codes());
}

/// Reference neighbourhood scale of `id`: the mean of its k smallest
/// distances to the other vectors of the model.
fn reference_scale(model: &BTreeMap<u64, (u32, Vec<f32>)>, id: u64, k: usize) -> f32 {
    let v = &model[&id].1;
    let mut d: Vec<f32> = model
        .iter()
        .filter(|(&other, _)| other != id)
        .map(|(_, (_, w))| Metric::L1.distance(v, w).unwrap())
        .collect();
    d.sort_by(f32::total_cmp);
    d.truncate(k);
    if d.is_empty() {
        0.0
    } else {
        (d.iter().map(|&x| x as f64).sum::<f64>() / d.len() as f64) as f32
    }
}

#[test]
fn radii_restored_from_a_checkpoint_after_deletes_and_inserts_are_the_exact_ones() {
    // A node's lists checkpointed; then shapes deleted and added (as by
    // other processes while this one was down); a new index of the current
    // vectors takes the checkpoint: lists with a deleted shape among their
    // nearest are pending, added shapes are offered to the rest, and once
    // the pending ones are computed every scale is the exact one.
    let mut rng = Rng(5);
    let (d, k) = (12, 4);
    let mut model: BTreeMap<u64, (u32, Vec<f32>)> = BTreeMap::new();
    let mut old = Index::new(Metric::L1, d).unwrap();
    for id in 0..80u64 {
        let v = rng.vector(d);
        old.insert(id, &v).unwrap();
        model.insert(id, (0, v));
    }
    old.keep_neighbourhoods(k);
    let checkpoint = old.neighbourhood_checkpoint().unwrap();
    assert_eq!(checkpoint.rows.len(), 80);
    assert!(checkpoint.rows.iter().all(|(_, l)| l.len() == k));
    for id in [3u64, 17, 40, 41, 66] {
        model.remove(&id);
    }
    for id in 100..110u64 {
        model.insert(id, (0, rng.vector(d)));
    }
    let mut index = Index::new(Metric::L1, d).unwrap();
    for (&id, (_, v)) in &model {
        index.insert(id, v).unwrap();
    }
    let restored = index.restore_neighbourhoods(checkpoint.clone());
    assert_eq!(restored.added, 10);
    assert_eq!(restored.kept + restored.pending, model.len());
    assert!(restored.pending >= 10, "the added rows are pending");
    assert!(restored.kept > 40, "most lists kept: {restored:?}");
    assert_eq!(index.neighbourhood_k(), None, "pending lists: not reported");
    index.keep_neighbourhoods(k);
    for &id in model.keys() {
        let want = reference_scale(&model, id, k);
        let got = index.neighbourhood_scale(id).unwrap();
        assert!(
            (got - want).abs() <= 1e-6 * want.max(1.0),
            "{id}: {got} vs {want}"
        );
    }
    // Unchanged vectors: everything kept, nothing to compute.
    let mut same = Index::new(Metric::L1, d).unwrap();
    for id in 0..80u64 {
        same.insert(id, old.get(id).unwrap()).unwrap();
    }
    let r = same.restore_neighbourhoods(checkpoint);
    assert_eq!((r.kept, r.pending, r.added), (80, 0, 0));
    assert_eq!(same.neighbourhood_scale(7), old.neighbourhood_scale(7));
}

#[test]
fn a_build_in_steps_between_updates_ends_with_the_exact_scales() {
    // What a query node does at start: the lists planned, computed a few
    // rows at a time while shapes come and go; no scale is reported until
    // every list is in, and then each is the exact one.
    let mut rng = Rng(91);
    let (d, k) = (16, 4);
    let mut index = Index::new(Metric::L1, d).unwrap();
    let mut model: BTreeMap<u64, (u32, Vec<f32>)> = BTreeMap::new();
    for id in 0..60u64 {
        let v = rng.vector(d);
        index.insert(id, &v).unwrap();
        model.insert(id, (0, v));
    }
    index.plan_neighbourhoods(k);
    assert_eq!(index.neighbourhood_progress(), Some((k, 60)));
    let mut next = 1000u64;
    let mut stale_refused = false;
    while index.neighbourhood_progress().unwrap().1 > 0 {
        assert_eq!(index.neighbourhood_k(), None, "not reported while pending");
        assert_eq!(index.max_neighbourhood_scale(), None);
        let ids = index.pending_neighbourhood_ids(7);
        let lists = index.neighbourhood_lists_for(&ids);
        // An update between computing and taking the lists: they are
        // refused (they miss the new row) and computed again.
        if !stale_refused {
            let v = rng.vector(d);
            index.insert(next, &v).unwrap();
            model.insert(next, (0, v));
            next += 1;
            assert!(!index.set_neighbourhood_lists(lists));
            stale_refused = true;
            continue;
        }
        assert!(index.set_neighbourhood_lists(lists));
        match rng.below(3) {
            0 => {
                let v = rng.vector(d);
                index.insert(next, &v).unwrap();
                model.insert(next, (0, v));
                next += 1;
            }
            1 => {
                let id = *model.keys().nth(rng.below(model.len())).unwrap();
                assert!(index.remove(id));
                model.remove(&id);
            }
            _ => {}
        }
    }
    assert_eq!(index.neighbourhood_k(), Some(k));
    for &id in model.keys() {
        let want = reference_scale(&model, id, k);
        let got = index.neighbourhood_scale(id).unwrap();
        assert!(
            (got - want).abs() <= 1e-6 * want.max(1.0),
            "{id}: {got} vs {want}"
        );
    }
    // A planned build finished at once gives the same.
    let mut whole = index.clone();
    whole.plan_neighbourhoods(0);
    whole.plan_neighbourhoods(k);
    whole.keep_neighbourhoods(k);
    for &id in model.keys() {
        assert_eq!(whole.neighbourhood_scale(id), index.neighbourhood_scale(id));
    }
}

#[test]
fn neighbourhood_scales_stay_exact_through_inserts_replacements_and_removals() {
    let mut rng = Rng(77);
    let (d, k) = (24, 5);
    let mut index = Index::new(Metric::L1, d).unwrap();
    let mut model: BTreeMap<u64, (u32, Vec<f32>)> = BTreeMap::new();
    // Some rows before the scales are kept (built in one go), the rest
    // maintained one update at a time.
    for id in 0..40u64 {
        let v = rng.vector(d);
        index.insert(id, &v).unwrap();
        model.insert(id, (0, v));
    }
    assert_eq!(index.neighbourhood_scale(3), None, "not kept yet");
    index.keep_neighbourhoods(k);
    assert_eq!(index.neighbourhood_k(), Some(k));
    let check = |index: &Index, model: &BTreeMap<u64, (u32, Vec<f32>)>| {
        let mut max = 0f32;
        for &id in model.keys() {
            let want = reference_scale(model, id, k);
            let got = index.neighbourhood_scale(id).unwrap();
            assert!(
                (got - want).abs() <= 1e-6 * want.max(1.0),
                "{id}: {got} vs {want}"
            );
            // The scale of a stored vector asked for as a query, itself left
            // out, is the same.
            let q = index
                .query_neighbourhood_scale(&model[&id].1, Some(id))
                .unwrap()
                .unwrap();
            assert!(
                (q - want).abs() <= 1e-6 * want.max(1.0),
                "{id}: {q} vs {want}"
            );
            max = max.max(want);
        }
        let got = index.max_neighbourhood_scale().unwrap();
        assert!((got - max).abs() <= 1e-6 * max.max(1.0));
    };
    check(&index, &model);
    for step in 0..120 {
        match rng.below(3) {
            // A new vector, sometimes a near-copy of a stored one (which then
            // enters that one's list first).
            0 => {
                let id = 1000 + step;
                let v = if step % 4 == 0 && !model.is_empty() {
                    let base = model
                        .values()
                        .nth(rng.below(model.len()))
                        .unwrap()
                        .1
                        .clone();
                    base.iter().map(|x| x + 1e-3 * rng.unit()).collect()
                } else {
                    rng.vector(d)
                };
                index.insert(id, &v).unwrap();
                model.insert(id, (0, v));
            }
            // A stored id gets another vector.
            1 if !model.is_empty() => {
                let id = *model.keys().nth(rng.below(model.len())).unwrap();
                let v = rng.vector(d);
                index.insert(id, &v).unwrap();
                model.insert(id, (0, v));
            }
            _ if model.len() > 2 => {
                let id = *model.keys().nth(rng.below(model.len())).unwrap();
                assert!(index.remove(id));
                model.remove(&id);
            }
            _ => {}
        }
        if step % 10 == 0 {
            check(&index, &model);
        }
    }
    check(&index, &model);
    // Down to fewer rows than k: every list holds all the others.
    let ids: Vec<u64> = model.keys().copied().collect();
    for &id in &ids[3..] {
        index.remove(id);
        model.remove(&id);
    }
    check(&index, &model);
    index.remove(ids[0]);
    index.remove(ids[1]);
    model.remove(&ids[0]);
    model.remove(&ids[1]);
    assert_eq!(index.neighbourhood_scale(ids[2]), Some(0.0), "alone");
    index.keep_neighbourhoods(0);
    assert_eq!(index.neighbourhood_scale(ids[2]), None);
    assert_eq!(
        index
            .query_neighbourhood_scale(&model[&ids[2]].1, None)
            .unwrap(),
        None
    );
}

/// The tiled build of the scales (pairs measured once, tiles over threads)
/// gives bit for bit the scales that one insert at a time maintains, on an
/// index large enough for the parallel path and for removals that recompute
/// more than one tile of rows; near-copies make ties and zero distances.
#[test]
fn neighbourhood_scales_built_in_tiles_match_those_kept_one_insert_at_a_time() {
    let mut rng = Rng(5);
    let (d, k) = (256, 25);
    let mut built = Index::new(Metric::L1, d).unwrap();
    let mut kept = Index::new(Metric::L1, d).unwrap();
    kept.keep_neighbourhoods(k);
    let mut vectors: Vec<Vec<f32>> = Vec::new();
    for id in 0..300u64 {
        let v = if id % 7 == 3 {
            // a near-copy, or an exact one, of an earlier vector
            let base = vectors[rng.below(vectors.len())].clone();
            let eps = if id % 2 == 0 { 0.0 } else { 1e-4 };
            base.iter().map(|x| x + eps * rng.unit()).collect()
        } else {
            rng.vector(d)
        };
        built.insert(id, &v).unwrap();
        kept.insert(id, &v).unwrap();
        vectors.push(v);
    }
    built.keep_neighbourhoods(k);
    let same = |a: &Index, b: &Index| {
        for id in 0..300u64 {
            let (x, y) = (a.neighbourhood_scale(id), b.neighbourhood_scale(id));
            assert_eq!(
                x.map(f32::to_bits),
                y.map(f32::to_bits),
                "{id}: {x:?} vs {y:?}"
            );
        }
    };
    same(&built, &kept);
    // A crowd of near-copies of one vector: removing it makes every one of
    // them stale (more than one tile of rows to recompute).
    let centre = vectors[10].clone();
    for id in 300..340u64 {
        let v: Vec<f32> = centre.iter().map(|x| x + 1e-5 * rng.unit()).collect();
        built.insert(id, &v).unwrap();
        kept.insert(id, &v).unwrap();
    }
    assert!(built.remove(10) && kept.remove(10));
    let mut fresh = Index::new(Metric::L1, d).unwrap();
    for id in (0..340u64).filter(|&id| id != 10) {
        fresh.insert(id, built.get(id).unwrap()).unwrap();
    }
    fresh.keep_neighbourhoods(k);
    for id in (0..340u64).filter(|&id| id != 10) {
        let want = fresh.neighbourhood_scale(id).unwrap().to_bits();
        assert_eq!(
            built.neighbourhood_scale(id).unwrap().to_bits(),
            want,
            "{id}"
        );
        assert_eq!(
            kept.neighbourhood_scale(id).unwrap().to_bits(),
            want,
            "{id}"
        );
    }
}

#[test]
fn rows_kept_in_a_file_answer_as_rows_in_memory() {
    // Two indexes driven alike, one with its rows in a (growing) mapped
    // file from the start, with codes, neighbourhood scales, tags,
    // replacements and removals: every search and scale is bitwise the same.
    let mut rng = Rng(4242);
    let d = 40;
    let mut memory = Index::new(Metric::L1, d).unwrap();
    let mut file = Index::new(Metric::L1, d).unwrap();
    file.keep_rows_in(tempfile::tempfile().unwrap()).unwrap();
    assert!(file.rows_in_file() && !memory.rows_in_file());
    // Room for 100 rows in the file, then growth past it by doubling.
    file.reserve(100).unwrap();
    assert_eq!(file.rows_file_bytes(), 100 * d * 4);
    for id in 0..600u64 {
        let v = rng.vector(d);
        let tag = (id % 3) as u32;
        memory.insert_tagged(id, tag, &v).unwrap();
        file.insert_tagged(id, tag, &v).unwrap();
    }
    // The file grew past its first 1,024 values by doubling; its rows are
    // not counted as the process's memory.
    assert!(
        file.rows_file_bytes() >= 600 * d * 4,
        "{}",
        file.rows_file_bytes()
    );
    assert!(file.memory_bytes() + 600 * d * 4 <= memory.memory_bytes());
    for index in [&mut memory, &mut file] {
        index.build_codes();
        index.keep_neighbourhoods(5);
    }
    let same = |memory: &Index, file: &Index, rng: &mut Rng| {
        for _ in 0..10 {
            let q = rng.vector(d);
            for filter in [Filter::All, Filter::Tag(1)] {
                for params in all_params() {
                    assert_eq!(
                        memory.search_with(&q, 12, filter, &params).unwrap(),
                        file.search_with(&q, 12, filter, &params).unwrap()
                    );
                }
            }
        }
        for &id in memory.ids() {
            assert_eq!(memory.neighbourhood_scale(id), file.neighbourhood_scale(id));
            assert_eq!(memory.get(id), file.get(id));
        }
    };
    same(&memory, &file, &mut rng);
    for step in 0..300u64 {
        let v = rng.vector(d);
        match rng.below(3) {
            0 => {
                let id = rng.below(600) as u64;
                assert_eq!(memory.remove(id), file.remove(id));
            }
            1 => {
                let id = rng.below(600) as u64;
                memory.insert(id, &v).unwrap();
                file.insert(id, &v).unwrap();
            }
            _ => {
                memory.insert(10_000 + step, &v).unwrap();
                file.insert(10_000 + step, &v).unwrap();
            }
        }
    }
    assert_eq!(memory.len(), file.len());
    same(&memory, &file, &mut rng);
    // A clone is an index of its own, in memory.
    let copy = file.clone();
    assert!(!copy.rows_in_file());
    same(&file, &copy, &mut rng);
}
