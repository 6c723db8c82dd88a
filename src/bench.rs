//! `heatseek bench eigen MESH… [--k 200] [--threads N] [--json]`: times the
//! spectral core (assembly, factorization, iteration, verification) on real
//! meshes, in the mesh's own units (no scale normalization), so that its
//! eigenvalues and timings compare directly with the reference's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use heatseek_mesh::load_path;
use heatseek_spectral::{
    solve_eigen, BoundaryCondition, EigenCount, EigenOptions, LaplaceBeltrami, LaplacianOptions,
    MassKind,
};
use serde_json::json;

use crate::config::Config;

#[derive(clap::Subcommand)]
pub enum Bench {
    /// Smallest eigenpairs of L φ = λ M φ: timings, residuals, inertia check.
    Eigen(EigenArgs),
    /// Record sizes, re-encoding rate and index load time of a store.
    Store(crate::bench_store::StoreArgs),
    /// Class retrieval of the extrinsic descriptors (D2, depth buffer,
    /// spherical harmonics) and their fusions with given distances.
    Extrinsic(crate::bench_extrinsic::ExtrinsicArgs),
    /// Add synthetic shapes drawn around a store's own shapes (a benchmark
    /// embedded in a large library).
    Distractors(crate::bench_radii::DistractorArgs),
    /// The partitioned neighbourhood build of a store's SS-BoF bags against
    /// the exact radii.
    Radii(crate::bench_radii::RadiiArgs),
}

#[derive(clap::Args)]
pub struct EigenArgs {
    /// Mesh files.
    #[arg(required = true)]
    meshes: Vec<PathBuf>,
    /// Eigenpairs to compute.
    #[arg(long, default_value_t = 200)]
    k: usize,
    /// Threads (1: single-threaded).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Mass matrix: lumped or voronoi.
    #[arg(long, default_value = "lumped")]
    mass: String,
    /// Boundary condition: neumann or dirichlet.
    #[arg(long, default_value = "neumann")]
    bc: String,
    /// Intrinsic Delaunay Laplacian.
    #[arg(long)]
    intrinsic_delaunay: bool,
    /// Krylov block size (0: automatic).
    #[arg(long, default_value_t = 0)]
    block: usize,
    /// Largest Krylov basis (0: automatic).
    #[arg(long, default_value_t = 0)]
    max_basis: usize,
    /// Spectrum slices (0: automatic).
    #[arg(long, default_value_t = 0)]
    slices: usize,
    /// Ritz convergence tolerance (default: the solver's, 1e-11).
    #[arg(long)]
    tol: Option<f64>,
    /// Refinement steps at most after the Krylov run (default: the
    /// solver's, 2).
    #[arg(long)]
    max_refinements: Option<usize>,
    /// Repetitions per mesh (the median is reported).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// One JSON object per line and mesh.
    #[arg(long)]
    json: bool,
}

pub fn run(bench: &Bench) -> anyhow::Result<ExitCode> {
    match bench {
        Bench::Eigen(args) => eigen(args),
        Bench::Store(args) => crate::bench_store::run(args),
        Bench::Extrinsic(args) => crate::bench_extrinsic::run(args),
        Bench::Distractors(args) => crate::bench_radii::distractors(args),
        Bench::Radii(args) => crate::bench_radii::radii(args),
    }
}

fn eigen(args: &EigenArgs) -> anyhow::Result<ExitCode> {
    let mut load = Config::load(None)?.mesh;
    load.allow_external_buffers = true;
    let lap = LaplacianOptions {
        mass: match args.mass.as_str() {
            "lumped" => MassKind::Lumped,
            "voronoi" => MassKind::Voronoi,
            other => anyhow::bail!("--mass must be lumped or voronoi, not {other}"),
        },
        boundary: match args.bc.as_str() {
            "neumann" => BoundaryCondition::Neumann,
            "dirichlet" => BoundaryCondition::Dirichlet,
            other => anyhow::bail!("--bc must be neumann or dirichlet, not {other}"),
        },
        intrinsic_delaunay: args.intrinsic_delaunay,
        ..LaplacianOptions::default()
    };
    let opts = EigenOptions {
        count: EigenCount::Fixed(args.k),
        threads: args.threads.max(1),
        block: args.block,
        max_basis: args.max_basis,
        slices: args.slices,
        tol: args.tol.unwrap_or(EigenOptions::default().tol),
        max_refinements: args
            .max_refinements
            .unwrap_or(EigenOptions::default().max_refinements),
        ..EigenOptions::default()
    };
    if !args.json {
        println!(
            "{:<40} {:>8} {:>5} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
            "mesh",
            "n",
            "k",
            "assemble",
            "factor",
            "solve",
            "verify",
            "total",
            "residual",
            "orthon.",
            "inertia"
        );
    }
    let mut failed = false;
    for path in &args.meshes {
        let mesh = load_path(path, &load).with_context(|| format!("loading {}", path.display()))?;
        let mut runs = Vec::new();
        for _ in 0..args.repeat.max(1) {
            let lb = LaplaceBeltrami::assemble(&mesh.mesh.vertices, &mesh.mesh.faces, &lap)?;
            // Keep the eigenvalues only: repeated runs must not hold several
            // #V × k eigenvector matrices (peak memory is part of the figure).
            let (basis, report) = solve_eigen(&lb, &opts)?;
            runs.push((basis.eigenvalues, report));
        }
        // The run of median total time.
        runs.sort_by(|a, b| a.1.total_s.total_cmp(&b.1.total_s));
        let (eigenvalues, r) = &runs[runs.len() / 2];
        failed |= !r.verified;
        if args.json {
            let line = json!({
                "mesh": path.display().to_string(),
                "n": r.n_vertices,
                "n_active": r.n,
                "k": r.k,
                "threads": r.threads,
                "method": r.method,
                "assembly_s": r.assembly_s,
                "factor_s": r.factor_s,
                "factor_nnz": r.factor_nnz,
                "supernodal_solve": r.supernodal_solve,
                "solve_s": r.solve_s,
                "solve_op_s": r.solve_op_s,
                "solve_orth_s": r.solve_orth_s,
                "solve_qr_s": r.solve_qr_s,
                "solve_rr_s": r.solve_rr_s,
                "solve_restart_s": r.solve_restart_s,
                "restarts": r.iterations,
                "solves": r.solves,
                "block": r.block,
                "max_basis": r.max_basis,
                "verify_s": r.verify_s,
                "total_s": r.total_s,
                "residual": r.residual,
                "backward_error": r.backward_error,
                "componentwise_backward_error": r.componentwise_backward_error,
                "orthonormality": r.orthonormality,
                "inertia_below": r.inertia_below,
                "computed_below": r.computed_below,
                "verified": r.verified,
                "slices": r.slices,
                "recoveries": r.recoveries,
                "refinements": r.refinements,
                "sigma": r.sigma,
                "clamped_cotangents": r.clamped_cotangents,
                "eigenvalues": eigenvalues,
            });
            println!("{line}");
        } else {
            println!(
                "{:<40} {:>8} {:>5} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.1e} {:>9.1e} {:>8}",
                path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned()),
                r.n_vertices,
                r.k,
                r.assembly_s,
                r.factor_s,
                r.solve_s,
                r.verify_s,
                r.total_s,
                r.residual,
                r.orthonormality,
                if r.verified { "ok" } else { "FAILED" }
            );
        }
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
