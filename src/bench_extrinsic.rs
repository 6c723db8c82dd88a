//! `heatseek bench extrinsic --list TSV --root DIR [--part dev|report|all]
//! [--distances NAME=FILE]… [--json OUT]`: class retrieval with the
//! extrinsic descriptors of `heatseek_extrinsic`, computed here from the
//! model files (no store, no server), each model queried against every other
//! model of its part; the Princeton Shape Benchmark's measures (NN, FT, ST,
//! mAP, DCG). `--distances` adds a method's distance matrix written by
//! `heatseek eval --distances` (for instance SS-BoF, ranked by the library)
//! and its fusions with each extrinsic candidate.
//!
//! The list (path, category; a header line starting with `path`) is split
//! by model: a hash of the path puts each model in `dev` (to choose on) or
//! `report` (to report on); classes with fewer than `--min-class` models in
//! the whole list are left out.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use heatseek_eval::{query_scores, QueryScores};
use heatseek_extrinsic::{
    d2, depth_buffer_descriptor, l1, l2, spherical_harmonic_descriptor, D2Params,
    DepthBufferParams, HarmonicParams,
};
use heatseek_mesh::load_path;
use rayon::prelude::*;
use serde_json::json;

use crate::config::Config;

#[derive(clap::Args)]
pub struct ExtrinsicArgs {
    /// The list: path (relative to --root), category.
    #[arg(long)]
    list: PathBuf,
    /// Where the listed files are.
    #[arg(long)]
    root: PathBuf,
    /// Which part of the split: dev, report or all.
    #[arg(long, default_value = "dev")]
    part: String,
    /// Classes with fewer models in the whole list are left out.
    #[arg(long, default_value_t = 3)]
    min_class: usize,
    /// The seed of the split.
    #[arg(long, default_value_t = 1)]
    split_seed: u64,
    /// A distance matrix of `heatseek eval --distances`, as NAME=FILE.
    #[arg(long)]
    distances: Vec<String>,
    /// Neighbourhood size of the scaled distances the fusions use (the
    /// library's `[ranking] neighbourhood`).
    #[arg(long, default_value_t = 25)]
    k: usize,
    /// Thresholds τ of the cascade fusions: a pair whose plain distance
    /// under a method NAME (given as NAME_plain=FILE beside NAME=FILE) is
    /// below τ ranks before every other pair, by NAME's distance; the
    /// rest by the extrinsic descriptor's.
    #[arg(long, value_delimiter = ',')]
    sure: Vec<f64>,
    /// Also write the scores as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also write the list of the chosen part (path, category) here, to
    /// give `heatseek eval` the same models.
    #[arg(long)]
    write_part: Option<PathBuf>,
}

/// The part of the split a listed path falls in (FNV-1a of the path).
pub fn part_of(path: &str, seed: u64) -> &'static str {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    for b in path.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    if h.is_multiple_of(2) {
        "dev"
    } else {
        "report"
    }
}

/// A square distance matrix over the part's models.
type Matrix = Vec<Vec<f64>>;

pub fn run(args: &ExtrinsicArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.list)
        .with_context(|| format!("reading {}", args.list.display()))?;
    let listed: Vec<(String, String)> = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with("path\t") && !l.starts_with("file\t"))
        .filter_map(|l| {
            let mut c = l.split('\t');
            Some((c.next()?.to_string(), c.next()?.trim().to_string()))
        })
        .collect();
    let mut sizes: HashMap<&str, usize> = HashMap::new();
    for (_, c) in &listed {
        *sizes.entry(c.as_str()).or_default() += 1;
    }
    let models: Vec<(String, String)> = listed
        .iter()
        .filter(|(p, c)| {
            sizes[c.as_str()] >= args.min_class
                && (args.part == "all" || part_of(p, args.split_seed) == args.part)
        })
        .cloned()
        .collect();
    if let Some(out) = &args.write_part {
        let mut s = String::from("path\tcategory\n");
        for (p, c) in &models {
            s.push_str(&format!("{p}\t{c}\n"));
        }
        std::fs::write(out, s)?;
    }
    eprintln!("{} models in part {}", models.len(), args.part);

    let mut load = Config::load(None)?.mesh;
    load.allow_external_buffers = true;
    let dbd_plain = DepthBufferParams {
        mirror_invariant: false,
        ..Default::default()
    };
    let dbd = DepthBufferParams::default();
    let shd = HarmonicParams::default();
    let d2p = D2Params::default();
    let started = Instant::now();
    #[allow(clippy::type_complexity)]
    let described: Vec<Result<([Vec<f32>; 4], [f64; 4]), String>> = models
        .par_iter()
        .map(|(p, _)| {
            let m = load_path(&args.root.join(p), &load)
                .map_err(|e| format!("{p}: {e}"))?
                .mesh;
            let mut times = [0.0; 4];
            let mut timed =
                |i: usize, f: &dyn Fn() -> Result<Vec<f32>, heatseek_extrinsic::ExtrinsicError>| {
                    let t = Instant::now();
                    let r = f().map_err(|e| format!("{p}: {e}"));
                    times[i] = t.elapsed().as_secs_f64();
                    r
                };
            let a = timed(0, &|| {
                depth_buffer_descriptor(&m.vertices, &m.faces, &dbd_plain)
            })?;
            let b = timed(1, &|| depth_buffer_descriptor(&m.vertices, &m.faces, &dbd))?;
            let c = timed(2, &|| {
                spherical_harmonic_descriptor(&m.vertices, &m.faces, &shd)
            })?;
            let d = timed(3, &|| d2(&m.vertices, &m.faces, &d2p))?;
            Ok(([a, b, c, d], times))
        })
        .collect();
    let mut descriptors = Vec::new();
    let mut times = vec![Vec::new(); 4];
    let mut failed = 0;
    for r in described {
        match r {
            Ok((d, t)) => {
                for i in 0..4 {
                    times[i].push(t[i]);
                }
                descriptors.push(Some(d));
            }
            Err(e) => {
                eprintln!("refused: {e}");
                failed += 1;
                descriptors.push(None);
            }
        }
    }
    eprintln!(
        "described in {:.1} s ({failed} refused)",
        started.elapsed().as_secs_f64()
    );
    let keep: Vec<usize> = (0..models.len())
        .filter(|&i| descriptors[i].is_some())
        .collect();
    let classes: Vec<&str> = keep.iter().map(|&i| models[i].1.as_str()).collect();
    let n = keep.len();
    let matrix = |which: usize, dist: fn(&[f32], &[f32]) -> f32| -> Matrix {
        (0..n)
            .into_par_iter()
            .map(|a| {
                let da = &descriptors[keep[a]].as_ref().unwrap()[which];
                (0..n)
                    .map(|b| dist(da, &descriptors[keep[b]].as_ref().unwrap()[which]) as f64)
                    .collect()
            })
            .collect()
    };
    let mut methods: Vec<(String, Matrix)> = vec![
        ("dbd-plain".into(), matrix(0, l1)),
        ("dbd".into(), matrix(1, l1)),
        ("shd".into(), matrix(2, l2)),
        ("d2".into(), matrix(3, l1)),
    ];
    let extrinsic = methods.len();
    for spec in &args.distances {
        let (name, file) = spec
            .split_once('=')
            .context("--distances takes NAME=FILE")?;
        let paths: Vec<&str> = keep.iter().map(|&i| models[i].0.as_str()).collect();
        methods.push((name.to_string(), read_matrix(file.as_ref(), &paths)?));
    }
    // Fusions: each external method with each extrinsic candidate, both
    // scaled by their neighbourhood radii.
    // The extrinsic candidates scaled by their radii; a given matrix is the
    // library's own ranking distance already (SS-BoF's is scaled: scaling
    // it again would reorder it), and is taken as it is.
    let scaled: Vec<Matrix> = methods
        .iter()
        .enumerate()
        .map(|(i, (_, m))| {
            if i < extrinsic {
                contextual(m, args.k)
            } else {
                m.clone()
            }
        })
        .collect();
    let mut fused = Vec::new();
    let plain_index: HashMap<String, usize> = methods
        .iter()
        .enumerate()
        .filter_map(|(i, (name, _))| name.strip_suffix("_plain").map(|n| (n.to_string(), i)))
        .collect();
    for e in extrinsic..methods.len() {
        if methods[e].0.ends_with("_plain") {
            continue;
        }
        if let Some(&p) = plain_index.get(&methods[e].0) {
            // The mirror-invariant depth buffer (the chosen descriptor).
            let (a, b, raw) = (&scaled[e], &scaled[1], &methods[p].1);
            for &tau in &args.sure {
                let cascade: Matrix = (0..n)
                    .map(|i| {
                        (0..n)
                            .map(|j| {
                                if raw[i][j] < tau {
                                    a[i][j] - 1e6
                                } else {
                                    b[i][j]
                                }
                            })
                            .collect()
                    })
                    .collect();
                fused.push((
                    format!("cascade({} < {tau}, {})", methods[e].0, methods[1].0),
                    cascade,
                ));
                let sure_min: Matrix = (0..n)
                    .map(|i| {
                        (0..n)
                            .map(|j| {
                                if raw[i][j] < tau {
                                    a[i][j].min(b[i][j])
                                } else {
                                    b[i][j]
                                }
                            })
                            .collect()
                    })
                    .collect();
                fused.push((
                    format!("sure-min({} < {tau}, {})", methods[e].0, methods[1].0),
                    sure_min,
                ));
                // As `method=fused` ranks: t divided by the query's own
                // radius (mean of its k nearest) times c, the unit factor.
                let t_plain = &methods[1].1;
                let r_q: Vec<f64> = radii(t_plain, args.k);
                for c in [0.25, 0.5, 1.0, 2.0] {
                    let lib: Matrix = (0..n)
                        .map(|i| {
                            let mut near: Vec<f64> =
                                (0..n).filter(|&j| j != i).map(|j| raw[i][j]).collect();
                            near.sort_by(f64::total_cmp);
                            let w = near.iter().take(3).filter(|&&d| d < tau).count() as f64 / 3.0;
                            (0..n)
                                .map(|j| {
                                    w * a[i][j] + (1.0 - w) * c * t_plain[i][j] / r_q[i].max(1e-20)
                                })
                                .collect()
                        })
                        .collect();
                    fused.push((format!("library-fused(τ {tau}, c {c})"), lib));
                }
                // Per query: a query with `m` or more shapes that NAME is
                // sure of (plain distance below τ) is ranked by NAME, the
                // others by the extrinsic descriptor; "soft": weighted by
                // min(1, count / m).
                for m in [1usize, 3] {
                    for soft in [false, true] {
                        let switched: Matrix = (0..n)
                            .map(|i| {
                                let sure = (0..n).filter(|&j| j != i && raw[i][j] < tau).count();
                                let w = if soft {
                                    (sure as f64 / m as f64).min(1.0)
                                } else if sure >= m {
                                    1.0
                                } else {
                                    0.0
                                };
                                (0..n).map(|j| w * a[i][j] + (1.0 - w) * b[i][j]).collect()
                            })
                            .collect();
                        fused.push((
                            format!(
                                "{}switch({} {m} < {tau}, {})",
                                if soft { "soft-" } else { "" },
                                methods[e].0,
                                methods[1].0
                            ),
                            switched,
                        ));
                    }
                }
            }
        }
        for x in 0..extrinsic {
            let (a, b) = (&scaled[e], &scaled[x]);
            let sum: Matrix = (0..n)
                .map(|i| (0..n).map(|j| a[i][j] + b[i][j]).collect())
                .collect();
            fused.push((format!("{}+{}", methods[e].0, methods[x].0), sum));
            let adaptive = adaptive_fusion(a, b, args.k);
            fused.push((
                format!("{}+{} adaptive", methods[e].0, methods[x].0),
                adaptive,
            ));
            let pair = |f: &dyn Fn(f64, f64) -> f64| -> Matrix {
                (0..n)
                    .map(|i| (0..n).map(|j| f(a[i][j], b[i][j])).collect())
                    .collect()
            };
            for alpha in [1.5, 2.0, 3.0] {
                fused.push((
                    format!("min({}·{alpha}, {})", methods[e].0, methods[x].0),
                    pair(&|s, t| (alpha * s).min(t)),
                ));
            }
            for w in [0.1, 0.25, 0.5] {
                fused.push((
                    format!("{}·{w}+{}", methods[e].0, methods[x].0),
                    pair(&|s, t| w * s + t),
                ));
            }
            fused.push((
                format!("min({}, {})", methods[e].0, methods[x].0),
                pair(&|s, t| s.min(t)),
            ));
            // Similarities exp(−d²) summed: a soft "either finds it close".
            fused.push((
                format!("soft-or({}, {})", methods[e].0, methods[x].0),
                pair(&|s, t| -((-s * s).exp() + (-t * t).exp())),
            ));
            for (kk, power) in [(10, 1.0), (10, 2.0), (5, 2.0)] {
                fused.push((
                    format!("{}+{} adaptive-cc{kk}^{power}", methods[e].0, methods[x].0),
                    adaptive_clustering(a, b, kk, power),
                ));
            }
            let near = adaptive_near(a, b, 5);
            fused.push((
                format!("{}+{} adaptive-5", methods[e].0, methods[x].0),
                near,
            ));
        }
    }
    for x in 0..extrinsic {
        let name = format!("{} scaled", methods[x].0);
        fused.push((name, scaled[x].clone()));
    }
    methods.extend(fused);

    let mut report = Vec::new();
    println!(
        "| method ({} models, part {}) | NN | FT | ST | mAP | DCG | FPR @ FNR 1% |\n|---|---|---|---|---|---|---|",
        n, args.part
    );
    for (name, m) in &methods {
        let s = scores(m, &classes);
        let tail = fpr_at_fnr(m, &classes, 0.01);
        println!(
            "| {name} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
            100.0 * s[0],
            100.0 * s[1],
            100.0 * s[2],
            100.0 * s[3],
            100.0 * s[4],
            100.0 * tail
        );
        report.push(json!({"method": name, "nn": s[0], "ft": s[1], "st": s[2], "map": s[3], "dcg": s[4], "queries": s[5]}));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let names = ["dbd-plain", "dbd", "shd", "d2"];
    let medians: Vec<f64> = times.iter_mut().map(median).collect();
    for (name, t) in names.iter().zip(&medians) {
        eprintln!("{name}: median {:.1} ms a model", t * 1e3);
    }
    if let Some(out) = &args.json {
        std::fs::write(
            out,
            serde_json::to_string_pretty(&json!({
                "part": args.part, "models": n, "refused": failed,
                "scores": report,
                "median_seconds": names.iter().zip(&medians).map(|(n, t)| (n.to_string(), *t)).collect::<HashMap<_, _>>(),
            }))?,
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The share of different-class pairs accepted by the one distance
/// threshold that rejects `fnr` of the same-class pairs (every ordered pair
/// of the matrix, itself left out): the far tail of a ROC over all queries.
fn fpr_at_fnr(m: &Matrix, classes: &[&str], fnr: f64) -> f64 {
    let n = classes.len();
    let mut same = Vec::new();
    let mut other = Vec::new();
    for q in 0..n {
        for j in 0..n {
            if j != q {
                if classes[j] == classes[q] {
                    same.push(m[q][j]);
                } else {
                    other.push(m[q][j]);
                }
            }
        }
    }
    if same.is_empty() || other.is_empty() {
        return 0.0;
    }
    same.sort_by(f64::total_cmp);
    let at = ((1.0 - fnr) * (same.len() - 1) as f64).round() as usize;
    let threshold = same[at.min(same.len() - 1)];
    other.iter().filter(|&&d| d <= threshold).count() as f64 / other.len() as f64
}

/// NN, FT, ST, mAP, DCG and the query count of the matrix `m` (each row a
/// query; itself left out) with relevance by `classes`.
fn scores(m: &Matrix, classes: &[&str]) -> [f64; 6] {
    let n = classes.len();
    let all: Vec<QueryScores> = (0..n)
        .filter_map(|q| {
            let mut order: Vec<usize> = (0..n).filter(|&j| j != q).collect();
            order.sort_by(|&a, &b| m[q][a].total_cmp(&m[q][b]).then(a.cmp(&b)));
            let relevance: Vec<bool> = order.iter().map(|&j| classes[j] == classes[q]).collect();
            query_scores(&relevance)
        })
        .collect();
    let c = all.len().max(1) as f64;
    let mean = |f: fn(&QueryScores) -> f64| all.iter().map(f).sum::<f64>() / c;
    [
        mean(|q| q.nearest_neighbour),
        mean(|q| q.first_tier),
        mean(|q| q.second_tier),
        mean(|q| q.average_precision),
        mean(|q| q.dcg),
        all.len() as f64,
    ]
}

/// Row `q` of `m` without its diagonal, ascending.
fn sorted_row(m: &Matrix, q: usize) -> Vec<f64> {
    let mut row: Vec<f64> = (0..m.len()).filter(|&j| j != q).map(|j| m[q][j]).collect();
    row.sort_by(f64::total_cmp);
    row
}

/// Row by row, (w_a·a + w_b·b) / (w_a + w_b) with the query's weights
/// `weights(q)` (equal where both are 0).
fn weighted(a: &Matrix, b: &Matrix, weights: impl Fn(usize) -> (f64, f64)) -> Matrix {
    (0..a.len())
        .map(|q| {
            let (wa, wb) = weights(q);
            let s = wa + wb;
            let (wa, wb) = if s > 0.0 {
                (wa / s, wb / s)
            } else {
                (0.5, 0.5)
            };
            (0..a.len()).map(|j| wa * a[q][j] + wb * b[q][j]).collect()
        })
        .collect()
}

/// r_x, the mean distance of x to its `k` nearest others.
fn radii(m: &Matrix, k: usize) -> Vec<f64> {
    (0..m.len())
        .map(|i| {
            let row = sorted_row(m, i);
            let k = k.min(row.len()).max(1);
            row[..k].iter().sum::<f64>() / k as f64
        })
        .collect()
}

/// d(q, x) / max(r_q, r_x), the library's contextual distance.
fn contextual(m: &Matrix, k: usize) -> Matrix {
    let r = radii(m, k);
    (0..m.len())
        .map(|i| {
            (0..m.len())
                .map(|j| m[i][j] / r[i].max(r[j]).max(f64::MIN_POSITIVE))
                .collect()
        })
        .collect()
}

/// Per-query weights by how well each method separates the query's
/// neighbours from the rest: w = median(d_q·) / mean of its k nearest − 1
/// (0 for a method that sees no structure around q), the two scaled
/// distances summed with those weights.
fn adaptive_fusion(a: &Matrix, b: &Matrix, k: usize) -> Matrix {
    let separation = |m: &Matrix, q: usize| {
        let row = sorted_row(m, q);
        let k = k.min(row.len()).max(1);
        let near = row[..k].iter().sum::<f64>() / k as f64;
        let median = row[row.len() / 2];
        (median / near.max(f64::MIN_POSITIVE) - 1.0).max(0.0)
    };
    weighted(a, b, |q| (separation(a, q), separation(b, q)))
}

/// Per-query weights from how tightly each descriptor's nearest `k` of the
/// query hold together: the fraction of ordered pairs (b, c) of them with c
/// among b's own nearest `k` (the local clustering of the k-NN graph),
/// raised to `power`. A descriptor that sees a class around the query sees
/// its members near each other too; one that sees noise does not.
fn adaptive_clustering(a: &Matrix, b: &Matrix, k: usize, power: f64) -> Matrix {
    let knn = |m: &Matrix| -> Vec<Vec<usize>> {
        (0..m.len())
            .map(|q| {
                let mut order: Vec<usize> = (0..m.len()).filter(|&j| j != q).collect();
                order.sort_by(|&x, &y| m[q][x].total_cmp(&m[q][y]).then(x.cmp(&y)));
                order.truncate(k);
                order
            })
            .collect()
    };
    let clustering = |nn: &Vec<Vec<usize>>, q: usize| {
        let n = &nn[q];
        let mut hits = 0usize;
        for &x in n {
            for &y in n {
                if x != y && nn[x].contains(&y) {
                    hits += 1;
                }
            }
        }
        let pairs = (n.len() * n.len().saturating_sub(1)).max(1);
        (hits as f64 / pairs as f64).powf(power)
    };
    let (na, nb) = (knn(a), knn(b));
    weighted(a, b, |q| (clustering(&na, q), clustering(&nb, q)))
}

/// Per-query weights from the query's own score curve (after Zheng et
/// al., CVPR 2015, query-adaptive late fusion): a descriptor whose `k`
/// nearest stand out from the rest (a small mean of the `k` nearest against
/// the median) gets w = 1 − near/median, one whose curve is flat about 0.
fn adaptive_near(a: &Matrix, b: &Matrix, k: usize) -> Matrix {
    let weight = |m: &Matrix, q: usize| {
        let row = sorted_row(m, q);
        let k = k.min(row.len()).max(1);
        let near = row[..k].iter().sum::<f64>() / k as f64;
        let median = row[row.len() / 2].max(f64::MIN_POSITIVE);
        (1.0 - near / median).clamp(0.0, 1.0)
    };
    weighted(a, b, |q| (weight(a, q), weight(b, q)))
}

/// The rows and columns `paths` of a `heatseek eval --distances` matrix.
fn read_matrix(file: &std::path::Path, paths: &[&str]) -> anyhow::Result<Matrix> {
    let text =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().context("empty matrix")?.split('\t').collect();
    let column: HashMap<&str, usize> = header
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, p)| (*p, i))
        .collect();
    let mut rows: HashMap<&str, Vec<f64>> = HashMap::new();
    for l in lines {
        let cells: Vec<&str> = l.split('\t').collect();
        rows.insert(
            cells[0],
            cells
                .iter()
                .map(|c| c.parse().unwrap_or(f64::INFINITY))
                .collect(),
        );
    }
    paths
        .iter()
        .map(|p| {
            let row = rows
                .get(p)
                .with_context(|| format!("{} has no row {p}", file.display()))?;
            paths
                .iter()
                .map(|q| {
                    column
                        .get(q)
                        .map(|&c| row[c])
                        .with_context(|| format!("{} has no column {q}", file.display()))
                })
                .collect()
        })
        .collect()
}
