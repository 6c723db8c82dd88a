//! The JSON the API answers with (decoupled from the stored types, so that
//! the storage layout can change without changing the API).

use std::time::{Duration, UNIX_EPOCH};

use heatseek_ingest::{Match, Radii, RankingInfo, SearchResult};
use heatseek_store::{ShapeRecord, Task, TaskKind, VocabularyRecord};
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

/// What a search learned about its query model (`query` of `POST /search`
/// and of `heatseek search --json`).
pub fn query_summary(processed: &heatseek_ingest::Processed) -> Value {
    serde_json::json!({
        "format": processed.format.name(),
        "mesh": processed.stats,
        "repair": processed.repair,
        "repair_summary": processed.repair.summary(),
        "spectrum": processed.spectrum_info,
        "resolution": processed.resolution,
        "eigen_attempts": processed.eigen_attempts,
        "stages": processed.stages,
    })
}

/// RFC 3339 time of epoch milliseconds.
pub fn time(ms: u64) -> String {
    humantime::format_rfc3339_millis(UNIX_EPOCH + Duration::from_millis(ms)).to_string()
}

#[derive(Serialize, ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Serialize, ToSchema)]
pub struct ErrorDetail {
    /// Stable machine-readable code, e.g. `truncated_file`, `no_vocabulary`.
    pub code: String,
    pub message: String,
}

#[derive(Serialize, ToSchema)]
pub struct StageView {
    pub name: String,
    pub ms: f64,
}

#[derive(Serialize, ToSchema)]
pub struct TaskView {
    pub id: u64,
    /// `ingest` or `retrain`.
    pub kind: String,
    /// `enqueued`, `processing`, `succeeded` or `failed`.
    pub status: String,
    /// The shape an ingest task creates (none when it was skipped).
    pub shape: Option<u64>,
    /// The stored shape whose mesh this upload repeats (ingest tasks).
    pub duplicate_of: Option<u64>,
    /// Whether the upload was not stored because it repeats `duplicate_of`
    /// and asked `on_duplicate=skip`.
    pub skipped: bool,
    /// The shape's name (ingest tasks).
    pub name: Option<String>,
    /// The vocabulary version a retrain produced.
    pub vocabulary: Option<u32>,
    pub error: Option<ErrorDetail>,
    /// Time per pipeline stage, in order.
    pub stages: Vec<StageView>,
    pub attempts: u32,
    pub enqueued_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

impl From<&Task> for TaskView {
    fn from(t: &Task) -> TaskView {
        TaskView {
            id: t.id,
            kind: t.kind.name().into(),
            status: t.status.name().into(),
            shape: t.shape(),
            duplicate_of: t.duplicate_of,
            skipped: t.skipped(),
            name: match &t.kind {
                TaskKind::Ingest(i) => Some(i.name.clone()),
                TaskKind::Retrain(_) => None,
            },
            vocabulary: t.vocabulary,
            error: t.error.as_ref().map(|e| ErrorDetail {
                code: e.code.clone(),
                message: e.message.clone(),
            }),
            stages: t
                .stages
                .iter()
                .map(|s| StageView {
                    name: s.name.clone(),
                    ms: (s.ms * 1000.0).round() / 1000.0,
                })
                .collect(),
            attempts: t.attempts,
            enqueued_at: time(t.enqueued_ms),
            started_at: t.started_ms.map(time),
            finished_at: t.finished_ms.map(time),
        }
    }
}

/// The answer to an upload: its task and the id the shape will have.
#[derive(Serialize, ToSchema)]
pub struct Accepted {
    pub task: TaskView,
    pub shape: Option<u64>,
}

#[derive(Serialize, ToSchema)]
pub struct AcceptedMany {
    /// One per uploaded file, in order.
    pub tasks: Vec<Accepted>,
}

#[derive(Serialize, ToSchema)]
pub struct ShapeView {
    pub id: u64,
    pub name: String,
    pub file_name: Option<String>,
    pub format: String,
    /// SHA-256 of the uploaded file.
    pub content_hash: String,
    pub upload_bytes: u64,
    /// Whether `GET /shapes/{id}/model` can return the original file.
    pub has_model: bool,
    /// The shape's picture.
    pub thumbnail: String,
    pub collection: Option<String>,
    pub created_at: String,
    /// Vertices, faces, components, boundary and non-manifold edges, area,
    /// bounding box.
    #[schema(value_type = Object)]
    pub mesh: Value,
    /// What the loader repaired.
    #[schema(value_type = Object)]
    pub repair: Value,
    pub repair_summary: String,
    /// Eigenpairs computed, largest normalized eigenvalue, residual, whether
    /// verified by inertia.
    #[schema(value_type = Object)]
    pub spectrum: Value,
    /// What the working resolution did before the spectral stage (vertices
    /// and faces before and after, components, welded gap vertices, action,
    /// milliseconds); null for shapes stored before it existed.
    #[schema(value_type = Object)]
    pub resolution: Value,
    /// Eigen solves it took to get a verified spectrum (0: not recorded).
    pub eigen_attempts: u32,
}

impl From<&ShapeRecord> for ShapeView {
    fn from(r: &ShapeRecord) -> ShapeView {
        ShapeView {
            id: r.id,
            name: r.name.clone(),
            file_name: r.file_name.clone(),
            format: r.format.clone(),
            content_hash: r.content_hash.clone(),
            upload_bytes: r.upload_bytes,
            has_model: r.upload_kept,
            thumbnail: format!("/shapes/{}/thumbnail.png", r.id),
            collection: r.collection.clone(),
            created_at: time(r.created_ms),
            mesh: serde_json::to_value(&r.stats).unwrap_or(Value::Null),
            repair: serde_json::to_value(&r.repair).unwrap_or(Value::Null),
            repair_summary: r.repair.summary(),
            spectrum: serde_json::to_value(&r.spectrum).unwrap_or(Value::Null),
            resolution: serde_json::to_value(&r.resolution).unwrap_or(Value::Null),
            eigen_attempts: r.eigen_attempts,
        }
    }
}

#[derive(Serialize, ToSchema)]
pub struct ShapePage {
    pub results: Vec<ShapeView>,
    pub total: usize,
    pub limit: usize,
    /// Pass as `after` for the next page; null on the last page.
    pub next: Option<u64>,
}

#[derive(Serialize, ToSchema)]
pub struct TaskPage {
    pub results: Vec<TaskView>,
    pub limit: usize,
    /// Pass as `from` for the next page; null on the last page.
    pub next: Option<u64>,
}

#[derive(Serialize, ToSchema)]
pub struct MatchView {
    pub id: u64,
    pub name: String,
    pub distance: f32,
    pub rank: usize,
    /// The shape's picture.
    pub thumbnail: String,
}

impl From<&Match> for MatchView {
    fn from(m: &Match) -> MatchView {
        MatchView {
            id: m.id,
            name: m.name.clone(),
            distance: m.distance,
            rank: m.rank,
            thumbnail: format!("/shapes/{}/thumbnail.png", m.id),
        }
    }
}

/// Which ranking answered: BoF and SS-BoF distances divided by the
/// neighbourhood radii (`scaled`: about 1 at a shape's typical neighbour),
/// or plain distances, with the reason.
#[derive(Serialize, ToSchema)]
#[schema(example = json!({"scaled": true, "k": 25, "vocabulary": 3, "radii": "exact"}))]
pub struct RankingView {
    pub scaled: bool,
    /// `[ranking] neighbourhood`: the radius is the mean distance to this
    /// many nearest shapes.
    pub k: usize,
    /// The vocabulary version the radii belong to.
    pub vocabulary: Option<u32>,
    /// How the radii were computed, when scaled: `exact` (each shape's k
    /// nearest among all) or `approximate` (a partitioned build, used
    /// where the exact one would take too long: `[ranking] radii`).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<String>, example = "exact")]
    pub radii: Option<&'static str>,
    /// Why the distances are not scaled (absent when they are): Shape DNA,
    /// scaling off, or the radii still being computed after a start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl From<&RankingInfo> for RankingView {
    fn from(r: &RankingInfo) -> RankingView {
        RankingView {
            scaled: r.scaled,
            k: r.k,
            vocabulary: r.vocabulary,
            radii: r.radii.map(|x| match x {
                Radii::Exact => "exact",
                Radii::Approximate => "approximate",
            }),
            reason: r.reason.clone(),
        }
    }
}

#[derive(Serialize, ToSchema)]
pub struct SearchView {
    /// Nearest first.
    pub matches: Vec<MatchView>,
    /// `ssbof`, `bof`, `shapedna`, `extrinsic` or `fused`.
    pub method: String,
    /// The vocabulary version the distances were computed under (null for
    /// Shape DNA without a vocabulary).
    pub vocabulary: Option<u32>,
    /// Which ranking answered (the meaning of `distance`).
    pub ranking: RankingView,
    pub took_ms: f64,
    /// For a search by model: the query's format, mesh statistics, repair
    /// report and pipeline stage times. For a search by id: the shape.
    #[schema(value_type = Object)]
    pub query: Value,
}

impl SearchView {
    pub fn new(r: &SearchResult, took_ms: f64, query: Value) -> SearchView {
        SearchView {
            matches: r.matches.iter().map(MatchView::from).collect(),
            method: r.method.name().into(),
            vocabulary: r.vocabulary,
            ranking: RankingView::from(&r.ranking),
            took_ms: (took_ms * 1000.0).round() / 1000.0,
            query,
        }
    }
}

#[derive(Serialize, ToSchema)]
pub struct VocabularyInfo {
    pub version: u32,
    /// V, the number of geometric words.
    pub words: usize,
    /// σ of the soft assignment (eq. 5).
    pub sigma: f64,
    pub sigma_rule: String,
    /// SS-BoF diffusion time.
    pub ssbof_time: f64,
    pub trained_at: String,
    pub train_ms: f64,
    /// Shapes whose summaries it was trained on.
    pub trained_on: u64,
    pub training_points: usize,
    #[schema(value_type = Object)]
    pub signature: Value,
}

impl From<&VocabularyRecord> for VocabularyInfo {
    fn from(v: &VocabularyRecord) -> VocabularyInfo {
        VocabularyInfo {
            version: v.version,
            words: v.vocabulary.words(),
            sigma: v.vocabulary.sigma,
            sigma_rule: serde_json::to_value(v.vocabulary.sigma_rule)
                .ok()
                .and_then(|s| s.as_str().map(String::from))
                .unwrap_or_default(),
            ssbof_time: v.ssbof_time,
            trained_at: time(v.created_ms),
            train_ms: v.train_ms,
            trained_on: v.trained_on,
            training_points: v.vocabulary.training_points,
            signature: serde_json::to_value(&v.vocabulary.signature).unwrap_or(Value::Null),
        }
    }
}

#[derive(Serialize, ToSchema)]
pub struct VocabularyView {
    /// The vocabulary searches use now; null before the first training.
    pub current: Option<VocabularyInfo>,
    /// Shapes in the library.
    pub shapes: usize,
    /// Shapes added since the current vocabulary was trained.
    pub added_since: usize,
    /// The worker trains the first vocabulary by itself at this many shapes
    /// (0: never).
    pub auto_train_after: usize,
    /// Every version ever trained.
    pub versions: Vec<u32>,
}

/// Where the extrinsic descriptors of the library stand (`/health`).
#[derive(Serialize, ToSchema)]
pub struct ExtrinsicView {
    pub described: usize,
    pub pending: usize,
    pub undescribable: usize,
}

#[derive(Serialize, ToSchema)]
pub struct Health {
    /// `ok`; `starting` while the neighbourhood radii are computed after a
    /// start (searches answer, ranked by plain distances, see `ranking`);
    /// `degraded` while the store cannot be reached or a change of the feed
    /// cannot be applied (searches still answer from memory).
    pub status: String,
    /// `false` while starting or degraded: the ranking differs from a
    /// started node's, or writes and store-backed reads fail (503
    /// `store_unavailable`), or this node's index is behind the store.
    pub ready: bool,
    /// Which ranking BoF and SS-BoF searches get now.
    pub ranking: RankingView,
    /// Extrinsic descriptors: shapes that have one, that are still being
    /// described from their kept uploads (stored before heatseek computed
    /// it), and that cannot be (upload not kept, no surface).
    pub extrinsic: ExtrinsicView,
    pub shapes: usize,
    /// Tasks waiting.
    pub queue: usize,
    /// Tasks being processed.
    pub processing: usize,
    pub version: String,
    /// `match`, `differ` or `unknown`: the running pipeline settings against
    /// those the stored shapes were computed with. With `differ`, a model
    /// searched now is described differently from its stored copy.
    pub pipeline_settings: String,
    /// With `differ`: each changed setting, `path: stored → running`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub settings_differences: Vec<String>,
    pub store: StoreHealth,
    /// A shared store's change feed, as this node follows it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feed: Option<FeedHealth>,
}

#[derive(Serialize, ToSchema)]
pub struct StoreHealth {
    /// Whether several processes share the store (PostgreSQL).
    pub shared: bool,
    /// Whether the last calls reached it.
    pub reachable: bool,
    /// Seconds since calls started failing, while unreachable.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unreachable_s: Option<f64>,
    /// The last failure, while unreachable.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Serialize, ToSchema)]
pub struct FeedHealth {
    /// The feed position this node's index is current to.
    pub position: u64,
    pub head: u64,
    /// Changes and seconds this node is behind the head.
    pub lag_changes: u64,
    pub lag_seconds: f64,
    /// The change this node is stopped at, if one cannot be applied.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stuck: Option<StuckView>,
    /// Reloads of the whole library after falling behind the pruned feed.
    pub resyncs: u64,
}

#[derive(Serialize, ToSchema)]
pub struct StuckView {
    pub seq: u64,
    /// `stored 12`, `deleted 12`, `vocabulary 3` or `unreadable`.
    pub change: String,
    pub error: String,
    /// Seconds since it first failed.
    pub for_s: f64,
    pub attempts: u64,
}

#[derive(Serialize, ToSchema)]
pub struct Deleted {
    pub deleted: ShapeView,
}
