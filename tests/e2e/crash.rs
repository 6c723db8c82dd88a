//! Crash tests: the real `heatseek` binary is killed with SIGKILL in the
//! middle of a bulk ingest, and in the middle of a retrain, then restarted.
//! Every acknowledged upload must end up as an intact shape, the index must
//! match the store, no task may be lost, and a retrain killed before its
//! switch must leave the old vocabulary current and usable. It runs on
//! the embedded sled store and on PostgreSQL (a throw-away cluster; the
//! killed process's leases lapse after `worker.lease_s` = 2 s there).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;

use heatseek_ingest::ranking::normalize_bag;
use heatseek_ingest::{Library, Method, PipelineParams};
use heatseek_mesh::shapes::{bent, capsule, ellipsoid, icosphere, rotation, torus, transformed};
use heatseek_mesh::write::{self, GltfOptions, PlyEncoding};
use heatseek_store::{content_hash, Store, StoreOptions, TaskStatus};
use serde_json::Value;

/// Where the store is: `url` empty for sled in the data directory.
#[derive(Clone)]
struct Backend {
    url: String,
}

thread_local! {
    static BACKEND: std::cell::RefCell<Backend> = const { std::cell::RefCell::new(Backend { url: String::new() }) };
}

fn backend() -> Backend {
    BACKEND.with(|b| b.borrow().clone())
}

fn heatseek() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_heatseek"));
    let b = backend();
    if !b.url.is_empty() {
        c.env("HEATSEEK_STORE__URL", &b.url)
            .env("HEATSEEK_WORKER__LEASE_S", "2")
            .env("HEATSEEK_WORKER__POLL_MS", "100");
    }
    c
}

/// 24 small models in six formats.
fn write_library(dir: &Path) -> BTreeMap<String, String> {
    let mut files = BTreeMap::new();
    for i in 0..24 {
        let f = i as f64;
        let mesh = match i % 4 {
            0 => bent(&capsule(0.3, 1.5 + 0.05 * f, 2), 1.5 + f),
            1 => torus(1.0, 0.3 + 0.01 * f, 40, 12),
            2 => ellipsoid(1.0, 0.6 + 0.01 * f, 0.4, 3),
            _ => transformed(
                &icosphere(1.0, 2),
                rotation([1.0, 2.0, 0.5], f),
                1.0 + f,
                [f; 3],
            ),
        };
        let (ext, bytes) = match i % 6 {
            0 => ("obj", write::obj(&mesh)),
            1 => ("off", write::off(&mesh)),
            2 => (
                "ply",
                write::ply(&mesh, PlyEncoding::BinaryLittleEndian, false),
            ),
            3 => ("stl", write::stl_binary(&mesh)),
            4 => ("glb", write::glb(&mesh, &GltfOptions::default())),
            _ => ("gltf", write::gltf_embedded(&mesh, &GltfOptions::default())),
        };
        let name = format!("m{i:02}.{ext}");
        std::fs::write(dir.join(&name), &bytes).unwrap();
        files.insert(name, content_hash(&bytes));
    }
    files
}

/// Runs the command, reading its JSON events, and kills it (SIGKILL) as
/// soon as `stop` says so; returns the events seen.
fn run_until(cmd: &mut Command, stop: impl Fn(&[Value]) -> bool) -> Vec<Value> {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    let mut events = Vec::new();
    for line in out.lines() {
        let line = line.unwrap();
        events.push(serde_json::from_str::<Value>(&line).unwrap());
        if stop(&events) {
            child.kill().unwrap();
            break;
        }
    }
    let status = child.wait().unwrap();
    assert!(!status.success(), "the process was killed, not finished");
    events
}

fn of_kind<'a>(events: &'a [Value], kind: &str) -> Vec<&'a Value> {
    events.iter().filter(|e| e["event"] == kind).collect()
}

fn open_library(data: &Path) -> Arc<Library> {
    let options = StoreOptions {
        url: backend().url,
        ..StoreOptions::default()
    };
    let store: Arc<dyn Store> = heatseek_store::open_store(data, &options).unwrap();
    Arc::new(Library::open(store, PipelineParams::default(), Default::default()).unwrap())
}

/// Everything in the store agrees with itself and with the index.
fn check_consistent(data: &Path, files: &BTreeMap<String, String>) -> Arc<Library> {
    let library = open_library(data);
    let store = library.store();
    assert!(
        store.unfinished_tasks().unwrap().is_empty(),
        "no task left behind"
    );
    let shapes = store.shapes(None, 1000).unwrap();
    assert_eq!(shapes.len(), files.len(), "each file exactly once");
    let v = store.current_vocabulary().unwrap().expect("a vocabulary");
    for s in &shapes {
        assert_eq!(
            files.get(&s.name),
            Some(&s.content_hash),
            "{} intact",
            s.name
        );
        assert_eq!(
            store
                .upload(&s.content_hash)
                .unwrap()
                .map(|b| content_hash(&b)),
            Some(s.content_hash.clone())
        );
        assert!(store.summary(s.id).unwrap().is_some());
        let e = store.encoding(v, s.id).unwrap().expect("encoded");
        let norm = library.ranking().bag_normalization;
        assert_eq!(
            library.vector(s.id, Method::Ssbof).unwrap(),
            normalize_bag(&e.ssbof, norm)
        );
        assert_eq!(
            library.vector(s.id, Method::Bof).unwrap(),
            normalize_bag(&e.bof, norm)
        );
        assert_eq!(library.vector(s.id, Method::Shapedna).unwrap(), s.shape_dna);
    }
    assert_eq!(library.len(), shapes.len());
    library
}

#[test]
fn sigkill_during_bulk_ingest_and_during_retrain_loses_nothing() {
    sigkill_test(Backend { url: String::new() });
}

#[test]
fn sigkill_during_bulk_ingest_and_during_retrain_loses_nothing_on_postgresql() {
    sigkill_test(Backend {
        url: heatseek_store::testpg::database(),
    });
}

fn sigkill_test(b: Backend) {
    BACKEND.with(|cell| *cell.borrow_mut() = b);
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    std::fs::create_dir(&models).unwrap();
    let data = dir.path().join("data");
    let files = write_library(&models);

    // 1. Kill the bulk ingest after a few shapes are done.
    let ingest = || {
        let mut c = heatseek();
        c.arg("ingest").arg(&models).arg("--data").arg(&data).args([
            "--json",
            "--batch",
            "4",
            "--workers",
            "1",
        ]);
        c
    };
    let events = run_until(&mut ingest(), |ev| of_kind(ev, "succeeded").len() >= 5);
    let acknowledged = of_kind(&events, "enqueued");
    let done = of_kind(&events, "succeeded");
    assert!(acknowledged.len() > done.len(), "killed half-way");

    // 2. Restart the same command: it resumes the queue and skips what was
    // acknowledged, then trains.
    let out = ingest().output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let events2: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let skipped = of_kind(&events2, "skipped").len();
    assert_eq!(
        skipped,
        acknowledged.len(),
        "acknowledged uploads are not enqueued twice"
    );
    assert_eq!(of_kind(&events2, "trained").len(), 1);
    let v1 = {
        let library = check_consistent(&data, &files);
        let store = library.store();
        for e in &acknowledged {
            let task = store.task(e["task"].as_u64().unwrap()).unwrap().unwrap();
            assert_eq!(task.status, TaskStatus::Succeeded, "{:?}", task.error);
            assert_eq!(task.shape(), e["shape"].as_u64());
            // A task interrupted while processing ran again.
            assert!(task.attempts >= 1);
            let shape = store.shape(e["shape"].as_u64().unwrap()).unwrap().unwrap();
            assert_eq!(shape.content_hash, e["hash"].as_str().unwrap());
        }
        library.vocabulary().unwrap().version
    };
    let probe = 3;
    let before = open_library(&data)
        .similar(probe, Method::Ssbof, 10, None)
        .unwrap();
    assert_eq!(before.vocabulary, Some(v1));
    assert_eq!(before.matches.len(), 10);

    // 3. Kill a retrain after it wrote its encodings, before it switched.
    let events = run_until_fault(
        heatseek()
            .arg("retrain")
            .arg("--data")
            .arg(&data)
            .args(["--json", "--words", "8"]),
        "retrain.encoded",
    );
    assert!(events
        .iter()
        .any(|e| e["event"] == "retrain" && e["step"] == "encoded"));
    assert!(events.iter().all(|e| e["step"] != "switched"));
    {
        let library = check_consistent_allowing_retrain(&data, &files);
        assert_eq!(
            library.vocabulary().unwrap().version,
            v1,
            "old vocabulary current"
        );
        assert_eq!(
            library.similar(probe, Method::Ssbof, 10, None).unwrap(),
            before
        );
    }

    // 4. The interrupted retrain is a task: the next worker start runs it
    // again, and then the new vocabulary is current everywhere.
    let out = ingest().output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let library = check_consistent(&data, &files);
    let current = library.vocabulary().unwrap();
    assert!(current.version > v1);
    assert_eq!(current.vocabulary.words(), 8);
    let after = library.similar(probe, Method::Ssbof, 10, None).unwrap();
    assert_eq!(after.vocabulary, Some(current.version));
}

/// As [`check_consistent`], but the killed retrain's task is still open.
fn check_consistent_allowing_retrain(
    data: &Path,
    files: &BTreeMap<String, String>,
) -> Arc<Library> {
    let library = open_library(data);
    let open = library.store().unfinished_tasks().unwrap();
    assert_eq!(open.len(), 1);
    assert_eq!(open[0].kind.name(), "retrain");
    assert_eq!(open[0].status, TaskStatus::Processing);
    assert_eq!(library.len(), files.len());
    let v = library.store().current_vocabulary().unwrap().unwrap();
    for id in library.ids() {
        let e = library.store().encoding(v, id).unwrap().unwrap();
        assert_eq!(
            library.vector(id, Method::Ssbof).unwrap(),
            normalize_bag(&e.ssbof, library.ranking().bag_normalization)
        );
    }
    library
}

/// Runs the command, reading its JSON events and its stderr, and kills it
/// (SIGKILL) as soon as it reports reaching fault point `point`; returns
/// the events seen.
fn run_until_fault(cmd: &mut Command, point: &str) -> Vec<Value> {
    let mut child = cmd
        .env("HEATSEEK_TEST_FAULT", point)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    let events = std::thread::spawn(move || {
        out.lines()
            .map_while(Result::ok)
            .map(|l| serde_json::from_str::<Value>(&l).unwrap())
            .collect::<Vec<_>>()
    });
    let want = format!("fault point {point} reached");
    let mut reached = false;
    for line in BufReader::new(child.stderr.take().unwrap()).lines() {
        if line.unwrap().contains(&want) {
            reached = true;
            break;
        }
    }
    assert!(reached, "the process ended before fault point {point}");
    child.kill().unwrap();
    child.wait().unwrap();
    events.join().unwrap()
}

#[test]
fn sigkill_in_the_commit_window_loses_nothing_and_stores_nothing_twice() {
    BACKEND.with(|cell| *cell.borrow_mut() = Backend { url: String::new() });
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    std::fs::create_dir(&models).unwrap();
    let files: BTreeMap<String, String> = write_library(&models).into_iter().take(6).collect();
    for entry in std::fs::read_dir(&models).unwrap() {
        let p = entry.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if !files.contains_key(&name) {
            std::fs::remove_file(p).unwrap();
        }
    }
    // Killed right before the commit (computed, nothing written), and
    // right after it (written and acknowledged by the store, not yet in the
    // process's index nor reported).
    for (point, recorded) in [("commit.before", false), ("commit.stored", true)] {
        let data = dir.path().join(point);
        let ingest = || {
            let mut c = heatseek();
            c.arg("ingest").arg(&models).arg("--data").arg(&data).args([
                "--json",
                "--workers",
                "1",
            ]);
            c
        };
        let events = run_until_fault(&mut ingest(), point);
        let acknowledged = of_kind(&events, "enqueued");
        assert_eq!(acknowledged.len(), files.len(), "{point}: all acknowledged");
        let (in_window, stored_before) = {
            let store = open_library(&data).store().clone();
            let processing = store.unfinished_tasks().unwrap();
            let stored = store.shapes(None, 100).unwrap().len();
            let window = if recorded {
                // the one task finished: its shape is stored
                let done = store.tasks(Some(TaskStatus::Succeeded), None, 10).unwrap();
                assert_eq!(done.len(), 1, "{point}");
                done[0].id
            } else {
                let p: Vec<_> = processing
                    .iter()
                    .filter(|t| t.status == TaskStatus::Processing)
                    .collect();
                assert_eq!(p.len(), 1, "{point}: one task in its commit window");
                p[0].id
            };
            (window, stored)
        };
        assert_eq!(stored_before, recorded as usize, "{point}");
        let out = ingest().output().unwrap();
        assert!(
            out.status.success(),
            "{point}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let library = check_consistent(&data, &files);
        let task = library.store().task(in_window).unwrap().unwrap();
        assert_eq!(
            task.status,
            TaskStatus::Succeeded,
            "{point}: {:?}",
            task.error
        );
        if recorded {
            assert_eq!(task.attempts, 1, "{point}: recorded once, not run again");
        } else {
            assert!(task.attempts >= 2, "{point}: ran again");
        }
    }
}
