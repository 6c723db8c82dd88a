//! Loads every model of a corpus of real files and tabulates the outcome by
//! source: files, loaded, refused by error code.
//!
//! ```text
//! cargo run --release -p heatseek-mesh --example load_corpus -- MANIFEST.tsv [--files OUT.tsv]
//! ```
//!
//! `MANIFEST.tsv` has a header line and tab-separated columns, among them
//! `source`, `local_path` (relative to the manifest's folder) and `format`;
//! rows whose format is not a model format (`bin` buffers) are skipped.
//! External glTF buffers are read from each file's folder, as bulk ingest
//! does. `--files` writes one line per file: source, path, outcome, code,
//! vertices, faces, milliseconds, message.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use heatseek_mesh::{load_path, Format, LoadOptions};

#[derive(Default)]
struct Row {
    files: usize,
    loaded: usize,
    refused: BTreeMap<String, usize>,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(manifest) = args.first().map(PathBuf::from) else {
        eprintln!("usage: load_corpus MANIFEST.tsv [--files OUT.tsv]");
        std::process::exit(2);
    };
    let files_out = args
        .iter()
        .position(|a| a == "--files")
        .and_then(|i| args.get(i + 1))
        .map(PathBuf::from);
    let root = manifest.parent().unwrap_or(Path::new(".")).to_path_buf();
    let text = std::fs::read_to_string(&manifest).expect("read the manifest");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split('\t').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("the manifest has no `{name}` column"))
    };
    let (c_source, c_path, c_format) = (col("source"), col("local_path"), col("format"));
    let opts = LoadOptions {
        allow_external_buffers: true,
        ..LoadOptions::default()
    };
    let mut rows: BTreeMap<String, Row> = BTreeMap::new();
    let mut out = files_out.map(|p| std::fs::File::create(p).expect("create --files output"));
    for line in lines {
        let f: Vec<&str> = line.split('\t').collect();
        let (Some(source), Some(path), Some(format)) =
            (f.get(c_source), f.get(c_path), f.get(c_format))
        else {
            continue;
        };
        if format.parse::<Format>().is_err() {
            continue;
        }
        let row = rows.entry(source.to_string()).or_default();
        row.files += 1;
        let t = Instant::now();
        let result = load_path(&root.join(path), &opts);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let (outcome, code, v, nf, message) = match &result {
            Ok(m) => {
                row.loaded += 1;
                (
                    "loaded",
                    "",
                    m.mesh.vertices.len(),
                    m.mesh.faces.len(),
                    String::new(),
                )
            }
            Err(e) => {
                *row.refused.entry(e.code().to_string()).or_default() += 1;
                ("refused", e.code(), 0, 0, e.to_string())
            }
        };
        if let Some(o) = &mut out {
            let message: String = message
                .replace(['\t', '\n'], " ")
                .chars()
                .take(300)
                .collect();
            let _ = writeln!(
                o,
                "{source}\t{path}\t{outcome}\t{code}\t{v}\t{nf}\t{ms:.1}\t{message}"
            );
        }
    }
    println!("| source | files | loaded | refused (code: files) |");
    println!("|---|---|---|---|");
    let mut total = Row::default();
    for (source, r) in &rows {
        let refused: Vec<String> = r.refused.iter().map(|(c, n)| format!("{c}: {n}")).collect();
        println!(
            "| {source} | {} | {} | {} |",
            r.files,
            r.loaded,
            refused.join(", ")
        );
        total.files += r.files;
        total.loaded += r.loaded;
        for (c, n) in &r.refused {
            *total.refused.entry(c.clone()).or_default() += n;
        }
    }
    let refused: Vec<String> = total
        .refused
        .iter()
        .map(|(c, n)| format!("{c}: {n}"))
        .collect();
    println!(
        "| **all** | {} | {} ({:.1}%) | {} |",
        total.files,
        total.loaded,
        100.0 * total.loaded as f64 / total.files.max(1) as f64,
        refused.join(", ")
    );
}
