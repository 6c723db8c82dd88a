//! `heatseek inspect FILE… [--json] [--working]`: load each file and report
//! what a user needs to know about it, or its typed error; with `--working`,
//! also what the working resolution makes of it (the mesh the spectrum is
//! computed on). One bad file does not stop the others; the exit code is 1
//! if any failed.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use heatseek_mesh::{load_path, LoadedMesh, MeshError};

use crate::config::Config;
use serde_json::json;

#[derive(clap::Args)]
pub struct Args {
    /// Mesh files (OBJ, glTF/GLB, OFF, PLY, STL).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// One JSON object per file, one per line.
    #[arg(long)]
    json: bool,
    /// Configuration file (TOML) overriding config/default.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Most vertices a file may have (overrides the configuration).
    #[arg(long)]
    max_vertices: Option<usize>,
    /// Most faces a file may have (overrides the configuration).
    #[arg(long)]
    max_faces: Option<usize>,
    /// Welding tolerance, relative to the bounding-box diagonal (negative: off).
    #[arg(long, allow_hyphen_values = true)]
    weld_tolerance: Option<f64>,
    /// Also build the working mesh (`[pipeline.resolution]`) and report it.
    #[arg(long)]
    working: bool,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let config = Config::load(args.config.as_deref())?;
    let resolution = config.pipeline.resolution;
    let mut opts = config.mesh;
    opts.max_vertices = args.max_vertices.unwrap_or(opts.max_vertices);
    opts.max_faces = args.max_faces.unwrap_or(opts.max_faces);
    opts.weld_tolerance = args.weld_tolerance.unwrap_or(opts.weld_tolerance);
    // Local files may use external glTF buffers from their own folder.
    opts.allow_external_buffers = true;
    let mut failed = 0;
    for path in &args.files {
        let start = Instant::now();
        let result = load_path(path, &opts);
        let seconds = start.elapsed().as_secs_f64();
        if result.is_err() {
            failed += 1;
        }
        let working = match (&result, args.working) {
            (Ok(m), true) => Some(
                heatseek_mesh::working_mesh_of(&m.mesh, &resolution, Some(m.stats.components)).1,
            ),
            _ => None,
        };
        if args.json {
            let mut v = to_json(path, &result, seconds);
            if let Some(w) = &working {
                v["working"] = json!(w);
            }
            println!("{v}");
        } else {
            print_text(path, &result, seconds);
            if let Some(w) = &working {
                println!(
                    "  working mesh    {} vertices, {} faces, {} components ({}, {:.1} ms; {} gap vertices welded)",
                    w.vertices_after,
                    w.faces_after,
                    w.components_after,
                    w.action,
                    w.ms,
                    w.gap_vertices_welded
                );
            }
        }
    }
    if !args.json && args.files.len() > 1 {
        println!(
            "{} files, {} loaded, {} failed",
            args.files.len(),
            args.files.len() - failed,
            failed
        );
    }
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn to_json(
    path: &std::path::Path,
    result: &Result<LoadedMesh, MeshError>,
    seconds: f64,
) -> serde_json::Value {
    match result {
        Ok(m) => json!({
            "file": path.display().to_string(),
            "ok": true,
            "format": m.format.name(),
            "input": {"vertices": m.input_vertices, "faces": m.input_faces, "triangles": m.input_triangles},
            "mesh": m.stats,
            "repair": m.report,
            "repair_summary": m.report.summary(),
            "load_seconds": seconds,
        }),
        Err(e) => json!({
            "file": path.display().to_string(),
            "ok": false,
            "error": {"code": e.code(), "message": e.to_string()},
            "load_seconds": seconds,
        }),
    }
}

fn print_text(path: &std::path::Path, result: &Result<LoadedMesh, MeshError>, seconds: f64) {
    println!("{}", path.display());
    match result {
        Ok(m) => {
            let s = &m.stats;
            println!("  format          {}", m.format);
            println!(
                "  vertices        {} in file, {} after repair",
                m.input_vertices, s.vertices
            );
            println!(
                "  faces           {} in file ({} triangles), {} after repair",
                m.input_faces, m.input_triangles, s.faces
            );
            println!("  components      {}", s.components);
            println!("  boundary edges  {}", s.boundary_edges);
            println!("  non-manifold    {} edges", s.non_manifold_edges);
            println!("  area            {:.6e}", s.area);
            println!(
                "  bounding box    [{:.4}, {:.4}, {:.4}] – [{:.4}, {:.4}, {:.4}] (diagonal {:.4})",
                s.bbox_min[0],
                s.bbox_min[1],
                s.bbox_min[2],
                s.bbox_max[0],
                s.bbox_max[1],
                s.bbox_max[2],
                s.diagonal
            );
            println!("  repair          {}", m.report.summary());
            if m.report.orientation_conflicts > 0 {
                println!(
                    "                  {} edges could not be oriented consistently",
                    m.report.orientation_conflicts
                );
            }
            println!("  load time       {:.1} ms", seconds * 1e3);
        }
        Err(e) => println!("  error [{}]     {e}", e.code()),
    }
}
