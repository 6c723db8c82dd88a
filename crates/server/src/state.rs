//! What every handler shares.

use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use heatseek_ingest::{job_estimate_of, Library, MemoryBudget, Worker};
use heatseek_mesh::LoadOptions;
use heatseek_mesh::{Format, Input};

use crate::upload::Model;
use heatseek_store::Store;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use crate::config::ServerConfig;
use crate::error::ApiError;
use crate::metrics::Metrics;

pub struct AppState {
    pub library: Arc<Library>,
    pub worker: Arc<Worker>,
    pub mesh: LoadOptions,
    pub config: ServerConfig,
    /// Slots of the bounded compute pool for request-time mesh processing.
    pub compute: Arc<Semaphore>,
    /// Slots for index scans (similar-by-id): one per core, so that many
    /// concurrent searches queue fairly instead of contending for the CPU.
    pub scans: Arc<Semaphore>,
    pub metrics: Arc<Metrics>,
    /// Shapes after which the worker trains the first vocabulary (0: never).
    pub auto_train_after: usize,
    /// Memory every model-loading job reserves from (shared with the
    /// worker, see `heatseek_ingest::admission`).
    pub memory: Arc<MemoryBudget>,
}

pub type SharedState = Arc<AppState>;

impl AppState {
    pub fn store(&self) -> &Arc<dyn Store> {
        self.library.store()
    }

    /// A compute slot, waiting at most `queue_wait_ms`; 503 with
    /// `Retry-After` when none frees up.
    /// The memory estimate of loading the largest of uploaded models (from
    /// their bytes, and from the geometry a glTF declares), to be computed
    /// by [`Self::compute`] on the blocking pool: a glTF's JSON is parsed
    /// for it.
    pub fn estimate(&self, models: &[Model]) -> impl FnOnce() -> u64 + Send + 'static {
        let models: Vec<(Bytes, Option<String>, Option<Format>)> = models
            .iter()
            .map(|m| (m.bytes.clone(), m.file_name.clone(), m.format))
            .collect();
        let (mesh, library) = (self.mesh.clone(), self.library.clone());
        move || {
            models
                .iter()
                .map(|(bytes, name, format)| {
                    let input = Input {
                        bytes,
                        name: name.as_deref(),
                        format: *format,
                        folder: None,
                    };
                    job_estimate_of(&input, &mesh, library.params())
                })
                .max()
                .unwrap_or(0)
        }
    }

    pub async fn compute_slot(&self) -> Result<OwnedSemaphorePermit, ApiError> {
        let wait = Duration::from_millis(self.config.queue_wait_ms);
        match tokio::time::timeout(wait, self.compute.clone().acquire_owned()).await {
            Ok(Ok(p)) => Ok(p),
            _ => Err(ApiError::busy(
                axum::http::StatusCode::SERVICE_UNAVAILABLE,
                "compute_pool_full",
                format!(
                    "all {} compute slots are busy; retry later",
                    self.config.max_concurrent_searches
                ),
            )),
        }
    }

    /// Runs an index scan on the blocking pool, holding a scan slot.
    pub async fn scan<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
    ) -> Result<T, ApiError> {
        let wait = Duration::from_millis(self.config.queue_wait_ms);
        let permit = match tokio::time::timeout(wait, self.scans.clone().acquire_owned()).await {
            Ok(Ok(p)) => p,
            _ => {
                return Err(ApiError::busy(
                    axum::http::StatusCode::SERVICE_UNAVAILABLE,
                    "search_pool_full",
                    "every search slot is busy; retry later",
                ))
            }
        };
        tokio::task::spawn_blocking(move || {
            let _permit = permit;
            f()
        })
        .await
        .map_err(|e| ApiError::internal(format!("the search failed: {e}")))?
    }

    /// Runs CPU-heavy work on models on the blocking pool, holding a
    /// compute slot and `want` bytes of the memory budget (the job's
    /// estimate: [`Self::estimate`] of an upload at hand), both waited for
    /// at most `queue_wait_ms`, then 503 with `Retry-After`, bounded by the
    /// request timeout.
    pub async fn compute<T: Send + 'static>(
        &self,
        want: impl FnOnce() -> u64 + Send + 'static,
        f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
    ) -> Result<T, ApiError> {
        let permit = self.compute_slot().await?;
        let (memory, wait) = (
            self.memory.clone(),
            Duration::from_millis(self.config.queue_wait_ms),
        );
        let job = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            // on the blocking pool: a glTF's estimate parses its JSON
            let want = want();
            let Some(_reserved) = memory.acquire(want, wait) else {
                return Err(ApiError::busy(
                    axum::http::StatusCode::SERVICE_UNAVAILABLE,
                    "memory_budget_full",
                    format!(
                        "the model needs about {} MiB and the memory budget ({} MiB) is in use; retry later",
                        want.min(memory.total()) >> 20,
                        memory.total() >> 20
                    ),
                ));
            };
            f()
        });
        match tokio::time::timeout(Duration::from_secs(self.config.request_timeout_s), job).await {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => Err(ApiError::internal(format!("the computation failed: {e}"))),
            Err(_) => Err(ApiError::busy(
                axum::http::StatusCode::SERVICE_UNAVAILABLE,
                "timeout",
                format!(
                    "the request took longer than {} s",
                    self.config.request_timeout_s
                ),
            )),
        }
    }
}
