//! Times the working resolution of mesh files, step by step:
//! `cargo run --release -p heatseek-mesh --example working_resolution -- FILE…`
//! (load, canonical frame, simplification or refinement), and prints the
//! vertex counts before and after. With `WORKING_OUT=DIR` each working mesh
//! is also written there as OFF (to time the eigen solve at the working
//! resolution against the reference).

use std::time::Instant;

use heatseek_mesh::resolution::{canonical_pose, simplify, working_mesh, ResolutionOptions};
use heatseek_mesh::{load_path, LoadOptions};

fn main() {
    let opts = ResolutionOptions::default();
    for path in std::env::args().skip(1) {
        let t = Instant::now();
        let loaded = match load_path(std::path::Path::new(&path), &LoadOptions::default()) {
            Ok(l) => l,
            Err(e) => {
                println!("{path}: {e}");
                continue;
            }
        };
        let load_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (canonical, _) = canonical_pose(&loaded.mesh);
        let frame_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (simplified, _how) = simplify(&canonical, opts.max_vertices);
        let simplify_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (split, _) = heatseek_mesh::nonmanifold::split_nonmanifold(canonical.clone());
        let split_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (filled, holes) = heatseek_mesh::holes::fill_holes(split, opts.fill_holes);
        let fill_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let _ = simplify(&filled, opts.max_vertices);
        let simplify_filled_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (work, report) = working_mesh(&loaded.mesh, &opts);
        let total_s = t.elapsed().as_secs_f64();
        if let Ok(dir) = std::env::var("WORKING_OUT") {
            let name = std::path::Path::new(&path)
                .file_stem()
                .map_or_else(|| "mesh".into(), |s| s.to_string_lossy().into_owned());
            let out = std::path::Path::new(&dir).join(format!("{name}.working.off"));
            if let Err(e) = std::fs::write(&out, heatseek_mesh::write::off(&work)) {
                println!("{}: {e}", out.display());
            }
        }
        println!(
            "{path}: {} → {} vertices ({}); load {load_s:.2} s, frame {frame_s:.2} s, simplify {simplify_s:.3} s ({} vertices), split {split_s:.3} s, {holes} holes filled in {fill_s:.3} s, simplify after that {simplify_filled_s:.3} s, working resolution in all {total_s:.3} s",
            loaded.mesh.vertices.len(),
            work.vertices.len(),
            report.action,
            simplified.vertices.len(),
        );
    }
}
