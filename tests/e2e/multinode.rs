//! Several processes on one PostgreSQL database, as on several machines:
//! two query nodes (`heatseek serve` with `worker.threads = 0`) and two
//! `heatseek worker` processes. Uploads go to both nodes; one worker is
//! SIGKILLed while it holds a task (stopped at its fault point
//! `task.leased`, so the kill always falls on a task in progress) and
//! started again. Every acknowledged upload
//! must become exactly one succeeded shape, both nodes must rank alike, and
//! a retrain and a delete made through one node must reach the other
//! within 2 s. The database is a throw-away cluster the test starts
//! (`heatseek_store::testpg`).

use std::time::Duration;

use heatseek_mesh::shapes::{bent, capsule, ellipsoid, icosphere, torus};
use heatseek_mesh::write;
use serde_json::Value;

use crate::common::{call, get, sql, within, Server, WorkerProcess};

/// 24 distinct models, large enough (2–3k vertices) that a solve takes a while.
fn models() -> Vec<(String, Vec<u8>)> {
    (0..24)
        .map(|i| {
            let f = i as f64;
            let mesh = match i % 4 {
                0 => bent(&capsule(0.3, 1.5 + 0.05 * f, 4), 1.0 + f),
                1 => torus(1.0, 0.3 + 0.01 * f, 70, 30),
                2 => ellipsoid(1.0, 0.6 + 0.01 * f, 0.4, 4),
                _ => icosphere(1.0 + f, 4),
            };
            (format!("m{i:02}.off"), write::off(&mesh))
        })
        .collect()
}

fn similar(node: &Server, id: u64) -> Value {
    let a = get(&node.url(&format!("/shapes/{id}/similar?k=10")));
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
    a.json()
}

#[test]
fn two_query_nodes_and_two_workers_share_one_postgresql_library() {
    let dir = tempfile::tempdir().unwrap();
    let db = heatseek_store::testpg::database();
    let shared: Vec<(&str, &str)> = vec![("HEATSEEK_STORE__URL", db.as_str())];
    let query_env: Vec<(&str, &str)> = shared
        .iter()
        .copied()
        .chain([("HEATSEEK_WORKER__THREADS", "0")])
        .collect();
    let worker_env: Vec<(&str, &str)> = shared
        .iter()
        .copied()
        .chain([
            ("HEATSEEK_WORKER__LEASE_S", "2"),
            ("HEATSEEK_WORKER__POLL_MS", "100"),
        ])
        .collect();
    let q1 = Server::start(&dir.path().join("q1"), &query_env);
    let q2 = Server::start(&dir.path().join("q2"), &query_env);
    // w1 stops at its first task, leased and not computed, until killed.
    let held_env: Vec<(&str, &str)> = worker_env
        .iter()
        .copied()
        .chain([("HEATSEEK_TEST_FAULT", "task.leased")])
        .collect();
    let w1 = WorkerProcess::start(dir.path(), "w1", &held_env);
    let w2 = WorkerProcess::start(dir.path(), "w2", &worker_env);

    // 24 uploads, alternately through each node, acknowledged with 202.
    let mut acknowledged = Vec::new();
    for (i, (name, bytes)) in models().iter().enumerate() {
        let node = if i % 2 == 0 { &q1 } else { &q2 };
        let a = call(
            "POST",
            &node.url(&format!("/shapes?name={name}")),
            Some((bytes, "application/octet-stream")),
            &[],
        );
        assert_eq!(a.status, 202, "{}", String::from_utf8_lossy(&a.bytes));
        let v = a.json();
        acknowledged.push((
            v["task"]["id"].as_u64().unwrap(),
            v["shape"].as_u64().unwrap(),
        ));
    }

    // SIGKILL w1 while it holds a task, then start it again.
    let owner = format!("%:{}", w1.pid());
    within(Duration::from_secs(120), "w1 holds a task", || {
        w1.count("fault point task.leased reached") == 1
    });
    let killed = sql(
        &db,
        &format!(
            "SELECT id::text FROM tasks WHERE status = 'processing' AND lease_owner LIKE '{owner}'"
        ),
    );
    assert_eq!(killed.len(), 1, "w1 holds one task: {killed:?}");
    let mut w1 = w1;
    w1.child.kill().unwrap();
    w1.child.wait().unwrap();
    drop(w1);
    let killed: u64 = killed[0].parse().unwrap();
    let w1 = WorkerProcess::start(dir.path(), "w1b", &worker_env);

    // Every acknowledged upload ends as exactly one succeeded shape.
    for &(task, shape) in &acknowledged {
        let mut t = Value::Null;
        within(Duration::from_secs(300), "tasks finished", || {
            t = get(&q2.url(&format!("/tasks/{task}"))).json();
            t["status"] == "succeeded" || t["status"] == "failed"
        });
        assert_eq!(t["status"], "succeeded", "{t}");
        assert_eq!(t["shape"], shape, "{t}");
        if task == killed {
            assert!(t["attempts"].as_u64().unwrap() >= 2, "ran again: {t}");
        }
    }
    let mut shapes: Vec<u64> = acknowledged.iter().map(|a| a.1).collect();
    shapes.sort();
    shapes.dedup();
    assert_eq!(shapes.len(), 24);
    for node in [&q1, &q2] {
        within(Duration::from_secs(2), "index current", || {
            get(&node.url("/health")).json()["shapes"] == 24
        });
        let listing = get(&node.url("/shapes?limit=100")).json();
        assert_eq!(listing["total"], 24, "{listing}");
        let listed: Vec<u64> = listing["results"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["id"].as_u64().unwrap())
            .collect();
        assert_eq!(listed, shapes, "each upload stored once");
    }

    // A retrain through q1 (run by a worker) is current on both nodes.
    let a = call(
        "POST",
        &q1.url("/vocabulary/retrain?wait=true"),
        Some((b"{\"words\": 16}", "application/json")),
        &[],
    );
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
    let version = a.json()["task"]["vocabulary"].as_u64().unwrap();
    for node in [&q1, &q2] {
        let took = within(Duration::from_secs(2), "vocabulary switch seen", || {
            get(&node.url("/vocabulary")).json()["current"]["version"] == version
        });
        eprintln!(
            "vocabulary {version} current on {} after {took:?}",
            node.base
        );
    }
    for &id in &shapes[..4] {
        let (a, b) = (similar(&q1, id), similar(&q2, id));
        assert_eq!(a["vocabulary"], version);
        assert_eq!(b["vocabulary"], version);
        assert_eq!(a["matches"].as_array().unwrap().len(), 10);
        assert_eq!(a["matches"], b["matches"], "the same ranking on both nodes");
    }

    // A second retrain through q1 while q2 answers searches: every answer
    // is wholly the old version's or wholly the new one's.
    let probe = shapes[2];
    let old = similar(&q2, probe);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let searcher = {
        let (url, stop) = (
            q2.url(&format!("/shapes/{probe}/similar?k=10")),
            stop.clone(),
        );
        std::thread::spawn(move || {
            let mut seen = Vec::new();
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                seen.push(get(&url).json());
            }
            seen
        })
    };
    let a = call(
        "POST",
        &q1.url("/vocabulary/retrain?wait=true"),
        Some((b"{\"words\": 20}", "application/json")),
        &[],
    );
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
    let v2 = a.json()["task"]["vocabulary"].as_u64().unwrap();
    within(Duration::from_secs(2), "second switch seen on q2", || {
        get(&q2.url("/vocabulary")).json()["current"]["version"] == v2
    });
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let seen = searcher.join().unwrap();
    let after = similar(&q2, probe);
    assert_eq!(after["vocabulary"], v2);
    assert_ne!(
        old["matches"], after["matches"],
        "20 words give other distances"
    );
    let (mut at_old, mut at_new) = (0, 0);
    for r in &seen {
        if r["vocabulary"] == version {
            assert_eq!(r["matches"], old["matches"]);
            at_old += 1;
        } else {
            assert_eq!(r["vocabulary"], v2);
            assert_eq!(r["matches"], after["matches"]);
            at_new += 1;
        }
    }
    eprintln!("searches during the switch: {at_old} under v{version}, {at_new} under v{v2}");
    assert!(
        at_old > 0 && at_new > 0,
        "searches on both sides of the switch"
    );

    // A delete through q1 is gone from q2 within 2 s.
    let victim = shapes[5];
    let a = call("DELETE", &q1.url(&format!("/shapes/{victim}")), None, &[]);
    assert_eq!(a.status, 200);
    let took = within(Duration::from_secs(2), "delete seen on q2", || {
        get(&q2.url(&format!("/shapes/{victim}/similar"))).status == 404
    });
    eprintln!("delete seen on q2 after {took:?}");
    let ranked = similar(&q2, shapes[4]);
    assert!(ranked["matches"]
        .as_array()
        .unwrap()
        .iter()
        .all(|m| m["id"] != victim));

    // Clean stops; the workers logged their health.
    let log = w1.stop();
    assert!(log.contains("worker healthy"), "{log}");
    assert!(log.contains("worker stopped"), "{log}");
    w2.stop();
    q1.stop();
    q2.stop();
}

/// `heatseek bench store` writing `n` synthetic shapes (clustered bags of a
/// `words`-word vocabulary) into the PostgreSQL database at `url`.
fn synthetic_library(url: &str, n: usize, words: usize) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_heatseek"))
        .args(["bench", "store", "--synthetic", &n.to_string()])
        .args([
            "--words",
            &words.to_string(),
            "--store-url",
            url,
            "--write-only",
        ])
        .env("HEATSEEK_LOG", "warn")
        .output()
        .expect("run heatseek bench store");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn query_nodes_rank_alike_above_the_old_threshold_and_after_deletes_below_it() {
    // 20,100 shapes: above the 20,000 at which ranking used to fall back to
    // plain L1 on a node that had grown past it (but not on one started
    // there). Two query nodes started on it, then 201 shapes deleted
    // through one (19,899, below), then a third node started: every node
    // ranks with the radii (`scaled`), and identically.
    let dir = tempfile::tempdir().unwrap();
    let db = heatseek_store::testpg::database();
    let n = 20_100;
    synthetic_library(&db, n, 8);
    let env = [
        ("HEATSEEK_STORE__URL", db.as_str()),
        ("HEATSEEK_WORKER__THREADS", "0"),
    ];
    let q1 = Server::start(&dir.path().join("q1"), &env);
    let q2 = Server::start(&dir.path().join("q2"), &env);
    let alike = |a: &Server, b: &Server, ids: &[u64]| {
        for &id in ids {
            let (x, y) = (similar(a, id), similar(b, id));
            assert_eq!(x["ranking"]["scaled"], true, "{}", x["ranking"]);
            assert_eq!(x["ranking"]["k"], 25);
            assert_eq!(x["ranking"], y["ranking"]);
            assert_eq!(x["matches"], y["matches"], "shape {id}");
            assert_eq!(x["matches"].as_array().unwrap().len(), 10);
        }
    };
    let probes = [202u64, 777, 5_000, 12_345, 20_100];
    alike(&q1, &q2, &probes);
    for h in [&q1, &q2] {
        let health = get(&h.url("/health")).json();
        assert_eq!(health["ranking"]["scaled"], true, "{health}");
        assert_eq!(health["shapes"], n);
        // (the synthetic shapes carry their extrinsic descriptors)
        assert_eq!(health["extrinsic"]["described"], n, "{health}");
    }
    // Deleted through q1; q2 follows the feed.
    for id in 1..=201u64 {
        let a = call("DELETE", &q1.url(&format!("/shapes/{id}")), None, &[]);
        assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
    }
    within(Duration::from_secs(60), "q2 followed the deletes", || {
        let h = get(&q2.url("/health")).json();
        h["shapes"] == n - 201 && h["feed"]["lag_changes"] == 0
    });
    alike(&q1, &q2, &probes);
    // A node started now, on the smaller library, ranks as the two that
    // lived through the deletes.
    let q3 = Server::start(&dir.path().join("q3"), &env);
    alike(&q3, &q1, &probes);
    for q in [q1, q2, q3] {
        q.stop();
    }
}
