#![doc = include_str!("../README.md")]
//!
//! ---
//!
//! # heatseek-server
//!
//! The HTTP query service over the library and the ingest worker (axum).
//! Writes are asynchronous and answer with a task, like Meilisearch's.
//!
//! ```text
//! POST   /shapes                upload one model (raw body, ?name= ?format= ?collection= ?wait=)
//!                               or several (multipart/form-data); 202 + task and shape id
//! GET    /shapes                list shapes (?limit= ?after=)
//! GET    /shapes/{id}           one shape: mesh statistics, repair report, spectrum
//! GET    /shapes/{id}/model     the original file, with its content type
//! DELETE /shapes/{id}           delete a shape
//! GET    /shapes/{id}/similar   ranked similar shapes (?k= ?method=ssbof|bof|shapedna|extrinsic|fused ?collection=)
//! POST   /search                ranked matches for a model in the body (not stored)
//! GET    /tasks/{id}            one task: status, error, stage timings
//! GET    /tasks                 tasks, newest first (?status= ?limit= ?from=)
//! POST   /vocabulary/retrain    train a new vocabulary and switch to it; 202 + task
//! GET    /vocabulary            the current vocabulary and how stale it is
//! GET    /health                liveness (never waits on the worker)
//! GET    /metrics               Prometheus text
//! GET    /openapi.json          OpenAPI 3 document of all of the above
//! GET    /shapes/{id}/thumbnail.png   the shape's picture
//! GET    /shapes/{id}/mesh      the repaired mesh as JSON (?hks_t= adds k_t(x,x) per vertex)
//! POST   /mesh                  the same for a model in the body (the page's query view)
//! GET    /                      the web page (static files embedded in the binary)
//! ```
//!
//! Errors are always `{"error": {"code", "message"}}` with their status.

mod config;
mod error;
mod extract;
mod metrics;
mod openapi;
mod routes;
mod state;
mod upload;
mod views;
mod web;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

use axum::extract::{DefaultBodyLimit, MatchedPath, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use heatseek_ingest::{Library, Worker};
use heatseek_mesh::LoadOptions;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

pub use config::ServerConfig;
pub use error::ApiError;
pub use metrics::Metrics;
pub use openapi::{document as openapi_document, ApiDoc, ROUTES};
pub use state::AppState;
pub use views::query_summary;

/// The application: routes, auth, metrics, request ids, tracing, limits.
pub fn app(state: Arc<AppState>) -> Router {
    let limit = usize::try_from(state.config.max_body_bytes).unwrap_or(usize::MAX);
    let mut router = Router::new();
    for &(method, path) in ROUTES {
        router = router.route(path, handler(method, path));
    }
    router
        .fallback(routes::not_found)
        .method_not_allowed_fallback(routes::method_not_allowed)
        .layer(axum::middleware::from_fn_with_state(state.clone(), authorize))
        .layer(axum::middleware::from_fn_with_state(state.clone(), track))
        .layer(DefaultBodyLimit::max(limit))
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(
            TraceLayer::new_for_http().make_span_with(|req: &Request| {
                let id = req
                    .headers()
                    .get("x-request-id")
                    .and_then(|v| v.to_str().ok())
                    .unwrap_or("-");
                tracing::info_span!("request", request_id = %id, method = %req.method(), uri = %req.uri())
            }),
        )
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
        .with_state(state)
}

/// The handler of a route of [`ROUTES`] (the router is made from that
/// list, so that it answers exactly the routes the document describes).
fn handler(method: &str, path: &str) -> axum::routing::MethodRouter<Arc<AppState>> {
    match (method, path) {
        ("POST", "/shapes") => post(routes::upload),
        ("GET", "/shapes") => get(routes::list_shapes),
        ("GET", "/shapes/{id}") => get(routes::get_shape),
        ("DELETE", "/shapes/{id}") => axum::routing::delete(routes::delete_shape),
        ("GET", "/shapes/{id}/model") => get(routes::get_model),
        ("GET", "/shapes/{id}/similar") => get(routes::similar),
        ("POST", "/search") => post(routes::search),
        ("GET", "/tasks") => get(routes::list_tasks),
        ("GET", "/tasks/{id}") => get(routes::get_task),
        ("GET", "/vocabulary") => get(routes::vocabulary),
        ("POST", "/vocabulary/retrain") => post(routes::retrain),
        ("GET", "/health") => get(routes::health),
        ("GET", "/ready") => get(routes::ready),
        ("GET", "/metrics") => get(routes::metrics),
        ("GET", "/openapi.json") => get(openapi::openapi),
        ("GET", "/shapes/{id}/thumbnail.png") => get(web::thumbnail),
        ("GET", "/shapes/{id}/mesh") => get(web::shape_mesh),
        ("POST", "/mesh") => post(web::posted_mesh),
        ("GET", "/") => get(web::index),
        ("GET", "/app.js") => get(web::app_js),
        ("GET", "/style.css") => get(web::style_css),
        ("GET", "/vendor/three.module.min.js") => get(web::three_js),
        ("GET", "/vendor/three.core.min.js") => get(web::three_core_js),
        ("GET", "/vendor/OrbitControls.js") => get(web::orbit_js),
        _ => panic!("{method} {path} is in ROUTES without a handler"),
    }
}

/// Constant-time comparison, so that a key cannot be guessed by timing.
fn same_key(given: &str, key: &str) -> bool {
    let (a, b) = (given.as_bytes(), key.as_bytes());
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

async fn authorize(State(s): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    // Liveness and the page's static files need no key (the page asks for
    // one); writes need the admin key: the rule the document states.
    let access = openapi::access(req.method().as_str(), req.uri().path());
    if access == openapi::Access::Public {
        return next.run(req).await;
    }
    let write = access == openapi::Access::Write;
    let admin = s.config.admin_key.as_deref();
    let read = s.config.read_key.as_deref();
    // Keys that grant this request.
    let accepted: Vec<&str> = if write {
        admin.into_iter().collect()
    } else if let Some(r) = read {
        std::iter::once(r).chain(admin).collect()
    } else {
        Vec::new()
    };
    let needs_key = if write {
        admin.is_some()
    } else {
        read.is_some()
    };
    if !needs_key {
        return next.run(req).await;
    }
    let given = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    match given {
        None => {
            let mut r = ApiError::new(
                StatusCode::UNAUTHORIZED,
                "missing_key",
                "this request needs an API key: send `Authorization: Bearer <key>`",
            )
            .into_response();
            r.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            r
        }
        Some(k) if accepted.iter().any(|a| same_key(k, a)) => next.run(req).await,
        Some(_) => ApiError::new(
            StatusCode::FORBIDDEN,
            "invalid_key",
            if write {
                "the key does not allow writes (uploads, deletes and retraining need the admin key)"
            } else {
                "the key is not valid for this request"
            },
        )
        .into_response(),
    }
}

async fn track(State(s): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = req.method().to_string();
    let start = Instant::now();
    let response = next.run(req).await;
    let m = &s.metrics;
    m.requests
        .get_or_create(&metrics::RequestLabels {
            method,
            route: route.clone(),
            status: response.status().as_u16(),
        })
        .inc();
    m.latency
        .get_or_create(&metrics::RouteLabels { route })
        .observe(start.elapsed().as_secs_f64());
    response
}

/// Everything `serve` needs.
pub struct Service {
    pub config: ServerConfig,
    pub library: Arc<Library>,
    pub worker: Arc<Worker>,
    pub mesh: LoadOptions,
    pub metrics: Arc<Metrics>,
    pub auto_train_after: usize,
    /// The memory budget shared with the worker ([`ServerConfig::budget_bytes`]).
    pub memory: Arc<heatseek_ingest::MemoryBudget>,
}

/// The address to listen on: the configured one, or its loopback twin when
/// no admin key is configured.
pub fn listen_address(config: &ServerConfig) -> Result<SocketAddr, String> {
    let mut addr: SocketAddr = config
        .bind
        .parse()
        .map_err(|e| format!("bind address `{}`: {e}", config.bind))?;
    if config.admin_key.is_none() && !addr.ip().is_loopback() {
        tracing::warn!(
            requested = %addr,
            "no admin key configured: listening on loopback only (set server.admin_key or HEATSEEK_SERVER__ADMIN_KEY to serve other hosts)"
        );
        addr.set_ip(std::net::Ipv4Addr::LOCALHOST.into());
    }
    Ok(addr)
}

/// Serves until `shutdown` resolves, then stops accepting, lets requests
/// in flight finish, and returns. `on_listen` gets the bound address.
pub async fn serve(
    service: Service,
    on_listen: impl FnOnce(SocketAddr),
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let mut service = service;
    // An empty key (an unset variable in a compose file) is no key.
    service.config.admin_key = service.config.admin_key.filter(|k| !k.trim().is_empty());
    service.config.read_key = service.config.read_key.filter(|k| !k.trim().is_empty());
    let addr = listen_address(&service.config)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    if service.config.admin_key.is_none() {
        tracing::warn!("no admin key configured: writes need no key (loopback only)");
    }
    let listener = tokio::net::TcpListener::bind(addr).await?;
    on_listen(listener.local_addr()?);
    let state = Arc::new(AppState {
        library: service.library,
        worker: service.worker,
        mesh: service.mesh,
        compute: Arc::new(tokio::sync::Semaphore::new(
            service.config.max_concurrent_searches.max(1),
        )),
        scans: Arc::new(tokio::sync::Semaphore::new(
            std::thread::available_parallelism().map_or(2, |n| n.get()),
        )),
        config: service.config,
        metrics: service.metrics,
        auto_train_after: service.auto_train_after,
        memory: service.memory,
    });
    axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutting down: no new connections; finishing requests in flight");
}
