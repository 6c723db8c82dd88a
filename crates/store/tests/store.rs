//! Round trips of every tree, the task queue, uploads by content hash,
//! deletion, vocabulary versions, and refusal of stores this build cannot read.

use heatseek_mesh::MeshDigest;
use heatseek_store::testdata::{encoding, record, summary, vocabulary};
use heatseek_store::{
    DuplicatePolicy, IngestedShape, NewUpload, RetrainTask, SledStore, Store, StoreError,
    StoreOptions, TaskKind, TaskStatus, SCHEMA_VERSION,
};

fn upload(name: &str, bytes: &[u8]) -> NewUpload {
    NewUpload {
        bytes: bytes.to_vec(),
        name: name.into(),
        file_name: Some(format!("{name}.obj")),
        format: None,
        collection: Some("parts".into()),
        // Uploads named b… skip duplicates, so both values round-trip.
        on_duplicate: if name.starts_with('b') {
            DuplicatePolicy::Skip
        } else {
            DuplicatePolicy::Keep
        },
    }
}

/// A digest that depends on `id`.
fn digest(id: u64) -> MeshDigest {
    let mesh = heatseek_mesh::shapes::icosphere(id as f64, 1);
    MeshDigest::of(&mesh)
}

fn open(dir: &std::path::Path) -> SledStore {
    SledStore::open(dir.join("db"), StoreOptions::default()).expect("open")
}

/// Enqueues one upload and finishes it with the test record for its id.
fn ingest(store: &SledStore, name: &str, bytes: &[u8], version: Option<u32>) -> u64 {
    let mut task = store
        .enqueue_ingest(vec![upload(name, bytes)])
        .unwrap()
        .remove(0);
    let TaskKind::Ingest(t) = &task.kind else {
        panic!("not an ingest task")
    };
    let id = t.shape;
    let mut rec = record(id);
    rec.content_hash = t.upload.clone();
    rec.upload_kept = t.keep_upload;
    rec.digest = Some(digest(id));
    task.status = TaskStatus::Succeeded;
    task.duplicate_of = Some(id + 100);
    store
        .finish_ingest(
            &task,
            Some(&IngestedShape {
                record: rec,
                summary: summary(id),
                encoding: version.map(|v| (v, encoding(id, 8))),
                thumbnail: Some(format!("png of {id}").into_bytes()),
            }),
        )
        .unwrap();
    id
}

#[test]
fn shapes_summaries_encodings_and_tasks_round_trip_across_reopen() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, tasks) = {
        let store = open(dir.path());
        let a = ingest(&store, "a", b"first file", Some(3));
        let b = ingest(&store, "b", b"second file", None);
        let tasks = store.tasks(None, None, 10).unwrap();
        (a, b, tasks)
    };
    let store = open(dir.path());
    assert_eq!(store.schema_version().unwrap(), SCHEMA_VERSION);
    assert_ne!(a, b);
    for id in [a, b] {
        let mut expected = record(id);
        let got = store.shape(id).unwrap().expect("record");
        expected.content_hash = got.content_hash.clone();
        expected.digest = Some(digest(id));
        assert_eq!(got, expected);
        assert_eq!(store.summary(id).unwrap().unwrap(), summary(id));
    }
    assert_eq!(store.encoding(3, a).unwrap().unwrap(), encoding(a, 8));
    assert_eq!(store.encoding(3, b).unwrap(), None);
    assert_eq!(
        store.thumbnail(a).unwrap().unwrap(),
        format!("png of {a}").into_bytes()
    );
    store.put_thumbnail(b, b"later").unwrap();
    assert_eq!(store.thumbnail(b).unwrap().unwrap(), b"later");
    assert!(
        store.put_thumbnail(999, b"x").is_err(),
        "no thumbnail without a shape"
    );
    assert_eq!(store.shape_count().unwrap(), 2);
    let listed: Vec<u64> = store
        .shapes(None, 10)
        .unwrap()
        .iter()
        .map(|r| r.id)
        .collect();
    assert_eq!(listed, vec![a, b]);
    assert_eq!(store.shapes(Some(a), 10).unwrap()[0].id, b);
    assert!(store.shapes(Some(b), 10).unwrap().is_empty());
    // Tasks: newest first, same after reopening, all succeeded.
    assert_eq!(store.tasks(None, None, 10).unwrap(), tasks);
    assert_eq!(tasks.len(), 2);
    assert!(tasks[0].id > tasks[1].id);
    assert_eq!(tasks[0].duplicate_of, Some(b + 100));
    let policies: Vec<DuplicatePolicy> = tasks
        .iter()
        .map(|t| match &t.kind {
            TaskKind::Ingest(i) => i.on_duplicate,
            TaskKind::Retrain(_) => panic!("an ingest task"),
        })
        .collect();
    assert_eq!(policies, vec![DuplicatePolicy::Skip, DuplicatePolicy::Keep]);
    assert_eq!(store.task_counts().unwrap(), [0, 0, 2, 0]);
    assert!(store.unfinished_tasks().unwrap().is_empty());
    // The kept upload is readable by its hash.
    let hash = store.shape(a).unwrap().unwrap().content_hash;
    assert_eq!(store.upload(&hash).unwrap().unwrap(), b"first file");
    let mut scanned = Vec::new();
    store
        .scan_summaries(&mut |id, s| {
            scanned.push((id, s));
            Ok(())
        })
        .unwrap();
    assert_eq!(scanned, vec![(a, summary(a)), (b, summary(b))]);
}

#[test]
fn task_queue_lists_by_status_and_keeps_unfinished_tasks() {
    let dir = tempfile::tempdir().unwrap();
    let store = open(dir.path());
    let queued = store
        .enqueue_ingest(vec![
            upload("x", b"x"),
            upload("y", b"y"),
            upload("z", b"z"),
        ])
        .unwrap();
    let retrain = store
        .enqueue_retrain(RetrainTask {
            words: Some(16),
            ..RetrainTask::default()
        })
        .unwrap();
    assert_eq!(queued.len(), 3);
    let shapes: Vec<u64> = queued.iter().map(|t| t.shape().unwrap()).collect();
    assert!(
        shapes.windows(2).all(|w| w[0] < w[1]),
        "fresh, increasing shape ids"
    );
    let mut processing = queued[1].clone();
    processing.status = TaskStatus::Processing;
    processing.attempts = 1;
    store.put_task(&processing).unwrap();
    drop(store);
    let store = open(dir.path());
    assert_eq!(store.task(processing.id).unwrap().unwrap(), processing);
    let unfinished: Vec<u64> = store
        .unfinished_tasks()
        .unwrap()
        .iter()
        .map(|t| t.id)
        .collect();
    assert_eq!(
        unfinished,
        vec![queued[0].id, queued[1].id, queued[2].id, retrain.id]
    );
    assert_eq!(store.task_counts().unwrap(), [3, 1, 0, 0]);
    let enqueued: Vec<u64> = store
        .tasks(Some(TaskStatus::Enqueued), None, 10)
        .unwrap()
        .iter()
        .map(|t| t.id)
        .collect();
    assert_eq!(enqueued, vec![retrain.id, queued[2].id, queued[0].id]);
    let page: Vec<u64> = store
        .tasks(None, Some(queued[2].id), 2)
        .unwrap()
        .iter()
        .map(|t| t.id)
        .collect();
    assert_eq!(page, vec![queued[2].id, queued[1].id]);
    assert_eq!(
        store.task(retrain.id).unwrap().unwrap().kind,
        TaskKind::Retrain(RetrainTask {
            words: Some(16),
            ..RetrainTask::default()
        })
    );
    // A failed ingest releases its upload.
    let mut failed = queued[0].clone();
    failed.status = TaskStatus::Failed;
    store.finish_ingest(&failed, None).unwrap();
    let TaskKind::Ingest(t) = &failed.kind else {
        unreachable!()
    };
    assert_eq!(store.upload(&t.upload).unwrap(), None);
    assert_eq!(store.shape(t.shape).unwrap(), None);
}

#[test]
fn same_content_is_stored_once_and_deletion_removes_everything() {
    let dir = tempfile::tempdir().unwrap();
    let store = open(dir.path());
    let v = store.next_vocabulary_version().unwrap();
    store.put_vocabulary(&vocabulary(v, 8)).unwrap();
    let a = ingest(&store, "a", b"same bytes", Some(v));
    let b = ingest(&store, "b", b"same bytes", Some(v));
    let hash = store.shape(a).unwrap().unwrap().content_hash;
    assert_eq!(hash, store.shape(b).unwrap().unwrap().content_hash);
    let deleted = store.delete_shape(a).unwrap().expect("deleted");
    assert_eq!(deleted.id, a);
    assert_eq!(store.shape(a).unwrap(), None);
    assert_eq!(store.summary(a).unwrap(), None);
    assert_eq!(store.encoding(v, a).unwrap(), None);
    assert_eq!(store.thumbnail(a).unwrap(), None, "the thumbnail goes too");
    assert_eq!(
        store.thumbnail(b).unwrap().unwrap(),
        format!("png of {b}").into_bytes()
    );
    // b still uses the upload.
    assert_eq!(store.upload(&hash).unwrap().unwrap(), b"same bytes");
    assert!(
        store.delete_shape(a).unwrap().is_none(),
        "second delete is a no-op"
    );
    store.delete_shape(b).unwrap().expect("deleted");
    assert_eq!(store.upload(&hash).unwrap(), None, "last user gone");
    assert_eq!(store.shape_count().unwrap(), 0);
}

#[test]
fn vocabulary_versions_encodings_and_the_current_pointer() {
    let dir = tempfile::tempdir().unwrap();
    let (v1, v2) = {
        let store = open(dir.path());
        assert_eq!(store.current_vocabulary().unwrap(), None);
        let v1 = store.next_vocabulary_version().unwrap();
        let v2 = store.next_vocabulary_version().unwrap();
        assert!(v2 > v1);
        assert!(matches!(
            store.set_current_vocabulary(v1),
            Err(StoreError::NotFound(_))
        ));
        store.put_vocabulary(&vocabulary(v1, 8)).unwrap();
        store.put_vocabulary(&vocabulary(v2, 4)).unwrap();
        store.set_current_vocabulary(v1).unwrap();
        store
            .put_encodings(v1, &[(1, encoding(1, 8)), (2, encoding(2, 8))])
            .unwrap();
        store.put_encodings(v2, &[(1, encoding(1, 4))]).unwrap();
        (v1, v2)
    };
    let store = open(dir.path());
    assert_eq!(store.pipeline_settings().unwrap(), None);
    store.set_pipeline_settings("{\"area\":20000}").unwrap();
    drop(store);
    let store = open(dir.path());
    assert_eq!(
        store.pipeline_settings().unwrap().as_deref(),
        Some("{\"area\":20000}"),
        "settings survive a reopen"
    );
    let v3 = store.next_vocabulary_version().unwrap();
    assert!(v3 > v2, "versions are never reused after a restart");
    assert_eq!(store.current_vocabulary().unwrap(), Some(v1));
    assert_eq!(store.vocabulary(v2).unwrap().unwrap(), vocabulary(v2, 4));
    assert_eq!(store.vocabulary_versions().unwrap(), vec![v1, v2]);
    let mut seen = Vec::new();
    store
        .scan_encodings(v1, &mut |id, e| {
            seen.push((id, e));
            Ok(())
        })
        .unwrap();
    assert_eq!(seen, vec![(1, encoding(1, 8)), (2, encoding(2, 8))]);
    assert_eq!(store.retain_encodings(Some(v1)).unwrap(), 1);
    assert_eq!(store.encoding(v2, 1).unwrap(), None);
    assert_eq!(store.encoding(v1, 2).unwrap().unwrap(), encoding(2, 8));
}

#[test]
fn an_upload_over_the_limit_is_refused_and_nothing_is_stored() {
    let dir = tempfile::tempdir().unwrap();
    let store = SledStore::open(
        dir.path().join("db"),
        StoreOptions {
            max_upload_bytes: 10,
            ..StoreOptions::default()
        },
    )
    .unwrap();
    let err = store
        .enqueue_ingest(vec![upload("ok", b"tiny"), upload("big", &[0u8; 11])])
        .unwrap_err();
    assert!(matches!(
        err,
        StoreError::UploadTooLarge {
            size: 11,
            limit: 10
        }
    ));
    assert!(store.tasks(None, None, 10).unwrap().is_empty());
}

#[test]
fn a_store_of_a_newer_schema_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    drop(open(dir.path()));
    {
        let db = sled::open(&path).unwrap();
        db.open_tree("meta")
            .unwrap()
            .insert("schema_version", &(SCHEMA_VERSION + 7).to_be_bytes())
            .unwrap();
        db.flush().unwrap();
    }
    let err = SledStore::open(&path, StoreOptions::default())
        .err()
        .expect("refused");
    let message = err.to_string();
    assert!(matches!(err, StoreError::NewerSchema { found, .. } if found == SCHEMA_VERSION + 7));
    assert!(
        message.contains("newer than this heatseek supports"),
        "{message}"
    );
    let db = sled::open(&path).unwrap();
    let v = db
        .open_tree("meta")
        .unwrap()
        .get("schema_version")
        .unwrap()
        .unwrap();
    assert_eq!(v.as_ref(), (SCHEMA_VERSION + 7).to_be_bytes());
}

#[test]
fn a_sled_database_that_is_not_a_heatseek_store_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db");
    {
        let db = sled::open(&path).unwrap();
        db.insert("something", "else").unwrap();
        db.flush().unwrap();
    }
    let err = SledStore::open(&path, StoreOptions::default())
        .err()
        .expect("refused");
    assert!(err.to_string().contains("not a heatseek store"), "{err}");
}
