#![doc = include_str!("../README.md")]
//!
//! ---
//!
//! # heatseek-ingest
//!
//! The engine between the numeric crates and the HTTP layer:
//!
//! - [`pipeline`]: one model from bytes to its per-shape record (pure
//!   computation: mesh → Laplacian → eigenbasis → HKS → summary, Shape DNA,
//!   BoF/SS-BoF);
//! - [`Library`]: the store and the in-memory indexes (search, commit,
//!   delete, the atomic vocabulary switch);
//! - [`Worker`]: threads that run the persisted task queue.

pub mod admission;
pub mod fault;
pub mod library;
pub mod pipeline;
pub mod ranking;
pub mod settings;
pub mod worker;

pub use admission::{
    admit, admitted_key, estimate_job_bytes, job_estimate, job_estimate_of, spectral_bytes,
    AdmittedModels, MemoryBudget, Reservation,
};
pub use heatseek_index::IndexError;
pub use library::{
    spawn_describer, spawn_radii_builder, Committed, DescribeProgress, FeedStatus, Library,
    LibraryError, LibraryStats, Match, Method, QueryVectors, Radii, RankingInfo, SearchResult,
    StuckChange, DUPLICATE_TOLERANCE,
};
pub use pipeline::{
    check_model, check_size, extrinsic_descriptor, load_model, process, process_loaded, reencode,
    solve_verified, Loaded, PipelineParams, Processed, EIGEN_INTRINSIC_FALLBACKS, EIGEN_RETRIES,
    EIGEN_UNVERIFIED, EXTRINSIC_KIND, EXTRINSIC_VALUES, FALLBACK_ATTEMPT_OFFSET,
};
pub use ranking::{BagNormalization, RadiiBuild, RankingParams};
pub use settings::{SettingsCheck, PIPELINE_REVISION};
pub use worker::{retrain_as_task, LeaseRenewer, Listener, Retrained, Worker, WorkerConfig};

/// Why the pipeline could not make a record of a model.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Mesh(#[from] heatseek_mesh::MeshError),
    #[error(
        "the mesh has {vertices} vertices; at least {need} are needed for its spectrum \
         (Shape DNA and the heat kernel signatures need that many eigenpairs)"
    )]
    TooSmall { vertices: usize, need: usize },
    #[error("eigen solve failed: {0}")]
    Spectral(#[from] heatseek_spectral::SpectralError),
    #[error(
        "the eigen solve could not be verified after every retry ({0}); \
         the shape was not stored"
    )]
    Unverified(String),
    #[error("descriptor: {0}")]
    Descriptor(#[from] heatseek_descriptor::DescriptorError),
}

impl PipelineError {
    /// A stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            PipelineError::Mesh(e) => e.code(),
            PipelineError::TooSmall { .. } => "mesh_too_small",
            PipelineError::Spectral(_) => "eigen_failed",
            PipelineError::Unverified(_) => "eigen_unverified",
            PipelineError::Descriptor(_) => "descriptor_failed",
        }
    }

    /// Whether the model itself is at fault (as opposed to the server).
    pub fn is_input_error(&self) -> bool {
        match self {
            PipelineError::Mesh(e) => e.code() != "io_error",
            PipelineError::TooSmall { .. }
            | PipelineError::Spectral(_)
            | PipelineError::Unverified(_) => true,
            PipelineError::Descriptor(_) => true,
        }
    }
}

/// A stable machine-readable code of a library error.
pub fn error_code(e: &LibraryError) -> &'static str {
    match e {
        LibraryError::NoVocabulary(_) => "no_vocabulary",
        LibraryError::ShapeNotFound(_) => "shape_not_found",
        LibraryError::Store(_) => "store_error",
        LibraryError::Index(e) => e.code(),
        LibraryError::Pipeline(e) => e.code(),
        LibraryError::Training(_) => "training_failed",
        LibraryError::SignatureMismatch { .. } => "signature_mismatch",
        LibraryError::NoExtrinsic => "no_extrinsic_descriptor",
    }
}
