//! The handlers. Each parses its typed parameters, hands CPU-heavy work to
//! the bounded compute pool, and answers JSON.

use std::time::{Duration, Instant};

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use heatseek_ingest::{admit, process, LibraryError};
use heatseek_mesh::Input;
use heatseek_store::{DuplicatePolicy, NewUpload, RetrainTask, TaskStatus};
use serde::Deserialize;
use serde_json::json;

use crate::error::ApiError;
use crate::extract::{blocking, parse_method, Id, Q};
use crate::state::SharedState;
use crate::upload::{check_length, models, Model, ModelParams};
use crate::views::*;

// ---------------------------------------------------------------- uploads

#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UploadParams {
    /// Name of the shape (default: the file name).
    pub name: Option<String>,
    /// obj, gltf, glb, off, ply or stl; overrides Content-Type, file name and
    /// content.
    pub format: Option<String>,
    /// File name, used for its extension.
    pub filename: Option<String>,
    /// Put the shape in this collection (searches can be restricted to it).
    pub collection: Option<String>,
    /// Answer when the task is done (or the request timeout passes).
    #[serde(default)]
    pub wait: bool,
    /// What to do when the model's mesh (after repair: the same vertices
    /// and faces, in any order and any file format) is already stored:
    /// `keep` (the default) stores it again and the task names the shape
    /// it repeats (`duplicate_of`); `skip` stores nothing, and the task
    /// succeeds with `skipped: true` and `duplicate_of`.
    pub on_duplicate: Option<String>,
}

impl UploadParams {
    fn on_duplicate(&self) -> Result<DuplicatePolicy, ApiError> {
        match &self.on_duplicate {
            None => Ok(DuplicatePolicy::Keep),
            Some(p) => p
                .parse()
                .map_err(|e: String| ApiError::bad_request("invalid_parameter", e)),
        }
    }

    fn model(&self) -> ModelParams {
        ModelParams {
            name: self.name.clone(),
            format: self.format.clone(),
            filename: self.filename.clone(),
        }
    }
}

impl SearchParams {
    fn model(&self) -> ModelParams {
        ModelParams {
            name: self.name.clone(),
            format: self.format.clone(),
            filename: self.filename.clone(),
        }
    }
}

fn default_name(m: &Model, index: usize, given: Option<&str>, many: bool) -> String {
    match (given, &m.file_name) {
        (Some(n), _) if !many => n.to_string(),
        (_, Some(f)) => f.clone(),
        (Some(n), None) => format!("{n}-{}", index + 1),
        (None, None) => format!("shape-{}", &heatseek_store::content_hash(&m.bytes)[..12]),
    }
}

/// Upload one or more models.
#[utoipa::path(post, path = "/shapes", tag = "shapes",
    params(UploadParams),
    request_body(content = Vec<u8>, description = "A model file (raw, with ?name= and optionally ?format=), or multipart/form-data with one or more files", content_type = "application/octet-stream"),
    responses(
        (status = 202, description = "Enqueued: the task and the shape id", body = Accepted),
        (status = 200, description = "With wait=true: the finished task", body = Accepted),
        (status = 400, body = ErrorBody), (status = 401, body = ErrorBody), (status = 403, body = ErrorBody),
        (status = 413, body = ErrorBody), (status = 415, body = ErrorBody), (status = 422, body = ErrorBody),
        (status = 429, body = ErrorBody)))]
pub async fn upload(
    State(s): State<SharedState>,
    Q(p): Q<UploadParams>,
    req: Request,
) -> Result<Response, ApiError> {
    check_length(req.headers(), s.config.max_body_bytes)?;
    let on_duplicate = p.on_duplicate()?;
    // The body (within the limit) is read before a refusal, so that a
    // client still sending it gets the answer, not a reset connection.
    let models = models(req, &p.model(), s.config.max_body_bytes).await?;
    let waiting = s.worker.queue_len();
    if waiting >= s.config.max_queue {
        return Err(ApiError::busy(
            StatusCode::TOO_MANY_REQUESTS,
            "queue_full",
            format!("{waiting} uploads are waiting to be processed; retry later"),
        ));
    }
    let many = models.len() > 1;
    // Refuse unusable models now, with the loader's reason, rather than
    // acknowledge them and fail their task later.
    let names: Vec<String> = models
        .iter()
        .enumerate()
        .map(|(i, m)| default_name(m, i, p.name.as_deref(), many))
        .collect();
    let (mesh, params, worker) = (s.mesh.clone(), s.library.params().clone(), s.worker.clone());
    // checked one after the other: the largest estimate of them
    let want = s.estimate(&models);
    let (models, names) = s
        .compute(want, move || {
            for (m, name) in models.iter().zip(&names) {
                // parsed as its task will parse it
                let input = Input {
                    bytes: &m.bytes,
                    name: m.file_name.as_deref().or(Some(name.as_str())),
                    format: m.format,
                    folder: None,
                };
                let model = admit(&input, &mesh, &params)?;
                // this process's worker may run the task: the parsed model
                // goes with it
                if worker.runs_tasks() {
                    let key = heatseek_ingest::admitted_key(
                        &heatseek_store::content_hash(&m.bytes),
                        m.format.map(|f| f.name()),
                        m.file_name.as_deref(),
                        name,
                    );
                    worker.offer_admitted(key, model);
                }
            }
            Ok((models, names))
        })
        .await?;
    let uploads: Vec<NewUpload> = models
        .iter()
        .zip(names)
        .map(|(m, name)| NewUpload {
            bytes: m.bytes.to_vec(),
            name,
            file_name: m.file_name.clone(),
            format: m.format.map(|f| f.name().to_string()),
            collection: p.collection.clone(),
            on_duplicate,
        })
        .collect();
    let bytes: u64 = uploads.iter().map(|u| u.bytes.len() as u64).sum();
    let store = s.store().clone();
    let tasks = blocking(move || Ok(store.enqueue_ingest(uploads)?)).await?;
    s.metrics.uploads_bytes.inc_by(bytes);
    s.worker
        .submit(&tasks.iter().map(|t| t.id).collect::<Vec<_>>());
    let mut status = StatusCode::ACCEPTED;
    let mut finished = tasks.clone();
    if p.wait {
        let worker = s.worker.clone();
        let timeout = Duration::from_secs(s.config.request_timeout_s);
        let ids: Vec<u64> = tasks.iter().map(|t| t.id).collect();
        finished = blocking(move || {
            let deadline = Instant::now() + timeout;
            let mut out = Vec::new();
            for id in ids {
                let left = deadline.saturating_duration_since(Instant::now());
                out.push(
                    worker
                        .wait_for(id, left)?
                        .ok_or_else(|| ApiError::internal("task vanished"))?,
                );
            }
            Ok(out)
        })
        .await?;
        if finished.iter().all(|t| t.status.is_finished()) {
            status = StatusCode::OK;
        }
    }
    let accepted: Vec<Accepted> = finished
        .iter()
        .map(|t| Accepted {
            task: TaskView::from(t),
            shape: t.shape(),
        })
        .collect();
    Ok(if many {
        (status, Json(json!(AcceptedMany { tasks: accepted }))).into_response()
    } else {
        let one = accepted.into_iter().next().expect("one model");
        (status, Json(json!(one))).into_response()
    })
}

// ---------------------------------------------------------------- shapes

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageParams {
    /// Shapes per page (default 20).
    pub limit: Option<usize>,
    /// Start after this shape id.
    pub after: Option<u64>,
}

/// List stored shapes in id order.
#[utoipa::path(get, path = "/shapes", tag = "shapes", params(PageParams),
    responses((status = 200, body = ShapePage)))]
pub async fn list_shapes(
    State(s): State<SharedState>,
    Q(p): Q<PageParams>,
) -> Result<Json<ShapePage>, ApiError> {
    let limit = p.limit.unwrap_or(20).clamp(1, s.config.max_page);
    let store = s.store().clone();
    blocking(move || {
        let page = store.shapes(p.after, limit + 1)?;
        let next = if page.len() > limit {
            page.get(limit - 1).map(|r| r.id)
        } else {
            None
        };
        Ok(Json(ShapePage {
            results: page.iter().take(limit).map(ShapeView::from).collect(),
            total: store.shape_count()?,
            limit,
            next,
        }))
    })
    .await
}

/// One stored shape.
#[utoipa::path(get, path = "/shapes/{id}", tag = "shapes",
    params(("id" = u64, Path, description = "Shape id")),
    responses((status = 200, body = ShapeView), (status = 404, body = ErrorBody)))]
pub async fn get_shape(
    State(s): State<SharedState>,
    Id(id): Id,
) -> Result<Json<ShapeView>, ApiError> {
    let store = s.store().clone();
    blocking(move || match store.shape(id)? {
        Some(r) => Ok(Json(ShapeView::from(&r))),
        None => Err(ApiError::not_found(
            "shape_not_found",
            format!("shape {id} not found"),
        )),
    })
    .await
}

/// The original uploaded file.
#[utoipa::path(get, path = "/shapes/{id}/model", tag = "shapes",
    params(("id" = u64, Path, description = "Shape id")),
    responses((status = 200, description = "The file, with its content type", content_type = "application/octet-stream"),
        (status = 404, body = ErrorBody)))]
pub async fn get_model(State(s): State<SharedState>, Id(id): Id) -> Result<Response, ApiError> {
    let store = s.store().clone();
    blocking(move || {
        let (bytes, r) = crate::upload::stored_model(store.as_ref(), id)?;
        let content_type = r
            .format
            .parse::<heatseek_mesh::Format>()
            .map(|f| f.content_type())
            .unwrap_or("application/octet-stream");
        let file = r
            .file_name
            .clone()
            .unwrap_or_else(|| format!("shape-{id}.{}", r.format))
            .replace(['"', '\\', '\r', '\n'], "_");
        Ok((
            [
                (header::CONTENT_TYPE, content_type.to_string()),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"{file}\""),
                ),
            ],
            Body::from(bytes),
        )
            .into_response())
    })
    .await
}

/// Delete a shape (from the store and every index), at once.
#[utoipa::path(delete, path = "/shapes/{id}", tag = "shapes",
    params(("id" = u64, Path, description = "Shape id")),
    responses((status = 200, body = Deleted), (status = 404, body = ErrorBody)))]
pub async fn delete_shape(
    State(s): State<SharedState>,
    Id(id): Id,
) -> Result<Json<Deleted>, ApiError> {
    let library = s.library.clone();
    blocking(move || match library.delete(id)? {
        Some(r) => Ok(Json(Deleted {
            deleted: ShapeView::from(&r),
        })),
        None => Err(ApiError::not_found(
            "shape_not_found",
            format!("shape {id} not found"),
        )),
    })
    .await
}

// ---------------------------------------------------------------- search

#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SearchParams {
    /// How many matches (default 10; may be as large as the library).
    pub k: Option<usize>,
    /// ssbof (default), bof, shapedna, extrinsic (the depth-buffer
    /// descriptor of the model's overall form) or fused (SS-BoF where it is
    /// sure, the overall form where it is not).
    pub method: Option<String>,
    /// Only shapes of this collection.
    pub collection: Option<String>,
    /// Name of the shape (default: the file name).
    pub name: Option<String>,
    /// obj, gltf, glb, off, ply or stl; overrides Content-Type, file name and
    /// content.
    pub format: Option<String>,
    /// File name, used for its extension.
    pub filename: Option<String>,
}

/// Search the library with a model (processed like an upload, not stored).
#[utoipa::path(post, path = "/search", tag = "search", params(SearchParams),
    request_body(content = Vec<u8>, description = "A model file, raw or as multipart/form-data", content_type = "application/octet-stream"),
    responses((status = 200, body = SearchView), (status = 400, body = ErrorBody),
        (status = 409, description = "No vocabulary yet for bof/ssbof", body = ErrorBody),
        (status = 413, body = ErrorBody), (status = 415, body = ErrorBody), (status = 422, body = ErrorBody),
        (status = 503, body = ErrorBody)))]
pub async fn search(
    State(s): State<SharedState>,
    Q(p): Q<SearchParams>,
    req: Request,
) -> Result<Json<SearchView>, ApiError> {
    let start = Instant::now();
    check_length(req.headers(), s.config.max_body_bytes)?;
    let method = parse_method(p.method.as_deref())?;
    let mut list = models(req, &p.model(), s.config.max_body_bytes).await?;
    // Checked before the (costly) processing, after the body is read.
    if method.needs_vocabulary() && s.library.vocabulary().is_none() {
        return Err(LibraryError::NoVocabulary(method.name()).into());
    }
    if list.len() != 1 {
        return Err(ApiError::bad_request(
            "one_model",
            format!("a search takes one model, the body holds {}", list.len()),
        ));
    }
    let model = list.remove(0);
    let k = p.k.unwrap_or(10);
    let (library, mesh) = (s.library.clone(), s.mesh.clone());
    let collection = p.collection.clone();
    let want = s.estimate(std::slice::from_ref(&model));
    let (result, query) = s
        .compute(want, move || {
            let input = Input {
                bytes: &model.bytes,
                name: model.file_name.as_deref(),
                format: model.format,
                folder: None,
            };
            // a query needs no thumbnail (1.4 s of a 2M-vertex search)
            let params = heatseek_ingest::PipelineParams {
                thumbnail_size: 0,
                ..library.params().clone()
            };
            let processed = process(&input, &mesh, &params)?;
            let vectors = library.query_vectors(&processed)?;
            let result =
                library.search(&vectors, method, k, collection.as_deref(), None, &|v, t| {
                    Ok(processed.encode(v, t)?)
                })?;
            Ok((result, crate::views::query_summary(&processed)))
        })
        .await?;
    Ok(Json(SearchView::new(
        &result,
        start.elapsed().as_secs_f64() * 1e3,
        query,
    )))
}

#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SimilarParams {
    /// How many matches (default 10; may be as large as the library).
    pub k: Option<usize>,
    /// ssbof (default), bof, shapedna, extrinsic (the depth-buffer
    /// descriptor of the model's overall form) or fused (SS-BoF where it is
    /// sure, the overall form where it is not).
    pub method: Option<String>,
    /// Only shapes of this collection.
    pub collection: Option<String>,
}

/// Shapes similar to a stored shape (itself excluded).
#[utoipa::path(get, path = "/shapes/{id}/similar", tag = "search",
    params(("id" = u64, Path, description = "Shape id"), SimilarParams),
    responses((status = 200, body = SearchView), (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub async fn similar(
    State(s): State<SharedState>,
    Id(id): Id,
    Q(p): Q<SimilarParams>,
) -> Result<Json<SearchView>, ApiError> {
    let start = Instant::now();
    let method = parse_method(p.method.as_deref())?;
    let library = s.library.clone();
    let k = p.k.unwrap_or(10);
    s.scan(move || {
        let r = library.similar(id, method, k, p.collection.as_deref())?;
        Ok(Json(SearchView::new(
            &r,
            start.elapsed().as_secs_f64() * 1e3,
            json!({"id": id}),
        )))
    })
    .await
}

// ---------------------------------------------------------------- tasks

/// One task.
#[utoipa::path(get, path = "/tasks/{id}", tag = "tasks",
    params(("id" = u64, Path, description = "Task id")),
    responses((status = 200, body = TaskView), (status = 404, body = ErrorBody)))]
pub async fn get_task(
    State(s): State<SharedState>,
    Id(id): Id,
) -> Result<Json<TaskView>, ApiError> {
    let store = s.store().clone();
    blocking(move || match store.task(id)? {
        Some(t) => Ok(Json(TaskView::from(&t))),
        None => Err(ApiError::not_found(
            "task_not_found",
            format!("task {id} not found"),
        )),
    })
    .await
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TaskParams {
    /// enqueued, processing, succeeded or failed.
    pub status: Option<String>,
    /// Tasks per page (default 20).
    pub limit: Option<usize>,
    /// Newest task id to include (pages go from newest to oldest).
    pub from: Option<u64>,
}

/// Tasks, newest first.
#[utoipa::path(get, path = "/tasks", tag = "tasks", params(TaskParams),
    responses((status = 200, body = TaskPage), (status = 400, body = ErrorBody)))]
pub async fn list_tasks(
    State(s): State<SharedState>,
    Q(p): Q<TaskParams>,
) -> Result<Json<TaskPage>, ApiError> {
    let status = p
        .status
        .as_deref()
        .map(|v| v.parse::<TaskStatus>())
        .transpose()
        .map_err(|e| ApiError::bad_request("invalid_parameter", e))?;
    let limit = p.limit.unwrap_or(20).clamp(1, s.config.max_page);
    let store = s.store().clone();
    blocking(move || {
        let tasks = store.tasks(status, p.from, limit + 1)?;
        let next = tasks.get(limit).map(|t| t.id);
        Ok(Json(TaskPage {
            results: tasks.iter().take(limit).map(TaskView::from).collect(),
            limit,
            next,
        }))
    })
    .await
}

// ---------------------------------------------------------------- vocabulary

#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RetrainBody {
    /// V (default: vocabulary.words of the configuration).
    pub words: Option<usize>,
    /// Training points drawn from the stored summaries.
    pub samples: Option<usize>,
    pub seed: Option<u64>,
}

#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct WaitParams {
    /// Answer when the task is done.
    #[serde(default)]
    pub wait: bool,
}

/// Train a new vocabulary from the stored shapes and switch to it.
#[utoipa::path(post, path = "/vocabulary/retrain", tag = "vocabulary", params(WaitParams),
    request_body(content = Option<RetrainBody>, content_type = "application/json"),
    responses((status = 202, body = Accepted), (status = 200, body = Accepted),
        (status = 400, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub async fn retrain(
    State(s): State<SharedState>,
    Q(p): Q<WaitParams>,
    body: axum::body::Bytes,
) -> Result<Response, ApiError> {
    let req: RetrainBody = if body.iter().all(u8::is_ascii_whitespace) {
        RetrainBody::default()
    } else {
        serde_json::from_slice(&body)
            .map_err(|e| ApiError::bad_request("malformed_json", format!("retrain body: {e}")))?
    };
    if let Some(w) = req.words {
        if !(2..=256).contains(&w) {
            return Err(ApiError::bad_request(
                "invalid_parameter",
                format!("words must be between 2 and 256, not {w}"),
            ));
        }
    }
    if s.library.is_empty() {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "empty_library",
            "the library holds no shapes to train a vocabulary on: upload some first",
        ));
    }
    let store = s.store().clone();
    let task = blocking(move || {
        Ok(store.enqueue_retrain(RetrainTask {
            words: req.words,
            samples: req.samples,
            seed: req.seed,
        })?)
    })
    .await?;
    s.worker.submit(&[task.id]);
    let mut status = StatusCode::ACCEPTED;
    let mut task = task;
    if p.wait {
        let worker = s.worker.clone();
        let timeout = Duration::from_secs(s.config.request_timeout_s);
        let id = task.id;
        task = blocking(move || {
            worker
                .wait_for(id, timeout)?
                .ok_or_else(|| ApiError::internal("task vanished"))
        })
        .await?;
        if task.status.is_finished() {
            status = StatusCode::OK;
        }
    }
    Ok((
        status,
        Json(Accepted {
            task: TaskView::from(&task),
            shape: None,
        }),
    )
        .into_response())
}

/// The current vocabulary.
#[utoipa::path(get, path = "/vocabulary", tag = "vocabulary",
    responses((status = 200, body = VocabularyView)))]
pub async fn vocabulary(State(s): State<SharedState>) -> Result<Json<VocabularyView>, ApiError> {
    let current = s.library.vocabulary();
    let shapes = s.library.len();
    let store = s.store().clone();
    let versions = blocking(move || Ok(store.vocabulary_versions()?)).await?;
    Ok(Json(VocabularyView {
        added_since: current
            .as_ref()
            .map_or(shapes, |v| shapes.saturating_sub(v.trained_on as usize)),
        current: current.as_deref().map(VocabularyInfo::from),
        shapes,
        auto_train_after: s.auto_train_after,
        versions,
    }))
}

// ---------------------------------------------------------------- operations

/// Liveness: answers at once, whatever the worker is doing.
#[utoipa::path(get, path = "/health", tag = "operations", responses((status = 200, body = Health)))]
pub async fn health(State(s): State<SharedState>) -> Json<Health> {
    let store = s.store();
    let shared = store.shared();
    let availability = store.availability();
    let now = heatseek_store::now_ms();
    let feed = shared.then(|| {
        let f = s.library.feed_status();
        FeedHealth {
            position: f.position,
            head: f.head,
            lag_changes: f.lag_changes,
            lag_seconds: f.lag_seconds,
            stuck: f.stuck.map(|st| StuckView {
                seq: st.seq,
                change: st.change,
                error: st.error,
                for_s: now.saturating_sub(st.since_ms) as f64 / 1e3,
                attempts: st.attempts,
            }),
            resyncs: f.resyncs,
        }
    });
    let healthy = availability.reachable && feed.as_ref().is_none_or(|f| f.stuck.is_none());
    let ranking = s.library.bag_ranking_info();
    let starting = s.library.radii_pending() > 0;
    Json(Health {
        status: match (healthy, starting) {
            (false, _) => "degraded",
            (true, true) => "starting",
            (true, false) => "ok",
        }
        .into(),
        ready: healthy && !starting,
        ranking: RankingView::from(&ranking),
        extrinsic: {
            let p = s.library.describe_progress();
            crate::views::ExtrinsicView {
                described: p.described,
                pending: p.pending,
                undescribable: p.undescribable,
            }
        },
        shapes: s.library.len(),
        queue: s.worker.queue_len(),
        processing: s.worker.busy(),
        version: env!("CARGO_PKG_VERSION").into(),
        pipeline_settings: s.library.settings_check().as_str().into(),
        settings_differences: s.library.settings_check().differences().to_vec(),
        store: StoreHealth {
            shared,
            reachable: availability.reachable,
            unreachable_s: availability
                .down_since_ms
                .map(|t| now.saturating_sub(t) as f64 / 1e3),
            error: availability.error,
        },
        feed,
    })
}

/// Readiness, for a load balancer's probe: `/health`'s body, answered 200
/// when `ready` and 503 otherwise (starting: the neighbourhood radii are
/// being computed; degraded: the store is away or the feed is stuck).
#[utoipa::path(get, path = "/ready", tag = "operations", responses(
    (status = 200, description = "ready: ranking like every started node", body = Health),
    (status = 503, description = "not ready (starting or degraded)", body = Health)))]
pub async fn ready(state: State<SharedState>) -> Response {
    let Json(h) = health(state).await;
    let status = if h.ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (status, Json(h)).into_response()
}

/// Prometheus metrics (text exposition format).
#[utoipa::path(get, path = "/metrics", tag = "operations",
    responses((status = 200, description = "Prometheus text", content_type = "text/plain")))]
pub async fn metrics(State(s): State<SharedState>) -> Response {
    let m = &s.metrics;
    m.queue_depth.set(s.worker.queue_len() as i64);
    m.processing.set(s.worker.busy() as i64);
    m.shapes.set(s.library.len() as i64);
    m.index_bytes.set(s.library.stats().index_bytes as i64);
    let relaxed = std::sync::atomic::Ordering::Relaxed;
    m.eigen_retries
        .set(heatseek_ingest::EIGEN_RETRIES.load(relaxed) as i64);
    m.eigen_unverified
        .set(heatseek_ingest::EIGEN_UNVERIFIED.load(relaxed) as i64);
    m.eigen_intrinsic_fallbacks
        .set(heatseek_ingest::EIGEN_INTRINSIC_FALLBACKS.load(relaxed) as i64);
    m.memory_budget.set(s.memory.total() as i64);
    m.memory_reserved.set(s.memory.in_use() as i64);
    let availability = s.store().availability();
    m.store_up.set(availability.reachable as i64);
    m.store_unreachable_seconds
        .set(availability.down_since_ms.map_or(0.0, |t| {
            heatseek_store::now_ms().saturating_sub(t) as f64 / 1e3
        }));
    let feed = s.library.feed_status();
    m.feed_lag_changes.set(feed.lag_changes as i64);
    m.feed_lag_seconds.set(feed.lag_seconds);
    m.feed_stuck.set(feed.stuck.is_some() as i64);
    m.feed_apply_errors.set(feed.apply_errors as i64);
    m.feed_resyncs.set(feed.resyncs as i64);
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        m.encode(),
    )
        .into_response()
}

pub async fn not_found() -> ApiError {
    ApiError::not_found("route_not_found", "no such route; see GET /openapi.json")
}

pub async fn method_not_allowed() -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        "this route does not take that method; see GET /openapi.json",
    )
}
