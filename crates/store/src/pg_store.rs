//! [`Store`] on PostgreSQL: the store several heatseek processes share.
//!
//! The client is the synchronous `postgres` crate, because the [`Store`]
//! trait is synchronous (the rest of heatseek calls it from plain threads
//! and from the server's blocking pool). That client drives a private tokio
//! runtime and panics when called from a thread that is already running
//! asynchronous tasks, so every connection lives on a thread of its own and
//! callers hand it a closure over a channel ([`Pool::run`]); a caller waits
//! for the answer the way it waits for sled's disk I/O.
//!
//! Semantics are the sled store's: every method documented as
//! *acknowledging* returns after its transaction committed (PostgreSQL's
//! commit is durable with the default `synchronous_commit = on`); an ingest
//! finishes in one transaction; the vocabulary switch is one committed
//! update. Besides, because other processes write at the same time:
//!
//! - tasks are *leased* ([`Store::lease_task`]): `FOR UPDATE SKIP LOCKED`
//!   picks the oldest task that is enqueued or whose lease lapsed; the lease
//!   holder renews it ([`Store::renew_leases`]) and finishing checks it, so
//!   the result of a worker that lost its lease is refused
//!   ([`StoreError::LeaseLost`]);
//! - an ingest commit locks the `library` row `FOR SHARE` and checks that
//!   its encoding is of the current vocabulary ([`StoreError::StaleVocabulary`]
//!   otherwise); the switch locks it `FOR UPDATE` and refuses while a shape
//!   lacks an encoding of the new version ([`StoreError::MissingEncodings`]);
//! - every shape write, delete and switch appends to the change feed
//!   ([`Store::changes`]) in commit order.
//!
//! TLS: with `sslmode=require` in the URL, connections are encrypted
//! (rustls) and the server's certificate is verified against `[store]
//! ca_file` or the system's roots; `disable` and `prefer` (the default)
//! connect in the clear.

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use postgres::config::SslMode;
use postgres::{Client, NoTls, Transaction};
use tokio_postgres_rustls::MakeRustlsConnect;

use crate::codec::{decode, encode};
use crate::record::{content_hash, now_ms};
use crate::sled_store::{
    ENCODING_LAYOUT, SHAPE_LAYOUT, SUMMARY_LAYOUT, TASK_LAYOUT, VOCABULARY_LAYOUT,
};
use crate::{
    Change, Encoding, IngestTask, IngestedShape, Leased, NewUpload, Result, RetrainTask, ShapeId,
    ShapeRecord, ShapeSummary, Store, StoreError, StoreOptions, Task, TaskError, TaskId, TaskKind,
    TaskStatus, VocabularyRecord, VocabularyVersion,
};

/// The numbered SQL migrations of `migrations/postgres/`: `MIGRATIONS[i]`
/// takes schema `i` to `i + 1`.
const MIGRATIONS: &[&str] = &[include_str!("../../../migrations/postgres/0001_init.sql")];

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

impl From<postgres::Error> for StoreError {
    fn from(e: postgres::Error) -> Self {
        match e.as_db_error() {
            Some(d) => StoreError::Engine(format!(
                "postgres: {}: {}{}",
                d.severity(),
                d.message(),
                d.detail().map(|s| format!(" ({s})")).unwrap_or_default()
            )),
            None => StoreError::Engine(format!("postgres: {e}")),
        }
    }
}

type Job = Box<dyn FnOnce(&mut Connection) + Send>;

struct Connection {
    url: String,
    tls: Option<MakeRustlsConnect>,
    client: Option<Client>,
}

impl Connection {
    /// The client, (re)connected if the last one broke.
    fn client(&mut self) -> Result<&mut Client> {
        if self.client.as_ref().is_none_or(Client::is_closed) {
            self.client = None;
            let connected = match &self.tls {
                Some(tls) => Client::connect(&self.url, tls.clone()),
                None => Client::connect(&self.url, NoTls),
            };
            let client = connected.map_err(|e| {
                StoreError::Engine(format!(
                    "cannot connect to {}: {}",
                    redact(&self.url),
                    error_chain(&e)
                ))
            })?;
            self.client = Some(client);
        }
        Ok(self.client.as_mut().expect("connected"))
    }
}

/// Connection threads, each owning one client.
struct Pool {
    jobs: Mutex<Option<mpsc::Sender<Job>>>,
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
}

/// An error with its causes (a TLS failure is the source of the source).
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(&format!(": {c}"));
        cause = c.source();
    }
    s
}

/// The TLS connector `url` asks for: rustls for `sslmode=require`, with the
/// roots of `ca_file` (PEM) or the system's; none otherwise.
fn tls_for(url: &str, ca_file: &str) -> Result<Option<MakeRustlsConnect>> {
    let config: postgres::Config = url.parse().map_err(|e| {
        StoreError::Engine(format!(
            "[store] url `{}` is not a PostgreSQL URL: {e}",
            redact(url)
        ))
    })?;
    if !matches!(config.get_ssl_mode(), SslMode::Require) {
        return Ok(None);
    }
    let mut roots = rustls::RootCertStore::empty();
    if ca_file.trim().is_empty() {
        let found = rustls_native_certs::load_native_certs();
        for cert in found.certs {
            let _ = roots.add(cert);
        }
        if roots.is_empty() {
            return Err(StoreError::Engine(
                "sslmode=require, but the system has no root certificates and [store] ca_file \
                 is empty: name the PEM file of the server's certificate authority"
                    .into(),
            ));
        }
    } else {
        use rustls::pki_types::pem::PemObject;
        let certs = rustls::pki_types::CertificateDer::pem_file_iter(ca_file.trim())
            .map_err(|e| StoreError::Engine(format!("[store] ca_file {ca_file}: {e}")))?;
        for cert in certs {
            let cert =
                cert.map_err(|e| StoreError::Engine(format!("[store] ca_file {ca_file}: {e}")))?;
            roots
                .add(cert)
                .map_err(|e| StoreError::Engine(format!("[store] ca_file {ca_file}: {e}")))?;
        }
        if roots.is_empty() {
            return Err(StoreError::Engine(format!(
                "[store] ca_file {ca_file} holds no certificate"
            )));
        }
    }
    // ring: no system library or C build system needed. rustls marks it
    // deprecated for lacking post-quantum key exchange (aws-lc-rs has it).
    #[allow(deprecated)]
    let provider = rustls::crypto::ring::default_provider();
    let config = rustls::ClientConfig::builder_with_provider(Arc::new(provider))
        .with_safe_default_protocol_versions()
        .map_err(|e| StoreError::Engine(format!("TLS: {e}")))?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(Some(MakeRustlsConnect::new(config)))
}

impl Pool {
    fn start(url: &str, tls: Option<MakeRustlsConnect>, size: usize) -> Pool {
        let (tx, rx) = mpsc::channel::<Job>();
        let rx = Arc::new(Mutex::new(rx));
        let threads = (0..size.max(1))
            .map(|i| {
                let rx = rx.clone();
                let mut conn = Connection {
                    url: url.to_string(),
                    tls: tls.clone(),
                    client: None,
                };
                std::thread::Builder::new()
                    .name(format!("heatseek-pg-{i}"))
                    .spawn(move || loop {
                        let job = match rx.lock().unwrap_or_else(|e| e.into_inner()).recv() {
                            Ok(job) => job,
                            Err(_) => return,
                        };
                        job(&mut conn);
                    })
                    .expect("spawn a connection thread")
            })
            .collect();
        Pool {
            jobs: Mutex::new(Some(tx)),
            threads: Mutex::new(threads),
        }
    }

    /// Runs `f` on a connection thread and waits for its answer.
    fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Client) -> Result<T> + Send + 'static,
    ) -> Result<T> {
        let (tx, rx) = mpsc::sync_channel(1);
        let job: Job = Box::new(move |conn: &mut Connection| {
            let answer = match conn.client() {
                Ok(client) => std::panic::catch_unwind(AssertUnwindSafe(|| f(client)))
                    .unwrap_or_else(|_| {
                        Err(StoreError::Engine(
                            "internal error: a database call panicked".into(),
                        ))
                    }),
                Err(e) => Err(e),
            };
            let _ = tx.send(answer);
        });
        self.jobs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .ok_or_else(|| StoreError::Engine("the store is closed".into()))?
            .send(job)
            .map_err(|_| StoreError::Engine("the connection threads are gone".into()))?;
        rx.recv()
            .map_err(|_| StoreError::Engine("a connection thread stopped".into()))?
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.jobs.lock().unwrap_or_else(|e| e.into_inner()).take();
        for t in std::mem::take(&mut *self.threads.lock().unwrap_or_else(|e| e.into_inner())) {
            let _ = t.join();
        }
    }
}

/// `postgres://user:secret@host/db` without the password, for messages.
fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s + 3 => {
            let user = &url[s + 3..at];
            match user.find(':') {
                Some(c) => format!("{}{}:***{}", &url[..s + 3], &user[..c], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

/// The PostgreSQL store.
pub struct PgStore {
    url: String,
    options: StoreOptions,
    pool: Pool,
    /// This process's name in `tasks.lease_owner` (host and pid).
    owner: String,
    /// Leases this process holds: task id → token.
    held: Arc<Mutex<HashMap<TaskId, i64>>>,
}

fn task_value(task: &Task) -> Result<Vec<u8>> {
    encode(TASK_LAYOUT, task)
}

fn decode_task(v: &[u8]) -> Result<Task> {
    decode(TASK_LAYOUT, "task", v)
}

fn id(v: u64) -> i64 {
    v as i64
}

/// Appends one row to the change feed. Call it last in a transaction: the
/// advisory lock it takes (held to the commit) numbers the rows in commit
/// order, so a follower reading `seq > cursor` never skips a row that
/// commits later with a smaller number.
fn feed(
    tx: &mut Transaction<'_>,
    kind: &str,
    shape: Option<ShapeId>,
    version: Option<u32>,
) -> Result<()> {
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_FEED])?;
    tx.execute(
        "INSERT INTO changes (seq, kind, shape_id, version) VALUES (nextval('change_seq'), $1, $2, $3)",
        &[&kind, &shape.map(id), &version.map(|v| v as i32)],
    )?;
    Ok(())
}

/// Inserts an enqueued retrain task with a fresh id.
fn insert_retrain(tx: &mut Transaction<'_>, retrain: RetrainTask) -> Result<Task> {
    let task_id: i64 = tx.query_one("SELECT nextval('task_ids')", &[])?.get(0);
    let task = Task::enqueued(task_id as u64, TaskKind::Retrain(retrain), now_ms());
    tx.execute(
        "INSERT INTO tasks (id, kind, status, value) VALUES ($1, 'retrain', 'enqueued', $2)",
        &[&task_id, &task_value(&task)?],
    )?;
    Ok(task)
}

/// Adds `delta` to an upload's reference count; at zero the upload goes.
fn add_ref(tx: &mut Transaction<'_>, hash: &str, delta: i64) -> Result<()> {
    let row = tx.query_opt(
        "UPDATE uploads SET refs = refs + $2 WHERE hash = $1 AND refs + $2 > 0 RETURNING refs",
        &[&hash, &delta],
    )?;
    if row.is_none() {
        tx.execute("DELETE FROM uploads WHERE hash = $1", &[&hash])?;
    }
    Ok(())
}

fn status_of(s: &str) -> Result<TaskStatus> {
    s.parse()
        .map_err(|e: String| StoreError::Corrupt(format!("task status: {e}")))
}

impl PgStore {
    /// Connects to the database at `url` (`postgres://user@host:port/db`),
    /// applies the numbered migrations of `migrations/postgres/` that it
    /// lacks (in one transaction, under an advisory lock, so that nodes
    /// starting together migrate once) and refuses a newer schema.
    pub fn open(url: &str, options: StoreOptions) -> Result<PgStore> {
        let tls = tls_for(url, &options.ca_file)?;
        let pool = Pool::start(url, tls, options.pool);
        let location = redact(url);
        pool.run(move |c| {
            let mut tx = c.transaction()?;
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
            tx.commit()?;
            Ok(())
        })?;
        let host = std::fs::read_to_string("/etc/hostname")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "host".into());
        Ok(PgStore {
            url: url.to_string(),
            options,
            pool,
            owner: format!("{host}:{}", std::process::id()),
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

    /// Writes shapes directly, without tasks or uploads: for benchmarks
    /// that need a large store quickly (the twin of `SledStore::bench_import`).
    #[doc(hidden)]
    pub fn bench_import(&self, shapes: &[crate::sled_store::BenchShape]) -> Result<()> {
        let mut rows = Vec::with_capacity(shapes.len());
        for (r, s, e) in shapes {
            rows.push((
                id(r.id),
                encode(SHAPE_LAYOUT, r)?,
                encode(SUMMARY_LAYOUT, s)?,
                match e {
                    Some((v, e)) => Some((*v as i32, encode(ENCODING_LAYOUT, e)?)),
                    None => None,
                },
            ));
        }
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let shape = tx.prepare("INSERT INTO shapes (id, record) VALUES ($1, $2)")?;
            let summary = tx.prepare("INSERT INTO summaries (id, summary) VALUES ($1, $2)")?;
            let encoding =
                tx.prepare("INSERT INTO encodings (version, id, encoding) VALUES ($1, $2, $3)")?;
            for (i, r, s, e) in &rows {
                tx.execute(&shape, &[i, r])?;
                tx.execute(&summary, &[i, s])?;
                if let Some((v, e)) = e {
                    tx.execute(&encoding, &[v, i, e])?;
                }
            }
            tx.execute(
                "SELECT setval('shape_ids', greatest((SELECT max(id) FROM shapes), 1))",
                &[],
            )?;
            tx.commit()?;
            Ok(())
        })
    }
}

impl Store for PgStore {
    fn location(&self) -> String {
        redact(&self.url)
    }

    fn shared(&self) -> bool {
        true
    }

    fn enqueue_ingest(&self, uploads: Vec<NewUpload>) -> Result<Vec<Task>> {
        for u in &uploads {
            if u.bytes.len() as u64 > self.options.max_upload_bytes {
                return Err(StoreError::UploadTooLarge {
                    size: u.bytes.len() as u64,
                    limit: self.options.max_upload_bytes,
                });
            }
        }
        let keep = self.options.keep_uploads;
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let now = now_ms();
            let mut out = Vec::with_capacity(uploads.len());
            for u in &uploads {
                let hash = content_hash(&u.bytes);
                tx.execute(
                    "INSERT INTO uploads (hash, bytes, refs) VALUES ($1, $2, 1) \
                     ON CONFLICT (hash) DO UPDATE SET refs = uploads.refs + 1",
                    &[&hash, &u.bytes],
                )?;
                let ids = tx.query_one("SELECT nextval('shape_ids'), nextval('task_ids')", &[])?;
                let (shape, task_id): (i64, i64) = (ids.get(0), ids.get(1));
                let ingest = IngestTask::of_upload(shape as u64, u, hash, keep);
                let task = Task::enqueued(task_id as u64, TaskKind::Ingest(ingest), now);
                tx.execute(
                    "INSERT INTO tasks (id, kind, status, value) VALUES ($1, 'ingest', 'enqueued', $2)",
                    &[&task_id, &task_value(&task)?],
                )?;
                out.push(task);
            }
            tx.commit()?;
            Ok(out)
        })
    }

    fn enqueue_retrain(&self, retrain: RetrainTask) -> Result<Task> {
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let task = insert_retrain(&mut tx, retrain)?;
            tx.commit()?;
            Ok(task)
        })
    }

    fn enqueue_retrain_unless_pending(&self, retrain: RetrainTask) -> Result<Option<Task>> {
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            // Serializes the check and the insert across processes.
            tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_RETRAIN])?;
            if tx
                .query_opt(
                    "SELECT 1 FROM tasks WHERE kind = 'retrain' \
                     AND status IN ('enqueued', 'processing') LIMIT 1",
                    &[],
                )?
                .is_some()
            {
                return Ok(None);
            }
            let task = insert_retrain(&mut tx, retrain)?;
            tx.commit()?;
            Ok(Some(task))
        })
    }

    fn task(&self, task: TaskId) -> Result<Option<Task>> {
        self.pool.run(move |c| {
            c.query_opt("SELECT value FROM tasks WHERE id = $1", &[&id(task)])?
                .map(|r| decode_task(r.get(0)))
                .transpose()
        })
    }

    fn tasks(
        &self,
        status: Option<TaskStatus>,
        from: Option<TaskId>,
        limit: usize,
    ) -> Result<Vec<Task>> {
        let from = from.map_or(i64::MAX, |f| f.min(i64::MAX as u64) as i64);
        let limit = limit.min(i64::MAX as usize) as i64;
        self.pool.run(move |c| {
            let rows = match status {
                Some(s) => c.query(
                    "SELECT value FROM tasks WHERE id <= $1 AND status = $2 ORDER BY id DESC LIMIT $3",
                    &[&from, &s.name(), &limit],
                )?,
                None => c.query(
                    "SELECT value FROM tasks WHERE id <= $1 ORDER BY id DESC LIMIT $2",
                    &[&from, &limit],
                )?,
            };
            rows.iter().map(|r| decode_task(r.get(0))).collect()
        })
    }

    fn unfinished_tasks(&self) -> Result<Vec<Task>> {
        self.pool.run(|c| {
            c.query(
                "SELECT value FROM tasks WHERE status IN ('enqueued', 'processing') ORDER BY id",
                &[],
            )?
            .iter()
            .map(|r| decode_task(r.get(0)))
            .collect()
        })
    }

    fn task_counts(&self) -> Result<[usize; 4]> {
        self.pool.run(|c| {
            let mut counts = [0; 4];
            for r in c.query("SELECT status, count(*) FROM tasks GROUP BY status", &[])? {
                let s = status_of(r.get(0))?;
                let n: i64 = r.get(1);
                counts[s as usize] = n as usize;
            }
            Ok(counts)
        })
    }

    fn queue_depth(&self) -> Result<usize> {
        self.pool.run(|c| {
            let n: i64 = c
                .query_one("SELECT count(*) FROM tasks WHERE status = 'enqueued'", &[])?
                .get(0);
            Ok(n as usize)
        })
    }

    fn put_task(&self, task: &Task) -> Result<()> {
        let value = task_value(task)?;
        let (tid, status, finished) = (id(task.id), task.status.name(), task.status.is_finished());
        let token = self.held_token(task.id);
        let changed = self.pool.run(move |c| {
            let n = match token {
                Some(token) => c.execute(
                    "UPDATE tasks SET status = $2, value = $3, \
                     lease_owner = CASE WHEN $4 THEN NULL ELSE lease_owner END, \
                     lease_token = CASE WHEN $4 THEN NULL ELSE lease_token END, \
                     lease_until = CASE WHEN $4 THEN NULL ELSE lease_until END \
                     WHERE id = $1 AND lease_token = $5",
                    &[&tid, &status, &value, &finished, &token],
                )?,
                None => c.execute(
                    "UPDATE tasks SET status = $2, value = $3 WHERE id = $1",
                    &[&tid, &status, &value],
                )?,
            };
            Ok(n)
        })?;
        if token.is_some() && finished {
            self.forget(task.id);
        }
        match (changed, token) {
            (0, Some(_)) => {
                self.forget(task.id);
                Err(StoreError::LeaseLost(task.id))
            }
            (0, None) => Err(StoreError::NotFound(format!("task {}", task.id))),
            _ => Ok(()),
        }
    }

    fn upload(&self, hash: &str) -> Result<Option<Vec<u8>>> {
        let hash = hash.to_string();
        self.pool.run(move |c| {
            Ok(
                c.query_opt("SELECT bytes FROM uploads WHERE hash = $1", &[&hash])?
                    .map(|r| r.get(0)),
            )
        })
    }

    fn finish_ingest(&self, task: &Task, outcome: Option<&IngestedShape>) -> Result<()> {
        let TaskKind::Ingest(ingest) = &task.kind else {
            return Err(StoreError::Corrupt(format!(
                "task {} is not an ingest task",
                task.id
            )));
        };
        let value = task_value(task)?;
        let values = match outcome {
            Some(s) => Some((
                encode(SHAPE_LAYOUT, &s.record)?,
                encode(SUMMARY_LAYOUT, &s.summary)?,
                match &s.encoding {
                    Some((v, e)) => Some((*v, encode(ENCODING_LAYOUT, e)?)),
                    None => None,
                },
                s.thumbnail.clone(),
            )),
            None => None,
        };
        // The task holds one reference to its upload; a stored shape that
        // keeps its upload takes it over, otherwise it is released.
        let keep = outcome.is_some_and(|s| s.record.upload_kept);
        let token = self.held_token(task.id);
        let (tid, shape, upload, status) = (
            id(task.id),
            ingest.shape,
            ingest.upload.clone(),
            task.status.name(),
        );
        let task_id = task.id;
        let result = self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let Some(row) = tx.query_opt(
                "SELECT status, lease_token FROM tasks WHERE id = $1 FOR UPDATE",
                &[&tid],
            )?
            else {
                return Err(StoreError::NotFound(format!("task {task_id}")));
            };
            let previous = status_of(row.get(0))?;
            let holder: Option<i64> = row.get(1);
            if token.is_some() && holder != token {
                return Err(StoreError::LeaseLost(task_id));
            }
            if let Some((record, summary, encoding, thumbnail)) = &values {
                let current: Option<i32> = tx
                    .query_one("SELECT current_vocabulary FROM library FOR SHARE", &[])?
                    .get(0);
                let current = current.map(|v| v as u32);
                if current != encoding.as_ref().map(|(v, _)| *v) {
                    return Err(StoreError::StaleVocabulary { current });
                }
                let sid = id(shape);
                tx.execute(
                    "INSERT INTO shapes (id, record) VALUES ($1, $2) \
                     ON CONFLICT (id) DO UPDATE SET record = EXCLUDED.record",
                    &[&sid, record],
                )?;
                tx.execute(
                    "INSERT INTO summaries (id, summary) VALUES ($1, $2) \
                     ON CONFLICT (id) DO UPDATE SET summary = EXCLUDED.summary",
                    &[&sid, summary],
                )?;
                if let Some(png) = thumbnail {
                    tx.execute(
                        "INSERT INTO thumbnails (id, png) VALUES ($1, $2) \
                         ON CONFLICT (id) DO UPDATE SET png = EXCLUDED.png",
                        &[&sid, png],
                    )?;
                }
                if let Some((v, e)) = encoding {
                    tx.execute(
                        "INSERT INTO encodings (version, id, encoding) VALUES ($1, $2, $3) \
                         ON CONFLICT (version, id) DO UPDATE SET encoding = EXCLUDED.encoding",
                        &[&(*v as i32), &sid, e],
                    )?;
                }
            }
            // A task finished twice (possible only by a caller's bug) must
            // not release its reference twice.
            if !previous.is_finished() && !keep {
                add_ref(&mut tx, &upload, -1)?;
            }
            tx.execute(
                "UPDATE tasks SET status = $2, value = $3, lease_owner = NULL, \
                 lease_token = NULL, lease_until = NULL WHERE id = $1",
                &[&tid, &status, &value],
            )?;
            if values.is_some() {
                feed(&mut tx, "stored", Some(shape), None)?;
            }
            tx.commit()?;
            Ok(())
        });
        match &result {
            Ok(()) | Err(StoreError::LeaseLost(_)) => self.forget(task.id),
            Err(_) => {}
        }
        result
    }

    fn lease_task(&self, lease: Duration, max_attempts: u32) -> Result<Leased> {
        let owner = self.owner.clone();
        let lease_ms = lease.as_millis().min(i64::MAX as u128) as f64;
        let leased = self.pool.run(move |c| {
            let mut abandoned = Vec::new();
            let mut without_retrain = false;
            loop {
                let mut tx = c.transaction()?;
                let row = tx.query_opt(
                    "SELECT id, kind, value FROM tasks \
                     WHERE (status = 'enqueued' OR (status = 'processing' AND lease_until < now())) \
                     AND ($1 = false OR kind <> 'retrain') \
                     ORDER BY id LIMIT 1 FOR UPDATE SKIP LOCKED",
                    &[&without_retrain],
                )?;
                let Some(row) = row else {
                    return Ok(LeasedRows {
                        task: None,
                        abandoned,
                    });
                };
                let (tid, kind): (i64, String) = (row.get(0), row.get(1));
                let mut task = decode_task(row.get(2))?;
                if kind == "retrain" {
                    // One retrain at a time across all processes: leasing
                    // one is serialized, and waits for none to be running.
                    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_RETRAIN])?;
                    let running = tx.query_opt(
                        "SELECT 1 FROM tasks WHERE kind = 'retrain' AND status = 'processing' \
                         AND lease_until >= now() AND id <> $1 LIMIT 1",
                        &[&tid],
                    )?;
                    if running.is_some() {
                        drop(tx);
                        without_retrain = true;
                        continue;
                    }
                }
                if task.attempts >= max_attempts {
                    task.status = TaskStatus::Failed;
                    task.finished_ms = Some(now_ms());
                    task.error = Some(TaskError {
                        code: "abandoned".into(),
                        message: format!(
                            "the task was leased {} times and each time its worker stopped \
                             before finishing it (crashed, was killed, or lost its lease); it is \
                             not tried again (worker.max_attempts = {max_attempts})",
                            task.attempts
                        ),
                    });
                    if let TaskKind::Ingest(ingest) = &task.kind {
                        add_ref(&mut tx, &ingest.upload, -1)?;
                    }
                    tx.execute(
                        "UPDATE tasks SET status = 'failed', value = $2, lease_owner = NULL, \
                         lease_token = NULL, lease_until = NULL WHERE id = $1",
                        &[&tid, &task_value(&task)?],
                    )?;
                    tx.commit()?;
                    abandoned.push(task);
                    continue;
                }
                task.status = TaskStatus::Processing;
                task.attempts += 1;
                task.started_ms = Some(now_ms());
                let token: i64 = tx.query_one("SELECT nextval('lease_tokens')", &[])?.get(0);
                tx.execute(
                    "UPDATE tasks SET status = 'processing', value = $2, lease_owner = $3, \
                     lease_token = $4, lease_until = now() + $5 * interval '1 millisecond' \
                     WHERE id = $1",
                    &[&tid, &task_value(&task)?, &owner, &token, &lease_ms],
                )?;
                tx.commit()?;
                return Ok(LeasedRows {
                    task: Some((task, token)),
                    abandoned,
                });
            }
        })?;
        let LeasedRows { task, abandoned } = leased;
        let task = task.map(|(task, token)| {
            self.held
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(task.id, token);
            task
        });
        Ok(crate::Leased { task, abandoned })
    }

    fn claim_task(&self, task: TaskId, lease: Duration) -> Result<Option<Task>> {
        let owner = self.owner.clone();
        let lease_ms = lease.as_millis().min(i64::MAX as u128) as f64;
        let claimed = self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let Some(row) = tx.query_opt(
                "SELECT value FROM tasks WHERE id = $1 AND (status = 'enqueued' OR \
                 (status = 'processing' AND lease_until < now())) FOR UPDATE",
                &[&id(task)],
            )?
            else {
                return Ok(None);
            };
            let mut t = decode_task(row.get(0))?;
            if matches!(t.kind, TaskKind::Retrain(_)) {
                // One retrain at a time, as for leases.
                tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_RETRAIN])?;
                let running = tx.query_opt(
                    "SELECT 1 FROM tasks WHERE kind = 'retrain' AND status = 'processing' \
                     AND lease_until >= now() AND id <> $1 LIMIT 1",
                    &[&id(task)],
                )?;
                if running.is_some() {
                    return Ok(None);
                }
            }
            t.status = TaskStatus::Processing;
            t.attempts += 1;
            t.started_ms = Some(now_ms());
            let token: i64 = tx.query_one("SELECT nextval('lease_tokens')", &[])?.get(0);
            tx.execute(
                "UPDATE tasks SET status = 'processing', value = $2, lease_owner = $3, \
                 lease_token = $4, lease_until = now() + $5 * interval '1 millisecond' \
                 WHERE id = $1",
                &[&id(task), &task_value(&t)?, &owner, &token, &lease_ms],
            )?;
            tx.commit()?;
            Ok(Some((t, token)))
        })?;
        Ok(claimed.map(|(t, token)| {
            self.held
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(t.id, token);
            t
        }))
    }

    fn renew_leases(&self, lease: Duration) -> Result<Vec<TaskId>> {
        let held: Vec<(TaskId, i64)> = self
            .held
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .map(|(&k, &v)| (k, v))
            .collect();
        if held.is_empty() {
            return Ok(Vec::new());
        }
        let lease_ms = lease.as_millis().min(i64::MAX as u128) as f64;
        let lost = self.pool.run(move |c| {
            let mut lost = Vec::new();
            for (task, token) in held {
                let n = c.execute(
                    "UPDATE tasks SET lease_until = now() + $3 * interval '1 millisecond' \
                     WHERE id = $1 AND lease_token = $2 AND status = 'processing'",
                    &[&id(task), &token, &lease_ms],
                )?;
                if n == 0 {
                    lost.push(task);
                }
            }
            Ok(lost)
        })?;
        for &t in &lost {
            self.forget(t);
        }
        Ok(lost)
    }

    fn release_task(&self, task: TaskId) -> Result<()> {
        let Some(token) = self.held_token(task) else {
            return Ok(());
        };
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            if let Some(row) = tx.query_opt(
                "SELECT value FROM tasks WHERE id = $1 AND lease_token = $2 FOR UPDATE",
                &[&id(task), &token],
            )? {
                let mut t = decode_task(row.get(0))?;
                t.status = TaskStatus::Enqueued;
                // Given back, not lost to a crash: the lease does not count.
                t.attempts = t.attempts.saturating_sub(1);
                tx.execute(
                    "UPDATE tasks SET status = 'enqueued', value = $2, lease_owner = NULL, \
                     lease_token = NULL, lease_until = NULL WHERE id = $1",
                    &[&id(task), &task_value(&t)?],
                )?;
            }
            tx.commit()?;
            Ok(())
        })?;
        self.forget(task);
        Ok(())
    }

    fn shape(&self, shape: ShapeId) -> Result<Option<ShapeRecord>> {
        self.pool.run(move |c| {
            c.query_opt("SELECT record FROM shapes WHERE id = $1", &[&id(shape)])?
                .map(|r| decode(SHAPE_LAYOUT, "shape record", r.get(0)))
                .transpose()
        })
    }

    fn summary(&self, shape: ShapeId) -> Result<Option<ShapeSummary>> {
        self.pool.run(move |c| {
            c.query_opt("SELECT summary FROM summaries WHERE id = $1", &[&id(shape)])?
                .map(|r| decode(SUMMARY_LAYOUT, "shape summary", r.get(0)))
                .transpose()
        })
    }

    fn shapes(&self, after: Option<ShapeId>, limit: usize) -> Result<Vec<ShapeRecord>> {
        let after = match after {
            Some(a) if a >= i64::MAX as u64 => return Ok(Vec::new()),
            Some(a) => a as i64,
            None => -1,
        };
        let limit = limit.min(i64::MAX as usize) as i64;
        self.pool.run(move |c| {
            c.query(
                "SELECT record FROM shapes WHERE id > $1 ORDER BY id LIMIT $2",
                &[&after, &limit],
            )?
            .iter()
            .map(|r| decode(SHAPE_LAYOUT, "shape record", r.get(0)))
            .collect()
        })
    }

    fn shape_count(&self) -> Result<usize> {
        self.pool.run(|c| {
            let n: i64 = c.query_one("SELECT count(*) FROM shapes", &[])?.get(0);
            Ok(n as usize)
        })
    }

    fn scan_shapes(&self, f: &mut dyn FnMut(ShapeRecord) -> Result<()>) -> Result<()> {
        self.scan(
            "SELECT id, record FROM shapes WHERE id > $1 ORDER BY id LIMIT $2",
            None,
            PAGE_SMALL,
            &mut |_, v| f(decode(SHAPE_LAYOUT, "shape record", &v)?),
        )
    }

    fn scan_summaries(&self, f: &mut dyn FnMut(ShapeId, ShapeSummary) -> Result<()>) -> Result<()> {
        self.scan(
            "SELECT id, summary FROM summaries WHERE id > $1 ORDER BY id LIMIT $2",
            None,
            PAGE_SUMMARIES,
            &mut |k, v| f(k, decode(SUMMARY_LAYOUT, "shape summary", &v)?),
        )
    }

    fn delete_shape(&self, shape: ShapeId) -> Result<Option<ShapeRecord>> {
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let Some(row) = tx.query_opt(
                "DELETE FROM shapes WHERE id = $1 RETURNING record",
                &[&id(shape)],
            )?
            else {
                return Ok(None);
            };
            let record: ShapeRecord = decode(SHAPE_LAYOUT, "shape record", row.get(0))?;
            tx.execute("DELETE FROM encodings WHERE id = $1", &[&id(shape)])?;
            if record.upload_kept {
                add_ref(&mut tx, &record.content_hash, -1)?;
            }
            feed(&mut tx, "deleted", Some(shape), None)?;
            tx.commit()?;
            Ok(Some(record))
        })
    }

    fn thumbnail(&self, shape: ShapeId) -> Result<Option<Vec<u8>>> {
        self.pool.run(move |c| {
            Ok(
                c.query_opt("SELECT png FROM thumbnails WHERE id = $1", &[&id(shape)])?
                    .map(|r| r.get(0)),
            )
        })
    }

    fn put_thumbnail(&self, shape: ShapeId, png: &[u8]) -> Result<()> {
        let png = png.to_vec();
        self.pool.run(move |c| {
            let n = c.execute(
                "INSERT INTO thumbnails (id, png) SELECT $1, $2 WHERE EXISTS \
                 (SELECT 1 FROM shapes WHERE id = $1) \
                 ON CONFLICT (id) DO UPDATE SET png = EXCLUDED.png",
                &[&id(shape), &png],
            )?;
            if n == 0 {
                return Err(StoreError::NotFound(format!("shape {shape}")));
            }
            Ok(())
        })
    }

    fn encoding(&self, version: VocabularyVersion, shape: ShapeId) -> Result<Option<Encoding>> {
        self.pool.run(move |c| {
            c.query_opt(
                "SELECT encoding FROM encodings WHERE version = $1 AND id = $2",
                &[&(version as i32), &id(shape)],
            )?
            .map(|r| decode(ENCODING_LAYOUT, "encoding", r.get(0)))
            .transpose()
        })
    }

    fn scan_encodings(
        &self,
        version: VocabularyVersion,
        f: &mut dyn FnMut(ShapeId, Encoding) -> Result<()>,
    ) -> Result<()> {
        self.scan(
            "SELECT id, encoding FROM encodings WHERE id > $1 AND version = $3 ORDER BY id LIMIT $2",
            Some(version as i32),
            PAGE_SMALL,
            &mut |k, v| f(k, decode(ENCODING_LAYOUT, "encoding", &v)?),
        )
    }

    fn put_encodings(
        &self,
        version: VocabularyVersion,
        batch: &[(ShapeId, Encoding)],
    ) -> Result<()> {
        if batch.is_empty() {
            return Ok(());
        }
        let rows = batch
            .iter()
            .map(|(k, e)| Ok((id(*k), encode(ENCODING_LAYOUT, e)?)))
            .collect::<Result<Vec<_>>>()?;
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let put = tx.prepare(
                "INSERT INTO encodings (version, id, encoding) VALUES ($1, $2, $3) \
                 ON CONFLICT (version, id) DO UPDATE SET encoding = EXCLUDED.encoding",
            )?;
            for (k, e) in &rows {
                tx.execute(&put, &[&(version as i32), k, e])?;
            }
            tx.commit()?;
            Ok(())
        })
    }

    fn retain_encodings(&self, keep: Option<VocabularyVersion>) -> Result<usize> {
        self.pool.run(move |c| {
            let n = match keep {
                Some(v) => {
                    c.execute("DELETE FROM encodings WHERE version <> $1", &[&(v as i32)])?
                }
                None => c.execute("DELETE FROM encodings", &[])?,
            };
            Ok(n as usize)
        })
    }

    fn next_vocabulary_version(&self) -> Result<VocabularyVersion> {
        self.pool.run(|c| {
            let v: i64 = c
                .query_one("SELECT nextval('vocabulary_versions')", &[])?
                .get(0);
            u32::try_from(v).map_err(|_| StoreError::Corrupt(format!("vocabulary version {v}")))
        })
    }

    fn put_vocabulary(&self, record: &VocabularyRecord) -> Result<()> {
        let (v, value) = (record.version as i32, encode(VOCABULARY_LAYOUT, record)?);
        self.pool.run(move |c| {
            c.execute(
                "INSERT INTO vocabularies (version, record) VALUES ($1, $2) \
                 ON CONFLICT (version) DO UPDATE SET record = EXCLUDED.record",
                &[&v, &value],
            )?;
            Ok(())
        })
    }

    fn vocabulary(&self, version: VocabularyVersion) -> Result<Option<VocabularyRecord>> {
        self.pool.run(move |c| {
            c.query_opt(
                "SELECT record FROM vocabularies WHERE version = $1",
                &[&(version as i32)],
            )?
            .map(|r| decode(VOCABULARY_LAYOUT, "vocabulary", r.get(0)))
            .transpose()
        })
    }

    fn vocabulary_versions(&self) -> Result<Vec<VocabularyVersion>> {
        self.pool.run(|c| {
            Ok(
                c.query("SELECT version FROM vocabularies ORDER BY version", &[])?
                    .iter()
                    .map(|r| r.get::<_, i32>(0) as u32)
                    .collect(),
            )
        })
    }

    fn current_vocabulary(&self) -> Result<Option<VocabularyVersion>> {
        self.pool.run(|c| {
            let v: Option<i32> = c
                .query_one("SELECT current_vocabulary FROM library", &[])?
                .get(0);
            Ok(v.map(|v| v as u32))
        })
    }

    fn set_current_vocabulary(&self, version: VocabularyVersion) -> Result<()> {
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let v = version as i32;
            tx.query_one("SELECT current_vocabulary FROM library FOR UPDATE", &[])?;
            if tx
                .query_opt("SELECT 1 FROM vocabularies WHERE version = $1", &[&v])?
                .is_none()
            {
                return Err(StoreError::NotFound(format!("vocabulary {version}")));
            }
            // Shapes committed by other processes since the retrain's scan:
            // the caller encodes them and switches again.
            let missing: Vec<ShapeId> = tx
                .query(
                    "SELECT s.id FROM shapes s WHERE NOT EXISTS \
                     (SELECT 1 FROM encodings e WHERE e.version = $1 AND e.id = s.id) \
                     ORDER BY s.id LIMIT 10000",
                    &[&v],
                )?
                .iter()
                .map(|r| r.get::<_, i64>(0) as u64)
                .collect();
            if !missing.is_empty() {
                return Err(StoreError::MissingEncodings {
                    version,
                    shapes: missing,
                });
            }
            tx.execute("UPDATE library SET current_vocabulary = $1", &[&v])?;
            feed(&mut tx, "vocabulary", None, Some(version))?;
            tx.commit()?;
            Ok(())
        })
    }

    fn pipeline_settings(&self) -> Result<Option<String>> {
        self.pool.run(|c| {
            Ok(c.query_one("SELECT pipeline_settings FROM library", &[])?
                .get(0))
        })
    }

    fn set_pipeline_settings(&self, settings: &str) -> Result<()> {
        let settings = settings.to_string();
        self.pool.run(move |c| {
            c.execute("UPDATE library SET pipeline_settings = $1", &[&settings])?;
            Ok(())
        })
    }

    fn changes(&self, after: u64, limit: usize) -> Result<Vec<Change>> {
        let (after, limit) = (after.min(i64::MAX as u64) as i64, limit.min(100_000) as i64);
        self.pool.run(move |c| {
            c.query(
                "SELECT seq, kind, shape_id, version FROM changes WHERE seq > $1 \
                 ORDER BY seq LIMIT $2",
                &[&after, &limit],
            )?
            .iter()
            .map(|r| {
                let seq = r.get::<_, i64>(0) as u64;
                let kind: &str = r.get(1);
                let shape: Option<i64> = r.get(2);
                let version: Option<i32> = r.get(3);
                let what = match (kind, shape, version) {
                    ("stored", Some(s), _) => crate::ChangeKind::Stored(s as u64),
                    ("deleted", Some(s), _) => crate::ChangeKind::Deleted(s as u64),
                    ("vocabulary", _, Some(v)) => crate::ChangeKind::Vocabulary(v as u32),
                    _ => {
                        return Err(StoreError::Corrupt(format!(
                            "change {seq} of kind `{kind}` is incomplete"
                        )))
                    }
                };
                Ok(Change { seq, what })
            })
            .collect()
        })
    }

    fn change_head(&self) -> Result<u64> {
        self.pool.run(|c| {
            let n: i64 = c
                .query_one("SELECT coalesce(max(seq), 0) FROM changes", &[])?
                .get(0);
            Ok(n as u64)
        })
    }

    fn flush(&self) -> Result<()> {
        // Every write committed before it returned.
        Ok(())
    }
}

/// What [`PgStore`]'s lease query hands back before the tokens are recorded.
struct LeasedRows {
    task: Option<(Task, i64)>,
    abandoned: Vec<Task>,
}
