//! End-to-end in a real browser: Debian's `chromium`, headless, driven by
//! `playwright-core` (npm, in `tests/web`) against the real server on
//! loopback with a small generated library. Drops a model on the page, checks
//! the top result and its thumbnail, opens the 3D view (non-blank canvas,
//! then HKS colours), provokes an error and checks its message. Screenshots
//! go to `target/tmp/browser-screenshots/`.
//!
//! Needs `/usr/bin/chromium` (or `CHROMIUM`) and `npm ci --prefix tests/web`;
//! `.ci/run` installs both. Without them this test fails and says so.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{call, Server};
use heatseek_mesh::shapes::{bent, capsule, ellipsoid, rotation, torus, transformed};
use heatseek_mesh::write;

#[test]
fn search_view_and_errors_in_a_real_browser() {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let web = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/web");
    assert!(
        Path::new(&chromium).exists(),
        "the browser test needs chromium at {chromium} (Debian: apt-get install chromium), or CHROMIUM=…"
    );
    assert!(
        web.join("node_modules/playwright-core").exists(),
        "the browser test needs its npm packages: npm ci --prefix tests/web"
    );

    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let c = capsule(0.3, 1.6, 2);
    let t = torus(1.0, 0.3, 40, 12);
    let e = ellipsoid(1.0, 0.6, 0.35, 3);
    for i in 0..3 {
        let f = i as f64;
        for (name, m) in [
            (
                format!("capsule-{i}.obj"),
                transformed(
                    &bent(&c, 1.6 + 2.0 * f),
                    rotation([1.0, f, 0.0], f),
                    1.0 + f,
                    [0.0; 3],
                ),
            ),
            (
                format!("torus-{i}.obj"),
                transformed(&t, rotation([0.0, 1.0, f], f), 1.0 + f, [0.0; 3]),
            ),
            (
                format!("ellipsoid-{i}.obj"),
                transformed(&e, rotation([f, 0.0, 1.0], f), 1.0 + f, [0.0; 3]),
            ),
        ] {
            let a = call(
                "POST",
                &server.url(&format!("/shapes?name={name}&wait=true")),
                Some((&write::obj(&m), "model/obj")),
                &[],
            );
            assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
        }
    }
    let a = call(
        "POST",
        &server.url("/vocabulary/retrain?wait=true"),
        Some((b"{\"words\": 16}", "application/json")),
        &[],
    );
    assert_eq!(a.status, 200);

    let query = dir.path().join("query.off");
    std::fs::write(
        &query,
        write::off(&transformed(
            &bent(&capsule(0.3, 1.6, 3), 2.3),
            rotation([0.0, 1.0, 1.0], 2.0),
            3.0,
            [0.0; 3],
        )),
    )
    .unwrap();
    let broken = dir.path().join("broken.off");
    std::fs::write(&broken, "OFF\n3 1 0\n0 0 0\n").unwrap();
    let out: PathBuf = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-screenshots");

    let run = Command::new("node")
        .arg(web.join("browser.mjs"))
        .env("BASE", &server.base)
        .env("QUERY", &query)
        .env("BROKEN", &broken)
        .env("EXPECT", "capsule")
        .env("OUT", &out)
        .env("CHROMIUM", &chromium)
        .output()
        .expect("node (Debian: apt-get install nodejs npm)");
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(run.status.success(), "browser test failed:\n{log}");
    for shot in ["search.png", "viewer.png", "viewer-hks.png", "error.png"] {
        assert!(out.join(shot).exists(), "{shot} missing:\n{log}");
    }
}
