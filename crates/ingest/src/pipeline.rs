//! The pipeline of one model: bytes → repaired mesh → cotangent Laplacian →
//! eigenbasis → area-normalized spectrum → point signatures → per-shape
//! summary and Shape DNA, and, under a vocabulary, BoF and SS-BoF.
//!
//! Pure computation: no store, no I/O besides what the caller passes in.

use std::time::Instant;

use heatseek_descriptor::{
    encode, shape_dna, signature, PointSet, ShapeSummary, SignatureParams, Spectrum, SummaryParams,
    Vocabulary,
};
use heatseek_mesh::{
    Format, Input, LoadOptions, LoadedMesh, Mesh, MeshDigest, MeshStats, RepairReport,
};
use heatseek_spectral::{
    solve_eigen, BoundaryCondition, EigenCount, EigenOptions, LaplaceBeltrami, LaplacianOptions,
    MassKind,
};
use heatseek_store::{Encoding, SpectrumInfo, Stage};
use serde::{Deserialize, Serialize};

use crate::PipelineError;

/// Parameters of the pipeline (`[pipeline]` in the configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineParams {
    /// Eigenpairs k of the Laplace–Beltrami operator (fewer on meshes with
    /// fewer vertices).
    pub eigenpairs: usize,
    /// Threads of one eigen solve.
    pub threads: usize,
    /// How the Laplace–Beltrami operator is discretized.
    pub laplacian: LaplacianParams,
    /// A0: every shape is rescaled to this total area so that the diffusion
    /// times mean the same on every shape (the heat kernel is not scale
    /// invariant; the paper's times assume shapes of about this area).
    pub area: f64,
    /// The point signature (HKS by default, eq. 3–4).
    pub signature: SignatureParams,
    /// Diffusion time t of SS-BoF (eq. 8).
    pub ssbof_time: f64,
    /// Length of Shape DNA (eigenvalues after the zero ones).
    pub shape_dna: usize,
    /// The per-shape summary kept for re-encoding.
    pub summary: SummaryParams,
    /// Side of the stored thumbnail in pixels (0: none).
    pub thumbnail_size: u32,
}

impl Default for PipelineParams {
    fn default() -> Self {
        PipelineParams {
            eigenpairs: 200,
            threads: 2,
            laplacian: LaplacianParams::default(),
            area: 2e4,
            signature: SignatureParams::default(),
            // The paper's is 1024; 256 ranked best on the study's first half
            // (README, retrieval quality).
            ssbof_time: 256.0,
            shape_dna: 100,
            summary: SummaryParams::default(),
            thumbnail_size: 192,
        }
    }
}

/// `[pipeline.laplacian]`: the discretization of L and M (see
/// `heatseek_spectral::LaplacianOptions`). The defaults are the reference's
/// (lumped mass, Neumann boundary, the mesh's own triangulation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaplacianParams {
    /// "lumped" (a third of each incident triangle) or "voronoi" (mixed
    /// Voronoi areas, Meyer et al. 2003).
    pub mass: MassParam,
    /// "neumann" (natural) or "dirichlet" (zero on mesh boundaries).
    pub boundary: BoundaryParam,
    /// Build L and M on an intrinsic Delaunay triangulation of the mesh.
    pub intrinsic_delaunay: bool,
}

impl Default for LaplacianParams {
    fn default() -> Self {
        LaplacianParams {
            mass: MassParam::Lumped,
            boundary: BoundaryParam::Neumann,
            intrinsic_delaunay: false,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MassParam {
    Lumped,
    Voronoi,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryParam {
    Neumann,
    Dirichlet,
}

impl LaplacianParams {
    pub fn options(&self) -> LaplacianOptions {
        LaplacianOptions {
            mass: match self.mass {
                MassParam::Lumped => MassKind::Lumped,
                MassParam::Voronoi => MassKind::Voronoi,
            },
            boundary: match self.boundary {
                BoundaryParam::Neumann => BoundaryCondition::Neumann,
                BoundaryParam::Dirichlet => BoundaryCondition::Dirichlet,
            },
            intrinsic_delaunay: self.intrinsic_delaunay,
            ..LaplacianOptions::default()
        }
    }
}

/// Everything the pipeline learned about one model, before any vocabulary.
#[derive(Debug, Clone)]
pub struct Processed {
    pub format: Format,
    /// The clean mesh the spectrum was computed on.
    pub mesh: Mesh,
    /// Its content fingerprint (duplicate detection).
    pub digest: MeshDigest,
    pub stats: MeshStats,
    pub repair: RepairReport,
    pub spectrum_info: SpectrumInfo,
    /// The area-normalized eigenbasis (kept to encode exactly).
    pub spectrum: Spectrum,
    /// #V by D point signatures.
    pub descriptors: PointSet,
    pub summary: ShapeSummary,
    pub shape_dna: Vec<f32>,
    /// A PNG picture from the principal axes (see [`crate::thumbnail`]).
    pub thumbnail: Option<Vec<u8>>,
    pub stages: Vec<Stage>,
}

fn stage(stages: &mut Vec<Stage>, name: &str, start: Instant) {
    stages.push(Stage {
        name: name.into(),
        ms: start.elapsed().as_secs_f64() * 1e3,
    });
}

/// The first stage of the pipeline: a model loaded, repaired and
/// fingerprinted, before anything costly (a duplicate can stop here).
#[derive(Debug, Clone)]
pub struct Loaded {
    pub loaded: LoadedMesh,
    pub digest: MeshDigest,
    pub stages: Vec<Stage>,
}

/// Loads one model (parse, repair, digest).
pub fn load_model(input: &Input<'_>, mesh: &LoadOptions) -> Result<Loaded, PipelineError> {
    let mut stages = Vec::new();
    let t = Instant::now();
    let loaded = heatseek_mesh::load(input, mesh)?;
    let digest = MeshDigest::of(&loaded.mesh);
    stage(&mut stages, "load", t);
    Ok(Loaded {
        loaded,
        digest,
        stages,
    })
}

/// Runs the pipeline on one model.
pub fn process(
    input: &Input<'_>,
    mesh: &LoadOptions,
    params: &PipelineParams,
) -> Result<Processed, PipelineError> {
    process_loaded(load_model(input, mesh)?, params)
}

/// Runs the rest of the pipeline on a loaded model.
pub fn process_loaded(model: Loaded, params: &PipelineParams) -> Result<Processed, PipelineError> {
    let Loaded {
        loaded,
        digest,
        mut stages,
    } = model;
    let need = check_size(&loaded, params)?;
    let n = loaded.mesh.vertices.len();
    let t = Instant::now();
    let lb = LaplaceBeltrami::assemble(
        &loaded.mesh.vertices,
        &loaded.mesh.faces,
        &params.laplacian.options(),
    )?;
    stage(&mut stages, "laplacian", t);
    let t = Instant::now();
    let k = params.eigenpairs.min(n - 1).max(need);
    let (basis, report) = solve_eigen(
        &lb,
        &EigenOptions {
            count: EigenCount::Fixed(k),
            threads: params.threads.max(1),
            ..EigenOptions::default()
        },
    )?;
    stage(&mut stages, "eigen", t);

    let t = Instant::now();
    let spectrum = Spectrum::normalized(
        &basis.eigenvalues,
        basis.eigenvectors.as_ref(),
        &basis.mass,
        Some(params.area),
    );
    let descriptors = signature(&spectrum, &params.signature);
    stage(&mut stages, "signature", t);
    let t = Instant::now();
    let thumbnail = (params.thumbnail_size > 0).then(|| {
        crate::thumbnail::render_thumbnail(
            &loaded.mesh.vertices,
            &loaded.mesh.faces,
            &crate::thumbnail::ThumbnailOptions {
                size: params.thumbnail_size,
                ..Default::default()
            },
        )
    });
    stage(&mut stages, "thumbnail", t);
    let t = Instant::now();
    let summary = ShapeSummary::build(&spectrum, &descriptors, &params.signature, &params.summary)?;
    let dna = shape_dna(&spectrum, params.shape_dna)?;
    stage(&mut stages, "summary", t);
    Ok(Processed {
        format: loaded.format,
        mesh: loaded.mesh,
        digest,
        stats: loaded.stats,
        repair: loaded.report,
        spectrum_info: SpectrumInfo {
            eigenpairs: basis.eigenvalues.len(),
            lambda_max: spectrum.eigenvalues.last().copied().unwrap_or(0.0),
            residual: report.residual,
            verified: report.verified,
        },
        spectrum,
        descriptors,
        summary,
        shape_dna: dna.iter().map(|&v| v as f32).collect(),
        thumbnail,
        stages,
    })
}

/// Refuses a mesh too coarse for the pipeline; returns the fewest
/// eigenpairs it needs. Shape DNA needs `shape_dna` eigenvalues after one
/// zero eigenvalue per component, so a mesh with fewer vertices than that
/// cannot give a meaningful spectrum.
pub fn check_size(
    loaded: &heatseek_mesh::LoadedMesh,
    params: &PipelineParams,
) -> Result<usize, PipelineError> {
    let n = loaded.mesh.vertices.len();
    let need = params.shape_dna + loaded.stats.components + 1;
    if n < need {
        return Err(PipelineError::TooSmall { vertices: n, need });
    }
    Ok(need)
}

impl Processed {
    /// BoF and SS-BoF under `vocabulary`, exactly (through the full
    /// eigenbasis, not the summary), at diffusion time `t`.
    pub fn encode(&self, vocabulary: &Vocabulary, t: f64) -> Result<Encoding, PipelineError> {
        let (bof, ssbof) = encode(&self.spectrum, &self.descriptors, vocabulary, t)?;
        Ok(to_encoding(&bof.0, &ssbof.packed))
    }
}

/// Re-encodes a stored shape from its summary (no mesh, no eigen solve).
pub fn reencode(
    summary: &ShapeSummary,
    vocabulary: &Vocabulary,
    t: f64,
) -> Result<Encoding, PipelineError> {
    let (bof, ssbof) = summary.encode(vocabulary, t)?;
    Ok(to_encoding(&bof.0, &ssbof.packed))
}

fn to_encoding(bof: &[f64], ssbof: &[f64]) -> Encoding {
    Encoding {
        bof: bof.iter().map(|&v| v as f32).collect(),
        ssbof: ssbof.iter().map(|&v| v as f32).collect(),
    }
}
