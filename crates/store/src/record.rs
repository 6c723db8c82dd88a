//! What the store keeps. A shape is split over three trees so that loading
//! the in-memory index reads only what it needs:
//!
//! - [`ShapeRecord`] (`shapes`, a few KiB): name, file, format, content hash,
//!   mesh statistics, repair report, Shape DNA;
//! - [`ShapeSummary`] (`summaries`, up to ~200 KiB): what re-encoding under a
//!   new vocabulary needs, read only by a retrain;
//! - [`Encoding`] (`encodings`, keyed by vocabulary version and shape): the
//!   BoF and SS-BoF vectors under one vocabulary.

use heatseek_descriptor::{Vocabulary, VocabularyParams};
use heatseek_mesh::{MeshDigest, MeshStats, RepairReport, ResolutionReport};
use serde::{Deserialize, Serialize};

pub use heatseek_descriptor::ShapeSummary;

pub type ShapeId = u64;
pub type TaskId = u64;
pub type VocabularyVersion = u32;

/// A model's extrinsic descriptor (`heatseek-extrinsic`): its overall form
/// in space, computed from the loaded model. `kind` names the descriptor and
/// its parameters, so that one computed otherwise is recognised (and
/// recomputed) rather than compared with the others.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtrinsicDescriptor {
    pub kind: String,
    pub values: Vec<f32>,
}

/// One stored shape, without its summary and encodings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShapeRecord {
    pub id: ShapeId,
    pub name: String,
    /// The uploaded file's name, when it had one.
    pub file_name: Option<String>,
    /// Format name as `heatseek_mesh::Format::name` gives it.
    pub format: String,
    /// SHA-256 of the uploaded bytes, lower-case hex.
    pub content_hash: String,
    pub upload_bytes: u64,
    /// Whether the original upload is kept (`GET /shapes/{id}/model`).
    pub upload_kept: bool,
    /// Milliseconds since the Unix epoch.
    pub created_ms: u64,
    /// Optional collection a search can be restricted to.
    pub collection: Option<String>,
    pub stats: MeshStats,
    pub repair: RepairReport,
    pub spectrum: SpectrumInfo,
    /// The first eigenvalues of the area-normalized shape (Shape DNA).
    pub shape_dna: Vec<f32>,
    /// The content fingerprint of the clean mesh, to recognise the same
    /// mesh uploaded again in other bytes (`None` for shapes stored before
    /// schema 3 whose upload was not kept).
    pub digest: Option<MeshDigest>,
    /// What the working resolution did before the spectral stage (vertices
    /// before and after, gap closing, time); `None` for shapes stored
    /// before schema 4.
    pub resolution: Option<ResolutionReport>,
    /// Eigen solves it took to get a verified spectrum (1 unless a retry
    /// was needed; 0 for shapes stored before schema 4). Above 10
    /// (`heatseek_ingest::FALLBACK_ATTEMPT_OFFSET`): the cotangent
    /// Laplacian's solves all failed and this spectrum is of the intrinsic
    /// Delaunay Laplacian (11 = its first solve).
    pub eigen_attempts: u32,
}

/// What an upload whose mesh is already in the library becomes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DuplicatePolicy {
    /// Stored as a shape of its own; the task records the shape it repeats.
    #[default]
    Keep,
    /// Not stored; the task succeeds and records the shape it repeats.
    Skip,
}

impl DuplicatePolicy {
    pub fn name(self) -> &'static str {
        match self {
            DuplicatePolicy::Keep => "keep",
            DuplicatePolicy::Skip => "skip",
        }
    }
}

impl std::str::FromStr for DuplicatePolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "keep" => Ok(DuplicatePolicy::Keep),
            "skip" => Ok(DuplicatePolicy::Skip),
            other => Err(format!(
                "unknown duplicate policy `{other}` (expected keep or skip)"
            )),
        }
    }
}

/// What the eigen solve found.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SpectrumInfo {
    pub eigenpairs: usize,
    pub lambda_max: f64,
    pub residual: f64,
    pub verified: bool,
}

/// BoF (eq. 6, V entries) and SS-BoF (eq. 8, V(V+1)/2 packed entries) of one
/// shape under one vocabulary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Encoding {
    pub bof: Vec<f32>,
    pub ssbof: Vec<f32>,
}

/// A trained vocabulary with what it was trained from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VocabularyRecord {
    pub version: VocabularyVersion,
    pub vocabulary: Vocabulary,
    pub params: VocabularyParams,
    /// The SS-BoF diffusion time the encodings under this version use.
    pub ssbof_time: f64,
    /// Shapes whose summaries were pooled.
    pub trained_on: u64,
    pub created_ms: u64,
    pub train_ms: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskStatus {
    Enqueued,
    Processing,
    Succeeded,
    Failed,
}

impl TaskStatus {
    pub fn name(self) -> &'static str {
        match self {
            TaskStatus::Enqueued => "enqueued",
            TaskStatus::Processing => "processing",
            TaskStatus::Succeeded => "succeeded",
            TaskStatus::Failed => "failed",
        }
    }

    pub fn is_finished(self) -> bool {
        matches!(self, TaskStatus::Succeeded | TaskStatus::Failed)
    }
}

impl std::str::FromStr for TaskStatus {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "enqueued" => TaskStatus::Enqueued,
            "processing" => TaskStatus::Processing,
            "succeeded" => TaskStatus::Succeeded,
            "failed" => TaskStatus::Failed,
            other => return Err(format!("unknown task status `{other}`")),
        })
    }
}

/// An upload waiting to become a shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IngestTask {
    /// The id the shape will have (known when the upload is acknowledged).
    pub shape: ShapeId,
    pub name: String,
    pub file_name: Option<String>,
    /// Explicit format, if the client named one.
    pub format: Option<String>,
    /// Content hash of the upload in the `uploads` tree.
    pub upload: String,
    pub upload_bytes: u64,
    pub keep_upload: bool,
    pub collection: Option<String>,
    /// What to do when the mesh is already in the library.
    pub on_duplicate: DuplicatePolicy,
}

/// A vocabulary retraining request; `None` takes the configured default.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RetrainTask {
    pub words: Option<usize>,
    pub samples: Option<usize>,
    pub seed: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    Ingest(IngestTask),
    Retrain(RetrainTask),
}

impl TaskKind {
    pub fn name(&self) -> &'static str {
        match self {
            TaskKind::Ingest(_) => "ingest",
            TaskKind::Retrain(_) => "retrain",
        }
    }
}

/// Why a task failed: a stable code and a message for people.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskError {
    pub code: String,
    pub message: String,
}

/// Time spent in one pipeline stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stage {
    pub name: String,
    pub ms: f64,
}

/// One unit of asynchronous work, persisted so that none is lost in a crash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    pub id: TaskId,
    pub kind: TaskKind,
    pub status: TaskStatus,
    pub error: Option<TaskError>,
    pub enqueued_ms: u64,
    pub started_ms: Option<u64>,
    pub finished_ms: Option<u64>,
    pub stages: Vec<Stage>,
    /// How many times processing started (more than one after a crash).
    pub attempts: u32,
    /// The vocabulary version a retrain produced.
    pub vocabulary: Option<VocabularyVersion>,
    /// The stored shape whose mesh an ingest task's upload repeats.
    pub duplicate_of: Option<ShapeId>,
}

impl IngestTask {
    /// The task of ingesting `upload` (content hash `hash`) as shape `shape`.
    pub fn of_upload(
        shape: ShapeId,
        upload: &crate::NewUpload,
        hash: String,
        keep_upload: bool,
    ) -> IngestTask {
        IngestTask {
            shape,
            name: upload.name.clone(),
            file_name: upload.file_name.clone(),
            format: upload.format.clone(),
            upload: hash,
            upload_bytes: upload.bytes.len() as u64,
            keep_upload,
            collection: upload.collection.clone(),
            on_duplicate: upload.on_duplicate,
        }
    }
}

impl Task {
    /// A task just enqueued (nothing run yet).
    pub fn enqueued(id: TaskId, kind: TaskKind, enqueued_ms: u64) -> Task {
        Task {
            id,
            kind,
            status: TaskStatus::Enqueued,
            error: None,
            enqueued_ms,
            started_ms: None,
            finished_ms: None,
            stages: Vec::new(),
            attempts: 0,
            vocabulary: None,
            duplicate_of: None,
        }
    }

    /// The shape an ingest task creates (none for a skipped duplicate).
    pub fn shape(&self) -> Option<ShapeId> {
        match &self.kind {
            TaskKind::Ingest(_) if self.skipped() => None,
            TaskKind::Ingest(t) => Some(t.shape),
            TaskKind::Retrain(_) => None,
        }
    }

    /// Whether an ingest task succeeded without storing its shape, because
    /// it repeats `duplicate_of` and asked to skip duplicates.
    pub fn skipped(&self) -> bool {
        matches!(&self.kind, TaskKind::Ingest(t) if t.on_duplicate == DuplicatePolicy::Skip)
            && self.duplicate_of.is_some()
            && self.status == TaskStatus::Succeeded
    }
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn content_hash(bytes: &[u8]) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in digest {
        s.push_str(&format!("{b:02x}"));
    }
    s
}
