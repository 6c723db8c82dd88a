#![doc = include_str!("../README.md")]
//!
//! ---
//!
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
//! | `extrinsic` | shape id | [`ExtrinsicDescriptor`] (the model's overall form) |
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
mod options;
mod pg;
mod record;
mod schema;
mod sled_store;
#[doc(hidden)]
pub mod testdata;
#[doc(hidden)]
pub mod testpg;

pub use options::StoreOptions;
pub use pg::{PgStore, PG_SCHEMA_VERSION};
pub use record::{
    content_hash, now_ms, DuplicatePolicy, Encoding, ExtrinsicDescriptor, IngestTask, RetrainTask,
    ShapeId, ShapeRecord, ShapeSummary, SpectrumInfo, Stage, Task, TaskError, TaskId, TaskKind,
    TaskStatus, VocabularyRecord, VocabularyVersion,
};
pub use schema::SCHEMA_VERSION;
pub use sled_store::{BenchShape, RecordSize, SledStore};

/// Opens the store the options name: PostgreSQL when `options.url` is set,
/// else the embedded sled store in `data`.
pub fn open_store(
    data: &std::path::Path,
    options: &StoreOptions,
) -> Result<std::sync::Arc<dyn Store>> {
    if options.url.trim().is_empty() {
        Ok(std::sync::Arc::new(SledStore::open(data, options.clone())?))
    } else {
        Ok(std::sync::Arc::new(PgStore::open(
            options.url.trim(),
            options.clone(),
        )?))
    }
}

/// Bytes per stored piece of a radii checkpoint ([`Store::put_radii`]).
pub const RADII_CHUNK: usize = 4 << 20;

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
    /// A shared store's task was leased by this process, and the lease
    /// lapsed (another worker may hold it now): the result is discarded.
    #[error("the lease on task {0} was lost (it ran past its lease, and another worker may have taken it): the result is discarded")]
    LeaseLost(TaskId),
    /// An ingest commit's encoding is not of the current vocabulary (another
    /// process switched meanwhile): encode under `current` and commit again.
    #[error(
        "the vocabulary was switched to {current:?} meanwhile: the shape must be encoded again"
    )]
    StaleVocabulary { current: Option<VocabularyVersion> },
    /// The vocabulary switch found shapes without an encoding of the new
    /// version (committed by other processes meanwhile): encode them and
    /// switch again.
    #[error("{} shapes have no encoding under vocabulary {version} yet", shapes.len())]
    MissingEncodings {
        version: VocabularyVersion,
        shapes: Vec<ShapeId>,
    },
    #[error("{0}")]
    Unsupported(&'static str),
    /// The database cannot be reached, or did not answer in time (it is
    /// restarting, crashed, frozen, or the network is down). Worth trying
    /// again later; the outcome of a write that failed so is unknown only
    /// if the database froze during its commit.
    #[error("the store is unavailable: {0}")]
    Unavailable(String),
    /// A follower's feed position lies before changes that were pruned
    /// (it was away longer than the feed's retention): it must reload.
    #[error(
        "the change feed was pruned up to {floor}, past this process's position {position}: \
         the library must be reloaded from the store"
    )]
    FeedPruned { position: u64, floor: u64 },
}

impl StoreError {
    /// Whether the same call may succeed later without any change (the
    /// database was away or slow), as opposed to an error of the data or
    /// of the request.
    pub fn is_transient(&self) -> bool {
        matches!(self, StoreError::Unavailable(_))
    }
}

impl From<sled::Error> for StoreError {
    fn from(e: sled::Error) -> Self {
        StoreError::Engine(e.to_string())
    }
}

use std::time::Duration;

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
    /// The model's extrinsic descriptor.
    pub extrinsic: Option<ExtrinsicDescriptor>,
}

/// One entry of a shared store's change feed ([`Store::changes`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Change {
    /// Position in the feed (increasing in commit order).
    pub seq: u64,
    pub what: ChangeKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChangeKind {
    /// A shape was stored (its record, summary and encoding are readable).
    Stored(ShapeId),
    Deleted(ShapeId),
    /// The current vocabulary became this version.
    Vocabulary(VocabularyVersion),
}

/// What [`Store::lease_task`] handed out.
#[derive(Debug, Clone, Default)]
pub struct Leased {
    /// The task now leased to this process (status `processing`, attempts
    /// counted), if one was waiting.
    pub task: Option<Task>,
    /// Tasks found leased too often (`max_attempts`) and ended `failed`.
    pub abandoned: Vec<Task>,
}

/// Whether the store answered lately ([`Store::availability`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Availability {
    /// The last call reached the store (or none has failed yet).
    pub reachable: bool,
    /// Since when (ms since the epoch) calls have failed, while unreachable.
    pub down_since_ms: Option<u64>,
    /// The last failure's message, while unreachable.
    pub error: Option<String>,
}

impl Availability {
    /// A store that is always there (the embedded one).
    pub fn up() -> Availability {
        Availability {
            reachable: true,
            ..Availability::default()
        }
    }
}

/// How far a follower is behind the change feed ([`Store::feed_lag`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FeedLag {
    /// The feed's last position.
    pub head: u64,
    /// Changes after the follower's position.
    pub changes: u64,
    /// Age of the oldest change not applied yet, in seconds (0 when none).
    pub seconds: f64,
}

/// What housekeeping removed ([`Store::prune`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Pruned {
    pub tasks: u64,
    pub changes: u64,
    pub nodes: u64,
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
    /// Enqueues a retraining unless one is enqueued or processing already
    /// (atomically on a shared store, where several workers may ask at
    /// once); `None` when one was pending. Acknowledging.
    fn enqueue_retrain_unless_pending(&self, retrain: RetrainTask) -> Result<Option<Task>> {
        if self
            .unfinished_tasks()?
            .iter()
            .any(|t| matches!(t.kind, TaskKind::Retrain(_)))
        {
            return Ok(None);
        }
        self.enqueue_retrain(retrain).map(Some)
    }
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
    /// The shape's extrinsic descriptor, if one was computed.
    fn extrinsic(&self, id: ShapeId) -> Result<Option<ExtrinsicDescriptor>>;
    /// Every stored extrinsic descriptor, in id order.
    fn scan_extrinsic(
        &self,
        f: &mut dyn FnMut(ShapeId, ExtrinsicDescriptor) -> Result<()>,
    ) -> Result<()>;
    /// Replaces a stored shape's extrinsic descriptor (a recompute), and on
    /// a shared store announces the shape again in the change feed so that
    /// query nodes take it. Acknowledging; `NotFound` if the shape is gone.
    fn put_extrinsic(&self, id: ShapeId, descriptor: &ExtrinsicDescriptor) -> Result<()>;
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
    /// Removes the encodings (and radii checkpoints) of every version but
    /// `keep`; returns how many encodings.
    fn retain_encodings(&self, keep: Option<VocabularyVersion>) -> Result<usize>;
    /// Replaces the neighbourhood radii checkpoint of vocabulary `version`
    /// (bytes the library encodes; any size, written atomically).
    fn put_radii(&self, version: VocabularyVersion, data: &[u8]) -> Result<()>;
    /// The radii checkpoint last put for `version`.
    fn radii(&self, version: VocabularyVersion) -> Result<Option<Vec<u8>>>;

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

    // ---- several processes (PostgreSQL) ----

    /// Whether other processes may use this store at the same time. Then the
    /// task queue is the store's (leases, [`Store::lease_task`]) and each
    /// process follows the others' writes by [`Store::changes`]; otherwise
    /// (sled) the one process owns the queue and knows every write.
    fn shared(&self) -> bool {
        false
    }
    /// Tasks waiting to be leased (cheaper than [`Store::task_counts`]).
    fn queue_depth(&self) -> Result<usize> {
        Ok(self.task_counts()?[0])
    }
    /// Leases the oldest task that is enqueued or whose lease lapsed, for
    /// `lease` (renewed by [`Store::renew_leases`]); at most one retrain
    /// runs at a time. A task already leased `max_attempts` times ends
    /// `failed` instead (code `abandoned`). Shared stores only.
    fn lease_task(&self, _lease: Duration, _max_attempts: u32) -> Result<Leased> {
        Err(StoreError::Unsupported(
            "this store is used by one process, which queues its tasks in memory",
        ))
    }
    /// Marks task `id` `processing` for this process (counting an attempt):
    /// on a shared store, leases it if it is enqueued or its lease lapsed;
    /// `None` when it is finished, gone, or held by another process.
    fn claim_task(&self, id: TaskId, _lease: Duration) -> Result<Option<Task>> {
        let Some(mut task) = self.task(id)? else {
            return Ok(None);
        };
        if task.status.is_finished() {
            return Ok(None);
        }
        task.status = TaskStatus::Processing;
        task.started_ms = Some(now_ms());
        task.attempts += 1;
        self.put_task(&task)?;
        Ok(Some(task))
    }
    /// Extends every lease this process holds; returns the tasks whose lease
    /// was lost (their results will be refused).
    fn renew_leases(&self, _lease: Duration) -> Result<Vec<TaskId>> {
        Ok(Vec::new())
    }
    /// Gives a leased task back to the queue unfinished (a clean stop).
    fn release_task(&self, _id: TaskId) -> Result<()> {
        Ok(())
    }
    /// The change feed after position `after`, oldest first (empty for a
    /// store one process owns); [`StoreError::FeedPruned`] when changes
    /// after `after` were pruned already.
    fn changes(&self, _after: u64, _limit: usize) -> Result<Vec<Change>> {
        Ok(Vec::new())
    }
    /// The feed's last position (0 when empty).
    fn change_head(&self) -> Result<u64> {
        Ok(0)
    }
    /// How far position `after` is behind the feed's head.
    fn feed_lag(&self, _after: u64) -> Result<FeedLag> {
        Ok(FeedLag::default())
    }
    /// Records that process `node` (its role: `query` or `worker`) has
    /// applied the feed up to `position`, so that pruning waits for it.
    fn heartbeat(&self, _node: &str, _role: &str, _position: u64) -> Result<()> {
        Ok(())
    }
    /// Removes finished tasks older than `[store] tasks_retention_s`,
    /// changes older than `changes_retention_s` that every live node has
    /// applied, and nodes not heard from in `node_timeout_s`.
    fn prune(&self) -> Result<Pruned> {
        Ok(Pruned::default())
    }
    /// This process's name among the store's nodes (host and pid).
    fn node_name(&self) -> String {
        format!("local:{}", std::process::id())
    }
    /// Whether the last calls reached the store.
    fn availability(&self) -> Availability {
        Availability::up()
    }
}
