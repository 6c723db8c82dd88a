//! Opening a library streams the stored records, encodings and extrinsic
//! descriptors into its indexes (the SS-BoF rows in memory or in a file);
//! an index's own error stops the open and comes back as that error, not as
//! a store failure.

use std::sync::Arc;

use crate::common::{self, run, upload};

use heatseek_descriptor::VocabularyParams;
use heatseek_ingest::{
    Library, LibraryError, Method, PipelineParams, Radii, RadiiBuild, RankingParams,
};
use heatseek_mesh::shapes::{ellipsoid, torus};
use heatseek_mesh::write;
use heatseek_store::{SledStore, Store, StoreOptions};

#[test]
fn a_reopened_library_answers_alike_and_a_stored_vector_of_another_length_is_an_index_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    let meshes = [
        ("torus", torus(1.0, 0.35, 40, 16)),
        ("ellipsoid", ellipsoid(1.0, 0.7, 0.35, 3)),
        ("flat-torus", torus(1.0, 0.15, 40, 16)),
    ];
    let answers = |library: &Library, id: u64| -> Vec<Vec<(u64, f32)>> {
        [
            Method::Ssbof,
            Method::Bof,
            Method::Shapedna,
            Method::Extrinsic,
        ]
        .into_iter()
        .map(|m| {
            library
                .similar(id, m, 5, None)
                .unwrap()
                .matches
                .iter()
                .map(|h| (h.id, h.distance))
                .collect()
        })
        .collect()
    };
    let (id, before) = {
        let (library, worker) =
            common::open(&path, common::small_params(), VocabularyParams::default());
        let uploads = meshes
            .iter()
            .map(|(name, m)| upload(name, write::obj(m), &format!("{name}.obj"), None))
            .collect();
        let id = run(&library, &worker, uploads)[0].shape().unwrap();
        common::retrain(&library, &worker);
        let before = answers(&library, id);
        assert!(before.iter().all(|a| a.len() == 2), "{before:?}");
        worker.shutdown();
        (id, before)
    };
    {
        let (library, worker) =
            common::open(&path, common::small_params(), VocabularyParams::default());
        assert_eq!(answers(&library, id), before);
        worker.shutdown();
    }
    {
        // The SS-BoF rows in a file: the same answers.
        let rows = tempfile::tempdir().unwrap();
        let store: Arc<dyn Store> =
            Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
        let ranking = RankingParams {
            ssbof_rows_dir: rows.path().to_string_lossy().into_owned(),
            ..RankingParams::default()
        };
        let library = Library::open_with(
            store,
            common::small_params(),
            VocabularyParams::default(),
            ranking,
        )
        .unwrap();
        assert_eq!(answers(&library, id), before);
        // A folder that does not exist is the rows file's error.
        drop(library);
        let store: Arc<dyn Store> =
            Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
        let ranking = RankingParams {
            ssbof_rows_dir: rows.path().join("missing").to_string_lossy().into_owned(),
            ..RankingParams::default()
        };
        match Library::open_with(
            store,
            common::small_params(),
            VocabularyParams::default(),
            ranking,
        ) {
            Err(LibraryError::Index(e)) => assert_eq!(e.code(), "index.rows_file", "{e}"),
            Err(e) => panic!("expected the rows file's error, got {e:?}"),
            Ok(_) => panic!("a rows folder that does not exist was used"),
        }
    }
    // The stored Shape DNA has `common::small_params().shape_dna` values; a library that
    // expects more cannot index it.
    let store: Arc<dyn Store> =
        Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
    let longer = PipelineParams {
        shape_dna: common::small_params().shape_dna + 5,
        ..common::small_params()
    };
    match Library::open(store, longer, VocabularyParams::default()) {
        Err(LibraryError::Index(e)) => {
            assert!(e.to_string().contains("entries"), "{e}")
        }
        Err(e) => panic!("expected the index's error, got {e:?}"),
        Ok(_) => panic!("a Shape DNA of another length was indexed"),
    }
}

#[test]
fn partitioned_radii_are_said_approximate_and_a_node_that_wants_exact_ones_computes_them() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    let id = {
        let (library, worker) =
            common::open(&path, common::small_params(), VocabularyParams::default());
        let uploads = [
            ("torus", torus(1.0, 0.35, 40, 16)),
            ("ellipsoid", ellipsoid(1.0, 0.7, 0.35, 3)),
            ("flat-torus", torus(1.0, 0.15, 40, 16)),
            ("round", ellipsoid(1.0, 0.9, 0.8, 3)),
        ]
        .iter()
        .map(|(name, m)| upload(name, write::obj(m), &format!("{name}.obj"), None))
        .collect();
        let id = run(&library, &worker, uploads)[0].shape().unwrap();
        common::retrain(&library, &worker);
        worker.shutdown();
        id
    };
    let serve = |radii: RadiiBuild| {
        let store: Arc<dyn Store> =
            Arc::new(SledStore::open(&path, StoreOptions::default()).expect("store"));
        let ranking = RankingParams {
            neighbourhood: 2,
            radii,
            ..RankingParams::default()
        };
        let library = Library::open_serving(
            store,
            common::small_params(),
            VocabularyParams::default(),
            ranking,
        )
        .unwrap();
        let pending = library.radii_pending();
        let mut steps = 0;
        while library.build_radii_step() > 0 {
            steps += 1;
            assert!(steps < 100, "the build ends");
        }
        (library, pending)
    };
    let ranked = |library: &Library| {
        let r = library.similar(id, Method::Ssbof, 3, None).unwrap();
        assert!(r.ranking.scaled, "{:?}", r.ranking);
        (r.ranking.radii, r.matches)
    };
    // A partitioned build: its responses and its checkpoint say so.
    let (library, pending) = serve(RadiiBuild::Partitioned);
    assert_eq!(pending, 8, "every list of BoF and SS-BoF computed");
    let (radii, approximate) = ranked(&library);
    assert_eq!(radii, Some(Radii::Approximate));
    assert_eq!(library.bag_ranking_info().radii, Some(Radii::Approximate));
    assert!(library.checkpoint_radii().unwrap());
    drop(library);
    // The default takes the checkpoint as it is, and still says approximate.
    let (library, pending) = serve(RadiiBuild::Auto);
    assert_eq!(pending, 0, "taken from the checkpoint");
    assert_eq!(
        ranked(&library),
        (Some(Radii::Approximate), approximate.clone())
    );
    drop(library);
    // A node that wants exact radii computes its own, and says exact (here
    // every cluster is probed, so the lists, and the ranking, are the same).
    let (library, pending) = serve(RadiiBuild::Exact);
    assert_eq!(pending, 8, "the approximate checkpoint is not taken");
    assert_eq!(ranked(&library), (Some(Radii::Exact), approximate));
}
