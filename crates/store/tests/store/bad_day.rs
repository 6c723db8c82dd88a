//! The PostgreSQL store on a bad day: a database that is stopped, crashed
//! or frozen makes calls fail `Unavailable` in bounded time (never hang),
//! availability says so and recovers by itself; a commit repeated after
//! its answer was lost is recognised; housekeeping prunes what it may and
//! moves the feed's floor. The outage tests run on a cluster of their own
//! (`testpg::OwnCluster`), durable as in production.

use std::time::{Duration, Instant};

use heatseek_store::testpg::OwnCluster;
use heatseek_store::{ChangeKind, PgStore, Store, StoreError, StoreOptions, TaskStatus};

use super::leases::{outcome, succeeded};
use super::upload;

/// Options whose call wait is short: 0.5 + 1 + 1 s.
fn quick() -> StoreOptions {
    StoreOptions {
        connect_timeout_ms: 500,
        statement_timeout_ms: 1_000,
        open_wait_s: 0,
        ..StoreOptions::default()
    }
}

/// A SQL statement on the store's database (a test's own connection).
pub fn sql(url: &str, statement: &str) {
    let (url, statement) = (url.to_string(), statement.to_string());
    std::thread::spawn(move || {
        let mut c = postgres::Client::connect(&url, postgres::NoTls).unwrap();
        c.batch_execute(&statement).unwrap();
    })
    .join()
    .unwrap();
}

fn count(url: &str, query: &str) -> i64 {
    let (url, query) = (url.to_string(), query.to_string());
    std::thread::spawn(move || {
        let mut c = postgres::Client::connect(&url, postgres::NoTls).unwrap();
        c.query_one(&query, &[]).unwrap().get::<_, i64>(0)
    })
    .join()
    .unwrap()
}

fn assert_unavailable<T: std::fmt::Debug>(r: heatseek_store::Result<T>, what: &str) {
    match r {
        Err(StoreError::Unavailable(m)) => assert!(!m.is_empty()),
        other => panic!("{what}: expected Unavailable, got {other:?}"),
    }
}

#[test]
fn calls_fail_unavailable_in_bounded_time_while_the_database_is_away_and_recover() {
    let cluster = OwnCluster::start();
    let url = cluster.database("away");
    let store = PgStore::open(&url, quick()).unwrap();
    let bound = quick().call_wait() + Duration::from_secs(2);
    store.enqueue_ingest(vec![upload("a", b"a")]).unwrap();
    assert!(store.availability().reachable);

    // Stopped: refused at once.
    cluster.stop_fast();
    let t = Instant::now();
    assert_unavailable(store.task_counts(), "stopped");
    assert!(t.elapsed() < bound, "{:?}", t.elapsed());
    let a = store.availability();
    assert!(
        !a.reachable && a.down_since_ms.is_some() && a.error.is_some(),
        "{a:?}"
    );
    cluster.start_again();
    assert_eq!(store.task_counts().unwrap()[0], 1, "the acknowledged task");
    assert!(store.availability().reachable);

    // Crashed and recovered from the WAL: the same.
    cluster.crash();
    assert_unavailable(store.queue_depth(), "crashed");
    cluster.start_again();
    assert_eq!(store.queue_depth().unwrap(), 1);

    // Frozen: nothing answers; every call gives up at the call wait, a
    // few of them at once included (all connections blocked).
    cluster.freeze();
    let t = Instant::now();
    let handles: Vec<_> = (0..6)
        .map(|i| {
            let url = url.clone();
            std::thread::spawn(move || {
                let s = PgStore::open(&url, quick());
                // Opening needs the database too: it fails in bounded time.
                (i, s.map(|_| ()))
            })
        })
        .collect();
    assert_unavailable(store.task_counts(), "frozen");
    assert_unavailable(
        store.enqueue_ingest(vec![upload("b", b"b")]),
        "frozen write",
    );
    for h in handles {
        let (i, r) = h.join().unwrap();
        assert_unavailable(r, &format!("open {i} while frozen"));
    }
    assert!(t.elapsed() < bound * 3, "{:?}", t.elapsed());
    assert!(!store.availability().reachable);
    cluster.thaw();
    // Back by itself: the blocked connections answer, or are made again.
    let t = Instant::now();
    loop {
        match store.task_counts() {
            Ok(_) => break,
            Err(StoreError::Unavailable(_)) if t.elapsed() < bound => {}
            Err(e) => panic!("{e}"),
        }
    }
    assert!(store.availability().reachable);
}

#[test]
fn a_commit_repeated_after_its_answer_was_lost_changes_nothing() {
    let url = heatseek_store::testpg::database();
    let store = PgStore::open(&url, StoreOptions::default()).unwrap();
    store.enqueue_ingest(vec![upload("a", b"a")]).unwrap();
    let task = store
        .lease_task(Duration::from_secs(30), 3)
        .unwrap()
        .task
        .unwrap();
    let done = succeeded(task.clone());
    let shape = outcome(&done, None);
    // The first commit went through; its answer "was lost", so the worker
    // still holds the lease token: the same call again is recognised.
    store.finish_ingest(&done, Some(&shape)).unwrap();
    let again = PgStore::open(&url, StoreOptions::default()).unwrap();
    assert_eq!(
        again.task(task.id).unwrap().unwrap().status,
        TaskStatus::Succeeded
    );
    // A renewal meanwhile neither renews nor loses the finished task.
    assert!(store
        .renew_leases(Duration::from_secs(30))
        .unwrap()
        .is_empty());
    let feed = store.changes(0, 100).unwrap();
    let stored = |f: &[heatseek_store::Change]| {
        f.iter()
            .filter(|c| matches!(c.what, ChangeKind::Stored(_)))
            .count()
    };
    assert_eq!(stored(&feed), 1);
    // A release of a finished task does not put it back in the queue.
    store.release_task(task.id).unwrap();
    assert_eq!(
        store.task(task.id).unwrap().unwrap().status,
        TaskStatus::Succeeded
    );
    assert_eq!(store.queue_depth().unwrap(), 0);
    assert_eq!(count(&url, "SELECT count(*) FROM uploads"), 1, "kept once");
}

#[test]
fn housekeeping_prunes_old_tasks_and_changes_every_live_node_has_passed() {
    let url = heatseek_store::testpg::database();
    let store = PgStore::open(&url, StoreOptions::default()).unwrap();
    let tasks = store
        .enqueue_ingest((0..6).map(|i| upload(&format!("m{i}"), &[i])).collect())
        .unwrap();
    for _ in &tasks {
        let t = store
            .lease_task(Duration::from_secs(30), 3)
            .unwrap()
            .task
            .unwrap();
        let done = succeeded(t);
        store
            .finish_ingest(&done, Some(&outcome(&done, None)))
            .unwrap();
    }
    let head = store.change_head().unwrap();
    assert_eq!(store.changes(0, 100).unwrap().len(), 6);
    // Fresh: nothing is old enough.
    assert_eq!(store.prune().unwrap(), Default::default());

    // Four tasks and every change are old now; one live node has applied
    // the feed up to its third change, a dead one only the first.
    sql(
        &url,
        "UPDATE tasks SET finished_at = now() - interval '8 days' WHERE id IN \
         (SELECT id FROM tasks ORDER BY id LIMIT 4); \
         UPDATE changes SET at = now() - interval '2 hours'",
    );
    let third = store.changes(0, 100).unwrap()[2].seq;
    let first = store.changes(0, 100).unwrap()[0].seq;
    store.heartbeat("live:1", "query", third).unwrap();
    store.heartbeat("dead:2", "query", first).unwrap();
    sql(
        &url,
        "UPDATE nodes SET seen = now() - interval '1 hour' WHERE name = 'dead:2'",
    );
    let pruned = store.prune().unwrap();
    assert_eq!(pruned.tasks, 4);
    assert_eq!(pruned.nodes, 1, "the dead node");
    assert_eq!(pruned.changes, 3, "up to the live node's position");
    assert_eq!(count(&url, "SELECT count(*) FROM tasks"), 2);
    assert_eq!(store.change_head().unwrap(), head);
    // A follower behind the floor is told so; one at it reads on.
    match store.changes(first, 100) {
        Err(StoreError::FeedPruned { floor, .. }) => assert_eq!(floor, third),
        other => panic!("expected FeedPruned, got {other:?}"),
    }
    assert_eq!(store.changes(third, 100).unwrap().len(), 3);
    let lag = store.feed_lag(third).unwrap();
    assert_eq!((lag.head, lag.changes), (head, 3));
    assert!(lag.seconds >= 7000.0, "{lag:?}");

    // The live node moves on: everything goes, and the head stays.
    store.heartbeat("live:1", "query", head).unwrap();
    assert_eq!(store.prune().unwrap().changes, 3);
    assert_eq!(store.changes(head, 100).unwrap().len(), 0);
    assert_eq!(
        store.change_head().unwrap(),
        head,
        "the floor keeps the head"
    );
    assert_eq!(store.feed_lag(head).unwrap().changes, 0);
}

#[test]
fn a_schema_1_database_is_migrated_with_its_finished_tasks_kept_and_prunable() {
    // A task's stored value, as a store writes it.
    let donor = heatseek_store::testpg::database();
    let d = PgStore::open(&donor, StoreOptions::default()).unwrap();
    d.enqueue_ingest(vec![upload("a", b"a")]).unwrap();
    let t = d
        .lease_task(Duration::from_secs(30), 3)
        .unwrap()
        .task
        .unwrap();
    d.put_task(&succeeded(t.clone())).unwrap();
    // A database at schema 1 holding that finished task.
    let url = heatseek_store::testpg::database();
    let (u, donor2) = (url.clone(), donor.clone());
    std::thread::spawn(move || {
        let mut src = postgres::Client::connect(&donor2, postgres::NoTls).unwrap();
        let value: Vec<u8> = src
            .query_one("SELECT value FROM tasks LIMIT 1", &[])
            .unwrap()
            .get(0);
        let mut c = postgres::Client::connect(&u, postgres::NoTls).unwrap();
        c.batch_execute(include_str!(
            "../../../../migrations/postgres/0001_init.sql"
        ))
        .unwrap();
        c.batch_execute("UPDATE heatseek_schema SET version = 1")
            .unwrap();
        c.execute(
            "INSERT INTO tasks (id, kind, status, value) VALUES (1, 'ingest', 'succeeded', $1)",
            &[&value],
        )
        .unwrap();
    })
    .join()
    .unwrap();
    let store = PgStore::open(&url, StoreOptions::default()).unwrap();
    assert_eq!(
        store.schema_version().unwrap(),
        heatseek_store::PG_SCHEMA_VERSION
    );
    assert_eq!(
        store.task(1).unwrap().unwrap().status,
        TaskStatus::Succeeded
    );
    assert_eq!(
        count(
            &url,
            "SELECT count(*) FROM tasks WHERE finished_at IS NOT NULL"
        ),
        1,
        "finished before the migration: counted from it"
    );
    assert_eq!(
        count(
            &url,
            "SELECT count(*) FROM pg_indexes WHERE indexname = 'encodings_by_id'"
        ),
        1
    );
    assert_eq!(store.prune().unwrap().tasks, 0);
    sql(
        &url,
        "UPDATE tasks SET finished_at = now() - interval '8 days'",
    );
    assert_eq!(store.prune().unwrap().tasks, 1);
}

#[test]
fn the_sled_store_prunes_finished_tasks_past_their_retention() {
    let dir = tempfile::tempdir().unwrap();
    let store =
        heatseek_store::SledStore::open(dir.path().join("db"), StoreOptions::default()).unwrap();
    let tasks = store
        .enqueue_ingest((0..4).map(|i| upload(&format!("m{i}"), &[i])).collect())
        .unwrap();
    let day = 24 * 3600 * 1000;
    let now = heatseek_store::now_ms();
    // Two old finished tasks, one old task still waiting, one recent.
    for (i, t) in tasks.iter().enumerate() {
        let mut t = t.clone();
        if i < 3 {
            t.enqueued_ms = now - 10 * day;
        }
        if i < 2 {
            t.status = TaskStatus::Failed;
            t.finished_ms = Some(now - 9 * day);
        }
        store.put_task(&t).unwrap();
    }
    let pruned = store.prune().unwrap();
    assert_eq!(pruned.tasks, 2);
    let left: Vec<u64> = store
        .tasks(None, None, 10)
        .unwrap()
        .iter()
        .map(|t| t.id)
        .collect();
    assert_eq!(left, vec![tasks[3].id, tasks[2].id]);
    assert_eq!(store.prune().unwrap().tasks, 0);
}
