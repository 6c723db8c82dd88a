//! End-to-end: the command line. Bulk ingest of a folder (a glTF with an
//! external buffer in a subfolder, a broken file that must not stop the
//! run), `search` offline and through a server (the same answer), and
//! `ingest --server` (duplicates skipped).

use std::path::Path;
use std::process::Command;

use crate::common::{get, succeeds, Server};
use heatseek_mesh::shapes::{bent, capsule, ellipsoid, rotation, torus, transformed};
use heatseek_mesh::write::{self, GltfOptions};
use serde_json::Value;

fn heatseek() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_heatseek"));
    c.env("HEATSEEK_PIPELINE__EIGENPAIRS", "120")
        .env("HEATSEEK_LOG", "warn");
    c
}

fn events(stdout: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

fn write_models(dir: &Path, offset: usize) {
    std::fs::create_dir_all(dir.join("tori")).unwrap();
    for i in 0..4 {
        let f = (i + offset) as f64;
        let c = transformed(
            &bent(&capsule(0.3, 1.6, 2), 1.5 + f),
            rotation([1.0, f, 0.0], f),
            1.0 + f,
            [0.0; 3],
        );
        std::fs::write(dir.join(format!("capsule-{f}.obj")), write::obj(&c)).unwrap();
        let e = transformed(
            &ellipsoid(1.0, 0.6, 0.35, 3),
            rotation([0.0, 1.0, f], f),
            0.5 + f,
            [f; 3],
        );
        std::fs::write(
            dir.join(format!("ellipsoid-{f}.stl")),
            write::stl_binary(&e),
        )
        .unwrap();
        let t = transformed(
            &torus(1.0, 0.3, 40, 12),
            rotation([f, 1.0, 0.0], f),
            0.3 + f,
            [0.0; 3],
        );
        if i == 0 {
            // A .gltf whose buffer is a separate file next to it.
            let (json, bin) = write::gltf_external(&t, &GltfOptions::default(), "torus.bin");
            std::fs::write(dir.join("tori").join(format!("torus-{f}.gltf")), json).unwrap();
            std::fs::write(dir.join("tori").join("torus.bin"), bin).unwrap();
        } else {
            std::fs::write(
                dir.join("tori").join(format!("torus-{f}.glb")),
                write::glb(&t, &GltfOptions::default()),
            )
            .unwrap();
        }
    }
}

#[test]
fn bulk_ingest_search_offline_and_through_the_server() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    write_models(&models, 0);
    std::fs::write(models.join("broken.off"), "OFF\n3 1 0\n0 0 0\n").unwrap();
    std::fs::write(models.join("notes.txt"), "not a model").unwrap();
    let data = dir.path().join("data");

    // Offline bulk ingest: one bad file fails, the rest goes in, a
    // vocabulary is trained at the end, the exit code says something failed.
    let out = heatseek()
        .arg("ingest")
        .arg(&models)
        .arg("--data")
        .arg(&data)
        .args(["--json", "--jobs", "2", "--collection-from-folder"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ev = events(&out.stdout);
    let done = ev.iter().find(|e| e["event"] == "done").unwrap();
    assert_eq!(done["succeeded"], 12, "{done}");
    assert_eq!(done["failed"], 1);
    assert_eq!(done["shapes"], 12);
    assert!(done["vocabulary"].is_u64());
    let failed: Vec<&Value> = ev.iter().filter(|e| e["event"] == "failed").collect();
    assert_eq!(failed[0]["name"], "broken.off");
    assert_eq!(failed[0]["error"]["code"], "truncated_file");
    assert!(ev
        .iter()
        .any(|e| e["event"] == "succeeded" && e["name"] == "tori/torus-0.gltf"));

    // Run again: everything is already there.
    let again = heatseek()
        .arg("ingest")
        .arg(&models)
        .arg("--data")
        .arg(&data)
        .arg("--json")
        .output()
        .unwrap();
    let ev = events(&again.stdout);
    let done = ev.iter().find(|e| e["event"] == "done").unwrap();
    assert_eq!(
        done["enqueued"], 1,
        "only the broken file is tried again: {done}"
    );
    assert_eq!(done["skipped"], 12);

    // Offline search, as a table and as JSON.
    let query = dir.path().join("query.off");
    let q = transformed(
        &bent(&capsule(0.3, 1.6, 3), 2.7),
        rotation([0.0, 0.0, 1.0], 1.0),
        4.0,
        [0.0; 3],
    );
    std::fs::write(&query, write::off(&q)).unwrap();
    let table = succeeds(
        heatseek()
            .arg("search")
            .arg(&query)
            .arg("--data")
            .arg(&data)
            .args(["--k", "3"]),
    );
    let text = String::from_utf8(table.stdout).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.contains("capsule-")).count(),
        3,
        "{text}"
    );
    let offline = heatseek()
        .arg("search")
        .arg(&query)
        .arg("--data")
        .arg(&data)
        .args(["--k", "5", "--json"])
        .output()
        .unwrap();
    let offline: Value = serde_json::from_slice(&offline.stdout).unwrap();
    assert_eq!(offline["method"], "ssbof");
    let names: Vec<&str> = offline["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert!(
        names[..3].iter().all(|n| n.starts_with("capsule-")),
        "{names:?}"
    );

    // Through the server: the same answer.
    let server = Server::start(&data, &[]);
    let remote = succeeds(heatseek().arg("search").arg(&query).args([
        "--server",
        &server.base,
        "--k",
        "5",
        "--json",
    ]));
    let remote: Value = serde_json::from_slice(&remote.stdout).unwrap();
    assert_eq!(remote["matches"], offline["matches"]);

    // Ingest through the server: new files go in, known content is skipped.
    let more = dir.path().join("more");
    write_models(&more, 10);
    std::fs::copy(
        models.join("capsule-0.obj"),
        more.join("same-as-capsule-0.obj"),
    )
    .unwrap();
    let out = succeeds(heatseek().arg("ingest").arg(&more).args([
        "--server",
        &server.base,
        "--json",
        "--jobs",
        "2",
    ]));
    let ev = events(&out.stdout);
    let done = ev.iter().find(|e| e["event"] == "done").unwrap();
    assert_eq!(done["succeeded"], 12, "{done}");
    assert_eq!(done["skipped"], 1);
    assert_eq!(get(&server.url("/health")).json()["shapes"], 24);
}

#[test]
fn bulk_ingest_reports_the_same_mesh_in_other_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let (first, second) = (dir.path().join("first"), dir.path().join("second"));
    std::fs::create_dir_all(&first).unwrap();
    std::fs::create_dir_all(&second).unwrap();
    let t = transformed(
        &torus(1.0, 0.3, 30, 12),
        rotation([1.0, 1.0, 0.0], 0.5),
        2.0,
        [0.0; 3],
    );
    std::fs::write(first.join("torus.obj"), write::obj(&t)).unwrap();
    std::fs::write(
        first.join("torus-copy.ply"),
        write::ply(&t, heatseek_mesh::write::PlyEncoding::Ascii, false),
    )
    .unwrap();
    std::fs::write(second.join("torus-again.stl"), write::stl_binary(&t)).unwrap();
    let data = dir.path().join("data");
    // Kept by default, and the summary says which shape it repeats.
    let out = succeeds(
        heatseek()
            .arg("ingest")
            .arg(&first)
            .arg("--data")
            .arg(&data)
            .args(["--jobs", "1", "--no-train"]),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("2 ingested"), "{text}");
    // Files are taken in name order: the PLY is stored first.
    assert!(
        text.contains("duplicate (kept): torus.obj: the same mesh as shape 1"),
        "{text}"
    );
    // Skipped on request: nothing stored, reported as such.
    let out = succeeds(
        heatseek()
            .arg("ingest")
            .arg(&second)
            .arg("--data")
            .arg(&data)
            .args(["--json", "--no-train", "--on-duplicate", "skip"]),
    );
    let ev = events(&out.stdout);
    let dup = ev
        .iter()
        .find(|e| e["event"] == "duplicate")
        .expect("a duplicate event");
    assert_eq!(dup["name"], "torus-again.stl");
    assert!(dup["duplicate_of"].is_u64());
    let done = ev.iter().find(|e| e["event"] == "done").unwrap();
    assert_eq!(
        (done["duplicates_skipped"].as_u64(), done["shapes"].as_u64()),
        (Some(1), Some(2)),
        "{done}"
    );
    assert_eq!(done["succeeded"], 0);
}
