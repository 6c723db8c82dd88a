//! The library over a real sled store: ingest through the worker, search by
//! every method, retrain and switch, delete, reopen; a search concurrent with
//! a switch sees one version; a retrain that dies before the switch leaves
//! the old vocabulary current.

use crate::common::{self, retrain, run};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use heatseek_descriptor::VocabularyParams;
use heatseek_ingest::ranking::normalize_bag;
use heatseek_ingest::{
    BagNormalization, Library, LibraryError, Method, PipelineParams, RankingParams, SettingsCheck,
    Worker,
};
use heatseek_mesh::shapes::{bent, capsule, ellipsoid, rotation, torus, transformed};
use heatseek_mesh::{write, Mesh};
use heatseek_store::{
    DuplicatePolicy, NewUpload, RetrainTask, SledStore, Store, StoreOptions, TaskStatus,
};

fn params() -> PipelineParams {
    PipelineParams {
        eigenpairs: 120,
        threads: 1,
        ..PipelineParams::default()
    }
}

fn vocabulary_params() -> VocabularyParams {
    VocabularyParams {
        words: 12,
        restarts: 2,
        ..VocabularyParams::default()
    }
}

/// Three classes of three members each: a capsule in three bends, a torus
/// in three rigid poses and scales, a flattened ellipsoid in three poses.
fn library_meshes() -> Vec<(String, Mesh)> {
    let c = capsule(0.35, 2.4, 2);
    let t = torus(1.0, 0.35, 40, 16);
    let e = ellipsoid(1.0, 0.7, 0.35, 3);
    vec![
        ("capsule-straight".into(), c.clone()),
        ("capsule-bent-3".into(), bent(&c, 3.0)),
        ("capsule-bent-1.6".into(), bent(&c, 1.6)),
        ("torus-a".into(), t.clone()),
        (
            "torus-b".into(),
            transformed(&t, rotation([1.0, 0.0, 0.0], 1.0), 2.0, [5.0, 0.0, 0.0]),
        ),
        (
            "torus-c".into(),
            transformed(&t, rotation([0.0, 1.0, 1.0], 2.0), 0.5, [0.0, 1.0, 0.0]),
        ),
        ("ellipsoid-a".into(), e.clone()),
        (
            "ellipsoid-b".into(),
            transformed(&e, rotation([0.0, 0.0, 1.0], 0.7), 3.0, [0.0; 3]),
        ),
        (
            "ellipsoid-c".into(),
            transformed(&e, rotation([1.0, 1.0, 0.0], 2.5), 0.2, [1.0; 3]),
        ),
    ]
}

fn upload(name: &str, bytes: Vec<u8>, file: &str) -> NewUpload {
    let collection = Some(name.split('-').next().unwrap().to_string());
    common::upload(name, bytes, file, collection)
}

fn open(path: &std::path::Path) -> (Arc<Library>, Worker) {
    common::open(path, params(), vocabulary_params())
}

fn ingest_all(library: &Library, worker: &Worker) -> Vec<u64> {
    let uploads: Vec<NewUpload> = library_meshes()
        .into_iter()
        .enumerate()
        .map(|(i, (name, m))| match i % 3 {
            0 => upload(&name, write::obj(&m), &format!("{name}.obj")),
            1 => upload(&name, write::off(&m), &format!("{name}.off")),
            _ => upload(&name, write::stl_binary(&m), &format!("{name}.stl")),
        })
        .collect();
    run(library, worker, uploads)
        .iter()
        .map(|t| t.shape().unwrap())
        .collect()
}

fn names(library: &Library, id: u64, method: Method, k: usize) -> Vec<String> {
    library
        .similar(id, method, k, None)
        .unwrap()
        .matches
        .into_iter()
        .map(|m| m.name)
        .collect()
}

fn class(name: &str) -> &str {
    name.split('-').next().unwrap()
}

#[test]
fn ingest_search_retrain_delete_and_reopen() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    let (ids, before) = {
        let (library, worker) = open(&path);
        let ids = ingest_all(&library, &worker);
        assert_eq!(library.len(), 9);
        // Each stored with its extrinsic descriptor (the depth buffer's six
        // mirror-invariant views, 45 values each), one per shape.
        let mut described = Vec::new();
        library
            .store()
            .scan_extrinsic(&mut |id, d| {
                assert_eq!(d.kind, heatseek_ingest::EXTRINSIC_KIND);
                assert_eq!(d.values.len(), heatseek_ingest::EXTRINSIC_VALUES);
                assert!(d.values.iter().all(|v| v.is_finite() && *v >= 0.0));
                described.push(id);
                Ok(())
            })
            .unwrap();
        let mut want = ids.clone();
        want.sort_unstable();
        assert_eq!(described, want);
        // A broken upload fails with the loader's code and stores nothing.
        let bad = library
            .store()
            .enqueue_ingest(vec![upload(
                "broken",
                b"OFF\n3 1 0\n0 0 0\n".to_vec(),
                "broken.off",
            )])
            .unwrap();
        worker.submit(&[bad[0].id]);
        let failed = worker
            .wait_for(bad[0].id, Duration::from_secs(30))
            .unwrap()
            .unwrap();
        assert_eq!(failed.status, TaskStatus::Failed);
        assert_eq!(failed.error.as_ref().unwrap().code, "truncated_file");
        assert_eq!(library.len(), 9);

        // Before any vocabulary: Shape DNA works, the bags say how to train.
        let err = library.similar(ids[0], Method::Ssbof, 3, None).unwrap_err();
        assert!(matches!(err, LibraryError::NoVocabulary("ssbof")));
        assert!(err.to_string().contains("retrain"), "{err}");
        let dna = library.similar(ids[3], Method::Shapedna, 8, None).unwrap();
        assert_eq!(dna.matches.len(), 8);
        assert!(
            !dna.matches.iter().any(|m| m.id == ids[3]),
            "itself excluded"
        );

        let v = retrain(&library, &worker);
        assert_eq!(library.vocabulary().unwrap().version, v);
        for &id in &ids {
            let me = library.store().shape(id).unwrap().unwrap().name;
            for method in [Method::Ssbof, Method::Bof, Method::Shapedna] {
                let top = names(&library, id, method, 2);
                assert!(
                    top.iter().all(|n| class(n) == class(&me)),
                    "{method:?}: {me} → {top:?}"
                );
            }
        }
        // The extrinsic descriptor sees form, not bending: rigid, scaled
        // copies of the tori and of the ellipsoids find each other.
        for &id in &ids[3..] {
            let me = library.store().shape(id).unwrap().unwrap().name;
            for method in [Method::Extrinsic, Method::Fused] {
                let top = names(&library, id, method, 2);
                assert!(
                    top.iter().all(|n| class(n) == class(&me)),
                    "{method:?}: {me} → {top:?}"
                );
            }
        }
        // k as large as the library ranks all of it (itself excluded).
        let all = library.similar(ids[0], Method::Ssbof, 1000, None).unwrap();
        assert_eq!(all.matches.len(), 8);
        assert!(all
            .matches
            .windows(2)
            .all(|w| w[0].distance <= w[1].distance));
        assert_eq!(all.vocabulary, Some(v));
        // A collection filter keeps one class.
        let tori = library
            .similar(ids[3], Method::Ssbof, 10, Some("torus"))
            .unwrap();
        assert_eq!(tori.matches.len(), 2);
        assert!(library
            .similar(ids[3], Method::Ssbof, 10, Some("none"))
            .unwrap()
            .matches
            .is_empty());

        // Delete: gone from the store and from every index.
        let removed = library.delete(ids[8]).unwrap().expect("deleted");
        assert_eq!(removed.name, "ellipsoid-c");
        assert!(library.store().shape(ids[8]).unwrap().is_none());
        assert!(library.store().summary(ids[8]).unwrap().is_none());
        assert!(library.store().encoding(v, ids[8]).unwrap().is_none());
        for method in [
            Method::Ssbof,
            Method::Bof,
            Method::Shapedna,
            Method::Extrinsic,
        ] {
            assert!(library.vector(ids[8], method).is_none());
            let r = library.similar(ids[6], method, 100, None).unwrap();
            assert!(r.matches.iter().all(|m| m.id != ids[8]));
            assert_eq!(r.matches.len(), 7);
        }
        let before: Vec<_> = ids[..8]
            .iter()
            .flat_map(|&id| {
                [Method::Ssbof, Method::Extrinsic].map(|m| library.similar(id, m, 8, None).unwrap())
            })
            .collect();
        worker.shutdown();
        (ids, before)
    };
    // Reopen: the same results from the indexes loaded from disk.
    let (library, _worker) = open(&path);
    assert_eq!(library.len(), 8);
    for (i, &id) in ids[..8].iter().enumerate() {
        for (j, m) in [Method::Ssbof, Method::Extrinsic].into_iter().enumerate() {
            assert_eq!(library.similar(id, m, 8, None).unwrap(), before[2 * i + j]);
        }
    }
}

#[test]
fn a_search_during_a_switch_sees_one_vocabulary_and_a_dead_retrain_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    let (library, worker) = open(&path);
    let ids = ingest_all(&library, &worker);
    let v1 = retrain(&library, &worker);
    let probe = ids[1];
    let old = library.similar(probe, Method::Ssbof, 8, None).unwrap();
    assert_eq!(old.vocabulary, Some(v1));

    // Searches loop while a retrain with another vocabulary size runs; the
    // switch waits until searches have answered under the old version, and
    // the searches stop once one has answered under the new one.
    let stop = Arc::new(AtomicBool::new(false));
    let (under_old, under_new) = (
        Arc::new(std::sync::atomic::AtomicUsize::new(0)),
        Arc::new(std::sync::atomic::AtomicUsize::new(0)),
    );
    let searcher = {
        let (library, stop) = (library.clone(), stop.clone());
        let (under_old, under_new) = (under_old.clone(), under_new.clone());
        std::thread::spawn(move || {
            let mut seen = Vec::new();
            while !stop.load(Ordering::SeqCst) {
                let r = library.similar(probe, Method::Ssbof, 8, None).unwrap();
                if r.vocabulary == Some(v1) {
                    under_old.fetch_add(1, Ordering::SeqCst);
                } else {
                    under_new.fetch_add(1, Ordering::SeqCst);
                }
                seen.push(r);
            }
            seen
        })
    };
    let new = library
        .retrain_with_hook(
            &RetrainTask {
                words: Some(20),
                ..RetrainTask::default()
            },
            &mut |step| {
                if step == "encoded" {
                    while under_old.load(Ordering::SeqCst) == 0 {
                        std::thread::yield_now();
                    }
                }
            },
        )
        .unwrap();
    while under_new.load(Ordering::SeqCst) == 0 {
        std::thread::yield_now();
    }
    stop.store(true, Ordering::SeqCst);
    let seen = searcher.join().unwrap();
    let after = library.similar(probe, Method::Ssbof, 8, None).unwrap();
    assert_eq!(after.vocabulary, Some(new.version));
    assert_ne!(old.matches, after.matches, "20 words give other distances");
    let (mut at_old, mut at_new) = (0, 0);
    for r in &seen {
        // Every result is wholly the old version's or wholly the new one's.
        if r.vocabulary == Some(v1) {
            assert_eq!(r, &old);
            at_old += 1;
        } else {
            assert_eq!(r, &after);
            at_new += 1;
        }
    }
    assert!(at_old > 0 && at_new > 0, "{at_old} old, {at_new} new");
    assert_eq!(
        library.store().current_vocabulary().unwrap(),
        Some(new.version)
    );

    // A retrain that dies after writing its encodings, before the switch.
    let crashed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        library
            .retrain_with_hook(
                &RetrainTask {
                    words: Some(6),
                    ..RetrainTask::default()
                },
                &mut |step| {
                    if step == "encoded" {
                        panic!("simulated crash before the switch");
                    }
                },
            )
            .ok();
    }));
    assert!(crashed.is_err());
    assert_eq!(library.vocabulary().unwrap().version, new.version);
    assert_eq!(
        library.similar(probe, Method::Ssbof, 8, None).unwrap(),
        after
    );
    worker.shutdown();
    drop(worker);
    drop(library);
    let (library, _worker) = open(&path);
    assert_eq!(library.vocabulary().unwrap().version, new.version);
    assert_eq!(
        library.similar(probe, Method::Ssbof, 8, None).unwrap(),
        after
    );
    // The dead retrain's encodings were removed at open.
    let versions = library.store().vocabulary_versions().unwrap();
    let orphan = *versions.iter().max().unwrap();
    assert!(orphan > new.version);
    assert!(library.store().encoding(orphan, probe).unwrap().is_none());
}

fn l1(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

#[test]
fn ranking_compares_normalized_bags_and_expands_the_query() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    // Build and train once with the defaults, then reopen the same store
    // under other `[ranking]` settings: the stored bags are the same, only
    // the comparison changes.
    let ids = {
        let (library, worker) = open(&path);
        let ids = ingest_all(&library, &worker);
        retrain(&library, &worker);
        worker.shutdown();
        ids
    };
    let reopen = |ranking: RankingParams| {
        let store: Arc<dyn Store> =
            Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
        Library::open_with(store, params(), vocabulary_params(), ranking).expect("library")
    };
    // A store trained on one signature is refused under another (its words
    // would encode new shapes' signatures of another kind).
    {
        let store: Arc<dyn Store> =
            Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
        let other = PipelineParams {
            signature: heatseek_descriptor::SignatureParams::Hks(Default::default()),
            ..params()
        };
        match Library::open(store, other, vocabulary_params()) {
            Err(e @ LibraryError::SignatureMismatch { .. }) => {
                assert!(e.to_string().contains("[pipeline.signature"), "{e}")
            }
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("opened under another signature"),
        }
    }
    let raw = reopen(RankingParams::paper());
    let v = raw.vocabulary().unwrap().version;
    let encodings: std::collections::HashMap<u64, heatseek_store::Encoding> = ids
        .iter()
        .map(|&id| (id, raw.store().encoding(v, id).unwrap().unwrap()))
        .collect();
    let stored = |id: u64| encodings[&id].clone();
    // The paper: the index holds the raw bags, distances are plain L1.
    let q = ids[0];
    let top = raw.similar(q, Method::Ssbof, 8, None).unwrap();
    for m in &top.matches {
        let d = l1(&stored(q).ssbof, &stored(m.id).ssbof);
        assert!(
            (m.distance - d).abs() <= 1e-3 * d.max(1.0),
            "{} vs {d}",
            m.distance
        );
    }
    drop(raw);

    // Hellinger without expansion: √(f/‖f‖₁) in the index, L1 between them.
    let hellinger = reopen(RankingParams {
        bag_normalization: BagNormalization::Hellinger,
        query_expansion: 0,
        neighbourhood: 0,
        ..RankingParams::default()
    });
    let root = |bag: &[f32]| normalize_bag(bag, BagNormalization::Hellinger);
    for &id in &ids {
        let b = hellinger.vector(id, Method::Bof).unwrap();
        assert_eq!(b, root(&stored(id).bof));
        let norm: f32 = b.iter().map(|x| x * x).sum();
        assert!((norm - 1.0).abs() < 1e-4);
    }
    let plain = hellinger.similar(q, Method::Bof, 8, None).unwrap();
    for m in &plain.matches {
        let d = l1(&root(&stored(q).bof), &root(&stored(m.id).bof));
        assert!((m.distance - d).abs() < 1e-4, "{} vs {d}", m.distance);
    }
    drop(hellinger);

    // With expansion: each shape is ranked by the smaller of its distances
    // to the query and to the mean of the query and its 2 nearest others
    // (never the query itself).
    let expanded = reopen(RankingParams {
        bag_normalization: BagNormalization::Hellinger,
        query_expansion: 2,
        neighbourhood: 0,
        ..RankingParams::default()
    });
    let first: Vec<u64> = plain.matches.iter().take(2).map(|m| m.id).collect();
    let mean: Vec<f32> = (0..root(&stored(q).bof).len())
        .map(|i| {
            (root(&stored(q).bof)[i]
                + root(&stored(first[0]).bof)[i]
                + root(&stored(first[1]).bof)[i])
                / 3.0
        })
        .collect();
    let second = expanded.similar(q, Method::Bof, 8, None).unwrap();
    assert_eq!(second.matches.len(), 8);
    assert!(second.matches.iter().all(|m| m.id != q));
    let mut closer_to_mean = 0;
    for m in &second.matches {
        let to_mean = l1(&mean, &root(&stored(m.id).bof));
        let to_query = l1(&root(&stored(q).bof), &root(&stored(m.id).bof));
        let d = to_mean.min(to_query);
        assert!((m.distance - d).abs() < 1e-4, "{} vs {d}", m.distance);
        closer_to_mean += (to_mean < to_query) as usize;
    }
    assert!(closer_to_mean > 0, "the expansion changed no distance");
    assert!(second
        .matches
        .windows(2)
        .all(|w| w[0].distance <= w[1].distance));
    // Shape DNA, the baseline, is never expanded.
    let dna = expanded.similar(q, Method::Shapedna, 3, None).unwrap();
    let qd = expanded.vector(q, Method::Shapedna).unwrap();
    for m in &dna.matches {
        let other = expanded.vector(m.id, Method::Shapedna).unwrap();
        let d: f32 = qd
            .iter()
            .zip(&other)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
            .sqrt();
        assert!((m.distance - d).abs() <= 1e-3 * d.max(1.0));
    }
    drop(expanded);

    // Neighbourhood scaling on top: each of those distances divided by the
    // larger of the two shapes' mean distances to their 3 nearest others
    // (unexpanded), the whole library ranked by that.
    let scaled = reopen(RankingParams {
        bag_normalization: BagNormalization::Hellinger,
        query_expansion: 2,
        neighbourhood: 3,
        ..RankingParams::default()
    });
    let r = |x: u64| -> f32 {
        let mut d: Vec<f32> = ids
            .iter()
            .filter(|&&y| y != x)
            .map(|&y| l1(&root(&stored(x).bof), &root(&stored(y).bof)))
            .collect();
        d.sort_by(f32::total_cmp);
        d[..3].iter().sum::<f32>() / 3.0
    };
    let mut want: Vec<(u64, f32)> = ids
        .iter()
        .filter(|&&m| m != q)
        .map(|&m| {
            let to_mean = l1(&mean, &root(&stored(m).bof));
            let to_query = l1(&root(&stored(q).bof), &root(&stored(m).bof));
            (m, to_mean.min(to_query) / r(q).max(r(m)))
        })
        .collect();
    want.sort_by(|a, b| a.1.total_cmp(&b.1));
    let got = scaled.similar(q, Method::Bof, ids.len(), None).unwrap();
    assert_eq!(got.matches.len(), ids.len() - 1);
    for (m, (id, d)) in got.matches.iter().zip(&want) {
        assert!(
            (m.distance - d).abs() <= 1e-4 * d.max(1.0),
            "{} vs {d}",
            m.distance
        );
        if m.id != *id {
            // only a near tie may swap
            assert!((want.iter().find(|w| w.0 == m.id).unwrap().1 - d).abs() < 1e-4);
        }
    }
    assert_eq!(
        got.ranking,
        heatseek_ingest::RankingInfo {
            scaled: true,
            k: 3,
            vocabulary: Some(v),
            radii: Some(heatseek_ingest::Radii::Exact),
            reason: None
        }
    );
    // The top 3 alone (a pool smaller than the library) is the same.
    let top3 = scaled.similar(q, Method::Bof, 3, None).unwrap();
    assert_eq!(top3.matches[..], got.matches[..3]);
    // A stored shape's own model is still first at distance 0.
    let query = heatseek_ingest::QueryVectors {
        vocabulary: Some(v),
        encoding: Some(stored(q)),
        shape_dna: scaled.vector(q, Method::Shapedna).unwrap(),
        extrinsic: scaled.vector(q, Method::Extrinsic),
    };
    let own = scaled
        .search(&query, Method::Bof, 2, None, None, &|_, _| unreachable!())
        .unwrap();
    assert_eq!((own.matches[0].id, own.matches[0].distance), (q, 0.0));
    // Opened to serve, the radii are computed after the open, step by step:
    // until then searches rank by the plain distances and say so; then
    // exactly as the library whose radii were computed at once.
    let ranking = scaled.ranking().clone();
    drop(scaled);
    let plain = {
        let unscaled = reopen(RankingParams {
            neighbourhood: 0,
            ..ranking.clone()
        });
        unscaled.similar(q, Method::Bof, 3, None).unwrap().matches
    };
    let served = {
        let store: Arc<dyn Store> =
            Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
        Library::open_serving(store, params(), vocabulary_params(), ranking.clone())
            .expect("library")
    };
    assert_eq!(served.radii_pending(), 2 * ids.len());
    let early = served.similar(q, Method::Bof, 3, None).unwrap();
    assert!(!early.ranking.scaled);
    assert!(
        early
            .ranking
            .reason
            .as_deref()
            .unwrap()
            .contains("being computed"),
        "{:?}",
        early.ranking
    );
    assert_eq!(early.matches, plain);
    let mut steps = 0;
    while served.build_radii_step() > 0 {
        steps += 1;
        assert!(steps < 1000, "the build ends");
    }
    let later = served.similar(q, Method::Bof, ids.len(), None).unwrap();
    assert_eq!(later.ranking, got.ranking);
    assert_eq!(later.matches, got.matches);
    // Checkpointed, a later start takes the radii instead of computing
    // them: scaled at once, the same ranking.
    assert!(served.checkpoint_radii().unwrap());
    drop(served);
    let restarted = {
        let store: Arc<dyn Store> =
            Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
        Library::open_serving(store, params(), vocabulary_params(), ranking.clone())
            .expect("library")
    };
    assert_eq!(restarted.radii_pending(), 0);
    let again = restarted.similar(q, Method::Bof, ids.len(), None).unwrap();
    assert_eq!(
        (again.ranking, again.matches),
        (later.ranking, later.matches)
    );
    drop(restarted);
}

#[test]
fn the_same_mesh_in_other_bytes_is_reported_kept_or_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let (library, worker) = open(dir.path());
    let mesh = transformed(
        &torus(1.0, 0.35, 40, 16),
        rotation([1.0, 2.0, 0.5], 0.3),
        1.5,
        [0.5, 0.0, 2.0],
    );
    let first = run(
        &library,
        &worker,
        vec![upload("torus-obj", write::obj(&mesh), "t.obj")],
    );
    let original = first[0].shape().unwrap();
    assert_eq!(first[0].duplicate_of, None);
    // The same mesh as PLY (float: other bits), as STL (every corner its
    // own vertex, welded back, in another order), and with its faces
    // listed backwards: kept by default, each naming the original.
    let mut reordered = mesh.clone();
    reordered.faces.reverse();
    let kept = run(
        &library,
        &worker,
        vec![
            upload(
                "torus-ply",
                write::ply(&mesh, write::PlyEncoding::BinaryLittleEndian, false),
                "t.ply",
            ),
            upload("torus-stl", write::stl_binary(&mesh), "t.stl"),
            upload("torus-off", write::off(&reordered), "t.off"),
        ],
    );
    for t in &kept {
        assert_eq!(t.duplicate_of, Some(original), "{:?}", t.kind);
        assert!(!t.skipped());
        assert!(library.contains(t.shape().unwrap()));
    }
    assert_eq!(library.len(), 4);
    // Skipped on request: nothing stored, the task says which shape it
    // repeats; it stops before the eigen solve (only a load stage).
    let mut skip = upload("torus-again", write::obj(&mesh), "again.obj");
    skip.on_duplicate = DuplicatePolicy::Skip;
    let skipped = run(&library, &worker, vec![skip]);
    assert!(skipped[0].skipped());
    assert_eq!(skipped[0].duplicate_of, Some(original));
    assert_eq!(skipped[0].shape(), None);
    assert_eq!(
        skipped[0]
            .stages
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>(),
        ["load"]
    );
    assert_eq!(library.len(), 4);
    // Two copies in one batch, both skipping: the first stored, the second
    // found by the check under the writer lock.
    let other = transformed(
        &capsule(0.35, 2.4, 2),
        rotation([0.0, 1.0, 0.0], 0.2),
        1.0,
        [3.0, 0.0, 0.0],
    );
    let twins: Vec<NewUpload> = ["a", "b"]
        .iter()
        .map(|n| {
            let mut u = upload(&format!("capsule-{n}"), write::obj(&other), "c.obj");
            u.on_duplicate = DuplicatePolicy::Skip;
            u
        })
        .collect();
    let twins = run(&library, &worker, twins);
    let stored: Vec<_> = twins.iter().filter(|t| !t.skipped()).collect();
    assert_eq!(stored.len(), 1, "{twins:?}");
    let twin = twins.iter().find(|t| t.skipped()).unwrap();
    assert_eq!(twin.duplicate_of, stored[0].shape());
    // Not the same content: a vertex moved by 1e-4 of the size, or the
    // whole mesh moved.
    let mut nudged = mesh.clone();
    nudged.vertices[7][2] += 4e-4;
    let moved = transformed(&mesh, rotation([0.0, 0.0, 1.0], 0.0), 1.0, [0.01, 0.0, 0.0]);
    let others = run(
        &library,
        &worker,
        vec![
            upload("torus-nudged", write::obj(&nudged), "n.obj"),
            upload("torus-moved", write::obj(&moved), "m.obj"),
        ],
    );
    for t in &others {
        assert_eq!(t.duplicate_of, None, "{:?}", t.kind);
    }
    // Deleting every copy forgets the mesh; reopening keeps what is left.
    for t in first.iter().chain(&kept) {
        library.delete(t.shape().unwrap()).unwrap();
    }
    let again = run(
        &library,
        &worker,
        vec![upload("torus-new", write::obj(&mesh), "t.obj")],
    );
    assert_eq!(again[0].duplicate_of, None);
    drop(worker);
    drop(library);
    let (library, worker) = open(dir.path());
    let mut last = upload("torus-last", write::off(&mesh), "t.off");
    last.on_duplicate = DuplicatePolicy::Skip;
    let last = run(&library, &worker, vec![last]);
    assert_eq!(
        last[0].duplicate_of,
        again[0].shape(),
        "digests reloaded at open"
    );
}

#[test]
fn a_library_opened_with_other_pipeline_settings_says_which() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    {
        // an empty store takes the running settings
        let (library, worker) = open(&path);
        assert_eq!(library.settings_check(), &SettingsCheck::Match);
        let m = capsule(0.35, 2.4, 2);
        run(
            &library,
            &worker,
            vec![upload("capsule-a", write::off(&m), "a.off")],
        );
    }
    let other = PipelineParams {
        resolution: heatseek_mesh::ResolutionOptions {
            max_vertices: 3000,
            ..params().resolution
        },
        threads: 2, // not a setting of the stored vectors
        ..params()
    };
    let (library, worker) = common::open(&path, other, vocabulary_params());
    assert_eq!(
        library.settings_check(),
        &SettingsCheck::Differ(vec!["resolution.max_vertices: 4000 → 3000".into()])
    );
    drop((library, worker));
    // the stored shapes keep their record: the original settings match again
    let (library, _worker) = open(&path);
    assert_eq!(library.settings_check(), &SettingsCheck::Match);
}

#[test]
fn a_model_admitted_by_this_process_travels_with_its_task_instead_of_being_parsed_again() {
    let dir = tempfile::tempdir().unwrap();
    let (library, worker) = open(dir.path());
    let cube = heatseek_mesh::shapes::icosphere(1.0, 2);
    let bytes = write::obj(&cube);
    // What the server's admission hands over for these bytes: here, to
    // prove that the worker used it, the model of another mesh.
    let other = heatseek_mesh::shapes::icosphere(1.0, 3);
    let other_bytes = write::off(&other);
    let admitted = heatseek_ingest::admit(
        &heatseek_mesh::Input::bytes(&other_bytes).named("other.off"),
        &heatseek_mesh::LoadOptions::default(),
        &params(),
    )
    .unwrap();
    assert!(worker.runs_tasks());
    let key = heatseek_ingest::admitted_key(
        &heatseek_store::content_hash(&bytes),
        None,
        Some("sphere.obj"),
        "sphere-a",
    );
    worker.offer_admitted(key, admitted);
    let tasks = run(
        &library,
        &worker,
        vec![upload("sphere-a", bytes.clone(), "sphere.obj")],
    );
    let shape = library
        .store()
        .shape(tasks[0].shape().unwrap())
        .unwrap()
        .unwrap();
    assert_eq!(
        shape.stats.vertices,
        other.vertices.len(),
        "the admitted model"
    );
    // Taken once: the same bytes uploaded again are parsed from the store.
    let tasks = run(
        &library,
        &worker,
        vec![upload("sphere-b", bytes, "sphere.obj")],
    );
    let shape = library
        .store()
        .shape(tasks[0].shape().unwrap())
        .unwrap()
        .unwrap();
    assert_eq!(shape.stats.vertices, cube.vertices.len());
    worker.shutdown();
}

#[test]
fn admitted_models_are_bounded_and_taken_once() {
    let models = heatseek_ingest::AdmittedModels::default();
    let mesh = heatseek_mesh::shapes::icosphere(1.0, 3);
    let load = |m: &Mesh| {
        heatseek_ingest::admit(
            &heatseek_mesh::Input::bytes(&write::off(m)).named("m.off"),
            &heatseek_mesh::LoadOptions::default(),
            &params(),
        )
        .unwrap()
    };
    for i in 0..(heatseek_ingest::AdmittedModels::MAX + 5) {
        models.put(format!("h{i}"), load(&mesh));
    }
    assert_eq!(models.len(), heatseek_ingest::AdmittedModels::MAX);
    assert!(models.take("h0").is_none(), "the oldest went first");
    let last = format!("h{}", heatseek_ingest::AdmittedModels::MAX + 4);
    assert!(models.take(&last).is_some());
    assert!(models.take(&last).is_none(), "taken once");
}
