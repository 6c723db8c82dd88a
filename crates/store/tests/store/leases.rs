//! What only a store shared by several processes does (PostgreSQL): leased
//! tasks, the one-retrain rule, the vocabulary check of commits and the
//! switch, and the change feed. Two `PgStore`s on one database stand for
//! two processes (each holds its own leases).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use heatseek_store::testdata::{encoding, record, summary, vocabulary};
use heatseek_store::{
    ChangeKind, IngestedShape, PgStore, RetrainTask, Store, StoreError, StoreOptions, Task,
    TaskKind, TaskStatus, PG_SCHEMA_VERSION,
};

use super::upload;

fn two_processes() -> (String, PgStore, PgStore) {
    let url = heatseek_store::testpg::database();
    let a = PgStore::open(&url, StoreOptions::default()).expect("open");
    let b = PgStore::open(&url, StoreOptions::default()).expect("open");
    (url, a, b)
}

/// The shape a finished ingest task stores (encoded under `version`).
pub fn outcome(task: &Task, version: Option<u32>) -> IngestedShape {
    let TaskKind::Ingest(t) = &task.kind else {
        panic!("not an ingest task")
    };
    let mut rec = record(t.shape);
    rec.content_hash = t.upload.clone();
    rec.upload_kept = t.keep_upload;
    IngestedShape {
        record: rec,
        summary: summary(t.shape),
        encoding: version.map(|v| (v, encoding(t.shape, 8))),
        thumbnail: None,
        extrinsic: None,
    }
}

pub fn succeeded(mut task: Task) -> Task {
    task.status = TaskStatus::Succeeded;
    task
}

const LONG: Duration = Duration::from_secs(30);

#[test]
fn two_processes_never_hold_one_task_and_a_lapsed_lease_moves_on() {
    let (_url, p1, p2) = two_processes();
    let queued = p1
        .enqueue_ingest(vec![
            upload("x", b"x"),
            upload("y", b"y"),
            upload("z", b"z"),
        ])
        .unwrap();
    let t1 = p1.lease_task(LONG, 5).unwrap().task.expect("a task");
    let t2 = p2.lease_task(LONG, 5).unwrap().task.expect("a task");
    let t3 = p2.lease_task(LONG, 5).unwrap().task.expect("a task");
    let mut ids = vec![t1.id, t2.id, t3.id];
    ids.sort();
    assert_eq!(ids, queued.iter().map(|t| t.id).collect::<Vec<_>>());
    assert_eq!(t1.id, queued[0].id, "oldest first");
    assert_eq!((t1.attempts, t1.status), (1, TaskStatus::Processing));
    assert!(p2.lease_task(LONG, 5).unwrap().task.is_none(), "all held");
    assert_eq!(p2.task_counts().unwrap(), [0, 3, 0, 0]);
    // p1 stops renewing (as a killed worker would): its lease lapses (its
    // time is moved past here, as it would pass) and the task goes to p2,
    // which counts the second attempt.
    super::bad_day::sql(
        &_url,
        &format!(
            "UPDATE tasks SET lease_until = now() - interval '1 second' WHERE id = {}",
            t1.id
        ),
    );
    let again = p2
        .lease_task(LONG, 5)
        .unwrap()
        .task
        .expect("the lapsed task");
    assert_eq!((again.id, again.attempts), (t1.id, 2));
    // p1's late result is refused and writes nothing.
    let late = p1.finish_ingest(&succeeded(t1.clone()), Some(&outcome(&t1, None)));
    assert!(
        matches!(late, Err(StoreError::LeaseLost(id)) if id == t1.id),
        "{late:?}"
    );
    let shape = t1.shape().unwrap();
    assert_eq!(p1.shape(shape).unwrap(), None);
    assert_eq!(
        p1.renew_leases(LONG).unwrap(),
        Vec::<u64>::new(),
        "p1 holds nothing now"
    );
    // p2's result is the one stored, once.
    p2.finish_ingest(&succeeded(again.clone()), Some(&outcome(&again, None)))
        .unwrap();
    assert!(p1.shape(shape).unwrap().is_some());
    assert_eq!(
        p2.renew_leases(LONG).unwrap(),
        Vec::<u64>::new(),
        "t2, t3 still held"
    );
    let stored: Vec<_> = p1
        .changes(0, 100)
        .unwrap()
        .into_iter()
        .filter(|c| c.what == ChangeKind::Stored(shape))
        .collect();
    assert_eq!(stored.len(), 1);
    // A clean stop gives a task back without counting the lease.
    p2.release_task(t2.id).unwrap();
    let t = p1.task(t2.id).unwrap().unwrap();
    assert_eq!((t.status, t.attempts), (TaskStatus::Enqueued, 0));
    let back = p1.lease_task(LONG, 5).unwrap().task.unwrap();
    assert_eq!((back.id, back.attempts), (t2.id, 1));
}

#[test]
fn a_task_that_keeps_losing_its_worker_ends_failed_and_frees_its_upload() {
    let (_url, p1, p2) = two_processes();
    let task = p1
        .enqueue_ingest(vec![upload("x", b"poison")])
        .unwrap()
        .remove(0);
    let TaskKind::Ingest(ingest) = &task.kind else {
        unreachable!()
    };
    let tiny = Duration::from_millis(1);
    for attempt in 1..=2 {
        let t = p1.lease_task(tiny, 2).unwrap().task.expect("leased");
        assert_eq!(t.attempts, attempt);
        std::thread::sleep(Duration::from_millis(20));
    }
    let leased = p2.lease_task(LONG, 2).unwrap();
    assert!(leased.task.is_none());
    assert_eq!(leased.abandoned.len(), 1);
    let failed = p2.task(task.id).unwrap().unwrap();
    assert_eq!(failed.status, TaskStatus::Failed);
    let error = failed.error.expect("an error");
    assert_eq!(error.code, "abandoned");
    assert!(
        error.message.contains("leased 2 times"),
        "{}",
        error.message
    );
    assert_eq!(p2.upload(&ingest.upload).unwrap(), None, "upload released");
}

#[test]
fn one_retrain_runs_at_a_time_across_processes() {
    let (_url, p1, p2) = two_processes();
    let r1 = p1.enqueue_retrain(RetrainTask::default()).unwrap();
    let r2 = p1.enqueue_retrain(RetrainTask::default()).unwrap();
    let ingest = p1
        .enqueue_ingest(vec![upload("x", b"x")])
        .unwrap()
        .remove(0);
    assert_eq!(p1.lease_task(LONG, 5).unwrap().task.unwrap().id, r1.id);
    // r2 is older than the ingest, but waits while r1 runs, whether it is
    // leased or claimed by id (`heatseek retrain`).
    assert_eq!(p2.lease_task(LONG, 5).unwrap().task.unwrap().id, ingest.id);
    assert!(p2.lease_task(LONG, 5).unwrap().task.is_none());
    assert!(p2.claim_task(r2.id, LONG).unwrap().is_none());
    // A first retrain asked for by two workers at once is enqueued once.
    assert!(p2
        .enqueue_retrain_unless_pending(RetrainTask::default())
        .unwrap()
        .is_none());
    let mut done = p1.task(r1.id).unwrap().unwrap();
    done.status = TaskStatus::Succeeded;
    p1.put_task(&done).unwrap();
    let r2 = p2.claim_task(r2.id, LONG).unwrap().expect("r1 finished");
    assert_eq!((r2.status, r2.attempts), (TaskStatus::Processing, 1));
    let mut done = r2;
    done.status = TaskStatus::Succeeded;
    p2.put_task(&done).unwrap();
    let r3 = p1
        .enqueue_retrain_unless_pending(RetrainTask::default())
        .unwrap()
        .expect("none pending");
    assert_eq!(p2.lease_task(LONG, 5).unwrap().task.unwrap().id, r3.id);
}

#[test]
fn commits_and_the_vocabulary_switch_check_each_other() {
    let (_url, p1, p2) = two_processes();
    let v1 = p1.next_vocabulary_version().unwrap();
    p1.put_vocabulary(&vocabulary(v1, 8)).unwrap();
    p1.set_current_vocabulary(v1).unwrap();
    let queued = p1
        .enqueue_ingest(vec![upload("x", b"x"), upload("y", b"y")])
        .unwrap();
    let (a, b) = (
        p1.lease_task(LONG, 5).unwrap().task.unwrap(),
        p1.lease_task(LONG, 5).unwrap().task.unwrap(),
    );
    assert_eq!(a.id, queued[0].id);
    p1.finish_ingest(&succeeded(a.clone()), Some(&outcome(&a, Some(v1))))
        .unwrap();
    // p2 switches to v2 (after encoding the one stored shape under it).
    let v2 = p2.next_vocabulary_version().unwrap();
    p2.put_vocabulary(&vocabulary(v2, 8)).unwrap();
    let missing = p2.set_current_vocabulary(v2);
    assert!(
        matches!(&missing, Err(StoreError::MissingEncodings { version, shapes })
            if *version == v2 && shapes == &vec![a.shape().unwrap()]),
        "{missing:?}"
    );
    assert_eq!(p2.current_vocabulary().unwrap(), Some(v1), "no switch");
    p2.put_encodings(v2, &[(a.shape().unwrap(), encoding(1, 8))])
        .unwrap();
    p2.set_current_vocabulary(v2).unwrap();
    // p1's commit encoded under v1 is refused, and goes through under v2.
    let stale = p1.finish_ingest(&succeeded(b.clone()), Some(&outcome(&b, Some(v1))));
    assert!(
        matches!(stale, Err(StoreError::StaleVocabulary { current }) if current == Some(v2)),
        "{stale:?}"
    );
    assert_eq!(p1.shape(b.shape().unwrap()).unwrap(), None);
    p1.finish_ingest(&succeeded(b.clone()), Some(&outcome(&b, Some(v2))))
        .unwrap();
    assert!(p2.encoding(v2, b.shape().unwrap()).unwrap().is_some());
}

#[test]
fn the_change_feed_lists_every_kind_of_acknowledged_write_in_order() {
    let (_url, p1, p2) = two_processes();
    assert_eq!(p1.change_head().unwrap(), 0);
    let a = super::ingest(&p1, "a", b"a", None);
    let b = super::ingest(&p2, "b", b"b", None);
    let v = p1.next_vocabulary_version().unwrap();
    p1.put_vocabulary(&vocabulary(v, 8)).unwrap();
    p1.put_encodings(v, &[(a, encoding(a, 8)), (b, encoding(b, 8))])
        .unwrap();
    p1.set_current_vocabulary(v).unwrap();
    p2.delete_shape(a).unwrap().expect("deleted");
    let feed = p1.changes(0, 100).unwrap();
    let what: Vec<ChangeKind> = feed.iter().map(|c| c.what).collect();
    assert_eq!(
        what,
        vec![
            ChangeKind::Stored(a),
            ChangeKind::Stored(b),
            ChangeKind::Vocabulary(v),
            ChangeKind::Deleted(a)
        ]
    );
    assert!(feed.windows(2).all(|w| w[0].seq < w[1].seq));
    assert_eq!(p2.change_head().unwrap(), feed[3].seq);
    assert_eq!(p2.changes(feed[1].seq, 100).unwrap(), feed[2..].to_vec());
}

#[test]
fn a_database_of_a_newer_schema_is_refused_and_left_untouched() {
    let url = heatseek_store::testpg::database();
    drop(PgStore::open(&url, StoreOptions::default()).unwrap());
    let sql = |q: String| {
        let url = url.clone();
        std::thread::spawn(move || {
            let mut c = postgres::Client::connect(&url, postgres::NoTls).unwrap();
            c.query_one(q.as_str(), &[]).unwrap().get::<_, i32>(0)
        })
        .join()
        .unwrap()
    };
    let newer = PG_SCHEMA_VERSION as i32 + 7;
    sql(format!(
        "UPDATE heatseek_schema SET version = {newer} RETURNING version"
    ));
    let err = PgStore::open(&url, StoreOptions::default())
        .err()
        .expect("refused");
    assert!(
        matches!(err, StoreError::NewerSchema { found, .. } if found == newer as u32),
        "{err}"
    );
    assert!(err
        .to_string()
        .contains("newer than this heatseek supports"));
    assert_eq!(sql("SELECT version FROM heatseek_schema".into()), newer);
}

#[test]
fn sslmode_require_encrypts_and_verifies_the_server() {
    let cluster = heatseek_store::testpg::cluster();
    let ca = cluster.ca_file.clone().unwrap_or_else(|e| panic!("{e}"));
    let db = heatseek_store::testpg::database();
    let plain = PgStore::open(&db, StoreOptions::default()).unwrap();
    assert!(
        !plain.connection_uses_tls().unwrap(),
        "prefer: in the clear"
    );
    let tls = PgStore::open(
        &format!("{db}?sslmode=require"),
        StoreOptions {
            ca_file: ca.display().to_string(),
            ..StoreOptions::default()
        },
    )
    .unwrap();
    assert!(tls.connection_uses_tls().unwrap());
    // It is a working store over TLS.
    let a = super::ingest(&tls, "a", b"over tls", None);
    assert!(plain.shape(a).unwrap().is_some());
    // A certificate no trusted authority signed is refused.
    let err = PgStore::open(&format!("{db}?sslmode=require"), StoreOptions::default())
        .err()
        .expect("refused");
    let message = err.to_string();
    assert!(
        message.contains("certificate") || message.contains("UnknownIssuer"),
        "{message}"
    );
}

#[test]
fn a_follower_never_skips_a_change_committed_by_concurrent_writers() {
    // Rows are numbered under an advisory lock held to the commit, so the
    // feed's order is the commit order: a follower reading `seq > cursor`
    // while writers commit never passes a row that commits later with a
    // smaller number. Four writers commit at once while one follows.
    let url = heatseek_store::testpg::database();
    let writers: Vec<PgStore> = (0..4)
        .map(|_| PgStore::open(&url, StoreOptions::default()).unwrap())
        .collect();
    let follower = PgStore::open(&url, StoreOptions::default()).unwrap();
    // The writers still running; each counts itself out when it ends, by
    // a panic too, so that the reader always stops and a writer's failure
    // is reported instead of leaving the reader polling for ever.
    let running = AtomicUsize::new(writers.len());
    struct Out<'a>(&'a AtomicUsize);
    impl Drop for Out<'_> {
        fn drop(&mut self) {
            self.0.fetch_sub(1, Ordering::SeqCst);
        }
    }
    let (committed, seen) = std::thread::scope(|s| {
        let handles: Vec<_> = writers
            .iter()
            .enumerate()
            .map(|(w, store)| {
                let out = Out(&running);
                s.spawn(move || {
                    let _out = out;
                    let mut shapes = Vec::new();
                    for i in 0..40 {
                        let name = format!("w{w}-{i}");
                        store
                            .enqueue_ingest(vec![upload(&name, name.as_bytes())])
                            .unwrap();
                        // A lease may find nothing while another writer
                        // holds the only row its snapshot sees (a task
                        // enqueued since is not in it): ask again.
                        let asked = std::time::Instant::now();
                        let t = loop {
                            if let Some(t) = store.lease_task(LONG, 5).unwrap().task {
                                break t;
                            }
                            assert!(asked.elapsed() < LONG, "no task leased within {LONG:?}");
                        };
                        let done = succeeded(t.clone());
                        store
                            .finish_ingest(&done, Some(&outcome(&done, None)))
                            .unwrap();
                        shapes.push(t.shape().unwrap());
                    }
                    shapes
                })
            })
            .collect();
        let reader = s.spawn(|| {
            let (mut cursor, mut seen) = (0u64, Vec::new());
            loop {
                // read after every writer has ended: the last round
                let last_round = running.load(Ordering::SeqCst) == 0;
                for c in follower.changes(cursor, 1000).unwrap() {
                    assert!(c.seq > cursor, "in order");
                    cursor = c.seq;
                    if let ChangeKind::Stored(id) = c.what {
                        seen.push(id);
                    }
                }
                if last_round {
                    return seen;
                }
            }
        });
        let seen = reader.join();
        let mut committed: Vec<u64> = handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect();
        committed.sort();
        (committed, seen.unwrap())
    });
    let mut sorted = seen.clone();
    sorted.sort();
    assert_eq!(committed.len(), 160);
    assert_eq!(
        sorted, committed,
        "every committed shape seen once, none skipped"
    );
}
