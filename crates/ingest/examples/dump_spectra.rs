//! Research tool: dumps, for every mesh listed in a benchmark's `labels.tsv`,
//! the area-normalized eigenbasis at N vertices drawn in proportion to area,
//! so that signature and encoding variants can be explored outside the
//! engine (the numbers reported come from `heatseek eval`, not from this).
//!
//!   cargo run --release -p heatseek-ingest --example dump_spectra -- \
//!       BENCH OUT [--samples N] [--voronoi] [--dirichlet] [--idt]
//!
//! OUT/index.tsv: `i  file  n  k  vertices`; OUT/i.bin, little endian:
//! f64 eigenvalues (k), f32 φ (n by k, row-major), the samples' eigenvector
//! rows; every sample stands for area A0/n.
use std::io::Write;
use std::path::PathBuf;

use heatseek_descriptor::Spectrum;
use heatseek_mesh::{Input, LoadOptions};
use heatseek_spectral::{
    solve_eigen, BoundaryCondition, EigenCount, EigenOptions, LaplaceBeltrami, LaplacianOptions,
    MassKind,
};
use rayon::prelude::*;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let bench = PathBuf::from(&args[0]);
    let out = PathBuf::from(&args[1]);
    let mut samples = 2000usize;
    let mut opts = LaplacianOptions::default();
    let mut i = 2;
    while i < args.len() {
        match args[i].as_str() {
            "--samples" => {
                samples = args[i + 1].parse().unwrap();
                i += 1;
            }
            "--voronoi" => opts.mass = MassKind::Voronoi,
            "--dirichlet" => opts.boundary = BoundaryCondition::Dirichlet,
            "--idt" => opts.intrinsic_delaunay = true,
            a => panic!("unknown argument {a}"),
        }
        i += 1;
    }
    std::fs::create_dir_all(&out).unwrap();
    let labels = std::fs::read_to_string(bench.join("labels.tsv")).unwrap();
    let files: Vec<String> = labels
        .lines()
        .skip(1)
        .filter_map(|l| l.split('\t').next().map(str::to_owned))
        .collect();
    let rows: Vec<String> = files
        .par_iter()
        .enumerate()
        .with_min_len(1)
        .map(|(i, f)| {
            let bytes = std::fs::read(bench.join(f)).unwrap();
            let loaded =
                heatseek_mesh::load(&Input::bytes(&bytes).named(f), &LoadOptions::default())
                    .unwrap();
            let lb = LaplaceBeltrami::assemble(&loaded.mesh.vertices, &loaded.mesh.faces, &opts)
                .unwrap();
            let n = loaded.mesh.vertices.len();
            let (basis, _) = solve_eigen(
                &lb,
                &EigenOptions {
                    count: EigenCount::Fixed(200.min(n - 1)),
                    threads: 1,
                    ..EigenOptions::default()
                },
            )
            .unwrap();
            let sp = Spectrum::normalized(
                &basis.eigenvalues,
                basis.eigenvectors.as_ref(),
                &basis.mass,
                Some(2e4),
            );
            // Systematic sampling in proportion to area over valid vertices.
            let w: Vec<f64> = (0..n)
                .map(|x| if sp.valid[x] { sp.mass[x] } else { 0.0 })
                .collect();
            let total: f64 = w.iter().sum();
            let step = total / samples as f64;
            let mut picks = Vec::with_capacity(samples);
            let (mut acc, mut next) = (0.0, step / 2.0);
            for (x, &wx) in w.iter().enumerate() {
                acc += wx;
                while acc > next && picks.len() < samples {
                    picks.push(x);
                    next += step;
                }
            }
            let k = sp.eigenvalues.len();
            let mut buf = Vec::with_capacity(8 * k + 4 * picks.len() * k);
            for l in &sp.eigenvalues {
                buf.extend_from_slice(&l.to_le_bytes());
            }
            for &x in &picks {
                for j in 0..k {
                    buf.extend_from_slice(&(sp.eigenvectors[(x, j)] as f32).to_le_bytes());
                }
            }
            std::fs::write(out.join(format!("{i}.bin")), buf).unwrap();
            eprintln!("{i} {f} {n}");
            format!("{i}\t{f}\t{}\t{k}\t{n}", picks.len())
        })
        .collect();
    let mut index = std::fs::File::create(out.join("index.tsv")).unwrap();
    for r in rows {
        writeln!(index, "{r}").unwrap();
    }
}
