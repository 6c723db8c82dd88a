//! # heatseek-store
//!
//! Everything heatseek persists, behind one narrow trait ([`Store`]) so that
//! the engine underneath could be replaced; the implementation is sled
//! ([`SledStore`]). sled calls itself beta, so the tests here (round trips,
//! migrations, and the crash test in the workspace's `tests/`) are what we
//! rely on.
//!
//! Trees:
//!
//! | tree | key | value |
//! |---|---|---|
//! | `meta` | name | schema version, id counters, current vocabulary, pipeline settings |
//! | `shapes` | shape id | [`ShapeRecord`] |
//! | `summaries` | shape id | [`ShapeSummary`] (what a re-encoding needs) |
//! | `encodings` | vocabulary version, shape id | [`Encoding`] (BoF, SS-BoF) |
//! | `vocabularies` | version | [`VocabularyRecord`] |
//! | `uploads` | content hash | the uploaded bytes (stored once per content) |
//! | `upload_refs` | content hash | how many tasks and shapes use it |
//! | `tasks` | task id | [`Task`] |
//! | `thumbnails` | shape id | a PNG picture of the shape |
//!
//! A shape record carries its mesh's content digest
//! (`heatseek_mesh::MeshDigest`), so that the library can recognise the
//! same mesh uploaded again in other bytes.
//!
//! Values use a compact binary encoding with a layout byte (`codec`). The
//! schema version in `meta` is checked on open: older stores are migrated by
//! the numbered migrations in the workspace's `migrations/` folder, newer
//! ones are refused.
//!
//! Durability: every method documented as *acknowledging* flushes sled to
//! disk before it returns, so a caller may acknowledge the write to a client.

mod codec;
mod record;
mod schema;
mod sled_store;
#[doc(hidden)]
pub mod testdata;

pub use record::{
    content_hash, now_ms, DuplicatePolicy, Encoding, IngestTask, RetrainTask, ShapeId, ShapeRecord,
    ShapeSummary, SpectrumInfo, Stage, Task, TaskError, TaskId, TaskKind, TaskStatus,
    VocabularyRecord, VocabularyVersion,
};
pub use schema::SCHEMA_VERSION;
pub use sled_store::{RecordSize, SledStore, StoreOptions};

/// Why a store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("storage engine: {0}")]
    Engine(String),
    #[error("stored data is corrupt: {0}")]
    Corrupt(String),
    #[error("cannot encode a value: {0}")]
    Encode(String),
    #[error(
        "the store at {path} has schema version {found}, newer than this heatseek supports \
         ({supported}); upgrade heatseek, or open a copy of the data with the version that wrote it"
    )]
    NewerSchema {
        path: String,
        found: u32,
        supported: u32,
    },
    #[error("migration {from}→{to} failed: {message}")]
    Migration { from: u32, to: u32, message: String },
    #[error("upload of {size} bytes is larger than the store's limit of {limit} bytes")]
    UploadTooLarge { size: u64, limit: u64 },
    #[error("{0} not found")]
    NotFound(String),
}

impl From<sled::Error> for StoreError {
    fn from(e: sled::Error) -> Self {
        StoreError::Engine(e.to_string())
    }
}

pub type Result<T, E = StoreError> = std::result::Result<T, E>;

/// One upload to enqueue for ingestion.
#[derive(Debug, Clone)]
pub struct NewUpload {
    pub bytes: Vec<u8>,
    pub name: String,
    pub file_name: Option<String>,
    pub format: Option<String>,
    pub collection: Option<String>,
    /// What the task does when the mesh is already in the library.
    pub on_duplicate: DuplicatePolicy,
}

/// What an ingest task produced.
#[derive(Debug, Clone)]
pub struct IngestedShape {
    pub record: ShapeRecord,
    pub summary: ShapeSummary,
    /// The encoding under the given vocabulary version, if one was current.
    pub encoding: Option<(VocabularyVersion, Encoding)>,
    /// A PNG thumbnail of the shape.
    pub thumbnail: Option<Vec<u8>>,
}

/// The store's interface. Object safe, so the rest of heatseek holds an
/// `Arc<dyn Store>`.
pub trait Store: Send + Sync {
    /// Where the data lives, for messages.
    fn location(&self) -> String;

    // ---- tasks and uploads ----

    /// Stores the uploads (once per content hash) and one ingest task for
    /// each, with fresh shape and task ids, in one transaction; acknowledging.
    fn enqueue_ingest(&self, uploads: Vec<NewUpload>) -> Result<Vec<Task>>;
    /// Enqueues a vocabulary retraining; acknowledging.
    fn enqueue_retrain(&self, retrain: RetrainTask) -> Result<Task>;
    fn task(&self, id: TaskId) -> Result<Option<Task>>;
    /// Newest first, ids at most `from`, optionally of one status.
    fn tasks(
        &self,
        status: Option<TaskStatus>,
        from: Option<TaskId>,
        limit: usize,
    ) -> Result<Vec<Task>>;
    /// Tasks not finished (enqueued or processing), oldest first.
    fn unfinished_tasks(&self) -> Result<Vec<Task>>;
    /// Counts of tasks by status: enqueued, processing, succeeded, failed.
    fn task_counts(&self) -> Result<[usize; 4]>;
    /// Replaces a task (status, timings); acknowledging.
    fn put_task(&self, task: &Task) -> Result<()>;
    fn upload(&self, hash: &str) -> Result<Option<Vec<u8>>>;
    /// Finishes an ingest task in one transaction: on success the shape, its
    /// summary and encoding are written; the task's status and the upload's
    /// reference count are updated either way; acknowledging.
    fn finish_ingest(&self, task: &Task, outcome: Option<&IngestedShape>) -> Result<()>;

    // ---- shapes ----

    fn shape(&self, id: ShapeId) -> Result<Option<ShapeRecord>>;
    fn summary(&self, id: ShapeId) -> Result<Option<ShapeSummary>>;
    /// Shapes in id order, ids greater than `after`.
    fn shapes(&self, after: Option<ShapeId>, limit: usize) -> Result<Vec<ShapeRecord>>;
    fn shape_count(&self) -> Result<usize>;
    fn scan_shapes(&self, f: &mut dyn FnMut(ShapeRecord) -> Result<()>) -> Result<()>;
    fn scan_summaries(&self, f: &mut dyn FnMut(ShapeId, ShapeSummary) -> Result<()>) -> Result<()>;
    /// Removes a shape, its summary, its encodings and (when no one else uses
    /// it) its upload; acknowledging. `None` if there was no such shape.
    fn delete_shape(&self, id: ShapeId) -> Result<Option<ShapeRecord>>;
    /// The shape's PNG thumbnail, if one was rendered.
    fn thumbnail(&self, id: ShapeId) -> Result<Option<Vec<u8>>>;
    /// Stores a thumbnail rendered later (for shapes stored without one).
    fn put_thumbnail(&self, id: ShapeId, png: &[u8]) -> Result<()>;

    // ---- encodings ----

    fn encoding(&self, version: VocabularyVersion, id: ShapeId) -> Result<Option<Encoding>>;
    fn scan_encodings(
        &self,
        version: VocabularyVersion,
        f: &mut dyn FnMut(ShapeId, Encoding) -> Result<()>,
    ) -> Result<()>;
    /// Writes encodings under a version (not acknowledging: a retrain flushes
    /// once, when it switches).
    fn put_encodings(
        &self,
        version: VocabularyVersion,
        batch: &[(ShapeId, Encoding)],
    ) -> Result<()>;
    /// Removes the encodings of every version but `keep`; returns how many.
    fn retain_encodings(&self, keep: Option<VocabularyVersion>) -> Result<usize>;

    // ---- vocabularies ----

    /// A fresh version number (never reused, even after a crash).
    fn next_vocabulary_version(&self) -> Result<VocabularyVersion>;
    fn put_vocabulary(&self, record: &VocabularyRecord) -> Result<()>;
    fn vocabulary(&self, version: VocabularyVersion) -> Result<Option<VocabularyRecord>>;
    fn vocabulary_versions(&self) -> Result<Vec<VocabularyVersion>>;
    fn current_vocabulary(&self) -> Result<Option<VocabularyVersion>>;
    /// Makes `version` current (its encodings must all be written);
    /// acknowledging. This single write is the atomic switch.
    fn set_current_vocabulary(&self, version: VocabularyVersion) -> Result<()>;

    /// The pipeline settings the stored shapes were computed with, as the
    /// ingest crate wrote them (opaque text here), if recorded.
    fn pipeline_settings(&self) -> Result<Option<String>>;
    /// Records the pipeline settings of the stored shapes; acknowledging.
    fn set_pipeline_settings(&self, settings: &str) -> Result<()>;

    fn flush(&self) -> Result<()>;
}
