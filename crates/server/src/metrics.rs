//! Prometheus metrics (`GET /metrics`), with the prometheus-client crate.

use std::sync::atomic::AtomicU64;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::registry::Registry;

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RequestLabels {
    pub method: String,
    pub route: String,
    pub status: u16,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RouteLabels {
    pub route: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct StageLabels {
    pub stage: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct TaskLabels {
    pub kind: String,
    pub status: String,
}

fn latency_histogram() -> Histogram {
    // 0.5 ms … ~16 s.
    Histogram::new(exponential_buckets(0.0005, 2.0, 16))
}

fn stage_histogram() -> Histogram {
    // 1 ms … ~9 min.
    Histogram::new(exponential_buckets(0.001, 2.5, 15))
}

pub struct Metrics {
    pub registry: Registry,
    pub requests: Family<RequestLabels, Counter>,
    pub latency: Family<RouteLabels, Histogram, fn() -> Histogram>,
    pub stages: Family<StageLabels, Histogram, fn() -> Histogram>,
    pub tasks: Family<TaskLabels, Counter>,
    pub queue_depth: Gauge,
    pub processing: Gauge,
    pub shapes: Gauge,
    pub index_bytes: Gauge<i64, std::sync::atomic::AtomicI64>,
    pub uploads_bytes: Counter<u64, AtomicU64>,
    /// Eigen solves retried after an unverified result, and eigenproblems
    /// left unverified (their task failed), since the process started.
    pub eigen_retries: Gauge,
    pub eigen_unverified: Gauge,
    pub eigen_intrinsic_fallbacks: Gauge,
    /// The memory budget and what running jobs reserve of it.
    pub memory_budget: Gauge,
    pub memory_reserved: Gauge,
    /// Whether the store answered lately, and for how long it has not.
    pub store_up: Gauge,
    pub store_unreachable_seconds: Gauge<f64, AtomicU64>,
    /// How far this node's index is behind a shared store's change feed,
    /// whether it is stopped at a change it cannot apply, how many changes
    /// failed to apply and how often it reloaded (since start).
    pub feed_lag_changes: Gauge,
    pub feed_lag_seconds: Gauge<f64, AtomicU64>,
    pub feed_stuck: Gauge,
    pub feed_apply_errors: Gauge,
    pub feed_resyncs: Gauge,
}

impl Metrics {
    pub fn new() -> Metrics {
        let mut registry = Registry::with_prefix("heatseek");
        let requests = Family::<RequestLabels, Counter>::default();
        let latency = Family::<RouteLabels, Histogram, fn() -> Histogram>::new_with_constructor(
            latency_histogram,
        );
        let stages = Family::<StageLabels, Histogram, fn() -> Histogram>::new_with_constructor(
            stage_histogram,
        );
        let tasks = Family::<TaskLabels, Counter>::default();
        let queue_depth = Gauge::default();
        let processing = Gauge::default();
        let shapes = Gauge::default();
        let index_bytes = Gauge::default();
        let uploads_bytes = Counter::default();
        registry.register("http_requests", "HTTP requests answered", requests.clone());
        registry.register(
            "http_request_duration_seconds",
            "Time to answer an HTTP request",
            latency.clone(),
        );
        registry.register(
            "pipeline_stage_seconds",
            "Time per ingest pipeline stage",
            stages.clone(),
        );
        registry.register("tasks_finished", "Tasks finished", tasks.clone());
        registry.register(
            "queue_depth",
            "Tasks waiting for the worker",
            queue_depth.clone(),
        );
        registry.register(
            "tasks_processing",
            "Tasks being processed",
            processing.clone(),
        );
        registry.register("shapes", "Shapes in the library", shapes.clone());
        registry.register(
            "index_bytes",
            "Memory held by the in-memory indexes",
            index_bytes.clone(),
        );
        registry.register(
            "upload_bytes",
            "Bytes of accepted uploads",
            uploads_bytes.clone(),
        );
        let eigen_retries = Gauge::default();
        let eigen_unverified = Gauge::default();
        let eigen_intrinsic_fallbacks = Gauge::default();
        let memory_budget = Gauge::default();
        let memory_reserved = Gauge::default();
        registry.register(
            "eigen_retries",
            "Eigen solves retried after an unverified result (since start)",
            eigen_retries.clone(),
        );
        registry.register(
            "eigen_unverified",
            "Eigenproblems still unverified after every retry; their task failed (since start)",
            eigen_unverified.clone(),
        );
        registry.register(
            "eigen_intrinsic_fallbacks",
            "Eigenproblems re-solved on the intrinsic Delaunay Laplacian after the cotangent one stayed unverified (since start)",
            eigen_intrinsic_fallbacks.clone(),
        );
        registry.register(
            "memory_budget_bytes",
            "Memory budget of model-loading jobs",
            memory_budget.clone(),
        );
        registry.register(
            "memory_reserved_bytes",
            "Memory reserved by running model-loading jobs",
            memory_reserved.clone(),
        );
        let store_up = Gauge::default();
        let store_unreachable_seconds = Gauge::<f64, AtomicU64>::default();
        let feed_lag_changes = Gauge::default();
        let feed_lag_seconds = Gauge::<f64, AtomicU64>::default();
        let feed_stuck = Gauge::default();
        let feed_apply_errors = Gauge::default();
        let feed_resyncs = Gauge::default();
        registry.register(
            "store_up",
            "1 while the store answers, 0 while it cannot be reached",
            store_up.clone(),
        );
        registry.register(
            "store_unreachable_seconds",
            "Seconds since the store stopped answering (0 while it answers)",
            store_unreachable_seconds.clone(),
        );
        registry.register(
            "feed_lag_changes",
            "Changes of the shared store's feed this node has not applied",
            feed_lag_changes.clone(),
        );
        registry.register(
            "feed_lag_seconds",
            "Age of the oldest change of the feed this node has not applied",
            feed_lag_seconds.clone(),
        );
        registry.register(
            "feed_stuck",
            "1 while this node is stopped at a change of the feed it cannot apply",
            feed_stuck.clone(),
        );
        registry.register(
            "feed_apply_errors",
            "Failed tries to apply a change of the feed (since start)",
            feed_apply_errors.clone(),
        );
        registry.register(
            "feed_resyncs",
            "Reloads of the library after falling behind the pruned feed (since start)",
            feed_resyncs.clone(),
        );
        Metrics {
            store_up,
            store_unreachable_seconds,
            feed_lag_changes,
            feed_lag_seconds,
            feed_stuck,
            feed_apply_errors,
            feed_resyncs,
            eigen_retries,
            eigen_unverified,
            eigen_intrinsic_fallbacks,
            memory_budget,
            memory_reserved,
            registry,
            requests,
            latency,
            stages,
            tasks,
            queue_depth,
            processing,
            shapes,
            index_bytes,
            uploads_bytes,
        }
    }

    pub fn observe_task(&self, task: &heatseek_store::Task) {
        self.tasks
            .get_or_create(&TaskLabels {
                kind: task.kind.name().into(),
                status: task.status.name().into(),
            })
            .inc();
        for s in &task.stages {
            self.stages
                .get_or_create(&StageLabels {
                    stage: s.name.clone(),
                })
                .observe(s.ms / 1e3);
        }
    }

    pub fn encode(&self) -> String {
        let mut out = String::new();
        prometheus_client::encoding::text::encode(&mut out, &self.registry)
            .expect("writing to a String");
        out
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics::new()
    }
}
