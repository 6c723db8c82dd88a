//! The `[store]` settings.

/// Settings of a store.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StoreOptions {
    /// Keep original uploads after ingestion (for `GET /shapes/{id}/model`).
    pub keep_uploads: bool,
    /// Largest upload accepted, in bytes.
    pub max_upload_bytes: u64,
    /// sled's page cache, in bytes.
    pub cache_bytes: u64,
    /// A PostgreSQL database shared by several heatseek processes
    /// (`postgres://user@host:port/db`); empty: the embedded sled store in
    /// the data directory.
    pub url: String,
    /// Connections to PostgreSQL this process opens for its work (lease
    /// renewal has one more of its own).
    pub pool: usize,
    /// With `sslmode=require` in `url`: a PEM file of the certificate
    /// authorities the server's certificate is checked against (empty: the
    /// system's roots).
    pub ca_file: String,
    /// PostgreSQL: longest wait for a TCP connection to the database, in ms.
    pub connect_timeout_ms: u64,
    /// PostgreSQL: longest a statement may run (the server cancels it) and,
    /// with `connect_timeout_ms`, longest a call waits for its answer (a
    /// frozen database), in ms. The call then fails `store_unavailable`.
    pub statement_timeout_ms: u64,
    /// PostgreSQL: how long opening the store waits for a database that
    /// does not answer yet (a container starting beside it), in seconds.
    pub open_wait_s: u64,
    /// Finished tasks older than this are removed, in seconds (0: kept).
    pub tasks_retention_s: u64,
    /// PostgreSQL: changes of the feed older than this, and that every live
    /// node has applied, are removed, in seconds (0: kept).
    pub changes_retention_s: u64,
    /// PostgreSQL: a process not heard from for this long is not live: it
    /// no longer holds back the feed's pruning (if it comes back behind the
    /// pruned changes, it reloads its library), in seconds.
    pub node_timeout_s: u64,
}

impl Default for StoreOptions {
    fn default() -> Self {
        StoreOptions {
            keep_uploads: true,
            max_upload_bytes: 256 << 20,
            cache_bytes: 256 << 20,
            url: String::new(),
            pool: 4,
            ca_file: String::new(),
            connect_timeout_ms: 5_000,
            statement_timeout_ms: 15_000,
            open_wait_s: 60,
            tasks_retention_s: 7 * 24 * 3600,
            changes_retention_s: 3600,
            node_timeout_s: 600,
        }
    }
}

impl StoreOptions {
    /// Longest a call to a PostgreSQL store waits for its answer.
    pub fn call_wait(&self) -> std::time::Duration {
        std::time::Duration::from_millis(
            self.connect_timeout_ms
                .max(1)
                .saturating_add(self.statement_timeout_ms.max(1))
                .saturating_add(1_000),
        )
    }
}
