//! The library's vocabulary of values: methods, matches, results, errors.

use heatseek_store::{Encoding, ShapeId, ShapeRecord, VocabularyVersion};
use serde::{Deserialize, Serialize};

use crate::PipelineError;

/// How shapes are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Spatially-sensitive bag of features, L1 (eq. 8–9).
    #[default]
    Ssbof,
    /// Bag of features, L1 (eq. 6–7).
    Bof,
    /// The first eigenvalues, L2 (the paper's baseline).
    Shapedna,
    /// The model's overall form: the depth-buffer descriptor of
    /// `heatseek-extrinsic`, L1 (docs/studies/2026-12-22-extrinsic.md).
    Extrinsic,
    /// SS-BoF and the extrinsic descriptor, switched per query by how sure
    /// SS-BoF is of its nearest (`library/fused.rs`).
    Fused,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Ssbof => "ssbof",
            Method::Bof => "bof",
            Method::Shapedna => "shapedna",
            Method::Extrinsic => "extrinsic",
            Method::Fused => "fused",
        }
    }

    pub fn needs_vocabulary(self) -> bool {
        !matches!(self, Method::Shapedna | Method::Extrinsic | Method::Fused)
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        match s.to_ascii_lowercase().as_str() {
            "ssbof" | "ss-bof" => Ok(Method::Ssbof),
            "bof" => Ok(Method::Bof),
            "shapedna" | "shape-dna" | "dna" => Ok(Method::Shapedna),
            "extrinsic" | "depth-buffer" | "dbd" => Ok(Method::Extrinsic),
            "fused" => Ok(Method::Fused),
            other => Err(format!(
                "unknown method `{other}` (expected ssbof, bof, shapedna, extrinsic or fused)"
            )),
        }
    }
}

/// One ranked result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Match {
    pub id: ShapeId,
    pub name: String,
    pub distance: f32,
    pub rank: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchResult {
    pub matches: Vec<Match>,
    pub method: Method,
    /// The vocabulary version the BoF/SS-BoF distances were computed under.
    pub vocabulary: Option<VocabularyVersion>,
    /// Which ranking answered (scaled by the neighbourhood radii or not).
    pub ranking: super::RankingInfo,
}

/// Why a search or write could not be done.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    #[error(
        "no vocabulary has been trained yet, so `{0}` cannot be used: train one with \
         POST /vocabulary/retrain (or `heatseek ingest` of a library), or search with method=shapedna"
    )]
    NoVocabulary(&'static str),
    #[error("shape {0} not found")]
    ShapeNotFound(ShapeId),
    #[error("store: {0}")]
    Store(#[from] heatseek_store::StoreError),
    #[error("index: {0}")]
    Index(#[from] heatseek_index::IndexError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error("cannot train a vocabulary: {0}")]
    Training(String),
    #[error(
        "the store's current vocabulary was trained on the signature {store}, but the \
         configuration asks for {config}: new shapes would be encoded under words of another \
         signature. Set [pipeline.signature] to the store's (stores made before heatseek \
         switched its default to the log-HKS need `[pipeline.signature.hks]`, those made \
         before its t0 became 512 `[pipeline.signature.log_hks] t0 = 1024`), or ingest into \
         a new data directory"
    )]
    SignatureMismatch { store: String, config: String },
    #[error(
        "the query model has no extrinsic descriptor (no surface to describe), so `extrinsic` \
         cannot rank it: search with method=ssbof"
    )]
    NoExtrinsic,
}

impl LibraryError {
    /// The store was away or slow: the same call may succeed later.
    pub fn is_transient(&self) -> bool {
        matches!(self, LibraryError::Store(e) if e.is_transient())
    }
}

/// Figures of the loaded library.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LibraryStats {
    pub shapes: usize,
    pub vocabulary: Option<VocabularyVersion>,
    pub index_bytes: usize,
    pub load_ms: f64,
}

/// Where two meshes count as the same content: every vertex within this
/// fraction of the bounding-box diagonal of its counterpart (a million times
/// single-precision rounding, a millionth of the size).
pub const DUPLICATE_TOLERANCE: f64 = 1e-6;

/// What [`Library::commit`] did with an ingest task's shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Committed {
    /// Stored (`task.duplicate_of` says if it repeats a stored shape).
    Stored(Box<ShapeRecord>),
    /// Not stored: it repeats `duplicate_of`, and the task asked to skip.
    Skipped { duplicate_of: ShapeId },
}

/// What a query model is compared by.
#[derive(Debug, Clone)]
pub struct QueryVectors {
    pub vocabulary: Option<VocabularyVersion>,
    pub encoding: Option<Encoding>,
    pub shape_dna: Vec<f32>,
    /// The model's extrinsic descriptor (`None`: no surface to describe).
    pub extrinsic: Option<Vec<f32>>,
}
