//! The extrinsic descriptor of shapes stored before heatseek computed it
//! (here: under another descriptor kind), recomputed from the kept uploads
//! while the library answers.

use crate::common::{self, run, upload};

use heatseek_descriptor::VocabularyParams;
use heatseek_ingest::{DescribeProgress, Method, EXTRINSIC_KIND};
use heatseek_mesh::shapes::{capsule, ellipsoid, rotation, torus, transformed};
use heatseek_mesh::{write, LoadOptions};
use heatseek_store::ExtrinsicDescriptor;

#[test]
fn shapes_without_a_current_extrinsic_descriptor_get_one_from_their_uploads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    let t = torus(1.0, 0.35, 40, 16);
    let e = ellipsoid(1.0, 0.7, 0.35, 3);
    let meshes = [
        ("torus-a", t.clone()),
        (
            "torus-b",
            transformed(&t, rotation([1.0, 0.0, 0.0], 1.0), 2.0, [5.0, 0.0, 0.0]),
        ),
        ("ellipsoid-a", e.clone()),
        (
            "ellipsoid-b",
            transformed(&e, rotation([0.0, 0.0, 1.0], 0.7), 3.0, [0.0; 3]),
        ),
        ("capsule-a", capsule(0.35, 2.4, 2)),
    ];
    let (ids, computed) = {
        let (library, worker) =
            common::open(&path, common::small_params(), VocabularyParams::default());
        let uploads = meshes
            .iter()
            .enumerate()
            .map(|(i, (name, m))| {
                if i % 2 == 0 {
                    upload(name, write::obj(m), &format!("{name}.obj"), None)
                } else {
                    upload(name, write::stl_binary(m), &format!("{name}.stl"), None)
                }
            })
            .collect();
        let ids: Vec<u64> = run(&library, &worker, uploads)
            .iter()
            .map(|t| t.shape().unwrap())
            .collect();
        let store = library.store();
        let computed: Vec<ExtrinsicDescriptor> = ids
            .iter()
            .map(|&id| store.extrinsic(id).unwrap().expect("computed at ingest"))
            .collect();
        // Three shapes as an older build left them: a descriptor of
        // another kind, which this build does not compare.
        for &id in &ids[..3] {
            store
                .put_extrinsic(
                    id,
                    &ExtrinsicDescriptor {
                        kind: "older-descriptor/1".into(),
                        values: vec![1.0; 7],
                    },
                )
                .unwrap();
        }
        worker.shutdown();
        (ids, computed)
    };
    let (library, _worker) =
        common::open(&path, common::small_params(), VocabularyParams::default());
    assert_eq!(
        library.describe_progress(),
        DescribeProgress {
            described: 2,
            pending: 3,
            undescribable: 0
        }
    );
    // Until they are described again, the extrinsic ranking leaves them out.
    let r = library
        .similar(ids[4], Method::Extrinsic, 10, None)
        .unwrap();
    assert_eq!(r.matches.len(), 1, "{r:?}");
    // One step describes two, the next the last; searches answer between.
    assert_eq!(
        library.describe_step(2, &LoadOptions::default()).unwrap(),
        2
    );
    assert_eq!(library.describe_progress().pending, 1);
    assert_eq!(
        library
            .similar(ids[4], Method::Extrinsic, 10, None)
            .unwrap()
            .matches
            .len(),
        3
    );
    assert_eq!(
        library.describe_step(8, &LoadOptions::default()).unwrap(),
        1
    );
    assert_eq!(
        library.describe_progress(),
        DescribeProgress {
            described: 5,
            pending: 0,
            undescribable: 0
        }
    );
    assert_eq!(
        library.describe_step(8, &LoadOptions::default()).unwrap(),
        0
    );
    // The same bytes give the same descriptor as the ingest computed.
    for (&id, want) in ids.iter().zip(&computed) {
        let got = library.store().extrinsic(id).unwrap().unwrap();
        assert_eq!(got.kind, EXTRINSIC_KIND);
        assert_eq!(&got, want, "shape {id}");
    }
    // The tori and the ellipsoids find each other again.
    let names = |id: u64| -> Vec<String> {
        library
            .similar(id, Method::Extrinsic, 1, None)
            .unwrap()
            .matches
            .into_iter()
            .map(|m| m.name)
            .collect()
    };
    assert_eq!(names(ids[0]), ["torus-b"]);
    assert_eq!(names(ids[2]), ["ellipsoid-b"]);
}
