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

/// A metric made and registered under `name` with `help`.
fn register<M: Default + Clone + prometheus_client::registry::Metric>(
    registry: &mut Registry,
    name: &str,
    help: &str,
) -> M {
    let m = M::default();
    registry.register(name, help, m.clone());
    m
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
        let queue_depth: Gauge =
            register(&mut registry, "queue_depth", "Tasks waiting for the worker");
        let processing: Gauge =
            register(&mut registry, "tasks_processing", "Tasks being processed");
        let shapes: Gauge = register(&mut registry, "shapes", "Shapes in the library");
        let index_bytes: Gauge = register(
            &mut registry,
            "index_bytes",
            "Memory held by the in-memory indexes",
        );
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
            "upload_bytes",
            "Bytes of accepted uploads",
            uploads_bytes.clone(),
        );
        let eigen_retries: Gauge = register(
            &mut registry,
            "eigen_retries",
            "Eigen solves retried after an unverified result (since start)",
        );
        let eigen_unverified: Gauge = register(
            &mut registry,
            "eigen_unverified",
            "Eigenproblems still unverified after every retry; their task failed (since start)",
        );
        let eigen_intrinsic_fallbacks: Gauge = register(&mut registry, "eigen_intrinsic_fallbacks", "Eigenproblems re-solved on the intrinsic Delaunay Laplacian after the cotangent one stayed unverified (since start)");
        let memory_budget: Gauge = register(
            &mut registry,
            "memory_budget_bytes",
            "Memory budget of model-loading jobs",
        );
        let memory_reserved: Gauge = register(
            &mut registry,
            "memory_reserved_bytes",
            "Memory reserved by running model-loading jobs",
        );
        let store_up: Gauge = register(
            &mut registry,
            "store_up",
            "1 while the store answers, 0 while it cannot be reached",
        );
        let store_unreachable_seconds: Gauge<f64, AtomicU64> = register(
            &mut registry,
            "store_unreachable_seconds",
            "Seconds since the store stopped answering (0 while it answers)",
        );
        let feed_lag_changes: Gauge = register(
            &mut registry,
            "feed_lag_changes",
            "Changes of the shared store's feed this node has not applied",
        );
        let feed_lag_seconds: Gauge<f64, AtomicU64> = register(
            &mut registry,
            "feed_lag_seconds",
            "Age of the oldest change of the feed this node has not applied",
        );
        let feed_stuck: Gauge = register(
            &mut registry,
            "feed_stuck",
            "1 while this node is stopped at a change of the feed it cannot apply",
        );
        let feed_apply_errors: Gauge = register(
            &mut registry,
            "feed_apply_errors",
            "Failed tries to apply a change of the feed (since start)",
        );
        let feed_resyncs: Gauge = register(
            &mut registry,
            "feed_resyncs",
            "Reloads of the library after falling behind the pruned feed (since start)",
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
