//! `[server]` of the configuration.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Address and port to listen on. Without an admin key the server only
    /// listens on loopback, whatever this says.
    pub bind: String,
    /// Largest request body, in bytes (uploads and search models).
    pub max_body_bytes: u64,
    /// Searches by model (each loads the mesh and solves its eigenproblem)
    /// and upload checks running at once; more wait up to `queue_wait_ms`.
    pub max_concurrent_searches: usize,
    /// How long a request waits for a compute slot (and memory) before 503.
    pub queue_wait_ms: u64,
    /// Bytes that model-loading jobs (searches by model, upload checks,
    /// ingest tasks) may reserve together, by their estimates; more wait.
    /// 0: a quarter of the machine's memory, at most
    /// [`DEFAULT_BUDGET_CAP`].
    pub memory_budget: u64,
    /// Ingest tasks waiting before uploads are refused with 429.
    pub max_queue: usize,
    /// Longest a search by model or a `wait=true` may take, in seconds.
    pub request_timeout_s: u64,
    /// Bearer key for writes (upload, delete, retrain); none: writes are
    /// open, and the server listens on loopback only.
    pub admin_key: Option<String>,
    /// Bearer key for reads (searches, listings, tasks); the admin key also
    /// reads. None: reads are open.
    pub read_key: Option<String>,
    /// Largest `k` a search may ask for beyond the library's size is
    /// clamped to the library; this caps `GET /shapes` pages.
    pub max_page: usize,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bind: "127.0.0.1:7878".into(),
            max_body_bytes: 256 << 20,
            max_concurrent_searches: 2,
            queue_wait_ms: 10_000,
            memory_budget: 0,
            max_queue: 10_000,
            request_timeout_s: 300,
            admin_key: None,
            read_key: None,
            max_page: 1000,
        }
    }
}

/// The default memory budget's ceiling: the server's peak RSS stays
/// within 2 GiB at the defaults with its own index and caches beside it
/// (estimates run about twice a large model's real peak: two 5M-vertex
/// searches side by side, both admitted by a 6 GiB budget, peaked at
/// 2.46 GiB; with this ceiling they run one after the other). A larger
/// machine that should load large models side by side sets
/// `memory_budget`.
pub const DEFAULT_BUDGET_CAP: u64 = 3 << 29;

impl ServerConfig {
    /// The memory budget in bytes: `memory_budget`, or a quarter of the
    /// machine's memory (`MemTotal` of /proc/meminfo), at most
    /// [`DEFAULT_BUDGET_CAP`] (1.5 GiB; also where /proc/meminfo cannot be
    /// read).
    pub fn budget_bytes(&self) -> u64 {
        if self.memory_budget > 0 {
            return self.memory_budget;
        }
        let total = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("MemTotal:"))
                    .and_then(|l| l.split_whitespace().nth(1))
                    .and_then(|kb| kb.parse::<u64>().ok())
            })
            .map(|kb| kb * 1024);
        total.map_or(DEFAULT_BUDGET_CAP, |t| (t / 4).min(DEFAULT_BUDGET_CAP))
    }
}
