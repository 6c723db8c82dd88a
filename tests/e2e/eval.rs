//! End-to-end: build a small benchmark from generated pose folders with the
//! real binary, then evaluate it: the report, its JSON, the ROC plots and
//! the per-query CSV are written, and the ranking is far better than chance.

use crate::common::succeeds;
use std::process::Command;

use heatseek_mesh::shapes::{bent, capsule, ellipsoid, rotation, torus, transformed};
use heatseek_mesh::write;
use serde_json::Value;

fn heatseek() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_heatseek"));
    c.env("HEATSEEK_PIPELINE__EIGENPAIRS", "120")
        .env("HEATSEEK_VOCABULARY__WORDS", "24")
        .env("HEATSEEK_LOG", "warn");
    c
}

#[test]
fn make_benchmark_then_evaluate_it() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("base");
    for (class, poses) in [
        (
            "capsule",
            [f64::INFINITY, 3.0, 1.8].map(|r| bent(&capsule(0.3, 1.6, 2), r)),
        ),
        (
            "torus",
            [0.0, 1.0, 2.0].map(|a| {
                transformed(
                    &bent(&torus(1.0, 0.3, 40, 12), 4.0 + 3.0 * a),
                    rotation([1.0, 0.0, 0.0], a),
                    1.0,
                    [0.0; 3],
                )
            }),
        ),
        (
            "ellipsoid",
            [0.0, 1.0, 2.0].map(|a| {
                transformed(
                    &ellipsoid(1.0, 0.6, 0.35, 3),
                    rotation([0.0, 1.0, 1.0], a),
                    1.0 + a,
                    [0.0; 3],
                )
            }),
        ),
    ] {
        std::fs::create_dir_all(base.join(class)).unwrap();
        for (i, m) in poses.iter().enumerate() {
            std::fs::write(
                base.join(class).join(format!("{class}{i}.off")),
                write::off(m),
            )
            .unwrap();
        }
    }
    let negatives = dir.path().join("negatives");
    std::fs::create_dir_all(&negatives).unwrap();
    std::fs::write(
        negatives.join("knot.obj"),
        write::obj(&torus(1.0, 0.6, 30, 14)),
    )
    .unwrap();
    let bench = dir.path().join("bench");
    succeeds(
        heatseek()
            .args(["eval", "--make-benchmark"])
            .arg(&base)
            .arg("--negatives")
            .arg(&negatives)
            .arg("--out")
            .arg(&bench)
            .args(["--strengths", "1"]),
    );
    let labels = std::fs::read_to_string(bench.join("labels.tsv")).unwrap();
    // 9 poses, 6 transformations at one strength for 3 classes, 1 negative.
    assert_eq!(labels.lines().count(), 1 + 9 + 18 + 1, "{labels}");

    let report = dir.path().join("report");
    succeeds(
        heatseek()
            .arg("eval")
            .arg(&bench)
            .arg("--out")
            .arg(&report)
            .args(["--jobs", "2", "--distances"]),
    );
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    for title in [
        "| SS-BoF |",
        "| BoF |",
        "| Shape DNA |",
        "| All |",
        "| null |",
        "| isometry |",
        "| partiality |",
    ] {
        assert!(md.contains(title), "{title} missing:\n{md}");
    }
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(json["shapes"], 28);
    for method in ["ssbof", "bof", "shapedna"] {
        let rows = json["methods"][method].as_array().unwrap();
        let all = rows.iter().find(|r| r["transformation"] == "All").unwrap();
        assert_eq!(all["queries"], 27);
        for r in rows {
            for k in ["eer", "fpr_at_fnr_1", "map", "nearest_neighbour"] {
                let v = r[k].as_f64().unwrap();
                assert!((0.0..=1.0).contains(&v), "{method} {k} = {v}");
            }
        }
        // Three classes of nine: chance gives mAP ≈ 0.3 and EER ≈ 50%.
        assert!(all["map"].as_f64().unwrap() > 0.6, "{method}: {all}");
        assert!(all["eer"].as_f64().unwrap() < 0.3, "{method}: {all}");
        let png = std::fs::read(report.join(format!("roc_{method}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(report.join(format!("roc_{method}.svg"))).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("All"),
            "legend in the SVG"
        );
    }
    let csv = std::fs::read_to_string(report.join("ranks.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 27);
    // The distance matrices: 28 × 28, zero on the diagonal, symmetric for
    // Shape DNA (no query expansion), and ranking as ranks.csv says.
    for method in ["ssbof", "shapedna"] {
        let text = std::fs::read_to_string(report.join(format!("distances_{method}.tsv"))).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
        assert_eq!(header.len(), 29);
        let m: Vec<(String, Vec<f64>)> = lines
            .map(|l| {
                let mut cols = l.split('\t');
                let file = cols.next().unwrap().to_string();
                (file, cols.map(|c| c.parse().unwrap()).collect())
            })
            .collect();
        assert_eq!(m.len(), 28);
        for (i, (file, row)) in m.iter().enumerate() {
            assert_eq!(file, header[i + 1]);
            assert_eq!(row.len(), 28);
            assert_eq!(row[i], 0.0);
            assert!(row.iter().all(|d| d.is_finite() && *d >= 0.0));
            if method == "shapedna" {
                for (j, d) in row.iter().enumerate() {
                    assert!((d - m[j].1[i]).abs() <= 1e-9 * d.max(1.0), "{file} {j}");
                }
            }
        }
        for line in csv.lines().skip(1).filter(|l| l.starts_with(method)) {
            let cols: Vec<&str> = line.split(',').collect();
            let q = header.iter().position(|h| *h == cols[1]).unwrap() - 1;
            let nearest = header.iter().position(|h| *h == cols[8]).unwrap() - 1;
            let row = &m[q].1;
            let min = (0..28)
                .filter(|&j| j != q)
                .map(|j| row[j])
                .fold(f64::INFINITY, f64::min);
            assert_eq!(row[nearest], min, "{line}");
        }
    }

    // Halves: disjoint classes that together make the whole benchmark, the
    // store reused (nothing ingested again). Half 1 retrains on its own
    // shapes; half 2 is ranked under that vocabulary, which never saw it.
    let mut shapes = 0;
    let mut classes = Vec::new();
    let mut vocabulary = Vec::new();
    for half in ["1", "2"] {
        let out_dir = dir.path().join(format!("half{half}"));
        succeeds(
            heatseek()
                .arg("eval")
                .arg(&bench)
                .arg("--out")
                .arg(&out_dir)
                .arg("--data")
                .arg(report.join("store"))
                .args(["--half", half, "--methods", "ssbof"])
                .args(if half == "1" { &["--retrain"][..] } else { &[] }),
        );
        let json: Value =
            serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(json["half"], half.parse::<u64>().unwrap());
        shapes += json["shapes"].as_u64().unwrap();
        vocabulary.push((
            json["vocabulary"].as_u64().unwrap(),
            json["vocabulary_trained_on"].as_u64().unwrap(),
            json["distinct_shapes"].as_u64().unwrap(),
        ));
        let csv = std::fs::read_to_string(out_dir.join("ranks.csv")).unwrap();
        let mut c: Vec<String> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().to_string())
            .collect();
        c.sort();
        c.dedup();
        assert!(!c.is_empty());
        classes.push(c);
    }
    assert_eq!(shapes, 28, "the halves partition the labelled files");
    assert_eq!(
        vocabulary[0].0, vocabulary[1].0,
        "half 2 reuses half 1's words"
    );
    assert_eq!(
        vocabulary[0].1, vocabulary[0].2,
        "trained on half 1's shapes only: {vocabulary:?}"
    );
    assert!(vocabulary[1].2 > 0 && vocabulary[0].1 + vocabulary[1].2 <= 28);
    assert!(
        classes[0].iter().all(|c| !classes[1].contains(c)),
        "{classes:?}"
    );
}
