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
    working_mesh_of, Format, Input, LoadOptions, LoadedMesh, Mesh, MeshDigest, MeshStats,
    RepairReport, ResolutionOptions, ResolutionReport,
};
use heatseek_spectral::{
    solve_eigen, BoundaryCondition, EigenCount, EigenOptions, Eigenbasis, LaplaceBeltrami,
    LaplacianOptions, MassKind, Shift, SolveReport, SpectralError,
};
use heatseek_store::{Encoding, ExtrinsicDescriptor, SpectrumInfo, Stage};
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
    /// The vertex band of the spectral stage (`[pipeline.resolution]`).
    pub resolution: ResolutionOptions,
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
            // Weyl's law λ_j ≈ 4πj/A0 puts λ_130 at 0.082 for A0 = 2e4:
            // its heat kernel term at the smallest time used (the summary's
            // and SS-BoF's t = 256) is e^(−21) ≈ 1e-9, below the summary's
            // tolerance; Shape DNA needs 100 after the zero eigenvalue.
            // 200 cost 1.5× the solve time for nothing the descriptors see.
            eigenpairs: 130,
            // One thread per solve: the worker and the search queue run
            // solves side by side instead (each solve is mostly small dense
            // products that two threads barely speed up: 2.40 s against
            // 2.50 s at 10k vertices).
            threads: 1,
            resolution: ResolutionOptions::default(),
            laplacian: LaplacianParams::default(),
            area: 2e4,
            signature: SignatureParams::default(),
            // The paper's is 1024; 256 ranked best on the study's first half
            // (docs/studies/2026-12-13-retrieval-study.md).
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
    /// The clean mesh as loaded (the duplicate check and the thumbnail
    /// use it; the spectrum comes from its working resolution).
    pub mesh: Mesh,
    /// The working mesh the spectrum, the signatures and the summary were
    /// computed on (in the model's coordinates).
    pub working: Mesh,
    /// What the working resolution did.
    pub resolution: ResolutionReport,
    /// Eigen solves it took (a retry after an unverified result counts).
    pub eigen_attempts: u32,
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
    /// The loaded model's extrinsic descriptor ([`extrinsic_descriptor`];
    /// `None` where it has no surface to describe).
    pub extrinsic: Option<ExtrinsicDescriptor>,
    pub stages: Vec<Stage>,
}

/// The name of the extrinsic descriptor heatseek computes, with its
/// parameters: a stored descriptor of another kind is not compared with it.
pub const EXTRINSIC_KIND: &str = "depth-buffer/64/8/mirror";

/// Values of an [`EXTRINSIC_KIND`] descriptor: six views, 45 mirror-invariant
/// Fourier magnitudes each.
pub const EXTRINSIC_VALUES: usize = 6 * 45;

/// The depth-buffer descriptor of the loaded model (the original
/// tessellation, not the working mesh: its silhouette is the model's own,
/// and the descriptor is cheap at any size); `None` where the model has no
/// surface to describe.
///
/// The depth buffer was chosen over the spherical harmonic descriptor and D2
/// by class retrieval on the development part of the everyday-object list
/// (docs/studies/2026-12-22-extrinsic.md).
pub fn extrinsic_descriptor(mesh: &Mesh) -> Option<ExtrinsicDescriptor> {
    heatseek_extrinsic::depth_buffer_descriptor(
        &mesh.vertices,
        &mesh.faces,
        &heatseek_extrinsic::DepthBufferParams::default(),
    )
    .ok()
    .map(|values| ExtrinsicDescriptor {
        kind: EXTRINSIC_KIND.into(),
        values,
    })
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
    let t = Instant::now();
    let (work, resolution) = working_mesh_of(
        &loaded.mesh,
        &params.resolution,
        Some(loaded.stats.components),
    );
    stage(&mut stages, "resolution", t);
    let n = work.vertices.len();
    let need = check_size(n, resolution.components_after, params)?;
    let t = Instant::now();
    let lb = LaplaceBeltrami::assemble(&work.vertices, &work.faces, &params.laplacian.options())?;
    stage(&mut stages, "laplacian", t);
    let t = Instant::now();
    let k = eigenpairs_for(n, resolution.components_after, params).max(need);
    let mut outcome = try_solves(&lb, k, params.threads, false)?;
    if let Err(reason) = &outcome {
        if !params.laplacian.intrinsic_delaunay {
            // The cotangent weights of needle triangles (CAD exports, badly
            // refined fans) can make the pencil too ill-conditioned to
            // verify; the intrinsic Delaunay triangulation of the same
            // surface (same geometry, the same operator in the limit,
            // non-negative weights) usually is not. Logged and counted, and
            // the shape's attempt count says it (FALLBACK_ATTEMPT_OFFSET).
            EIGEN_INTRINSIC_FALLBACKS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            tracing::warn!(
                vertices = n,
                k,
                previous = %reason,
                "eigen solve not verified on the cotangent Laplacian, retrying on the intrinsic Delaunay one"
            );
            let opts = LaplacianOptions {
                intrinsic_delaunay: true,
                ..params.laplacian.options()
            };
            let lb = LaplaceBeltrami::assemble(&work.vertices, &work.faces, &opts)?;
            outcome = try_solves(&lb, k, params.threads, true)?
                .map(|(basis, report, a)| (basis, report, a + FALLBACK_ATTEMPT_OFFSET));
        }
    }
    let (mut basis, mut report, mut eigen_attempts) = outcome.map_err(unverified)?;
    // Zero eigenvalues beyond the parts the mesh has (a part the Laplacian
    // sees as several: pieces joined only through faces whose cotangent
    // weights vanish) take pairs from Shape DNA and the signatures: solved
    // once more with one pair more per extra zero.
    let zeros = zero_eigenvalues(&basis);
    let components = resolution.components_after.max(1);
    if zeros > components && basis.eigenvalues.len() < n {
        let k2 = (k + zeros - components).min(n);
        // on the Laplacian that verified (the intrinsic one after a fallback)
        let lb2 = if eigen_attempts > FALLBACK_ATTEMPT_OFFSET {
            let opts = LaplacianOptions {
                intrinsic_delaunay: true,
                ..params.laplacian.options()
            };
            LaplaceBeltrami::assemble(&work.vertices, &work.faces, &opts)?
        } else {
            lb
        };
        let (b, r, a) = try_solves(&lb2, k2, params.threads, true)?.map_err(unverified)?;
        basis = b;
        report = r;
        eigen_attempts += a;
    }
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
        heatseek_render::render_thumbnail(
            &loaded.mesh.vertices,
            &loaded.mesh.faces,
            &heatseek_render::ThumbnailOptions {
                size: params.thumbnail_size,
                ..Default::default()
            },
        )
    });
    stage(&mut stages, "thumbnail", t);
    let t = Instant::now();
    let extrinsic = extrinsic_descriptor(&loaded.mesh);
    stage(&mut stages, "extrinsic", t);
    let t = Instant::now();
    let summary = ShapeSummary::build(&spectrum, &descriptors, &params.signature, &params.summary)?;
    let dna = shape_dna(&spectrum, params.shape_dna)?;
    stage(&mut stages, "summary", t);
    Ok(Processed {
        format: loaded.format,
        mesh: loaded.mesh,
        working: work,
        resolution,
        eigen_attempts,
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
        extrinsic,
        stages,
    })
}

/// The eigenpairs asked of a working mesh of `vertices` vertices and
/// `components` parts: [`PipelineParams::eigenpairs`] for one part, and
/// one more for every further part.
///
/// Each part without a Dirichlet boundary has a zero eigenvalue (its
/// constant), which carries no geometry. A fixed count would leave a model
/// of 40 separate parts (a keyboard's keys) with 40 of its 130 pairs
/// spent on constants, and Shape DNA, 100 eigenvalues after the zeros,
/// without enough pairs. With one pair more per part the count of non-zero
/// eigenvalues below a given λ is what Weyl's law gives for the model's
/// whole area, however many parts it is made of (the part-count-independent
/// reading): λ_j·A ≈ 4πj summed over the parts is the law of their union.
///
/// Inputs: the working mesh's vertex and part counts. Output: k ≤ vertices − 1.
pub fn eigenpairs_for(vertices: usize, components: usize, params: &PipelineParams) -> usize {
    (params.eigenpairs + components.saturating_sub(1)).min(vertices.saturating_sub(1))
}

/// Eigenvalues of a basis that are zero up to round-off (the test of
/// `heatseek_descriptor::Spectrum::zero_eigenvalues`: λ·A below 1e-6).
fn zero_eigenvalues(basis: &Eigenbasis) -> usize {
    let area: f64 = basis.mass.iter().sum();
    basis
        .eigenvalues
        .iter()
        .take_while(|&&l| l * area < 1e-6)
        .count()
}

/// Refuses a working mesh too coarse for the pipeline; returns the fewest
/// eigenpairs it needs. Shape DNA needs `shape_dna` eigenvalues after one
/// zero eigenvalue per component, so a mesh with fewer vertices than that
/// cannot give a meaningful spectrum (with the default band every mesh is
/// refined far above this first).
///
/// Inputs: the working mesh's vertex and component counts.
pub fn check_size(
    vertices: usize,
    components: usize,
    params: &PipelineParams,
) -> Result<usize, PipelineError> {
    let need = params.shape_dna + components + 1;
    if vertices < need {
        return Err(PipelineError::TooSmall { vertices, need });
    }
    Ok(need)
}

/// Whether a loaded model will be large enough for the pipeline once at its
/// working resolution (what an upload is checked for before it is
/// acknowledged). Cheap: the working mesh is built only for a mesh that is
/// too small as it is.
pub fn check_model(loaded: &LoadedMesh, params: &PipelineParams) -> Result<(), PipelineError> {
    let (n, c) = (loaded.mesh.vertices.len(), loaded.stats.components);
    if check_size(n, c, params).is_ok() {
        return Ok(());
    }
    let (work, r) = working_mesh_of(&loaded.mesh, &params.resolution, Some(c));
    check_size(work.vertices.len(), r.components_after, params).map(|_| ())
}

/// Retries of eigen solves (see [`solve_verified`]).
pub static EIGEN_RETRIES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
/// Eigenproblems that stayed unverified after every retry (their task
/// failed with `eigen_unverified`).
pub static EIGEN_UNVERIFIED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The k smallest eigenpairs, verified, or an error: never an unverified
/// spectrum in silence.
///
/// A failed or unverified solve (inertia count, residual above 1e-8 where
/// the componentwise backward error is also above 1e-12, orthonormality;
/// after the solver's own refinement steps, see
/// [`heatseek_spectral::EigenOptions::max_refinements`]) is retried on one thread with another start block, a shift farther
/// below the spectrum and twice the restarts, then, for problems of up to
/// 3,000 unknowns, by the dense solver ([`process_loaded`] then tries the
/// intrinsic Delaunay Laplacian). Each retry is
/// logged and counted ([`EIGEN_RETRIES`], exported by `/metrics`). Output:
/// the basis, the report of the verified solve and the number of solves.
pub fn solve_verified(
    lb: &LaplaceBeltrami,
    k: usize,
    threads: usize,
) -> Result<(Eigenbasis, SolveReport, u32), PipelineError> {
    try_solves(lb, k, threads, false)?.map_err(unverified)
}

/// Laplacians rebuilt on the intrinsic Delaunay triangulation after every
/// solve on the cotangent Laplacian stayed unverified (see
/// [`process_loaded`]).
pub static EIGEN_INTRINSIC_FALLBACKS: std::sync::atomic::AtomicU64 =
    std::sync::atomic::AtomicU64::new(0);

/// A shape's `eigen_attempts` above this count were solved on the
/// intrinsic Delaunay Laplacian after the cotangent one's (at most 3)
/// attempts failed: 11, 12 and 13 are its first, second and third.
pub const FALLBACK_ATTEMPT_OFFSET: u32 = 10;

/// Counts, logs and reports a problem that stayed unverified.
fn unverified(reason: String) -> PipelineError {
    EIGEN_UNVERIFIED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    tracing::error!(reason = %reason, "eigen solve could not be verified");
    PipelineError::Unverified(reason)
}

/// The attempts of [`solve_verified`] on one Laplacian: `Ok(Ok(..))` the
/// first verified one and the solves it took, `Ok(Err(reason))` when none
/// verified (not yet counted as unverified: the caller may try another
/// Laplacian). `retry`: an earlier Laplacian of the same mesh failed, so
/// every solve here counts as a retry.
#[allow(clippy::type_complexity)]
fn try_solves(
    lb: &LaplaceBeltrami,
    k: usize,
    threads: usize,
    retry: bool,
) -> Result<Result<(Eigenbasis, SolveReport, u32), String>, PipelineError> {
    use std::sync::atomic::Ordering::Relaxed;
    let base = EigenOptions {
        count: EigenCount::Fixed(k),
        threads: threads.max(1),
        ..EigenOptions::default()
    };
    let area: f64 = lb.mass.iter().sum();
    let attempts = [
        base,
        EigenOptions {
            threads: 1,
            seed: base.seed.wrapping_add(7919),
            // −2π/A by default; −20π/A puts σ farther from λ_0 = 0 (a
            // better conditioned factor when near-zero eigenvalues cluster)
            shift: Shift::Fixed(-20.0 * std::f64::consts::PI / area.max(f64::MIN_POSITIVE)),
            max_restarts: 2 * base.max_restarts,
            ..base
        },
        EigenOptions {
            threads: 1,
            method: heatseek_spectral::Method::Dense,
            ..base
        },
    ];
    let n = lb.active.len();
    let mut last: Option<String> = None;
    for (i, opts) in attempts.iter().enumerate() {
        if matches!(opts.method, heatseek_spectral::Method::Dense) && n > 3000 {
            continue;
        }
        if i > 0 || retry {
            EIGEN_RETRIES.fetch_add(1, Relaxed);
        }
        if i > 0 {
            tracing::warn!(
                attempt = i + 1,
                vertices = n,
                k,
                previous = last.as_deref().unwrap_or(""),
                "eigen solve not verified, retrying"
            );
        }
        match solve_eigen(lb, opts) {
            Ok((basis, report)) if report.verified => {
                return Ok(Ok((basis, report, i as u32 + 1)));
            }
            Ok((_, report)) => {
                last = Some(format!(
                    "residual {:.1e}, componentwise backward error {:.1e}, orthonormality {:.1e}, {} eigenvalues below τ by inertia, {} computed",
                    report.residual,
                    report.componentwise_backward_error,
                    report.orthonormality,
                    report.inertia_below,
                    report.computed_below
                ));
            }
            // a factorization that lost positive definiteness to rounding
            // (needle triangles of weight ~1e6 beside masses of 1e-9: a
            // sword's blade) is retried like an unverified result: the
            // next attempt's shift is ten times farther below the spectrum
            Err(
                e @ (SpectralError::NoConvergence(_)
                | SpectralError::Verification(_)
                | SpectralError::Factorization(_)),
            ) => {
                last = Some(e.to_string());
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(Err(last.unwrap_or_default()))
}

impl Processed {
    /// BoF and SS-BoF under `vocabulary` at diffusion time `t`, through the
    /// shape's summary: the way every stored shape is encoded, at ingest and
    /// after every retrain, so that a query and the library vector of the
    /// same mesh are the same computation on the same numbers (an exact
    /// query against summary-encoded library vectors differed by 6–9% with
    /// hard words, enough to rank another shape first).
    pub fn encode(&self, vocabulary: &Vocabulary, t: f64) -> Result<Encoding, PipelineError> {
        reencode(&self.summary, vocabulary, t)
    }

    /// BoF and SS-BoF through the full eigenbasis (eq. 6 and 8 as written),
    /// what the summary approximates; for measuring that approximation.
    pub fn encode_exact(&self, vocabulary: &Vocabulary, t: f64) -> Result<Encoding, PipelineError> {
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
