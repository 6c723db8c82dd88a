//! End-to-end: the real `heatseek inspect` binary on generated files.

use std::process::Command;

use heatseek_mesh::shapes::{icosphere, torus};
use heatseek_mesh::write::{self, GltfOptions};

fn heatseek() -> Command {
    Command::new(env!("CARGO_BIN_EXE_heatseek"))
}

#[test]
fn inspect_reports_every_file_and_fails_only_for_the_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let good_stl = dir.path().join("sphere.stl");
    std::fs::write(&good_stl, write::stl_binary(&icosphere(1.0, 2))).unwrap();
    let good_glb = dir.path().join("torus.glb");
    std::fs::write(
        &good_glb,
        write::glb(&torus(2.0, 0.5, 16, 8), &GltfOptions::default()),
    )
    .unwrap();
    let bad = dir.path().join("broken.off");
    std::fs::write(&bad, "OFF\n3 1 0\n0 0 0\n").unwrap();

    let out = heatseek()
        .arg("inspect")
        .arg("--json")
        .args([&good_stl, &bad, &good_glb])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "a failed file makes the exit code 1"
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "the bad file does not stop the others");
    assert_eq!(lines[0]["ok"], true);
    assert_eq!(lines[0]["format"], "stl");
    assert_eq!(lines[0]["mesh"]["vertices"], 162);
    assert_eq!(lines[0]["input"]["vertices"], 3 * 320);
    assert_eq!(lines[0]["repair"]["welded_vertices"], 3 * 320 - 162);
    assert_eq!(lines[0]["mesh"]["boundary_edges"], 0);
    assert_eq!(lines[1]["ok"], false);
    assert_eq!(lines[1]["error"]["code"], "truncated_file");
    assert_eq!(lines[2]["ok"], true);
    assert_eq!(lines[2]["mesh"]["faces"], 256);

    // Human output, all good: exit code 0.
    let out = heatseek()
        .arg("inspect")
        .args([&good_stl, &good_glb])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("vertices welded"), "{text}");
    assert!(text.contains("2 files, 2 loaded, 0 failed"), "{text}");
}
