//! The OpenAPI 3.1 document of the API (`GET /openapi.json`).
//!
//! utoipa makes it from the handlers' annotations and the views' schemas;
//! [`document`] completes it with what annotations do not say well: the
//! model bodies (raw bytes of every accepted media type, or multipart), the
//! two keys and which operations need which, the error answers every
//! operation can give (with their codes), and examples of the main calls.
//! [`ROUTES`] lists every route of the router (the server's tests check
//! that the router answers exactly those, and that the document describes
//! exactly those).

use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde_json::{json, Value};

use crate::{routes, views, web};

#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "heatseek",
        description = "Search engine for 3D shapes (Shape Google: heat kernel signatures, bags of \
            geometric words). Writes answer with a task (`202`); `wait=true` answers when it is done. \
            Errors are `{\"error\": {\"code\", \"message\"}}` with a stable code. Keys: when the \
            server has an admin key, uploads, deletes and retraining need it \
            (`Authorization: Bearer <key>`); when it has a read key, every other call but `/health` \
            and the page's files needs the read key or the admin key."
    ),
    paths(
        routes::upload,
        routes::list_shapes,
        routes::get_shape,
        routes::get_model,
        routes::delete_shape,
        routes::similar,
        routes::search,
        routes::get_task,
        routes::list_tasks,
        routes::retrain,
        routes::vocabulary,
        routes::health,
        routes::ready,
        routes::metrics,
        openapi,
        web::thumbnail,
        web::shape_mesh,
        web::posted_mesh,
        web::index,
        web::app_js,
        web::style_css,
        web::three_js,
        web::three_core_js,
        web::orbit_js,
    ),
    components(schemas(
        views::ErrorBody,
        views::ErrorDetail,
        views::TaskView,
        views::StageView,
        views::Accepted,
        views::AcceptedMany,
        views::ShapeView,
        views::ShapePage,
        views::TaskPage,
        views::MatchView,
        views::SearchView,
        views::VocabularyInfo,
        views::VocabularyView,
        views::Health,
        views::StoreHealth,
        views::FeedHealth,
        views::StuckView,
        views::Deleted,
        routes::RetrainBody,
    )),
    tags(
        (name = "shapes", description = "Upload, list, read and delete stored shapes."),
        (name = "search", description = "Ranked matches for a model or a stored shape."),
        (name = "tasks", description = "What uploads and retrains became."),
        (name = "vocabulary", description = "The geometric words BoF and SS-BoF are made of."),
        (name = "operations", description = "Health, metrics, this document."),
        (name = "web", description = "The web page's files.")
    )
)]
pub struct ApiDoc;

/// Every route of the router: (method, path), in the router's syntax.
pub const ROUTES: &[(&str, &str)] = &[
    ("POST", "/shapes"),
    ("GET", "/shapes"),
    ("GET", "/shapes/{id}"),
    ("DELETE", "/shapes/{id}"),
    ("GET", "/shapes/{id}/model"),
    ("GET", "/shapes/{id}/similar"),
    ("POST", "/search"),
    ("GET", "/tasks"),
    ("GET", "/tasks/{id}"),
    ("GET", "/vocabulary"),
    ("POST", "/vocabulary/retrain"),
    ("GET", "/health"),
    ("GET", "/ready"),
    ("GET", "/metrics"),
    ("GET", "/openapi.json"),
    ("GET", "/shapes/{id}/thumbnail.png"),
    ("GET", "/shapes/{id}/mesh"),
    ("POST", "/mesh"),
    ("GET", "/"),
    ("GET", "/app.js"),
    ("GET", "/style.css"),
    ("GET", "/vendor/three.module.min.js"),
    ("GET", "/vendor/three.core.min.js"),
    ("GET", "/vendor/OrbitControls.js"),
];

/// The media types a model body may have (the format also comes from
/// `format=`, the file name's extension, or the content itself).
pub const MODEL_MEDIA_TYPES: &[&str] = &[
    "application/octet-stream",
    "model/obj",
    "model/gltf+json",
    "model/gltf-binary",
    "model/off",
    "model/ply",
    "model/stl",
    "application/sla",
    "text/plain",
];

/// Which key an operation needs when the server has keys.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Access {
    /// Never a key (`/health`, the page's files).
    Public,
    /// The read key or the admin key, when the server has a read key.
    Read,
    /// The admin key, when the server has one.
    Write,
}

/// The access an operation needs (the same rule the router's `authorize`
/// applies).
pub fn access(method: &str, path: &str) -> Access {
    let public = path == "/health"
        || path == "/ready"
        || (method == "GET"
            && (path == "/"
                || path == "/app.js"
                || path == "/style.css"
                || path.starts_with("/vendor/")));
    if public {
        Access::Public
    } else if (method == "POST" && (path == "/shapes" || path == "/vocabulary/retrain"))
        || method == "DELETE"
    {
        Access::Write
    } else {
        Access::Read
    }
}

/// The error answers, their meaning and the codes each can carry.
const ERRORS: &[(&str, &str, &[&str])] = &[
    (
        "400",
        "A parameter, path id or body that the server cannot take.",
        &[
            "invalid_parameter",
            "malformed_query",
            "invalid_id",
            "unknown_method",
            "malformed_json",
            "malformed_multipart",
            "malformed_request",
            "empty_body",
            "one_model",
            "no_model",
            "index.dimension_mismatch",
        ],
    ),
    (
        "401",
        "A key is needed and none was sent (`WWW-Authenticate: Bearer`).",
        &["missing_key"],
    ),
    (
        "403",
        "The key sent does not allow this call.",
        &["invalid_key"],
    ),
    (
        "404",
        "No such shape, task, stored model or route.",
        &[
            "shape_not_found",
            "task_not_found",
            "not_found",
            "model_not_kept",
            "route_not_found",
        ],
    ),
    (
        "405",
        "The route exists, not with this method.",
        &["method_not_allowed"],
    ),
    (
        "409",
        "Not possible now: no vocabulary yet, or the training was refused.",
        &["no_vocabulary", "training_failed", "empty_library"],
    ),
    (
        "413",
        "A body or a model over the server's limits.",
        &[
            "payload_too_large",
            "too_many_vertices",
            "too_many_faces",
            "too_many_instances",
        ],
    ),
    (
        "415",
        "A model format the server does not read.",
        &["unknown_format"],
    ),
    (
        "422",
        "The model was read but cannot be used.",
        &[
            "truncated_file",
            "malformed_file",
            "no_triangles",
            "all_faces_degenerate",
            "index_out_of_range",
            "non_finite_coordinate",
            "unsupported_feature",
            "external_reference",
            "nesting_too_deep",
            "empty_input",
            "mesh_too_small",
            "eigen_failed",
            "eigen_unverified",
            "descriptor_failed",
        ],
    ),
    (
        "429",
        "The ingest queue is full; retry after `Retry-After` seconds.",
        &["queue_full"],
    ),
    (
        "500",
        "A fault of the server (logged).",
        &["internal_error"],
    ),
    (
        "503",
        "Busy or away: the compute pool or the memory budget is full, the request took \
        longer than its timeout, or the store cannot be reached (searches still answer from \
        memory); retry after `Retry-After` seconds.",
        &[
            "compute_pool_full",
            "search_pool_full",
            "memory_budget_full",
            "timeout",
            "store_unavailable",
        ],
    ),
];

/// Statuses every operation of each kind can answer beside its own.
fn common_errors(method: &str, path: &str, has_input: bool) -> Vec<&'static str> {
    let mut s = vec!["500"];
    match access(method, path) {
        Access::Public => {}
        Access::Read | Access::Write => s.extend(["401", "403", "503"]),
    }
    if has_input {
        s.push("400");
    }
    s
}

fn error_response(status: &str) -> Value {
    let (_, what, codes) = ERRORS
        .iter()
        .find(|e| e.0 == status)
        .expect("a known status");
    let mut r = json!({
        "description": format!("{what} Codes: {}.", codes.iter().map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", ")),
        "content": {"application/json": {
            "schema": {"$ref": "#/components/schemas/ErrorBody"},
            "example": {"error": {"code": codes[0], "message": what}}
        }}
    });
    if status == "429" || status == "503" {
        r["headers"] = json!({"Retry-After": {
            "description": "Seconds to wait before trying again.",
            "schema": {"type": "integer", "minimum": 0}
        }});
    }
    if status == "401" {
        r["headers"] =
            json!({"WWW-Authenticate": {"schema": {"type": "string", "const": "Bearer"}}});
    }
    r
}

/// A raw model body of every accepted media type (and multipart for
/// uploads of several files).
fn model_body(multipart: bool) -> Value {
    let mut content = serde_json::Map::new();
    for t in MODEL_MEDIA_TYPES {
        content.insert(
            t.to_string(),
            json!({"schema": {"type": "string", "format": "binary"}}),
        );
    }
    if multipart {
        content.insert(
            "multipart/form-data".into(),
            json!({"schema": {
                "type": "object",
                "properties": {"file": {"type": "array", "items": {"type": "string", "format": "binary"}}},
                "description": "One or more model files, each a part with a file name."
            }}),
        );
    }
    json!({
        "required": true,
        "description": "A model file (OBJ, glTF, GLB, OFF, PLY or STL) as the raw body; its format \
            comes from `format=`, the Content-Type, the file name's extension or the content.",
        "content": content
    })
}

/// The document served at `/openapi.json`.
pub fn document() -> Value {
    use utoipa::OpenApi;
    let mut doc = serde_json::to_value(ApiDoc::openapi()).expect("the document serializes");
    doc["info"]["version"] = json!(env!("CARGO_PKG_VERSION"));
    doc["components"]["securitySchemes"] = json!({
        "admin_key": {"type": "http", "scheme": "bearer",
            "description": "`[server] admin_key`: uploads, deletes, retraining (and everything else)."},
        "read_key": {"type": "http", "scheme": "bearer",
            "description": "`[server] read_key`: every call that does not write."}
    });
    let paths = doc["paths"].as_object_mut().expect("paths");
    for (path, item) in paths.iter_mut() {
        for (method, op) in item.as_object_mut().expect("a path item").iter_mut() {
            let m = method.to_uppercase();
            let has_input = op
                .get("parameters")
                .is_some_and(|p| p.as_array().is_some_and(|a| !a.is_empty()))
                || op.get("requestBody").is_some();
            // who may call it: with no key configured anyone may (an empty
            // requirement), else the key of its access
            op["security"] = match access(&m, path) {
                Access::Public => json!([{}]),
                Access::Read => json!([{"read_key": []}, {"admin_key": []}, {}]),
                Access::Write => json!([{"admin_key": []}, {}]),
            };
            if (m == "POST") && (path == "/shapes" || path == "/search" || path == "/mesh") {
                op["requestBody"] = model_body(path == "/shapes");
            }
            let responses = op["responses"].as_object_mut().expect("responses");
            for status in common_errors(&m, path, has_input) {
                responses
                    .entry(status.to_string())
                    .or_insert_with(|| error_response(status));
            }
            // the annotations' bare error answers get their codes
            for (status, r) in responses.iter_mut() {
                if ERRORS.iter().any(|e| e.0 == status) {
                    *r = error_response(status);
                }
            }
        }
    }
    add_examples(&mut doc);
    doc
}

/// Examples of the main calls' answers.
fn add_examples(doc: &mut Value) {
    let task = json!({"id": 7, "kind": "ingest", "status": "enqueued", "shape": 7,
        "duplicate_of": null, "skipped": false, "name": "cat3.off", "vocabulary": null,
        "error": null, "stages": [], "attempts": 0,
        "enqueued_at": "2026-12-22T10:00:00.000Z", "started_at": null, "finished_at": null});
    let search = json!({"matches": [
            {"id": 17, "name": "cat/cat3.off", "distance": 0.42, "rank": 1, "thumbnail": "/shapes/17/thumbnail.png"},
            {"id": 12, "name": "cat/cat1.off", "distance": 0.71, "rank": 2, "thumbnail": "/shapes/12/thumbnail.png"}],
        "method": "ssbof", "vocabulary": 1, "took_ms": 412.5, "query": {"format": "ply"}});
    let set = |doc: &mut Value, path: &str, method: &str, status: &str, example: Value| {
        if let Some(c) = doc["paths"][path][method]["responses"][status]["content"]
            ["application/json"]
            .as_object_mut()
        {
            c.insert("example".into(), example);
        }
    };
    set(
        doc,
        "/shapes",
        "post",
        "202",
        json!({"task": task, "shape": 7}),
    );
    set(doc, "/search", "post", "200", search.clone());
    set(doc, "/shapes/{id}/similar", "get", "200", search);
}

/// This API's OpenAPI 3.1 document.
#[utoipa::path(get, path = "/openapi.json", tag = "operations",
    responses((status = 200, description = "OpenAPI 3.1 document", content_type = "application/json")))]
pub async fn openapi() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        serde_json::to_string_pretty(&document()).unwrap_or_else(|_| "{}".into()),
    )
        .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    #[test]
    fn the_document_describes_exactly_the_routes_of_the_router() {
        let doc = document();
        let documented: BTreeSet<(String, String)> = doc["paths"]
            .as_object()
            .unwrap()
            .iter()
            .flat_map(|(p, item)| {
                item.as_object()
                    .unwrap()
                    .keys()
                    .map(move |m| (m.to_uppercase(), p.clone()))
            })
            .collect();
        let routed: BTreeSet<(String, String)> = ROUTES
            .iter()
            .map(|(m, p)| (m.to_string(), p.to_string()))
            .collect();
        assert_eq!(documented, routed);
        // and the router has a handler for each (it is made from the list)
        for (m, p) in ROUTES {
            let _ = crate::handler(m, p);
        }
    }

    #[test]
    fn every_operation_says_its_keys_errors_and_bodies() {
        let doc = document();
        for (path, item) in doc["paths"].as_object().unwrap() {
            for (method, op) in item.as_object().unwrap() {
                let m = method.to_uppercase();
                let security = op["security"].as_array().unwrap();
                match access(&m, path) {
                    Access::Public => assert_eq!(security.len(), 1, "{m} {path}"),
                    Access::Read => assert!(security.iter().any(|s| s.get("read_key").is_some())),
                    Access::Write => assert!(
                        security.iter().any(|s| s.get("admin_key").is_some())
                            && !security.iter().any(|s| s.get("read_key").is_some()),
                        "{m} {path}"
                    ),
                }
                let responses = op["responses"].as_object().unwrap();
                assert!(responses.contains_key("500"), "{m} {path}");
                for (status, r) in responses {
                    if status.starts_with('4') || status.starts_with('5') {
                        assert_eq!(
                            r["content"]["application/json"]["schema"]["$ref"],
                            "#/components/schemas/ErrorBody",
                            "{m} {path} {status}"
                        );
                    }
                }
                if op.get("parameters").is_some() {
                    for p in op["parameters"].as_array().unwrap() {
                        // a parameter in the path is one of the path's
                        if p["in"] == "path" {
                            let name = p["name"].as_str().unwrap();
                            assert!(path.contains(&format!("{{{name}}}")), "{m} {path} {name}");
                        }
                    }
                }
            }
        }
        for (path, method) in [("/shapes", "post"), ("/search", "post"), ("/mesh", "post")] {
            let body = &doc["paths"][path][method]["requestBody"]["content"];
            for t in MODEL_MEDIA_TYPES {
                assert_eq!(body[t]["schema"]["format"], "binary", "{path} {t}");
            }
        }
        assert!(
            doc["paths"]["/shapes"]["post"]["requestBody"]["content"]["multipart/form-data"]
                .is_object()
        );
    }
}
