//! Top-10 latency of the index on synthetic SS-BoF-like vectors, beside this
//! machine's measured memory read bandwidth.
//!
//! `cargo run --release -p heatseek-index --example bench_index -- [N,N,...] [queries]`
//! (default sizes 10000,100000,1000000 and 50 queries). With
//! `HEATSEEK_BENCH_NEIGHBOURHOOD=k` it also times building the neighbourhood
//! scales of every row (`Index::keep_neighbourhoods`) and an insert and a
//! removal that keep them exact.
//!
//! Vectors: V = 48 words, D = 48·49/2 = 1176 packed upper-triangle entries of
//! h hᵀ with h a skewed (squared-exponential) word histogram, times
//! multiplicative noise: non-negative, a few large entries, most tiny — the
//! shape of a real SS-BoF (eq. 8).

use std::time::Instant;

use heatseek_index::{Filter, Hit, Index, Metric, Parallel, SearchParams};
use rayon::prelude::*;

const V: usize = 48;
const D: usize = V * (V + 1) / 2;
const K: usize = 10;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f32 {
        ((self.next() >> 40) as f32 + 0.5) / (1u64 << 24) as f32
    }
}

/// One SS-BoF-like vector  #D for seed `seed`.
fn ssbof(seed: u64, out: &mut [f32]) {
    let mut rng = Rng(seed.wrapping_mul(0xA24B_AED4_963E_E407));
    let mut h = [0f32; V];
    let mut total = 0f32;
    for x in h.iter_mut() {
        let e = -rng.unit().ln();
        *x = e * e;
        total += *x;
    }
    let mut p = 0;
    for i in 0..V {
        for j in i..V {
            out[p] = h[i] * h[j] / (total * total) * (0.5 + rng.unit());
            p += 1;
        }
    }
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
}

/// Best-of-5 read bandwidth (GB/s) summing a 1 GiB f32 array on `threads`.
fn bandwidth(buf: &[f32], threads: usize) -> f64 {
    fn sum(x: &[f32]) -> f32 {
        let mut acc = [0f32; 16];
        for c in x.chunks_exact(16) {
            for i in 0..16 {
                acc[i] += c[i];
            }
        }
        acc.iter().sum()
    }
    let p = pool(threads);
    let mut best = f64::INFINITY;
    let mut sink = 0f32;
    for _ in 0..5 {
        let t = Instant::now();
        sink += p.install(|| buf.par_chunks(1 << 20).map(sum).sum::<f32>());
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(sink);
    (buf.len() * 4) as f64 / best / 1e9
}

struct Row {
    label: &'static str,
    median_ms: f64,
    p99_ms: f64,
    gbs: f64,
    reranked: f64,
    widened: usize,
}

fn time_queries(
    index: &Index,
    queries: &[Vec<f32>],
    threads: usize,
    params: SearchParams,
) -> (Vec<Vec<Hit>>, Vec<f64>, f64, usize) {
    let p = pool(threads);
    p.install(|| {
        // Warm-up (page faults, pool start).
        let _ = index.search_with(&queries[0], K, Filter::All, &params);
        let mut hits = Vec::new();
        let mut ms = Vec::new();
        let mut reranked = 0usize;
        let mut widened = 0usize;
        for q in queries {
            let t = Instant::now();
            let (h, s) = index
                .search_with_stats(q, K, Filter::All, &params)
                .expect("search");
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            reranked += s.reranked;
            widened += s.widened as usize;
            hits.push(h);
        }
        (hits, ms, reranked as f64 / queries.len() as f64, widened)
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sizes: Vec<usize> = args
        .get(1)
        .map(|s| s.split(',').map(|x| x.parse().expect("size")).collect())
        .unwrap_or_else(|| vec![10_000, 100_000, 1_000_000]);
    let nq: usize = args.get(2).map_or(50, |s| s.parse().expect("queries"));

    {
        let buf: Vec<f32> = (0..(1usize << 28)).map(|i| (i & 7) as f32).collect();
        let b1 = bandwidth(&buf, 1);
        let b2 = bandwidth(&buf, 2);
        println!("memory read bandwidth (sum of 1 GiB f32, best of 5): 1 thread {b1:.1} GB/s, 2 threads {b2:.1} GB/s");
    }

    let queries: Vec<Vec<f32>> = (0..nq)
        .map(|i| {
            let mut v = vec![0f32; D];
            ssbof(u64::MAX - i as u64, &mut v);
            v
        })
        .collect();

    println!(
        "\n| N | method | median ms | p99 ms | GB/s scanned | rows re-ranked | widened | top-10 = exact |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &n in &sizes {
        let t = Instant::now();
        let mut index = Index::with_capacity(Metric::L1, D, n).expect("index");
        let chunk = 8192;
        let mut buf = vec![0f32; chunk * D];
        for start in (0..n).step_by(chunk) {
            let m = chunk.min(n - start);
            buf[..m * D]
                .par_chunks_mut(D)
                .enumerate()
                .for_each(|(i, v)| ssbof((start + i) as u64, v));
            for (i, v) in buf[..m * D].chunks_exact(D).enumerate() {
                index.insert((start + i) as u64, v).expect("insert");
            }
        }
        let build_s = t.elapsed().as_secs_f64();
        let mem_f32 = index.memory_bytes();
        let t = Instant::now();
        index.build_codes();
        let codes_s = t.elapsed().as_secs_f64();
        let mem_all = index.memory_bytes();

        let exact = SearchParams {
            use_codes: false,
            ..Default::default()
        };
        let configs = [
            (
                "exact f32, 1 thread",
                1,
                SearchParams {
                    parallel: Parallel::Sequential,
                    ..exact
                },
            ),
            (
                "exact f32, 2 threads",
                2,
                SearchParams {
                    parallel: Parallel::Rayon,
                    ..exact
                },
            ),
            (
                "u8 codes + exact re-rank, 2 threads (pool 80)",
                2,
                SearchParams {
                    parallel: Parallel::Rayon,
                    ..Default::default()
                },
            ),
            (
                "u8 codes + exact re-rank, 2 threads, pool 4096",
                2,
                SearchParams {
                    parallel: Parallel::Rayon,
                    min_candidates: 4096,
                    ..Default::default()
                },
            ),
        ];
        let mut reference: Option<Vec<Vec<Hit>>> = None;
        let mut rows = Vec::new();
        for (label, threads, params) in configs {
            let (hits, mut ms, reranked, widened) = time_queries(&index, &queries, threads, params);
            ms.sort_by(f64::total_cmp);
            let median = percentile(&ms, 0.5);
            let bytes = if params.use_codes {
                (n * D) as f64 + reranked * (D * 4) as f64
            } else {
                (n * D * 4) as f64
            };
            let same = match &reference {
                None => {
                    reference = Some(hits);
                    true
                }
                Some(r) => *r == hits,
            };
            rows.push((
                Row {
                    label,
                    median_ms: median,
                    p99_ms: percentile(&ms, 0.99),
                    gbs: bytes / (median * 1e-3) / 1e9,
                    reranked,
                    widened,
                },
                same,
            ));
        }
        for (r, same) in rows {
            println!(
                "| {n} | {} | {:.2} | {:.2} | {:.1} | {:.0} | {}/{nq} | {} |",
                r.label,
                r.median_ms,
                r.p99_ms,
                r.gbs,
                r.reranked,
                r.widened,
                if same { "yes" } else { "NO" }
            );
        }
        println!(
            "|   | N = {n}: build {build_s:.1} s, codes {codes_s:.1} s; memory {:.0} MB f32 only, {:.0} MB with codes | | | | | | |",
            mem_f32 as f64 / 1e6,
            mem_all as f64 / 1e6
        );
        if let Some(k) = std::env::var("HEATSEEK_BENCH_NEIGHBOURHOOD")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
        {
            let t = Instant::now();
            index.keep_neighbourhoods(k);
            let build = t.elapsed().as_secs_f64();
            let (mut ins, mut rem) = (Vec::new(), Vec::new());
            for (i, q) in queries.iter().take(10).enumerate() {
                let id = u64::MAX - i as u64;
                let t = Instant::now();
                index.insert(id, q).expect("insert");
                ins.push(t.elapsed().as_secs_f64() * 1e3);
                let t = Instant::now();
                index.remove(id);
                rem.push(t.elapsed().as_secs_f64() * 1e3);
            }
            ins.sort_by(f64::total_cmp);
            rem.sort_by(f64::total_cmp);
            println!(
                "|   | N = {n}: neighbourhood scales (k = {k}) built in {build:.1} s; insert {:.1} ms, removal {:.1} ms (medians of 10) | | | | | | |",
                ins[ins.len() / 2],
                rem[rem.len() / 2]
            );
            index.keep_neighbourhoods(0);
        }
    }
}
