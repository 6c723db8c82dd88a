//! `heatseek bench distractors --data DIR --count N [--seed S]`: adds N
//! synthetic shapes to a store, drawn around its own shapes under its
//! current vocabulary, so that a labelled benchmark in it (`heatseek eval
//! … --data DIR`) is judged embedded in a large library.
//!
//! `heatseek bench radii --data DIR [--probes 1,2,4,6,8] [--sample 1000]
//! [--json]`: the partitioned (approximate) neighbourhood build of the
//! store's SS-BoF bags against the exact radii, per number of probed
//! clusters: the build's time, the recall of the k nearest and the relative
//! error of r_x on a sample of shapes (the exact lists of the sample come
//! from exact searches).
//!
//! Distractors come in clusters of `--members` (25, a benchmark class): a
//! cluster's centre is a mixture t·a + (1 − t)·b of two stored shapes' bags
//! (BoF and SS-BoF alike, t uniform), Shape DNA and extrinsic descriptor;
//! each member varies around it (each entry times exp(±0.35), as `bench
//! store --synthetic` does). They lie between the library's own shapes,
//! which is where they shrink its radii most. The store's radii checkpoint
//! is dropped, so that the next open computes every shape's list.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use heatseek_index::{Filter, Index, Metric, NeighbourhoodBuild};
use heatseek_ingest::ranking::normalize_bag;
use heatseek_spectral::rng::SplitMix64;
use heatseek_store::{Encoding, ExtrinsicDescriptor, ShapeRecord, SledStore, Store};
use serde_json::json;

use crate::config::Config;

#[derive(clap::Args)]
pub struct DistractorArgs {
    /// The store (sled) to add to.
    #[arg(long)]
    data: PathBuf,
    /// Distractors to add.
    #[arg(long)]
    count: usize,
    /// Shapes per distractor cluster.
    #[arg(long, default_value_t = 25)]
    members: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Keep the store's radii checkpoint (its shapes' lists are then taken
    /// at the next open and offered the distractors exactly, so that they
    /// are the exact lists; only the distractors' own are computed).
    #[arg(long)]
    keep_radii: bool,
}

#[derive(clap::Args)]
pub struct RadiiArgs {
    /// The store (sled) whose current vocabulary's SS-BoF bags are measured.
    #[arg(long)]
    data: PathBuf,
    /// Clusters probed per shape, one build each.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,6,8")]
    probes: Vec<usize>,
    /// Shapes whose exact lists are computed (spread over the ids).
    #[arg(long, default_value_t = 1000)]
    sample: usize,
    /// Sample only the shapes of ids FIRST..=LAST (a benchmark's shapes
    /// among distractors added after them).
    #[arg(long, value_name = "FIRST..=LAST", value_parser = parse_ids)]
    ids: Option<(u64, u64)>,
    #[arg(long)]
    json: bool,
}

/// Uniform on [0, 1).
fn unit(rng: &mut SplitMix64) -> f32 {
    (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32
}

pub fn distractors(args: &DistractorArgs) -> anyhow::Result<ExitCode> {
    let config = Config::load(None)?;
    let store = SledStore::open(&args.data, config.store.clone())?;
    let Some(version) = store.current_vocabulary()? else {
        anyhow::bail!("the store has no vocabulary yet: ingest its shapes first");
    };
    let mut records: Vec<ShapeRecord> = Vec::new();
    store.scan_shapes(&mut |r| {
        records.push(r);
        Ok(())
    })?;
    let mut base = Vec::new();
    for r in &records {
        if let Some(e) = store.encoding(version, r.id)? {
            base.push((r.clone(), e, store.extrinsic(r.id)?));
        }
    }
    anyhow::ensure!(
        base.len() >= 2,
        "the store needs at least two encoded shapes"
    );
    let first = records.iter().map(|r| r.id).max().unwrap_or(0) + 1;
    let mut rng = SplitMix64::new(args.seed);
    let mix = |a: &[f32], b: &[f32], t: f32| -> Vec<f32> {
        a.iter()
            .zip(b)
            .map(|(x, y)| t * x + (1.0 - t) * y)
            .collect()
    };
    let t0 = Instant::now();
    let members = args.members.max(1);
    let mut batch = Vec::with_capacity(1000);
    let mut made = 0usize;
    while made < args.count {
        let a = &base[rng.next_u64() as usize % base.len()];
        let b = &base[rng.next_u64() as usize % base.len()];
        let t = unit(&mut rng);
        let bof = mix(&a.1.bof, &b.1.bof, t);
        let ssbof = mix(&a.1.ssbof, &b.1.ssbof, t);
        let dna = if a.0.shape_dna.len() == b.0.shape_dna.len() {
            mix(&a.0.shape_dna, &b.0.shape_dna, t)
        } else {
            a.0.shape_dna.clone()
        };
        let ext = match (&a.2, &b.2) {
            (Some(x), Some(y)) if x.values.len() == y.values.len() => Some(ExtrinsicDescriptor {
                kind: x.kind.clone(),
                values: mix(&x.values, &y.values, t),
            }),
            (x, _) => x.clone(),
        };
        for _ in 0..members.min(args.count - made) {
            let jitter = |rng: &mut SplitMix64, v: &[f32], s: f32| -> Vec<f32> {
                v.iter()
                    .map(|&x| x * (s * (2.0 * unit(rng) - 1.0)).exp())
                    .collect()
            };
            let id = first + made as u64;
            let mut record = a.0.clone();
            record.id = id;
            record.name = format!("distractor-{id:07}");
            record.file_name = Some(format!("distractor-{id:07}.obj"));
            record.content_hash = format!("{:064x}", rng.next_u64());
            record.upload_kept = false;
            record.collection = None;
            record.digest = None;
            record.shape_dna = jitter(&mut rng, &dna, 0.02);
            let encoding = Encoding {
                bof: jitter(&mut rng, &bof, 0.35),
                ssbof: jitter(&mut rng, &ssbof, 0.35),
            };
            let extrinsic = ext.as_ref().map(|x| ExtrinsicDescriptor {
                kind: x.kind.clone(),
                values: jitter(&mut rng, &x.values, 0.25),
            });
            // (a tiny summary: distractors are never re-encoded from it)
            let summary = tiny_summary(&config);
            batch.push((record, summary, Some((version, encoding)), extrinsic));
            made += 1;
            if batch.len() == 1000 {
                store.bench_import(&batch)?;
                batch.clear();
            }
        }
    }
    store.bench_import(&batch)?;
    // The store's radii checkpoint (of the shapes before) is dropped, so
    // that the next open computes every list as for a library of this size
    // built from scratch (which is what `eval` then measures).
    if !args.keep_radii {
        store.put_radii(version, b"")?;
    }
    store.flush()?;
    eprintln!(
        "added {made} distractors (ids {first}–{}) around {} shapes of vocabulary {version} in {:.1} s",
        first + made as u64 - 1,
        base.len(),
        t0.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

fn parse_ids(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s
        .split_once("..=")
        .ok_or_else(|| format!("{s:?}: give FIRST..=LAST"))?;
    let p = |x: &str| x.trim().parse::<u64>().map_err(|e| format!("{x:?}: {e}"));
    Ok((p(a)?, p(b)?))
}

fn tiny_summary(config: &Config) -> heatseek_descriptor::ShapeSummary {
    let sig = config.pipeline.signature.clone();
    let d = sig.dim();
    heatseek_descriptor::ShapeSummary {
        signature: sig,
        areas: vec![1.0],
        descriptors: vec![0.5; d],
        eigenvalues: vec![0.0],
        spectral: vec![1.0],
    }
}

pub fn radii(args: &RadiiArgs) -> anyhow::Result<ExitCode> {
    let config = Config::load(None)?;
    let store = SledStore::open(&args.data, config.store.clone())?;
    let Some(version) = store.current_vocabulary()? else {
        anyhow::bail!("the store has no vocabulary");
    };
    let k = config.ranking.neighbourhood.max(1);
    let mut index: Option<Index> = None;
    store.scan_encodings(version, &mut |id, e| {
        let v = normalize_bag(&e.ssbof, config.ranking.bag_normalization);
        let index = match &mut index {
            Some(i) => i,
            None => index.insert(Index::new(Metric::L1, v.len()).expect("a bag has entries")),
        };
        index
            .insert(id, &v)
            .map_err(|e| heatseek_store::StoreError::Encode(e.to_string()))
    })?;
    let Some(mut index) = index else {
        anyhow::bail!("the store holds no encodings");
    };
    let n = index.len();
    if n >= 20_000 {
        index.build_codes();
    }
    // The exact lists of a sample, by exact searches (k + 1: the shape
    // itself is first).
    let mut ids: Vec<u64> = index
        .ids()
        .iter()
        .copied()
        .filter(|&id| args.ids.is_none_or(|(a, b)| (a..=b).contains(&id)))
        .collect();
    ids.sort_unstable();
    let n_sampled = ids.len();
    let sample: Vec<u64> = ids
        .iter()
        .step_by(n_sampled.div_ceil(args.sample.max(1)).max(1))
        .copied()
        .collect();
    let t = Instant::now();
    let exact: Vec<(u64, Vec<(u64, f32)>)> = sample
        .iter()
        .map(|&id| {
            let q = index.get(id).expect("stored").to_vec();
            let hits = index
                .search(&q, k + 1, Filter::All)
                .expect("a stored vector");
            let list = hits
                .into_iter()
                .filter(|h| h.id != id)
                .take(k)
                .map(|h| (h.id, h.distance))
                .collect();
            (id, list)
        })
        .collect();
    let exact_s = t.elapsed().as_secs_f64();
    eprintln!(
        "{n} shapes, D = {}; exact lists of {} sampled shapes in {exact_s:.1} s ({:.1} ms each)",
        index.dim(),
        sample.len(),
        exact_s * 1e3 / sample.len() as f64
    );
    let mut rows = Vec::new();
    if !args.json {
        println!("| probes | build s | recall@{k} | r_x error: mean | median | p99 | max |");
        println!("|---|---|---|---|---|---|---|");
    }
    for &probes in &args.probes {
        let mut built = index.clone();
        built.set_neighbourhood_build(NeighbourhoodBuild::Partitioned { probes });
        let t = Instant::now();
        built.keep_neighbourhoods(k);
        let build_s = t.elapsed().as_secs_f64();
        let checkpoint = built.neighbourhood_checkpoint().expect("complete");
        let lists: std::collections::HashMap<u64, &Vec<heatseek_index::Near>> =
            checkpoint.rows.iter().map(|(id, l)| (*id, l)).collect();
        let (mut found, mut wanted) = (0usize, 0usize);
        let mut errors: Vec<f64> = Vec::new();
        for (id, want) in &exact {
            let got = lists[id];
            wanted += want.len();
            found += want
                .iter()
                .filter(|(o, _)| got.iter().any(|e| e.id == *o))
                .count();
            let r_exact = want.iter().map(|x| x.1 as f64).sum::<f64>() / want.len().max(1) as f64;
            let r_got = built.neighbourhood_scale(*id).expect("complete") as f64;
            errors.push(if r_exact > 0.0 {
                (r_got - r_exact) / r_exact
            } else {
                0.0
            });
        }
        errors.sort_by(f64::total_cmp);
        let at = |p: f64| errors[((errors.len() - 1) as f64 * p).round() as usize];
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let recall = found as f64 / wanted.max(1) as f64;
        if !args.json {
            println!(
                "| {probes} | {build_s:.1} | {:.4} | {:.3}% | {:.3}% | {:.3}% | {:.3}% |",
                recall,
                100.0 * mean,
                100.0 * at(0.5),
                100.0 * at(0.99),
                100.0 * at(1.0)
            );
        }
        rows.push(json!({"probes": probes, "build_s": build_s, "recall": recall,
            "error_mean": mean, "error_median": at(0.5), "error_p99": at(0.99), "error_max": at(1.0)}));
    }
    if args.json {
        println!(
            "{}",
            json!({"shapes": n, "dim": index.dim(), "k": k, "sample": sample.len(),
                "exact_ms_per_shape": exact_s * 1e3 / sample.len() as f64, "builds": rows})
        );
    }
    Ok(ExitCode::SUCCESS)
}
