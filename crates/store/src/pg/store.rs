//! The PostgreSQL store's handle: its pools, its leases, opening and
//! migrating, and what every part of it shares.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::pool::{commit, redact, Connector, Health, Pool};
use crate::{Result, StoreError, StoreOptions, TaskId};

/// The numbered SQL migrations of `migrations/postgres/`: `MIGRATIONS[i]`
/// takes schema `i` to `i + 1`.
const MIGRATIONS: &[&str] = &[
    include_str!("../../../../migrations/postgres/0001_init.sql"),
    include_str!("../../../../migrations/postgres/0002_bad_day.sql"),
    include_str!("../../../../migrations/postgres/0003_radii.sql"),
    include_str!("../../../../migrations/postgres/0004_extrinsic.sql"),
];

/// The PostgreSQL schema this build writes.
pub const PG_SCHEMA_VERSION: u32 = MIGRATIONS.len() as u32;

/// Advisory lock keys (one 64-bit namespace per database).
pub(super) const LOCK_MIGRATE: i64 = 0x6865_6174_0001;
pub(super) const LOCK_FEED: i64 = 0x6865_6174_0002;
pub(super) const LOCK_RETRAIN: i64 = 0x6865_6174_0003;
/// Held while a radii checkpoint is replaced (nodes write theirs at once).
pub(super) const LOCK_RADII: i64 = 0x6865_6174_0004;

/// Rows per page of a scan: summaries are large (up to ~200 KiB), records
/// and encodings small.
pub(super) const PAGE_SUMMARIES: i64 = 64;
pub(super) const PAGE_SMALL: i64 = 2000;

/// The PostgreSQL store.
pub struct PgStore {
    pub(super) url: String,
    pub(super) options: StoreOptions,
    /// The connections every call but lease renewal uses.
    pub(super) pool: Pool,
    /// One connection for lease renewal alone, so that no slow call of
    /// this process can make it late.
    pub(super) leases: Pool,
    pub(super) health: Arc<Health>,
    /// This process's name in `tasks.lease_owner` and `nodes` (host and pid).
    pub(super) owner: String,
    /// Leases this process holds: task id → token.
    pub(super) held: Arc<Mutex<HashMap<TaskId, i64>>>,
}

pub(super) fn id(v: u64) -> i64 {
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

    pub(super) fn held_token(&self, task: TaskId) -> Option<i64> {
        self.held
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&task)
            .copied()
    }

    pub(super) fn forget(&self, task: TaskId) {
        self.held
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&task);
    }

    /// Pages through `sql` (which selects `id, value` with `id > $1 ORDER BY
    /// id LIMIT $2`), calling `f` on the caller's thread.
    pub(super) fn scan(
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
