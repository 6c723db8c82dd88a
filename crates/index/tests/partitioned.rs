//! The partitioned (approximate) neighbourhood build against the exact one:
//! every distance a list holds is the exact kernel's, the lists of a
//! clustered library are found, the result does not depend on the row
//! order, and a build in steps between inserts and removals ends complete;
//! and a small checkpoint of a library that grew is restored exactly.

use std::collections::BTreeMap;

use heatseek_index::{Index, Metric, NeighbourhoodBuild};

mod common;
use common::Rng;

/// `clusters` groups of `members` vectors  #d: a random centre each, the
/// members within ±`spread` of it.
fn clustered(
    rng: &mut Rng,
    clusters: usize,
    members: usize,
    d: usize,
    spread: f32,
) -> Vec<Vec<f32>> {
    let centres: Vec<Vec<f32>> = (0..clusters)
        .map(|_| (0..d).map(|_| rng.unit()).collect())
        .collect();
    (0..clusters * members)
        .map(|i| {
            centres[i % clusters]
                .iter()
                .map(|&c| c + spread * (2.0 * rng.unit() - 1.0))
                .collect()
        })
        .collect()
}

/// The exact k smallest distances of `id` to the other vectors.
fn exact_list(model: &BTreeMap<u64, Vec<f32>>, id: u64, k: usize) -> Vec<(f32, u64)> {
    let mut d: Vec<(f32, u64)> = model
        .iter()
        .filter(|(&o, _)| o != id)
        .map(|(&o, w)| (Metric::L1.distance(&model[&id], w).unwrap(), o))
        .collect();
    d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    d.truncate(k);
    d
}

#[test]
fn a_partitioned_build_finds_a_clustered_librarys_lists_and_says_it_is_approximate() {
    let mut rng = Rng(3);
    let (d, k) = (24, 5);
    let mut model: BTreeMap<u64, Vec<f32>> = BTreeMap::new();
    let mut index = Index::new(Metric::L1, d).unwrap();
    for (i, v) in clustered(&mut rng, 60, 10, d, 0.05).into_iter().enumerate() {
        index.insert(i as u64, &v).unwrap();
        model.insert(i as u64, v);
    }
    // (with the 8-bit codes, which the rows' assignment then reads)
    index.build_codes();
    index.set_neighbourhood_build(NeighbourhoodBuild::Partitioned { probes: 2 });
    index.plan_neighbourhoods(k);
    // Steps of little work (a few lists each), with shapes coming and
    // going between them; a step computed before an update is refused.
    let mut next = 10_000u64;
    let mut steps = 0;
    let mut refused = 0;
    while index.neighbourhood_progress().unwrap().1 > 0 {
        assert_eq!(
            index.neighbourhoods_approximate(),
            None,
            "not reported while pending"
        );
        let step = index.neighbourhood_step(20_000);
        assert!(!step.is_empty());
        steps += 1;
        match rng.below(8) {
            0 => {
                let base = model.values().nth(rng.below(model.len())).unwrap().clone();
                let v: Vec<f32> = base.iter().map(|x| x + 0.01 * rng.unit()).collect();
                index.insert(next, &v).unwrap();
                model.insert(next, v);
                next += 1;
                assert!(!index.apply_neighbourhood_step(step));
                refused += 1;
            }
            1 => {
                let id = *model.keys().nth(rng.below(model.len())).unwrap();
                assert!(index.remove(id));
                model.remove(&id);
                assert!(!index.apply_neighbourhood_step(step));
                refused += 1;
            }
            _ => assert!(index.apply_neighbourhood_step(step)),
        }
    }
    assert!(
        steps > 20 && refused > 0,
        "{steps} steps, {refused} refused"
    );
    assert_eq!(index.neighbourhood_k(), Some(k));
    assert_eq!(index.neighbourhoods_approximate(), Some(true));
    let checkpoint = index.neighbourhood_checkpoint().unwrap();
    assert!(checkpoint.approximate);
    let (mut found, mut wanted) = (0usize, 0usize);
    for (id, list) in &checkpoint.rows {
        assert_eq!(list.len(), k);
        for e in list {
            // Every entry is an exact distance to a stored shape.
            let want = Metric::L1.distance(&model[id], &model[&e.id]).unwrap();
            assert_eq!(e.distance, want, "{id} → {}", e.id);
        }
        let exact = exact_list(&model, *id, k);
        wanted += k;
        found += exact
            .iter()
            .filter(|(_, o)| list.iter().any(|e| e.id == *o))
            .count();
        // A list is never nearer than the exact one.
        assert!(index.neighbourhood_scale(*id).unwrap() >= mean(&exact) * (1.0 - 1e-6));
    }
    let recall = found as f64 / wanted as f64;
    assert!(recall >= 0.95, "recall {recall}");

    // Restored from its checkpoint, the index still says so.
    let mut again = Index::new(Metric::L1, d).unwrap();
    for (&id, v) in &model {
        again.insert(id, v).unwrap();
    }
    let r = again.restore_neighbourhoods(checkpoint);
    assert_eq!((r.pending, r.added), (0, 0));
    assert_eq!(again.neighbourhoods_approximate(), Some(true));
}

fn mean(list: &[(f32, u64)]) -> f32 {
    (list.iter().map(|x| x.0 as f64).sum::<f64>() / list.len() as f64) as f32
}

#[test]
fn the_partitioned_lists_depend_on_the_rows_not_their_order() {
    // Two nodes holding the same shapes, inserted in other orders, build
    // the same lists: the sample, the centroids and the steps follow the
    // ids.
    let mut rng = Rng(8);
    let (d, k) = (16, 4);
    let rows = clustered(&mut rng, 30, 12, d, 0.2);
    let build = |order: &mut dyn Iterator<Item = usize>| {
        let mut index = Index::new(Metric::L1, d).unwrap();
        for i in order {
            index.insert(i as u64, &rows[i]).unwrap();
        }
        index.set_neighbourhood_build(NeighbourhoodBuild::Partitioned { probes: 1 });
        index.keep_neighbourhoods(k);
        index
    };
    let a = build(&mut (0..rows.len()));
    let b = build(&mut (0..rows.len()).rev());
    let mut shuffled: Vec<usize> = (0..rows.len()).collect();
    for i in (1..shuffled.len()).rev() {
        shuffled.swap(i, rng.below(i + 1));
    }
    let c = build(&mut shuffled.into_iter());
    for id in 0..rows.len() as u64 {
        let s = a.neighbourhood_scale(id).unwrap();
        assert_eq!(b.neighbourhood_scale(id), Some(s), "{id}");
        assert_eq!(c.neighbourhood_scale(id), Some(s), "{id}");
    }
    assert_eq!(a.neighbourhoods_approximate(), Some(true));
    // Exact, the same index says it is not approximate.
    let mut exact = a.clone();
    exact.set_neighbourhood_build(NeighbourhoodBuild::Exact);
    exact.plan_neighbourhoods(0);
    exact.keep_neighbourhoods(k);
    assert_eq!(exact.neighbourhoods_approximate(), Some(false));
    for id in 0..rows.len() as u64 {
        assert!(
            exact.neighbourhood_scale(id).unwrap()
                <= a.neighbourhood_scale(id).unwrap() * (1.0 + 1e-6)
        );
    }
}

#[test]
fn a_small_checkpoint_of_a_library_that_grew_gives_the_exact_lists() {
    // A checkpoint of 12 shapes, then 90 more added (more than it kept):
    // the kept lists are offered the added rows (each kept list against the
    // added rows), the added rows' lists computed; every scale is exact.
    let mut rng = Rng(21);
    let (d, k) = (10, 3);
    let rows = clustered(&mut rng, 6, 17, d, 0.3);
    let mut small = Index::new(Metric::L1, d).unwrap();
    for (i, v) in rows.iter().enumerate().take(12) {
        small.insert(i as u64, v).unwrap();
    }
    small.keep_neighbourhoods(k);
    let checkpoint = small.neighbourhood_checkpoint().unwrap();
    let mut grown = Index::new(Metric::L1, d).unwrap();
    let mut model = BTreeMap::new();
    for (i, v) in rows.iter().enumerate() {
        grown.insert(i as u64, v).unwrap();
        model.insert(i as u64, v.clone());
    }
    let r = grown.restore_neighbourhoods(checkpoint);
    assert_eq!((r.kept, r.added), (12, rows.len() - 12));
    grown.keep_neighbourhoods(k);
    for &id in model.keys() {
        let want = mean(&exact_list(&model, id, k));
        let got = grown.neighbourhood_scale(id).unwrap();
        assert!(
            (got - want).abs() <= 1e-6 * want.max(1.0),
            "{id}: {got} vs {want}"
        );
    }
    assert_eq!(grown.neighbourhoods_approximate(), Some(false));
}
