//! Table sizes of a PostgreSQL store after many ingests and deletes, with
//! and without retention, and the time a shape's delete takes beside a
//! large `encodings` table, with and without the index that serves it.
//!
//! ```text
//! cargo run --release -p heatseek-store --example churn -- URL CYCLES [RETENTION_S] [PRELOAD]
//! ```
//! `URL` names an empty database (it is written to), or `-` for a
//! throw-away cluster (fsync on) started for the run. Each cycle enqueues an
//! upload, leases and finishes its task with a stored shape, and deletes the
//! shape; every 500 cycles the process heartbeats its feed position and
//! prunes, as a node's housekeeping does (every minute there). With
//! `RETENTION_S` > 0 finished tasks and applied changes older than that are
//! pruned; 0 keeps them. `PRELOAD` shapes with encodings of five vocabulary
//! versions are written first, then 200 deletes are timed with the index
//! and again without it.

use std::time::{Duration, Instant};

use heatseek_store::testdata::{encoding, record, summary};
use heatseek_store::{
    BenchShape, DuplicatePolicy, IngestedShape, NewUpload, PgStore, Store, StoreOptions, TaskKind,
    TaskStatus,
};

fn sql_rows(url: &str, q: &str) -> Vec<(String, i64)> {
    let mut c = postgres::Client::connect(url, postgres::NoTls).expect("connect");
    c.query(q, &[])
        .expect(q)
        .iter()
        .map(|r| (r.get::<_, String>(0), r.get::<_, i64>(1)))
        .collect()
}

fn sizes(url: &str) -> Vec<(String, i64, i64)> {
    let mut c = postgres::Client::connect(url, postgres::NoTls).expect("connect");
    [
        "tasks",
        "changes",
        "nodes",
        "shapes",
        "summaries",
        "encodings",
        "uploads",
    ]
    .iter()
    .map(|t| {
        let r = c
            .query_one(
                &format!("SELECT count(*), pg_total_relation_size('{t}') FROM {t}"),
                &[],
            )
            .unwrap();
        (t.to_string(), r.get::<_, i64>(0), r.get::<_, i64>(1))
    })
    .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `-`: a throw-away cluster of the tests' kind (fsync on).
    let own;
    let url = match args.first().map(String::as_str) {
        Some("-") | None => {
            own = heatseek_store::testpg::OwnCluster::start();
            own.database("churn")
        }
        Some(u) => u.to_string(),
    };
    let cycles: usize = args.get(1).map_or(10_000, |s| s.parse().unwrap());
    let retention: u64 = args.get(2).map_or(0, |s| s.parse().unwrap());
    let preload: usize = args.get(3).map_or(0, |s| s.parse().unwrap());
    // Run on a plain thread: the synchronous client may not run inside an
    // async runtime (none here), and its answers come on this thread.
    let options = StoreOptions {
        tasks_retention_s: retention,
        changes_retention_s: retention,
        ..StoreOptions::default()
    };
    let store = PgStore::open(&url, options).expect("open");
    assert_eq!(store.shape_count().unwrap(), 0, "give an empty database");
    let node = store.node_name();
    let started = Instant::now();
    let mut pruned = (0u64, 0u64);
    for i in 0..cycles {
        let tasks = store
            .enqueue_ingest(vec![NewUpload {
                bytes: format!("model {i}").into_bytes(),
                name: format!("m{i}"),
                file_name: None,
                format: None,
                collection: None,
                on_duplicate: DuplicatePolicy::Keep,
            }])
            .unwrap();
        let mut task = store
            .lease_task(Duration::from_secs(30), 3)
            .unwrap()
            .task
            .expect("the task just enqueued");
        assert_eq!(task.id, tasks[0].id);
        let TaskKind::Ingest(ingest) = &task.kind else {
            unreachable!()
        };
        let mut rec = record(ingest.shape);
        rec.content_hash = ingest.upload.clone();
        rec.upload_kept = ingest.keep_upload;
        let shape = IngestedShape {
            record: rec,
            summary: summary(ingest.shape),
            encoding: None,
            thumbnail: None,
            extrinsic: None,
        };
        task.status = TaskStatus::Succeeded;
        store.finish_ingest(&task, Some(&shape)).unwrap();
        store.delete_shape(ingest.shape).unwrap();
        if (i + 1) % 500 == 0 {
            store
                .heartbeat(&node, "query", store.change_head().unwrap())
                .unwrap();
            let p = store.prune().unwrap();
            pruned.0 += p.tasks;
            pruned.1 += p.changes;
        }
    }
    let took = started.elapsed();
    println!(
        "{cycles} ingest+delete cycles in {:.1} s ({:.2} ms a cycle), retention {retention} s: \
         pruned {} tasks and {} changes",
        took.as_secs_f64(),
        took.as_secs_f64() * 1e3 / cycles as f64,
        pruned.0,
        pruned.1
    );
    println!("table\trows\tbytes");
    for (t, rows, bytes) in sizes(&url) {
        println!("{t}\t{rows}\t{bytes}");
    }
    if preload == 0 {
        return;
    }
    // A large encodings table: PRELOAD shapes under five versions.
    let first = 10_000_000u64;
    for v in 1..=5u32 {
        let batch: Vec<BenchShape> = (0..preload as u64)
            .map(|k| {
                let id = first + k;
                if v == 1 {
                    (record(id), summary(id), Some((v, encoding(id, 48))), None)
                } else {
                    (record(id), summary(id), None, None)
                }
            })
            .collect();
        if v == 1 {
            for chunk in batch.chunks(5_000) {
                store.bench_import(chunk).unwrap();
            }
        } else {
            let enc: Vec<_> = (0..preload as u64)
                .map(|k| (first + k, encoding(first + k, 48)))
                .collect();
            for chunk in enc.chunks(5_000) {
                store.put_encodings(v, chunk).unwrap();
            }
        }
    }
    let rows = sql_rows(&url, "SELECT 'encodings', count(*) FROM encodings");
    let time_deletes = |from: u64| -> f64 {
        let mut ms: Vec<f64> = (0..200u64)
            .map(|k| {
                let t = Instant::now();
                store.delete_shape(from + k).unwrap().expect("a shape");
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        ms[ms.len() / 2]
    };
    let with_index = time_deletes(first);
    {
        let mut c = postgres::Client::connect(&url, postgres::NoTls).unwrap();
        c.batch_execute("DROP INDEX encodings_by_id").unwrap();
    }
    let without = time_deletes(first + 200);
    {
        let mut c = postgres::Client::connect(&url, postgres::NoTls).unwrap();
        c.batch_execute("CREATE INDEX encodings_by_id ON encodings (id)")
            .unwrap();
    }
    println!(
        "delete of a shape beside {} encoding rows: median {with_index:.2} ms with encodings_by_id, \
         {without:.2} ms without",
        rows[0].1
    );
}
