//! [`Store`] on PostgreSQL: the store several heatseek processes share.
//!
//! The client is the synchronous `postgres` crate, because the [`Store`]
//! trait is synchronous (the rest of heatseek calls it from plain threads
//! and from the server's blocking pool); `pool` runs each call on a
//! connection thread, bounded in time (a caller waits for the answer the
//! way it waits for sled's disk I/O, never longer than
//! [`StoreOptions::call_wait`]).
//!
//! Semantics are the sled store's: every method documented as
//! *acknowledging* returns after its transaction committed (PostgreSQL's
//! commit is durable with the default `synchronous_commit = on`); an ingest
//! finishes in one transaction; the vocabulary switch is one committed
//! update. Besides, because other processes write at the same time:
//!
//! - tasks are *leased* ([`Store::lease_task`]): `FOR UPDATE SKIP LOCKED`
//!   picks the oldest task that is enqueued or whose lease lapsed; the lease
//!   holder renews it ([`Store::renew_leases`], on a connection of its own
//!   that no other call can hold up) and finishing checks it, so the result
//!   of a worker that lost its lease is refused ([`StoreError::LeaseLost`]);
//! - finishing is idempotent: the finished task keeps its lease token, so
//!   a commit repeated because its answer was lost (the connection broke
//!   after the commit) is recognised and changes nothing;
//! - an ingest commit locks the `library` row `FOR SHARE` and checks that
//!   its encoding is of the current vocabulary ([`StoreError::StaleVocabulary`]
//!   otherwise); the switch locks it `FOR UPDATE` and refuses while a shape
//!   lacks an encoding of the new version ([`StoreError::MissingEncodings`]);
//! - every shape write, delete and switch appends to the change feed
//!   ([`Store::changes`]) in commit order; every process records how far
//!   it has applied it (`nodes`), and housekeeping prunes what every live
//!   process has passed ([`Store::prune`]).
//!
//! A database that is away makes calls fail [`StoreError::Unavailable`]
//! (see `pool`), and [`Store::availability`] says since when.
//!
//! TLS: with `sslmode=require` in the URL, connections are encrypted
//! (rustls) and the server's certificate is verified against `[store]
//! ca_file` or the system's roots; `disable` and `prefer` (the default)
//! connect in the clear.
//!
//! | file | what |
//! |---|---|
//! | `pool.rs` | connection threads, timeouts, error classes, availability |
//! | `tasks.rs` | the task queue: enqueue, lease, renew, finish |
//! | `shapes.rs` | shapes, summaries, thumbnails, encodings |
//! | `vocabularies.rs` | vocabularies, the switch, pipeline settings |
//! | `feed.rs` | the change feed, nodes, pruning |

mod feed;
mod pool;
mod shapes;
mod store;
mod tasks;
mod vocabularies;

pub use store::{PgStore, PG_SCHEMA_VERSION};

use std::time::Duration;

use pool::redact;

use crate::{
    Availability, Change, Encoding, ExtrinsicDescriptor, FeedLag, IngestedShape, Leased, NewUpload,
    Pruned, Result, RetrainTask, ShapeId, ShapeRecord, ShapeSummary, Store, Task, TaskId,
    TaskStatus, VocabularyRecord, VocabularyVersion,
};

impl Store for PgStore {
    fn location(&self) -> String {
        redact(&self.url)
    }

    fn shared(&self) -> bool {
        true
    }

    fn enqueue_ingest(&self, uploads: Vec<NewUpload>) -> Result<Vec<Task>> {
        tasks::enqueue_ingest(self, uploads)
    }

    fn enqueue_retrain(&self, retrain: RetrainTask) -> Result<Task> {
        tasks::enqueue_retrain(self, retrain)
    }

    fn enqueue_retrain_unless_pending(&self, retrain: RetrainTask) -> Result<Option<Task>> {
        tasks::enqueue_retrain_unless_pending(self, retrain)
    }

    fn task(&self, task: TaskId) -> Result<Option<Task>> {
        tasks::task(self, task)
    }

    fn tasks(
        &self,
        status: Option<TaskStatus>,
        from: Option<TaskId>,
        limit: usize,
    ) -> Result<Vec<Task>> {
        tasks::tasks(self, status, from, limit)
    }

    fn unfinished_tasks(&self) -> Result<Vec<Task>> {
        tasks::unfinished_tasks(self)
    }

    fn task_counts(&self) -> Result<[usize; 4]> {
        tasks::task_counts(self)
    }

    fn queue_depth(&self) -> Result<usize> {
        tasks::queue_depth(self)
    }

    fn put_task(&self, task: &Task) -> Result<()> {
        tasks::put_task(self, task)
    }

    fn upload(&self, hash: &str) -> Result<Option<Vec<u8>>> {
        tasks::upload(self, hash)
    }

    fn finish_ingest(&self, task: &Task, outcome: Option<&IngestedShape>) -> Result<()> {
        tasks::finish_ingest(self, task, outcome)
    }

    fn lease_task(&self, lease: Duration, max_attempts: u32) -> Result<Leased> {
        tasks::lease_task(self, lease, max_attempts)
    }

    fn claim_task(&self, task: TaskId, lease: Duration) -> Result<Option<Task>> {
        tasks::claim_task(self, task, lease)
    }

    fn renew_leases(&self, lease: Duration) -> Result<Vec<TaskId>> {
        tasks::renew_leases(self, lease)
    }

    fn release_task(&self, task: TaskId) -> Result<()> {
        tasks::release_task(self, task)
    }

    fn shape(&self, shape: ShapeId) -> Result<Option<ShapeRecord>> {
        shapes::shape(self, shape)
    }

    fn summary(&self, shape: ShapeId) -> Result<Option<ShapeSummary>> {
        shapes::summary(self, shape)
    }

    fn shapes(&self, after: Option<ShapeId>, limit: usize) -> Result<Vec<ShapeRecord>> {
        shapes::shapes(self, after, limit)
    }

    fn shape_count(&self) -> Result<usize> {
        shapes::shape_count(self)
    }

    fn scan_shapes(&self, f: &mut dyn FnMut(ShapeRecord) -> Result<()>) -> Result<()> {
        shapes::scan_shapes(self, f)
    }

    fn scan_summaries(&self, f: &mut dyn FnMut(ShapeId, ShapeSummary) -> Result<()>) -> Result<()> {
        shapes::scan_summaries(self, f)
    }

    fn delete_shape(&self, shape: ShapeId) -> Result<Option<ShapeRecord>> {
        shapes::delete_shape(self, shape)
    }

    fn extrinsic(&self, shape: ShapeId) -> Result<Option<ExtrinsicDescriptor>> {
        shapes::extrinsic(self, shape)
    }

    fn scan_extrinsic(
        &self,
        f: &mut dyn FnMut(ShapeId, ExtrinsicDescriptor) -> Result<()>,
    ) -> Result<()> {
        shapes::scan_extrinsic(self, f)
    }

    fn put_extrinsic(&self, shape: ShapeId, descriptor: &ExtrinsicDescriptor) -> Result<()> {
        shapes::put_extrinsic(self, shape, descriptor)
    }

    fn thumbnail(&self, shape: ShapeId) -> Result<Option<Vec<u8>>> {
        shapes::thumbnail(self, shape)
    }

    fn put_thumbnail(&self, shape: ShapeId, png: &[u8]) -> Result<()> {
        shapes::put_thumbnail(self, shape, png)
    }

    fn encoding(&self, version: VocabularyVersion, shape: ShapeId) -> Result<Option<Encoding>> {
        shapes::encoding(self, version, shape)
    }

    fn scan_encodings(
        &self,
        version: VocabularyVersion,
        f: &mut dyn FnMut(ShapeId, Encoding) -> Result<()>,
    ) -> Result<()> {
        shapes::scan_encodings(self, version, f)
    }

    fn put_encodings(
        &self,
        version: VocabularyVersion,
        batch: &[(ShapeId, Encoding)],
    ) -> Result<()> {
        shapes::put_encodings(self, version, batch)
    }

    fn retain_encodings(&self, keep: Option<VocabularyVersion>) -> Result<usize> {
        shapes::retain_encodings(self, keep)
    }

    fn put_radii(&self, version: VocabularyVersion, data: &[u8]) -> Result<()> {
        shapes::put_radii(self, version, data)
    }

    fn radii(&self, version: VocabularyVersion) -> Result<Option<Vec<u8>>> {
        shapes::radii(self, version)
    }

    fn next_vocabulary_version(&self) -> Result<VocabularyVersion> {
        vocabularies::next_vocabulary_version(self)
    }

    fn put_vocabulary(&self, record: &VocabularyRecord) -> Result<()> {
        vocabularies::put_vocabulary(self, record)
    }

    fn vocabulary(&self, version: VocabularyVersion) -> Result<Option<VocabularyRecord>> {
        vocabularies::vocabulary(self, version)
    }

    fn vocabulary_versions(&self) -> Result<Vec<VocabularyVersion>> {
        vocabularies::vocabulary_versions(self)
    }

    fn current_vocabulary(&self) -> Result<Option<VocabularyVersion>> {
        vocabularies::current_vocabulary(self)
    }

    fn set_current_vocabulary(&self, version: VocabularyVersion) -> Result<()> {
        vocabularies::set_current_vocabulary(self, version)
    }

    fn pipeline_settings(&self) -> Result<Option<String>> {
        vocabularies::pipeline_settings(self)
    }

    fn set_pipeline_settings(&self, settings: &str) -> Result<()> {
        vocabularies::set_pipeline_settings(self, settings)
    }

    fn changes(&self, after: u64, limit: usize) -> Result<Vec<Change>> {
        feed::changes(self, after, limit)
    }

    fn change_head(&self) -> Result<u64> {
        feed::change_head(self)
    }

    fn feed_lag(&self, after: u64) -> Result<FeedLag> {
        feed::feed_lag(self, after)
    }

    fn heartbeat(&self, node: &str, role: &str, position: u64) -> Result<()> {
        feed::heartbeat(self, node, role, position)
    }

    fn prune(&self) -> Result<Pruned> {
        feed::prune(self)
    }

    fn node_name(&self) -> String {
        self.owner.clone()
    }

    fn availability(&self) -> Availability {
        self.health.get()
    }

    fn flush(&self) -> Result<()> {
        // Every write committed before it returned.
        Ok(())
    }
}
