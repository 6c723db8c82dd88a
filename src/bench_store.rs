//! `heatseek bench store`: figures of the store and the library.
//!
//! ```text
//! heatseek bench store --data DIR [--json]          an existing store
//! heatseek bench store --synthetic 100000 [--json]  a fresh store of synthetic shapes
//! heatseek bench store --synthetic 100000 --store-url postgres://…   the same in an empty PostgreSQL database
//! heatseek bench store --synthetic 1000000 --keep DIR [--write-only]  leave the store for `heatseek serve --data DIR`
//! ```
//! Synthetic shapes are drawn around clusters (about 25 a cluster, a
//! benchmark class's size), so that neighbourhood radii and the index see
//! the structure of a real library rather than uniform noise.
//! Reports the encoded size of each shape's values (record, summary,
//! encoding) as a distribution and by mesh size, the rate at which shapes are
//! re-encoded from their summaries under a vocabulary (what a retrain does
//! per shape), and the time to load the in-memory indexes from disk.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use heatseek_descriptor::{PointSet, ShapeSummary, SigmaRule, Vocabulary, VocabularyParams};
use heatseek_ingest::{reencode, Library, Method};
use heatseek_mesh::{MeshStats, RepairReport};
use heatseek_spectral::rng::SplitMix64;
use heatseek_store::{
    BenchShape, Encoding, ExtrinsicDescriptor, PgStore, ShapeRecord, SledStore, SpectrumInfo,
    Store, VocabularyRecord,
};
use rayon::prelude::*;
use serde_json::json;

use crate::config::Config;

#[derive(clap::Args)]
pub struct StoreArgs {
    /// An existing store.
    #[arg(long, conflicts_with = "synthetic")]
    data: Option<PathBuf>,
    /// Build a fresh store of this many synthetic shapes (in a temporary
    /// folder) and measure it.
    #[arg(long)]
    synthetic: Option<usize>,
    /// With --synthetic: write the shapes into this (empty) PostgreSQL
    /// database instead of a temporary sled store; the figures that read
    /// sled's files (record sizes, disk) are left out.
    #[arg(long, requires = "synthetic")]
    store_url: Option<String>,
    /// With --synthetic: write the sled store into this (new) folder and
    /// keep it, for `heatseek serve --data DIR`.
    #[arg(long, requires = "synthetic", conflicts_with = "store_url")]
    keep: Option<PathBuf>,
    /// Write the synthetic store and stop (no measurements).
    #[arg(long, requires = "synthetic")]
    write_only: bool,
    /// Words of the synthetic vocabulary.
    #[arg(long, default_value_t = 48)]
    words: usize,
    /// Repetitions (medians are reported).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Also run a full retrain (train, re-encode every shape, write, switch)
    /// on the store and time it.
    #[arg(long)]
    retrain: bool,
    #[arg(long)]
    json: bool,
}

/// Uniform on [0, 1).
fn unit(rng: &mut SplitMix64) -> f64 {
    (rng.uniform_pm1() + 1.0) / 2.0
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn percentile(sorted: &[usize], p: f64) -> usize {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

pub fn run(args: &StoreArgs) -> anyhow::Result<ExitCode> {
    let config = Config::load(None)?;
    if let (Some(url), Some(n)) = (&args.store_url, args.synthetic) {
        let store = Arc::new(PgStore::open(url, config.store.clone())?);
        anyhow::ensure!(
            store.shape_count()? == 0,
            "the database at --store-url already holds shapes; give an empty one"
        );
        let t = Instant::now();
        synthesize(
            &*store,
            &|b| Ok(store.bench_import(b)?),
            n,
            args.words,
            &config,
        )?;
        eprintln!(
            "wrote {n} synthetic shapes into PostgreSQL in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        if args.write_only {
            return Ok(ExitCode::SUCCESS);
        }
        let mut report = serde_json::Map::new();
        return measure(args, &config, store, &mut report);
    }
    let tmp;
    let path = match (&args.data, args.synthetic) {
        (Some(d), _) => d.clone(),
        (None, Some(n)) => {
            let p = match &args.keep {
                Some(dir) => {
                    anyhow::ensure!(
                        !dir.exists() || std::fs::read_dir(dir)?.next().is_none(),
                        "--keep {}: give a new or empty folder",
                        dir.display()
                    );
                    dir.clone()
                }
                None => {
                    tmp = tempfile::tempdir_in(".")?;
                    tmp.path().join("store")
                }
            };
            let t = Instant::now();
            let store = SledStore::open(&p, config.store.clone())?;
            synthesize(
                &store,
                &|b| Ok(store.bench_import(b)?),
                n,
                args.words,
                &config,
            )?;
            store.flush()?;
            drop(store);
            eprintln!(
                "wrote {n} synthetic shapes in {:.1} s",
                t.elapsed().as_secs_f64()
            );
            if args.write_only {
                return Ok(ExitCode::SUCCESS);
            }
            p
        }
        (None, None) => anyhow::bail!("give --data DIR or --synthetic N"),
    };
    let store = Arc::new(SledStore::open(&path, config.store.clone())?);
    let mut report = serde_json::Map::new();

    // Sizes.
    let mut sizes = Vec::new();
    store.scan_shapes(&mut |r| {
        sizes.push((r.stats.vertices, r.id));
        Ok(())
    })?;
    anyhow::ensure!(!sizes.is_empty(), "the store holds no shapes");
    let mut totals = Vec::new();
    let mut rows = Vec::new();
    for &(v, id) in &sizes {
        let s = store.record_size(id)?.expect("listed");
        totals.push(s.total());
        rows.push((v, s));
    }
    let mut sorted = totals.clone();
    sorted.sort();
    let kib = |b: usize| b as f64 / 1024.0;
    println!("## Record sizes ({} shapes)", sizes.len());
    println!(
        "total per shape (record + summary + encoding): min {:.1} KiB, median {:.1}, p90 {:.1}, max {:.1} KiB",
        kib(sorted[0]),
        kib(percentile(&sorted, 0.5)),
        kib(percentile(&sorted, 0.9)),
        kib(*sorted.last().unwrap())
    );
    println!("| vertices | shapes | record KiB | summary KiB | encoding KiB | total KiB (median) | max KiB |");
    println!("|---|---|---|---|---|---|---|");
    let bins = [
        (0, 10_000),
        (10_000, 30_000),
        (30_000, 60_000),
        (60_000, usize::MAX),
    ];
    let mut by_bin = Vec::new();
    for (lo, hi) in bins {
        let mut sel: Vec<_> = rows.iter().filter(|(v, _)| *v >= lo && *v < hi).collect();
        if sel.is_empty() {
            continue;
        }
        sel.sort_by_key(|(_, s)| s.total());
        let m = sel[sel.len() / 2].1;
        let max = sel.last().unwrap().1.total();
        let label = if hi == usize::MAX {
            format!("≥ {lo}")
        } else {
            format!("{lo}–{hi}")
        };
        println!(
            "| {label} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
            sel.len(),
            kib(m.record),
            kib(m.summary),
            kib(m.encoding),
            kib(m.total()),
            kib(max)
        );
        by_bin.push(json!({"vertices": label, "shapes": sel.len(), "median_bytes": m.total(), "max_bytes": max}));
    }
    report.insert(
        "sizes".into(),
        json!({"min": sorted[0], "median": percentile(&sorted, 0.5),
        "p90": percentile(&sorted, 0.9), "max": sorted.last(), "by_vertices": by_bin}),
    );
    println!(
        "on disk: {:.1} MiB",
        store.size_on_disk()? as f64 / (1 << 20) as f64
    );
    measure(args, &config, store, &mut report)
}

/// Index load, re-encoding rate, retrain and search latency of a store.
fn measure(
    args: &StoreArgs,
    config: &Config,
    dyn_store: Arc<dyn Store>,
    report: &mut serde_json::Map<String, serde_json::Value>,
) -> anyhow::Result<ExitCode> {
    let store = &dyn_store;
    let mut sizes = Vec::new();
    store.scan_shapes(&mut |r| {
        sizes.push((r.stats.vertices, r.id));
        Ok(())
    })?;

    // Index load.
    let mut loads = Vec::new();
    let mut stats = None;
    for _ in 0..args.repeat.max(1) {
        let t = Instant::now();
        let lib = Library::open_with(
            dyn_store.clone(),
            config.pipeline.clone(),
            config.vocabulary.clone(),
            config.ranking.clone(),
        )?;
        loads.push(t.elapsed().as_secs_f64());
        stats = Some(lib.stats());
    }
    let stats = stats.unwrap();
    let load = median(&mut loads);
    println!(
        "\n## Index load\n{} shapes, vocabulary {:?}: {:.3} s (median of {}), {:.1} MiB of index",
        stats.shapes,
        stats.vocabulary,
        load,
        loads.len(),
        stats.index_bytes as f64 / (1 << 20) as f64
    );
    report.insert("load_s".into(), json!(load));
    report.insert("index_bytes".into(), json!(stats.index_bytes));

    // Re-encoding from summaries (in memory: the CPU cost a retrain pays per
    // shape, apart from reading and writing the store).
    let vocab = match store.current_vocabulary()? {
        Some(v) => store.vocabulary(v)?.expect("current"),
        None => anyhow::bail!("the store has no vocabulary; run `heatseek retrain` first"),
    };
    let mut summaries = Vec::new();
    // (A synthetic store's tiny placeholder summaries are left out.)
    store.scan_summaries(&mut |_, s| {
        if s.len() > 1 {
            summaries.push(s);
        }
        Ok(())
    })?;
    let threads = rayon::current_num_threads();
    for (label, parallel) in [("1 thread", false), ("all threads", true)] {
        let mut rates = Vec::new();
        for _ in 0..args.repeat.max(1) {
            let t = Instant::now();
            let n = if parallel {
                summaries
                    .par_iter()
                    .map(|s| reencode(s, &vocab.vocabulary, vocab.ssbof_time).map(|_| 1usize))
                    .sum::<Result<usize, _>>()?
            } else {
                summaries
                    .iter()
                    .map(|s| reencode(s, &vocab.vocabulary, vocab.ssbof_time).map(|_| 1usize))
                    .sum::<Result<usize, _>>()?
            };
            rates.push(n as f64 / t.elapsed().as_secs_f64());
        }
        let rate = median(&mut rates);
        let words = vocab.vocabulary.words();
        let k_median = {
            let mut k: Vec<f64> = summaries
                .iter()
                .map(|s| s.eigenvalues.len() as f64)
                .collect();
            median(&mut k)
        };
        println!(
            "re-encode at V = {words} ({label}{}): {:.0} shapes/s (median of {}; S = {}, median k' = {k_median})",
            if parallel { format!(", {threads}") } else { String::new() },
            rate,
            rates.len(),
            summaries[0].len(),
        );
        report.insert(
            format!(
                "reencode_per_s_{}",
                if parallel { "parallel" } else { "serial" }
            ),
            json!(rate),
        );
    }
    if args.retrain {
        let lib = Library::open_with(
            dyn_store.clone(),
            config.pipeline.clone(),
            config.vocabulary.clone(),
            config.ranking.clone(),
        )?;
        let mut marks = Vec::new();
        let t = Instant::now();
        let v = lib.retrain_with_hook(&Default::default(), &mut |step| {
            marks.push((step.to_string(), t.elapsed().as_secs_f64()))
        })?;
        let total = t.elapsed().as_secs_f64();
        let at = |name: &str| marks.iter().find(|m| m.0 == name).map_or(0.0, |m| m.1);
        let encode = at("encoded") - at("trained");
        println!(
            "retrain of {} shapes: train {:.2} s, re-encode + write {:.2} s ({:.0} shapes/s), switch {:.2} s, total {:.2} s → vocabulary {}",
            lib.len(),
            at("trained"),
            encode,
            lib.len() as f64 / encode.max(1e-9),
            at("switched") - at("encoded"),
            total,
            v.version
        );
        report.insert(
            "retrain_reencode_per_s".into(),
            json!(lib.len() as f64 / encode.max(1e-9)),
        );
    }
    // Search latency, the paper's comparison (raw bags, no expansion) and
    // the configured `[ranking]` side by side on the same index: median of
    // 21 similar-by-id queries, k = 10.
    let ids: Vec<u64> = sizes
        .iter()
        .step_by((sizes.len() / 21).max(1))
        .map(|s| s.1)
        .take(21)
        .collect();
    for (label, ranking) in [
        ("paper", heatseek_ingest::RankingParams::paper()),
        ("configured", config.ranking.clone()),
    ] {
        let lib = Library::open_with(
            dyn_store.clone(),
            config.pipeline.clone(),
            config.vocabulary.clone(),
            ranking.clone(),
        )?;
        if lib.vocabulary().is_none() {
            break;
        }
        for method in [Method::Ssbof, Method::Bof] {
            let mut ms = Vec::with_capacity(ids.len());
            for &id in &ids {
                let t = Instant::now();
                let r = lib.similar(id, method, 10, None)?;
                ms.push(t.elapsed().as_secs_f64() * 1e3);
                anyhow::ensure!(!r.matches.is_empty() || lib.len() == 1);
            }
            ms.sort_by(f64::total_cmp);
            let median = ms[ms.len() / 2];
            println!(
                "similar({}, k = 10) over {} shapes, {label} ranking {:?}/{}/{}: median {:.2} ms of {}",
                method.name(),
                lib.len(),
                ranking.bag_normalization,
                ranking.query_expansion,
                ranking.neighbourhood,
                median,
                ms.len()
            );
            report.insert(
                format!("similar_{}_{label}_median_ms", method.name()),
                json!(median),
            );
        }
    }
    if args.json {
        println!("{}", serde_json::Value::Object(report.clone()));
    }
    Ok(ExitCode::SUCCESS)
}

/// A store of `n` shapes with realistic records and encodings (random
/// vectors of the real lengths) and small summaries (the load does not read
/// them; re-encoding cost depends on S and k', set to the defaults).
fn synthesize(
    store: &dyn Store,
    import: &dyn Fn(&[BenchShape]) -> anyhow::Result<()>,
    n: usize,
    words: usize,
    config: &Config,
) -> anyhow::Result<()> {
    let sig = config.pipeline.signature.clone();
    let d = sig.dim();
    let mut rng = SplitMix64::new(7);
    let v = store.next_vocabulary_version()?;
    let centers: Vec<f64> = (0..words * d).map(|_| unit(&mut rng)).collect();
    store.put_vocabulary(&VocabularyRecord {
        version: v,
        vocabulary: Vocabulary {
            centers: PointSet {
                dim: d,
                data: centers,
            },
            sigma: 0.1,
            sigma_rule: SigmaRule::ClusterSize,
            signature: sig.clone(),
            training_points: 0,
            inertia: 0.0,
        },
        params: VocabularyParams {
            words,
            ..VocabularyParams::default()
        },
        ssbof_time: config.pipeline.ssbof_time,
        trained_on: n as u64,
        created_ms: heatseek_store::now_ms(),
        train_ms: 0.0,
    })?;
    store.set_current_vocabulary(v)?;
    let (s, k) = (config.pipeline.summary.points, 150);
    let summary_of = |rng: &mut SplitMix64| ShapeSummary {
        signature: sig.clone(),
        areas: (0..s).map(|_| unit(rng) as f32 / s as f32).collect(),
        descriptors: (0..s * d).map(|_| unit(rng) as f32).collect(),
        eigenvalues: (0..k).map(|j| j as f64 * 1e-3).collect(),
        spectral: (0..s * k).map(|_| unit(rng) as f32 - 0.5).collect(),
    };
    // Full-size summaries for a few hundred shapes (what the re-encoding
    // rate is measured on), tiny ones for the rest to keep the disk small.
    let tiny = ShapeSummary {
        signature: sig.clone(),
        areas: vec![1.0],
        descriptors: vec![0.5; d],
        eigenvalues: vec![0.0],
        spectral: vec![1.0],
    };
    // Clusters of about 25 shapes (a benchmark class): a centre bag with a
    // few dominant words and a centre spectrum; each member varies around
    // its centre. SS-BoF entries follow the centre's word pairs.
    let members = 25;
    let clusters = n.div_ceil(members).max(1);
    let dna = config.pipeline.shape_dna;
    let bof_centres: Vec<f32> = (0..clusters * words)
        .map(|_| (unit(&mut rng) as f32).powi(3))
        .collect();
    let dna_centres: Vec<f32> = (0..clusters)
        .flat_map(|_| {
            let stretch = 1.0 + 0.3 * unit(&mut rng) as f32;
            (0..dna).map(move |i| (i + 1) as f32 * stretch)
        })
        .collect();
    // Extrinsic descriptors (Fourier magnitudes of depth views): a centre
    // per cluster, decaying with the coefficient, each member varying
    // around it.
    let ext = heatseek_ingest::EXTRINSIC_VALUES;
    let ext_centres: Vec<f32> = (0..clusters * ext)
        .map(|i| unit(&mut rng) as f32 / (1 + i % 45) as f32)
        .collect();
    let mut batch = Vec::with_capacity(1000);
    for id in 1..=n as u64 {
        let c = (id as usize - 1) % clusters;
        let record = ShapeRecord {
            id,
            name: format!("synthetic-{id:06}"),
            file_name: Some(format!("synthetic-{id:06}.obj")),
            format: "obj".into(),
            content_hash: format!("{:064x}", rng.next_u64()),
            upload_bytes: 1 << 20,
            upload_kept: false,
            created_ms: heatseek_store::now_ms(),
            collection: None,
            digest: None,
            resolution: None,
            eigen_attempts: 1,
            stats: MeshStats {
                vertices: 50_000,
                faces: 100_000,
                components: 1,
                boundary_edges: 0,
                non_manifold_edges: 0,
                area: 1.0,
                bbox_min: [0.0; 3],
                bbox_max: [1.0; 3],
                diagonal: 3f64.sqrt(),
            },
            repair: RepairReport::default(),
            spectrum: SpectrumInfo {
                eigenpairs: 200,
                lambda_max: 1.0,
                residual: 1e-12,
                verified: true,
            },
            shape_dna: dna_centres[c * dna..(c + 1) * dna]
                .iter()
                .map(|&x| x * (1.0 + 0.02 * rng.uniform_pm1() as f32))
                .collect(),
        };
        let bof: Vec<f32> = bof_centres[c * words..(c + 1) * words]
            .iter()
            .map(|&x| x * (0.35 * rng.uniform_pm1() as f32).exp())
            .collect();
        let mut ssbof = Vec::with_capacity(words * (words + 1) / 2);
        for i in 0..words {
            for j in i..words {
                ssbof.push((bof[i] * bof[j]).sqrt() * (1.0 + 0.2 * rng.uniform_pm1() as f32));
            }
        }
        let encoding = Encoding { bof, ssbof };
        let summary = if id <= 500 {
            summary_of(&mut rng)
        } else {
            tiny.clone()
        };
        let extrinsic = ExtrinsicDescriptor {
            kind: heatseek_ingest::EXTRINSIC_KIND.to_string(),
            values: ext_centres[c * ext..(c + 1) * ext]
                .iter()
                .map(|&x| x * (0.25 * rng.uniform_pm1() as f32).exp())
                .collect(),
        };
        batch.push((record, summary, Some((v, encoding)), Some(extrinsic)));
        if batch.len() == 1000 {
            import(&batch)?;
            batch.clear();
        }
    }
    import(&batch)?;
    Ok(())
}
