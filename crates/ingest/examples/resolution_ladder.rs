//! The resolution ladder: one surface (`heatseek_mesh::shapes::ladder_model`)
//! at several tessellations through the pipeline, with what the working
//! resolution did and how far its low spectrum and its mean signature are
//! from the finest rung's.
//!
//! `cargo run --release -p heatseek-ingest --example resolution_ladder -- 10 20 30 60 200 700`
//! (n = 700 is about 2M vertices).
use heatseek_ingest::{process, PipelineParams};
use heatseek_mesh::shapes::ladder_model;
use heatseek_mesh::{write, Input, LoadOptions};
use std::time::Instant;

fn main() {
    let ns: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("n"))
        .collect();
    let params = PipelineParams {
        thumbnail_size: 0,
        ..PipelineParams::default()
    };
    let mut rungs = Vec::new();
    for &n in &ns {
        let m = ladder_model(n);
        let bytes = write::ply(
            &m,
            heatseek_mesh::write::PlyEncoding::BinaryLittleEndian,
            true,
        );
        let t = Instant::now();
        let p = process(
            &Input::bytes(&bytes).named("ladder.ply"),
            &LoadOptions {
                max_vertices: 50_000_000,
                max_faces: 50_000_000,
                ..LoadOptions::default()
            },
            &params,
        )
        .expect("processed");
        let secs = t.elapsed().as_secs_f64();
        eprintln!(
            "n = {n}: {:?}\n  λ·A {:?}",
            p.resolution,
            &p.spectrum.eigenvalues[1..11]
        );
        rungs.push((n, m.vertices.len(), p, secs));
    }
    let (_, _, finest, _) = rungs.last().expect("a rung");
    let reference = finest.summary.mean_signature();
    println!("| n | vertices in | working | what was done | λ1..λ10 max change | λ2..λ10 max change | mean signature change | pipeline s |");
    println!("|---|---|---|---|---|---|---|---|");
    for (n, v, p, secs) in &rungs {
        let change = |from: usize| {
            (from..=10)
                .map(|j| {
                    let (a, b) = (p.spectrum.eigenvalues[j], finest.spectrum.eigenvalues[j]);
                    (a - b).abs() / b
                })
                .fold(0.0, f64::max)
        };
        let sig = p.summary.mean_signature();
        let l1 = sig
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .sum::<f64>()
            / reference.iter().map(|b| b.abs()).sum::<f64>();
        println!(
            "| {n} | {v} | {} | {} | {:.4} | {:.4} | {:.4} | {secs:.2} |",
            p.resolution.vertices_after,
            p.resolution.action,
            change(1),
            change(2),
            l1
        );
    }
}
