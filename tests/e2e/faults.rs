//! A bad day for the shared store, with the real binary and a real
//! PostgreSQL (a cluster of the test's own, fsync on): two query nodes and
//! two workers take uploads and answer searches while the database is
//! restarted (`pg_ctl stop -m fast`, started again), crashed (`-m
//! immediate`: recovery from the WAL) and frozen (SIGSTOP on every server
//! process, then SIGCONT). Each outage falls on a worker's commit for
//! certain: worker `w1` holds at its fault point `commit.before` with a
//! computed shape, the database goes away, `w1` is let go and must find the
//! store away, and only then does the database come back; uploads and
//! searches keep coming throughout, so other tasks meet the outage wherever
//! it falls.
//!
//! It passes only if every acknowledged upload ends as exactly one stored
//! shape (an upload answered 503 may or may not be stored, at most once),
//! every upload is answered 202 or 503 `store_unavailable` with
//! `Retry-After` (never 500), no request takes longer than its bound,
//! searches answer from memory throughout, and every process recovers by
//! itself: both nodes ready and current, ranking alike, taking uploads.
//! A follower fed a change it cannot apply reports it in `/health` and
//! `/metrics` within seconds, and recovers once the change can be applied.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use heatseek_mesh::shapes::{bent, capsule, ellipsoid, icosphere, torus};
use heatseek_mesh::write;
use heatseek_store::testpg::OwnCluster;
use serde_json::Value;

use crate::common::{call, get, within, Server, WorkerProcess};

/// The `n`-th distinct model (1–2k vertices).
fn model(n: usize) -> (String, Vec<u8>) {
    let f = n as f64;
    let mesh = match n % 4 {
        0 => bent(&capsule(0.3, 1.5 + 0.02 * f, 3), 1.0 + 0.1 * f),
        1 => torus(1.0, 0.3 + 0.005 * f, 48, 20),
        2 => ellipsoid(1.0, 0.6 + 0.005 * f, 0.4, 3),
        _ => icosphere(1.0 + 0.1 * f, 3),
    };
    (format!("f{n:03}.off"), write::off(&mesh))
}

/// One upload as the client saw it.
#[derive(Debug, Clone)]
struct Attempt {
    name: String,
    status: u16,
    code: String,
    retry_after: Option<String>,
    task: Option<u64>,
    shape: Option<u64>,
    at: Instant,
    took: Duration,
}

/// Longest any request may take: the store's call wait (1 + 2 + 1 s) and
/// the parsing of a small model, with room for two busy cores.
const BOUND: Duration = Duration::from_secs(15);

fn store_env(db: &str) -> Vec<(String, String)> {
    [
        ("HEATSEEK_STORE__URL", db),
        ("HEATSEEK_STORE__CONNECT_TIMEOUT_MS", "1000"),
        ("HEATSEEK_STORE__STATEMENT_TIMEOUT_MS", "2000"),
        ("HEATSEEK_WORKER__FOLLOW_MS", "100"),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

fn refs(env: &[(String, String)]) -> Vec<(&str, &str)> {
    env.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect()
}

/// Uploads one model every `every` to the nodes in turn until `stop`.
fn uploader(
    nodes: Vec<String>,
    every: Duration,
    stop: Arc<AtomicBool>,
    log: Arc<Mutex<Vec<Attempt>>>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut n = 0;
        while !stop.load(Ordering::SeqCst) && n < 60 {
            let (name, bytes) = model(n);
            let base = &nodes[n % nodes.len()];
            let at = Instant::now();
            let a = call(
                "POST",
                &format!("{base}/shapes?name={name}"),
                Some((&bytes, "application/octet-stream")),
                &[],
            );
            let took = at.elapsed();
            let v: Value = serde_json::from_slice(&a.bytes).unwrap_or(Value::Null);
            log.lock().unwrap().push(Attempt {
                name,
                status: a.status,
                code: v["error"]["code"].as_str().unwrap_or("").to_string(),
                retry_after: a.header("retry-after").map(str::to_string),
                task: v["task"]["id"].as_u64(),
                shape: v["shape"].as_u64(),
                at,
                took,
            });
            n += 1;
            // The pace of the load, not a wait for anything.
            std::thread::sleep(every.saturating_sub(took));
        }
    })
}

/// Searches by id and by model on the nodes in turn until `stop`;
/// returns (status, time taken) of each.
fn searcher(
    nodes: Vec<String>,
    probe: u64,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<(u16, Duration, String)>> {
    std::thread::spawn(move || {
        let (_, query) = model(1);
        let mut seen = Vec::new();
        let mut n = 0;
        while !stop.load(Ordering::SeqCst) {
            let base = &nodes[n % nodes.len()];
            let t = Instant::now();
            let a = if n % 4 == 3 {
                call(
                    "POST",
                    &format!("{base}/search?k=3&method=shapedna"),
                    Some((&query, "application/octet-stream")),
                    &[],
                )
            } else {
                get(&format!(
                    "{base}/shapes/{probe}/similar?k=5&method=shapedna"
                ))
            };
            seen.push((
                a.status,
                t.elapsed(),
                String::from_utf8_lossy(&a.bytes[..a.bytes.len().min(200)]).to_string(),
            ));
            n += 1;
        }
        seen
    })
}

/// [`within`], with `diagnose`'s text (a log) in the panic message.
fn within_or(
    limit: Duration,
    what: &str,
    f: impl FnMut() -> bool,
    diagnose: impl Fn() -> String,
) -> Duration {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| within(limit, what, f))) {
        Ok(d) => d,
        Err(_) => panic!("{what}: not within {limit:?}\n{}", diagnose()),
    }
}

/// The nodes' health.
fn health(node: &Server) -> Value {
    get(&node.url("/health")).json()
}

#[test]
fn every_acknowledged_upload_is_stored_once_through_a_restart_a_crash_and_a_freeze() {
    let cluster = OwnCluster::start();
    let db = cluster.database("faults");
    let dir = tempfile::tempdir().unwrap();
    let env = store_env(&db);
    let mut query_env = env.clone();
    query_env.push(("HEATSEEK_WORKER__THREADS".into(), "0".into()));
    let mut worker_env = env.clone();
    worker_env.extend([
        ("HEATSEEK_WORKER__LEASE_S".to_string(), "3".to_string()),
        ("HEATSEEK_WORKER__POLL_MS".to_string(), "100".to_string()),
    ]);
    let mut held_env = worker_env.clone();
    held_env.push(("HEATSEEK_TEST_FAULT".into(), "commit.before:hold".into()));
    let q1 = Server::start(&dir.path().join("q1"), &refs(&query_env));
    let q2 = Server::start(&dir.path().join("q2"), &refs(&query_env));
    let mut w1 = WorkerProcess::start_held(dir.path(), "w1", &refs(&held_env));
    let w2 = WorkerProcess::start(dir.path(), "w2", &refs(&worker_env));
    let nodes = vec![q1.base.clone(), q2.base.clone()];

    let stop = Arc::new(AtomicBool::new(false));
    let attempts = Arc::new(Mutex::new(Vec::new()));
    let uploads = uploader(
        nodes.clone(),
        Duration::from_millis(600),
        stop.clone(),
        attempts.clone(),
    );
    // A shape to search by id, once both nodes have it.
    let mut probe = None;
    within(Duration::from_secs(120), "a first shape stored", || {
        probe = attempts.lock().unwrap().iter().find_map(|a| {
            let s = a.shape?;
            let on = |n: &Server| {
                get(&n.url(&format!("/shapes/{s}/similar?k=1&method=shapedna"))).status == 200
            };
            (on(&q1) && on(&q2)).then_some(s)
        });
        probe.is_some()
    });
    let searches = searcher(nodes.clone(), probe.unwrap(), stop.clone());

    // The three outages, each on w1's commit.
    let reached = "fault point commit.before reached";
    let away = "the store is unavailable; trying again";
    let back = "the store answered again";
    // (or, when the outage outlasted w1's lease and w2 took the task over:)
    let taken = "this result is discarded";
    let mut figures = Vec::new();
    let mut held = 0;
    for fault in ["restart", "crash", "freeze"] {
        within(
            Duration::from_secs(120),
            "w1 holds a computed shape",
            || w1.count(reached) > held,
        );
        held = w1.count(reached);
        let (away_before, back_before) = (w1.count(away), w1.count(back) + w1.count(taken));
        let t_fault = Instant::now();
        match fault {
            "restart" => cluster.stop_fast(),
            "crash" => cluster.crash(),
            _ => cluster.freeze(),
        }
        w1.send("go");
        within(
            Duration::from_secs(30),
            "w1's commit meets the outage",
            || w1.count(away) > away_before,
        );
        if fault == "freeze" {
            // Frozen a while longer than a call waits, so that uploads meet
            // it too: the length of the fault, not a wait for anything.
            std::thread::sleep(Duration::from_secs(5));
        }
        let t_heal = Instant::now();
        match fault {
            "freeze" => cluster.thaw(),
            _ => cluster.start_again(),
        }
        let healed = t_heal.elapsed();
        // The commit is tried again once the store answers, and comes to
        // the fault point again: let it through.
        within_or(
            Duration::from_secs(60),
            "w1 tries its commit again",
            || w1.count(reached) > held,
            || w1.log(),
        );
        held = w1.count(reached);
        w1.send("go");
        // From the database's return: w1's commit through (or refused, its
        // lease lapsed, if w2 took the task over), an upload
        // acknowledged, both nodes ready and current (each timed when first
        // seen).
        let (mut commit, mut write, mut current) = (None, None, None);
        within_or(
            Duration::from_secs(60),
            "recovered",
            || {
                let t = t_heal.elapsed();
                if commit.is_none() && w1.count(back) + w1.count(taken) > back_before {
                    commit = Some(t);
                }
                if write.is_none() {
                    write = attempts
                        .lock()
                        .unwrap()
                        .iter()
                        .filter(|a| a.status == 202 && a.at + a.took > t_heal)
                        .map(|a| (a.at + a.took) - t_heal)
                        .min();
                }
                if current.is_none()
                    && [&q1, &q2].iter().all(|n| {
                        let h = health(n);
                        h["ready"] == true && h["feed"]["lag_changes"] == 0
                    })
                {
                    current = Some(t);
                }
                commit.is_some() && write.is_some() && current.is_some()
            },
            || w1.log(),
        );
        let (commit, first_write, caught_up) = (commit.unwrap(), write.unwrap(), current.unwrap());
        figures.push(format!(
            "{fault}: outage {:.1} s (start {:.1} s); after it: w1's commit {:.2} s, first \
             acknowledged upload {:.2} s, both nodes current {:.2} s",
            (t_heal - t_fault).as_secs_f64(),
            healed.as_secs_f64(),
            commit.as_secs_f64(),
            first_write.as_secs_f64(),
            caught_up.as_secs_f64()
        ));
    }
    w1.send("free");
    stop.store(true, Ordering::SeqCst);
    uploads.join().unwrap();
    let searched = searches.join().unwrap();
    let attempts = attempts.lock().unwrap().clone();
    for f in &figures {
        eprintln!("{f}");
    }

    // Every answer was 202, or 503 store_unavailable with Retry-After, in time.
    let refused = attempts.iter().filter(|a| a.status == 503).count();
    for a in &attempts {
        assert!(a.took < BOUND, "{a:?}");
        match a.status {
            202 => assert!(a.task.is_some() && a.shape.is_some(), "{a:?}"),
            503 => {
                assert_eq!(a.code, "store_unavailable", "{a:?}");
                assert!(a.retry_after.is_some(), "{a:?}");
            }
            _ => panic!("an upload answered {}: {a:?}", a.status),
        }
    }
    assert!(refused > 0, "uploads met the outages: {attempts:?}");
    // Searches answered from memory throughout.
    for (status, took, body) in &searched {
        assert_eq!(*status, 200, "{body}");
        assert!(*took < BOUND, "{took:?}");
    }

    // Every acknowledged upload ends as exactly one stored shape.
    let acknowledged: Vec<&Attempt> = attempts.iter().filter(|a| a.status == 202).collect();
    for a in &acknowledged {
        let task = a.task.unwrap();
        let mut t = Value::Null;
        within(Duration::from_secs(300), "every task finished", || {
            t = get(&q1.url(&format!("/tasks/{task}"))).json();
            t["status"] == "succeeded" || t["status"] == "failed"
        });
        assert_eq!(t["status"], "succeeded", "{} {t}", a.name);
        assert_eq!(t["shape"].as_u64(), a.shape, "{t}");
    }
    let listing = |n: &Server| -> Vec<(u64, String)> {
        let v = get(&n.url("/shapes?limit=1000")).json();
        v["results"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r["id"].as_u64().unwrap(),
                    r["name"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    };
    let stored = listing(&q1);
    for a in &acknowledged {
        let n = stored.iter().filter(|(_, name)| *name == a.name).count();
        assert_eq!(n, 1, "{} stored {n} times", a.name);
        assert!(stored.iter().any(|(id, _)| Some(*id) == a.shape));
    }
    for (id, name) in &stored {
        let tried: Vec<&Attempt> = attempts.iter().filter(|a| &a.name == name).collect();
        assert_eq!(tried.len(), 1, "{name} was uploaded once");
        assert!(
            tried[0].status == 202 || tried[0].status == 503,
            "shape {id} {name}: {:?}",
            tried[0]
        );
    }

    // Every process recovered by itself: both nodes ready, current, ranking
    // alike, and taking uploads.
    within(
        Duration::from_secs(30),
        "both nodes current at the end",
        || {
            [&q1, &q2].iter().all(|n| {
                let h = health(n);
                h["ready"] == true && h["feed"]["lag_changes"] == 0 && h["shapes"] == stored.len()
            })
        },
    );
    for &(id, _) in stored.iter().take(3) {
        let path = format!("/shapes/{id}/similar?k=5&method=shapedna");
        assert_eq!(
            get(&q1.url(&path)).json()["matches"],
            get(&q2.url(&path)).json()["matches"]
        );
    }
    let (name, bytes) = model(99);
    for node in [&q1, &q2] {
        let a = call(
            "POST",
            &node.url(&format!(
                "/shapes?name={name}-{}&wait=true",
                node.base.len()
            )),
            Some((&bytes, "application/octet-stream")),
            &[],
        );
        assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
    }
    for w in [&w1, &w2] {
        let log = w.log();
        assert!(!log.contains("could not be recorded"), "{log}");
        assert!(!log.contains("panicked"), "{log}");
    }
    eprintln!(
        "{} uploads: {} acknowledged, {refused} refused with 503 (of them {} stored anyway); {} searches",
        attempts.len(),
        acknowledged.len(),
        stored.len() - acknowledged.len(),
        searched.len()
    );
    w1.stop();
    w2.stop();
    q1.stop();
    q2.stop();
}

/// The value of metric `name` in a Prometheus text page.
fn metric(page: &str, name: &str) -> Option<f64> {
    page.lines()
        .find(|l| l.split_whitespace().next() == Some(name))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
}

#[test]
fn a_follower_fed_a_change_it_cannot_apply_reports_it_within_seconds() {
    let db = heatseek_store::testpg::database();
    let dir = tempfile::tempdir().unwrap();
    let mut env = store_env(&db);
    env.push(("HEATSEEK_WORKER__THREADS".into(), "0".into()));
    let q = Server::start(&dir.path().join("q"), &refs(&env));
    assert_eq!(health(&q)["ready"], true);
    // A switch to a vocabulary that does not exist: the follower cannot
    // apply it (nor may it skip it).
    crate::common::sql(
        &db,
        "INSERT INTO changes (seq, kind, version) VALUES (nextval('change_seq'), 'vocabulary', 999) \
         RETURNING seq::text",
    );
    let took = within(Duration::from_secs(5), "reported in /health", || {
        let h = health(&q);
        h["ready"] == false && h["feed"]["stuck"]["change"] == "vocabulary 999"
    });
    let h = health(&q);
    assert_eq!(h["status"], "degraded", "{h}");
    assert!(
        h["feed"]["stuck"]["error"]
            .as_str()
            .unwrap()
            .contains("999"),
        "{h}"
    );
    assert_eq!(h["feed"]["lag_changes"], 1, "{h}");
    assert_eq!(h["store"]["reachable"], true, "{h}");
    // The readiness probe's answer: 503, with the same body.
    let r = get(&q.url("/ready"));
    assert_eq!(r.status, 503);
    assert_eq!(r.json()["feed"]["stuck"]["change"], "vocabulary 999");
    within(Duration::from_secs(5), "reported in /metrics", || {
        let page = String::from_utf8(get(&q.url("/metrics")).bytes).unwrap();
        metric(&page, "heatseek_feed_stuck") == Some(1.0)
            && metric(&page, "heatseek_feed_lag_changes") == Some(1.0)
            && metric(&page, "heatseek_feed_apply_errors").is_some_and(|n| n >= 1.0)
    });
    eprintln!("a stuck change reported after {took:?}");
    // Searches still answer (from memory).
    assert_eq!(get(&q.url("/shapes?limit=5")).status, 200);
    // Once the change is gone the follower moves on by itself.
    crate::common::sql(
        &db,
        "DELETE FROM changes WHERE kind = 'vocabulary' AND version = 999 RETURNING seq::text",
    );
    within(Duration::from_secs(5), "ready again", || {
        let h = health(&q);
        h["ready"] == true && h["feed"].get("stuck").is_none()
    });
    let page = String::from_utf8(get(&q.url("/metrics")).bytes).unwrap();
    assert_eq!(metric(&page, "heatseek_feed_stuck"), Some(0.0));
    assert_eq!(get(&q.url("/ready")).status, 200);
    q.stop();
}
