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
mod tasks;
mod vocabularies;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pool::{commit, redact, Connector, Health, Pool};

use crate::{
    Availability, Change, Encoding, FeedLag, IngestedShape, Leased, NewUpload, Pruned, Result,
    RetrainTask, ShapeId, ShapeRecord, ShapeSummary, Store, StoreError, StoreOptions, Task, TaskId,
    TaskStatus, VocabularyRecord, VocabularyVersion,
};

/// The numbered SQL migrations of `migrations/postgres/`: `MIGRATIONS[i]`
/// takes schema `i` to `i + 1`.
const MIGRATIONS: &[&str] = &[
    include_str!("../../../../migrations/postgres/0001_init.sql"),
    include_str!("../../../../migrations/postgres/0002_bad_day.sql"),
];

/// The PostgreSQL schema this build writes.
pub const PG_SCHEMA_VERSION: u32 = MIGRATIONS.len() as u32;

/// Advisory lock keys (one 64-bit namespace per database).
const LOCK_MIGRATE: i64 = 0x6865_6174_0001;
const LOCK_FEED: i64 = 0x6865_6174_0002;
const LOCK_RETRAIN: i64 = 0x6865_6174_0003;

/// Rows per page of a scan: summaries are large (up to ~200 KiB), records
/// and encodings small.
const PAGE_SUMMARIES: i64 = 64;
const PAGE_SMALL: i64 = 2000;

/// The PostgreSQL store.
pub struct PgStore {
    url: String,
    options: StoreOptions,
    /// The connections every call but lease renewal uses.
    pool: Pool,
    /// One connection for lease renewal alone, so that no slow call of
    /// this process can make it late.
    leases: Pool,
    health: Arc<Health>,
    /// This process's name in `tasks.lease_owner` and `nodes` (host and pid).
    owner: String,
    /// Leases this process holds: task id → token.
    held: Arc<Mutex<HashMap<TaskId, i64>>>,
}

fn id(v: u64) -> i64 {
    v as i64
}

impl PgStore {
    /// Connects to the database at `url` (`postgres://user@host:port/db`),
    /// applies the numbered migrations of `migrations/postgres/` that it
    /// lacks (in one transaction, under an advisory lock, so that nodes
    /// starting together migrate once) and refuses a newer schema. A
    /// database that does not answer yet is waited for, at most `[store]
    /// open_wait_s`.
    pub fn open(url: &str, options: StoreOptions) -> Result<PgStore> {
        let host = std::fs::read_to_string("/etc/hostname")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "host".into());
        let owner = format!("{host}:{}", std::process::id());
        let connector = Connector::new(url, &options, &owner)?;
        let health = Arc::new(Health::default());
        let wait = options.call_wait();
        let pool = Pool::start(&connector, options.pool, "call", wait, health.clone());
        let leases = Pool::start(&connector, 1, "lease", wait, health.clone());
        let started = Instant::now();
        let mut pause = Duration::from_millis(100);
        loop {
            match migrate(&pool, redact(url)) {
                Err(StoreError::Unavailable(m))
                    if started.elapsed() < Duration::from_secs(options.open_wait_s) =>
                {
                    tracing::warn!(error = %m, "waiting for PostgreSQL");
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_secs(2));
                }
                r => break r?,
            }
        }
        Ok(PgStore {
            url: url.to_string(),
            options,
            pool,
            leases,
            health,
            owner,
            held: Arc::new(Mutex::new(HashMap::new())),
        })
    }

    pub fn options(&self) -> &StoreOptions {
        &self.options
    }

    /// Whether this process's connections are encrypted (the server's view).
    #[doc(hidden)]
    pub fn connection_uses_tls(&self) -> Result<bool> {
        self.pool.run(|c| {
            Ok(c.query_one(
                "SELECT coalesce((SELECT ssl FROM pg_stat_ssl WHERE pid = pg_backend_pid()), false)",
                &[],
            )?
            .get(0))
        })
    }

    /// The schema version in the database.
    pub fn schema_version(&self) -> Result<u32> {
        self.pool.run(|c| {
            let v: i32 = c
                .query_one("SELECT version FROM heatseek_schema", &[])?
                .get(0);
            Ok(v as u32)
        })
    }

    fn held_token(&self, task: TaskId) -> Option<i64> {
        self.held
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&task)
            .copied()
    }

    fn forget(&self, task: TaskId) {
        self.held
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&task);
    }

    /// Pages through `sql` (which selects `id, value` with `id > $1 ORDER BY
    /// id LIMIT $2`), calling `f` on the caller's thread.
    fn scan(
        &self,
        sql: &'static str,
        extra: Option<i32>,
        page: i64,
        f: &mut dyn FnMut(u64, Vec<u8>) -> Result<()>,
    ) -> Result<()> {
        let mut after: i64 = -1;
        loop {
            let rows: Vec<(i64, Vec<u8>)> = self.pool.run(move |c| {
                let rows = match extra {
                    Some(x) => c.query(sql, &[&after, &page, &x])?,
                    None => c.query(sql, &[&after, &page])?,
                };
                Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
            })?;
            let n = rows.len() as i64;
            for (k, v) in rows {
                after = k;
                f(k as u64, v)?;
            }
            if n < page {
                return Ok(());
            }
        }
    }
}

/// Applies the migrations the database lacks (see [`PgStore::open`]).
fn migrate(pool: &Pool, location: String) -> Result<()> {
    // The usual case, an up-to-date schema, is one quick read.
    let current = pool.run(|c| {
        let exists: bool = c
            .query_one("SELECT to_regclass('heatseek_schema') IS NOT NULL", &[])?
            .get(0);
        if !exists {
            return Ok(None);
        }
        let v: i32 = c
            .query_one("SELECT version FROM heatseek_schema", &[])?
            .get(0);
        Ok(Some(v as u32))
    })?;
    if current == Some(PG_SCHEMA_VERSION) {
        return Ok(());
    }
    // Building an index on a large table may take longer than a statement
    // is allowed to, and than a call usually waits.
    pool.run_within(Duration::from_secs(24 * 3600), move |c| {
        let mut tx = c.transaction()?;
        tx.batch_execute("SET LOCAL statement_timeout = 0")?;
        tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_MIGRATE])?;
        let exists: bool = tx
            .query_one("SELECT to_regclass('heatseek_schema') IS NOT NULL", &[])?
            .get(0);
        let found = if exists {
            let v: i32 = tx
                .query_one("SELECT version FROM heatseek_schema", &[])?
                .get(0);
            v as u32
        } else {
            0
        };
        if found > PG_SCHEMA_VERSION {
            return Err(StoreError::NewerSchema {
                path: location,
                found,
                supported: PG_SCHEMA_VERSION,
            });
        }
        for (i, sql) in MIGRATIONS.iter().enumerate().skip(found as usize) {
            let to = i as u32 + 1;
            tx.batch_execute(sql).map_err(|e| StoreError::Migration {
                from: i as u32,
                to,
                message: StoreError::from(e).to_string(),
            })?;
            tx.execute("UPDATE heatseek_schema SET version = $1", &[&(to as i32)])?;
            tracing::info!(from = i, to, "applied PostgreSQL migration");
        }
        commit(tx)?;
        Ok(())
    })
}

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
