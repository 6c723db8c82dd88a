//! `heatseek eval DIR [--labels DIR/labels.tsv] [--methods ssbof,bof,shapedna]
//! [--out REPORT_DIR] [--data STORE]`: the paper's Section 4 on a labelled
//! library. The files are bulk-ingested into the store (those already there
//! are skipped), then every labelled positive is a query through
//! `Library::similar` (the ranking code path of the API) against every other
//! labelled shape; `heatseek_eval::protocol` turns the rankings into the
//! paper's table (EER, FPR at FNR = 1% and 0.1%) plus mAP, NN and tiers.
//!
//! `heatseek eval --make-benchmark BASE_DIR --out BENCH_DIR`: builds a
//! SHREC'10-style benchmark (see `heatseek_eval::benchmark`).
//!
//! Writes to `--out`: `report.md`, `report.json`, `roc_<method>.png` and
//! `.svg`, `ranks.csv`.

use std::collections::{HashMap, HashSet};
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use heatseek_eval::plot::{roc_chart, use_font, Curve};
use heatseek_eval::protocol::{evaluate_with, markdown_table, read_labels, Label, Protocol};
use heatseek_ingest::Method;
use heatseek_store::{content_hash, RetrainTask};
use serde_json::json;

use crate::ingest::{open_library, StoreArgs};

#[derive(clap::Args)]
pub struct Args {
    /// The labelled library (files named in labels.tsv, relative to it).
    #[arg(required_unless_present = "make_benchmark")]
    dir: Option<PathBuf>,
    /// labels.tsv: file, class, transformation, instance[, strength]
    /// (default: DIR/labels.tsv).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Methods to evaluate.
    #[arg(long, value_delimiter = ',', default_value = "ssbof,bof,shapedna")]
    methods: Vec<String>,
    /// Where the report goes (default: DIR/report); with --make-benchmark,
    /// where the benchmark goes.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    store: StoreArgs,
    /// Models processed at once while ingesting (default: one per core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Train a new vocabulary after ingesting even if one exists. With
    /// --half, it learns its words from that half's shapes only (every
    /// stored shape is re-encoded), so a vocabulary trained with --half 1
    /// has never seen half 2.
    #[arg(long)]
    retrain: bool,
    /// Keep the store's vocabulary as it is: no training after the ingest
    /// even where the library has grown past twice the shapes it was
    /// trained on (a benchmark embedded among `bench distractors`).
    #[arg(long, conflicts_with = "retrain")]
    no_train: bool,
    /// TrueType font for the plots (default: DejaVu Sans or Liberation Sans
    /// from the system).
    #[arg(long)]
    font: Option<PathBuf>,
    /// Build a benchmark from BASE_DIR (one folder of poses per class)
    /// instead of evaluating.
    #[arg(long, value_name = "BASE_DIR")]
    make_benchmark: Option<PathBuf>,
    /// With --make-benchmark: a folder of negatives (each its own class).
    #[arg(long)]
    negatives: Option<PathBuf>,
    /// With --make-benchmark: the seed of every transformation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Evaluate one half of the classes only (1 or 2): pose classes and
    /// negatives are split in two by a hash of their names (with
    /// --split-seed), so that parameters can be chosen on one half and
    /// reported on the other.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=2))]
    half: Option<u8>,
    /// The seed of the split into halves.
    #[arg(long, default_value_t = 1)]
    split_seed: u64,
    /// The database of a transformation's row: `paper` (the paper's Sec. 5:
    /// every shape not under that transformation) or `library` (every other
    /// shape, heatseek's first rounds). "All" is the same under both.
    #[arg(long, default_value = "paper")]
    protocol: Protocol,
    /// Also write each method's distance matrix, `distances_<method>.tsv`
    /// (and `distances_<method>_plain.tsv`, the plain distances of the
    /// index's vectors)
    /// in the report folder: a header of the labelled files, then one row
    /// per query file, its distance to every file (0 to itself), for
    /// studies of other rankings outside heatseek.
    #[arg(long)]
    distances: bool,
    /// With --make-benchmark: transformation strengths (1 mild … 5 strong).
    #[arg(long, value_delimiter = ',', default_value = "1,3,5")]
    strengths: Vec<u32>,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    if let Some(base) = &args.make_benchmark {
        return crate::benchmark_cmd::run(
            base,
            args.negatives.as_deref(),
            args.out.as_deref(),
            args.seed,
            &args.strengths,
        );
    }
    let dir = args.dir.clone().expect("clap requires DIR");
    let labels_path = args
        .labels
        .clone()
        .unwrap_or_else(|| dir.join("labels.tsv"));
    let labels = read_labels(
        &std::fs::read_to_string(&labels_path)
            .with_context(|| format!("reading {}", labels_path.display()))?,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", labels_path.display()))?;
    let labels = match args.half {
        None => labels,
        Some(h) => half_of(labels, h, args.split_seed),
    };
    let out = args.out.clone().unwrap_or_else(|| dir.join("report"));
    std::fs::create_dir_all(&out)?;
    let methods: Vec<Method> = args
        .methods
        .iter()
        .map(|m| m.parse().map_err(|e: String| anyhow::anyhow!(e)))
        .collect::<Result<_, _>>()?;
    use_font(args.font.as_deref()).map_err(|e| anyhow::anyhow!(e))?;

    // 1. Ingest (skips what the store holds) with the same bulk ingest.
    let mut store = args.store.clone();
    if store.data.is_none() {
        store.data = Some(out.join("store"));
    }
    let files: Vec<PathBuf> = labels.iter().map(|l| dir.join(&l.file)).collect();
    let half_note = args.half.map_or(String::new(), |h| {
        format!(", half {h} of split {}", args.split_seed)
    });
    let t = Instant::now();
    let ingest = crate::ingest::Args {
        paths: files.clone(),
        store: store.clone(),
        collection: None,
        collection_from_folder: false,
        allow_duplicates: false,
        // A benchmark's shapes are all kept, repeats included (they are
        // its data); the repeats are reported.
        on_duplicate: "keep".into(),
        batch: 32,
        jobs: args.jobs,
        server: None,
        key: None,
        // A retrain on one half happens below, once the half's shapes are
        // known; the ingest's own training would only be replaced.
        no_train: args.no_train || (args.retrain && args.half.is_some()),
        retrain: args.retrain && args.half.is_none(),
        json: false,
    };
    let code = crate::ingest::run(&ingest)?;
    let ingest_s = t.elapsed().as_secs_f64();
    if code != ExitCode::SUCCESS {
        eprintln!("some files could not be ingested; they are left out of the evaluation");
    }

    // 2. Labelled files ↔ stored shapes, by content hash.
    let config = store.config()?;
    let library = open_library(&config)?;
    let mut by_hash: HashMap<String, u64> = HashMap::new();
    library.store().scan_shapes(&mut |r| {
        by_hash.insert(r.content_hash, r.id);
        Ok(())
    })?;
    let mut kept: Vec<Label> = Vec::new();
    let mut ids: Vec<u64> = Vec::new();
    for (l, f) in labels.iter().zip(&files) {
        let bytes = std::fs::read(f).with_context(|| format!("reading {}", f.display()))?;
        match by_hash.get(&content_hash(&bytes)) {
            Some(&id) => {
                kept.push(l.clone());
                ids.push(id);
            }
            None => eprintln!("left out (not in the store): {}", l.file),
        }
    }
    // Labelled files with identical content (a transformation that changed
    // nothing, say) are one stored shape: each is its own item, at distance
    // 0 from its twins.
    let mut labels_of: HashMap<u64, Vec<usize>> = HashMap::new();
    for (i, &id) in ids.iter().enumerate() {
        labels_of.entry(id).or_default().push(i);
    }
    anyhow::ensure!(!kept.is_empty(), "no labelled file is in the store");
    if args.retrain && args.half.is_some() {
        let only: HashSet<u64> = ids.iter().copied().collect();
        let t = Instant::now();
        let v = library.retrain_on(&RetrainTask::default(), Some(&only), &mut |_| {})?;
        eprintln!(
            "vocabulary {} trained on the {} shapes of this half in {:.1} s (all {} re-encoded)",
            v.version,
            only.len(),
            t.elapsed().as_secs_f64(),
            library.len()
        );
    }

    // 3. Rankings through the library, per method.
    let mut md = format!(
        "# Evaluation of {}{}\n\nProtocol: {}. {} labelled files ({} distinct stored shapes, {} left out), vocabulary {:?}; ingest {:.1} s\n\n",
        dir.display(),
        half_note,
        match args.protocol {
            Protocol::Paper => "the paper's (a transformation's queries against every shape not under it)",
            Protocol::Library => "whole library (every query against every other shape)",
        },
        kept.len(),
        ids.iter().collect::<std::collections::HashSet<_>>().len(),
        labels.len() - kept.len(),
        library.vocabulary().map(|v| v.version),
        ingest_s
    );
    let mut report = serde_json::Map::new();
    let mut csv = String::from(
        "method,query,class,transformation,strength,relevant,first_relevant_rank,average_precision,nearest,nearest_distance\n",
    );
    for &method in &methods {
        let t = Instant::now();
        let mut by_shape: HashMap<u64, Vec<(u64, f64)>> = HashMap::new();
        for &id in labels_of.keys() {
            let r = library.similar(id, method, library.len(), None)?;
            by_shape.insert(
                id,
                r.matches
                    .iter()
                    .map(|m| (m.id, m.distance as f64))
                    .collect(),
            );
        }
        let rankings: Vec<Vec<(usize, f64)>> = ids
            .iter()
            .enumerate()
            .map(|(q, id)| {
                let twins = labels_of[id].iter().filter(|&&j| j != q).map(|&j| (j, 0.0));
                let others = by_shape[id].iter().flat_map(|(other, d)| {
                    labels_of
                        .get(other)
                        .into_iter()
                        .flatten()
                        .map(move |&j| (j, *d))
                });
                twins.chain(others).collect()
            })
            .collect();
        let rank_s = t.elapsed().as_secs_f64();
        if args.distances {
            write_distances(
                &out.join(format!("distances_{}.tsv", method.name())),
                &kept,
                &rankings,
            )?;
            // The same pairs by the plain distance of the vectors the index
            // holds (no neighbourhood scaling, no query expansion): what a
            // fusion needs when it reads a distance in absolute terms.
            let vectors: Vec<Option<Vec<f32>>> =
                ids.iter().map(|&id| library.vector(id, method)).collect();
            let metric = |a: &[f32], b: &[f32]| -> f64 {
                let terms = a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).abs());
                match method {
                    Method::Shapedna => terms.map(|d| d * d).sum::<f64>().sqrt(),
                    _ => terms.sum(),
                }
            };
            let plain: Vec<Vec<(usize, f64)>> = vectors
                .iter()
                .map(|a| {
                    vectors
                        .iter()
                        .enumerate()
                        .filter_map(|(j, b)| match (a, b) {
                            (Some(a), Some(b)) => Some((j, metric(a, b))),
                            _ => None,
                        })
                        .collect()
                })
                .collect();
            write_distances(
                &out.join(format!("distances_{}_plain.tsv", method.name())),
                &kept,
                &plain,
            )?;
        }
        let (rows, per_query) = evaluate_with(&kept, &rankings, args.protocol);
        md.push_str(&markdown_table(method_title(method), &rows));
        md.push_str(&format!(
            "\n{} shapes ranked in {:.2} s. ![ROC {m}](roc_{m}.png)\n\n",
            labels_of.len(),
            rank_s,
            m = method.name()
        ));
        for q in &per_query {
            let l = &kept[q.query];
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{:.6},{},{}\n",
                method.name(),
                l.file,
                l.class,
                l.transformation,
                l.strength,
                q.relevant,
                q.first_relevant_rank,
                q.average_precision,
                kept[q.nearest].file,
                q.nearest_distance
            ));
        }
        let curves: Vec<Curve<'_>> = rows
            .iter()
            .map(|r| Curve {
                label: &r.transformation,
                points: &r.roc,
            })
            .collect();
        let negatives_per_query = ids.len().saturating_sub(1).max(1) as f64;
        let min_fpr = (1.0 / (negatives_per_query * ids.len() as f64)).max(1e-5);
        let min_fpr = 10f64.powf(min_fpr.log10().floor());
        roc_chart(
            &format!("ROC, {}", method_title(method)),
            &curves,
            min_fpr,
            Some(&out.join(format!("roc_{}.png", method.name()))),
            Some(&out.join(format!("roc_{}.svg", method.name()))),
        )
        .map_err(|e| anyhow::anyhow!(e))?;
        report.insert(method.name().into(), json!(rows));
    }
    std::fs::write(out.join("report.md"), &md)?;
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&json!({
            "dir": dir,
            "half": args.half,
            "split_seed": args.split_seed,
            "protocol": args.protocol,
            "shapes": kept.len(),
            "left_out": labels.len() - kept.len(),
            "vocabulary": library.vocabulary().map(|v| v.version),
            "vocabulary_trained_on": library.vocabulary().map(|v| v.trained_on),
            "distinct_shapes": labels_of.len(),
            "ingest_seconds": ingest_s,
            "methods": report,
        }))?,
    )?;
    std::fs::write(out.join("ranks.csv"), csv)?;
    let mut stdout = std::io::stdout();
    writeln!(stdout, "{md}")?;
    writeln!(stdout, "report written to {}", out.display())?;
    Ok(ExitCode::SUCCESS)
}

/// The distance matrix of `rankings` (query `q`'s row: its distance to
/// every labelled file, 0 on the diagonal, empty where a file is not ranked).
fn write_distances(
    path: &std::path::Path,
    labels: &[Label],
    rankings: &[Vec<(usize, f64)>],
) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    let mut s = String::from("query");
    for l in labels {
        write!(s, "\t{}", l.file)?;
    }
    s.push('\n');
    let mut row = vec![f64::NAN; labels.len()];
    for (q, ranking) in rankings.iter().enumerate() {
        row.fill(f64::NAN);
        row[q] = 0.0;
        for &(j, d) in ranking {
            row[j] = d;
        }
        s.push_str(&labels[q].file);
        for d in &row {
            if d.is_nan() {
                s.push('\t');
            } else {
                write!(s, "\t{d}")?;
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

fn method_title(m: Method) -> &'static str {
    match m {
        Method::Ssbof => "SS-BoF",
        Method::Bof => "BoF",
        Method::Shapedna => "Shape DNA",
        Method::Extrinsic => "Extrinsic (depth buffer)",
        Method::Fused => "Fused (SS-BoF, extrinsic)",
    }
}

/// The labels of one half of the classes: positives' classes and negatives'
/// classes are each sorted by a hash of (seed, name) and dealt alternately
/// into halves 1 and 2, so both halves get about as many of each.
fn half_of(labels: Vec<Label>, half: u8, seed: u64) -> Vec<Label> {
    let mut size: HashMap<&str, usize> = HashMap::new();
    for l in &labels {
        *size.entry(l.class.as_str()).or_default() += 1;
    }
    let hash = |name: &str| {
        // FNV-1a over the seed and the name: stable across runs and builds.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed;
        for b in name.bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        h
    };
    let mut chosen = std::collections::HashSet::new();
    for negatives in [false, true] {
        let mut classes: Vec<&str> = size
            .iter()
            .filter(|(_, &n)| (n == 1) == negatives)
            .map(|(c, _)| *c)
            .collect();
        classes.sort_by_key(|c| (hash(c), c.to_string()));
        for (i, c) in classes.into_iter().enumerate() {
            if (i % 2) as u8 + 1 == half {
                chosen.insert(c.to_string());
            }
        }
    }
    labels
        .into_iter()
        .filter(|l| chosen.contains(&l.class))
        .collect()
}
