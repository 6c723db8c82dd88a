//! `heatseek eval --make-benchmark BASE_DIR --out BENCH_DIR [--negatives DIR]
//! [--seed S] [--strengths 1,3,5]`: a SHREC'10-style benchmark built from
//! folders of poses, with `labels.tsv` for `heatseek eval`.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use heatseek_eval::benchmark::{build_benchmark, BenchmarkSpec};

pub fn run(
    base: &Path,
    negatives: Option<&Path>,
    out: Option<&Path>,
    seed: u64,
    strengths: &[u32],
) -> anyhow::Result<ExitCode> {
    let out = out.ok_or_else(|| anyhow::anyhow!("--make-benchmark needs --out BENCH_DIR"))?;
    let spec = BenchmarkSpec {
        seed,
        strengths: strengths.to_vec(),
        ..BenchmarkSpec::default()
    };
    let t = Instant::now();
    let summary = build_benchmark(base, negatives, out, &spec)?;
    println!(
        "benchmark in {}: {} classes, {} files in {:.1} s",
        out.display(),
        summary.classes,
        summary.files,
        t.elapsed().as_secs_f64()
    );
    for (t, n) in &summary.by_transformation {
        println!("  {t}: {n}");
    }
    for w in &summary.warnings {
        eprintln!("warning: {w}");
    }
    println!(
        "next: heatseek eval {} (ingests, then evaluates)",
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
