//! The web page (static files embedded in the binary) and the routes only
//! it needs: thumbnails and meshes with their heat kernel signature.

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use heatseek_ingest::{process, PipelineParams};
use heatseek_mesh::{Input, LoadOptions};
use heatseek_render::{render_thumbnail, ThumbnailOptions};
use serde::Deserialize;
use serde_json::{json, Value};

use crate::error::ApiError;
use crate::extract::{Id, Q};
use crate::state::SharedState;
use crate::upload::{check_length, models, stored_model, ModelParams};

const INDEX: &str = include_str!("../web/index.html");
const APP: &str = include_str!("../web/app.js");
const STYLE: &str = include_str!("../web/style.css");
const THREE: &str = include_str!("../web/vendor/three.module.min.js");
const THREE_CORE: &str = include_str!("../web/vendor/three.core.min.js");
const ORBIT: &str = include_str!("../web/vendor/OrbitControls.js");

fn asset(content_type: &'static str, body: &'static str, cache: bool) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (
                header::CACHE_CONTROL,
                if cache {
                    "public, max-age=86400"
                } else {
                    "no-cache"
                },
            ),
        ],
        body,
    )
        .into_response()
}

/// The web page.
#[utoipa::path(get, path = "/", tag = "web",
    responses((status = 200, description = "The page", content_type = "text/html")))]
pub async fn index() -> Response {
    asset("text/html; charset=utf-8", INDEX, false)
}
/// The page's script.
#[utoipa::path(get, path = "/app.js", tag = "web",
    responses((status = 200, description = "Script", content_type = "text/javascript")))]
pub async fn app_js() -> Response {
    asset("text/javascript; charset=utf-8", APP, false)
}
/// The page's style sheet.
#[utoipa::path(get, path = "/style.css", tag = "web",
    responses((status = 200, description = "Style sheet", content_type = "text/css")))]
pub async fn style_css() -> Response {
    asset("text/css; charset=utf-8", STYLE, false)
}
/// three.js (vendored), for the page's 3D view.
#[utoipa::path(get, path = "/vendor/three.module.min.js", tag = "web",
    responses((status = 200, description = "Script", content_type = "text/javascript")))]
pub async fn three_js() -> Response {
    asset("text/javascript; charset=utf-8", THREE, true)
}
/// three.js's core (vendored).
#[utoipa::path(get, path = "/vendor/three.core.min.js", tag = "web",
    responses((status = 200, description = "Script", content_type = "text/javascript")))]
pub async fn three_core_js() -> Response {
    asset("text/javascript; charset=utf-8", THREE_CORE, true)
}
/// three.js's orbit controls (vendored).
#[utoipa::path(get, path = "/vendor/OrbitControls.js", tag = "web",
    responses((status = 200, description = "Script", content_type = "text/javascript")))]
pub async fn orbit_js() -> Response {
    asset("text/javascript; charset=utf-8", ORBIT, true)
}

fn png(bytes: Vec<u8>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "public, max-age=3600"),
        ],
        Body::from(bytes),
    )
        .into_response()
}

/// A stored shape's thumbnail, rendered (and stored) now when the shape was
/// stored without one.
#[utoipa::path(get, path = "/shapes/{id}/thumbnail.png", tag = "shapes",
    params(("id" = u64, Path, description = "Shape id")),
    responses((status = 200, description = "PNG", content_type = "image/png"), (status = 404, body = crate::views::ErrorBody)))]
pub async fn thumbnail(State(s): State<SharedState>, Id(id): Id) -> Result<Response, ApiError> {
    let store = s.store().clone();
    if let Some(p) = tokio::task::spawn_blocking({
        let store = store.clone();
        move || store.thumbnail(id)
    })
    .await
    .map_err(|e| ApiError::internal(e.to_string()))??
    {
        return Ok(png(p));
    }
    let (mesh, size) = (s.mesh.clone(), s.library.params().thumbnail_size.max(64));
    let want = stored_estimate(&s, id).await?;
    let bytes = s
        .compute(
            move || want,
            move || {
                let (bytes, r) = stored_model(store.as_ref(), id)?;
                let loaded = heatseek_mesh::load(
                    &Input {
                        bytes: &bytes,
                        name: r.file_name.as_deref(),
                        format: r.format.parse().ok(),
                        folder: None,
                    },
                    &mesh,
                )?;
                let p = render_thumbnail(
                    &loaded.mesh.vertices,
                    &loaded.mesh.faces,
                    &ThumbnailOptions {
                        size,
                        ..Default::default()
                    },
                );
                store.put_thumbnail(id, &p)?;
                Ok(p)
            },
        )
        .await?;
    Ok(png(bytes))
}

#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct MeshParams {
    /// Also compute the heat kernel signature k_t(x, x) at this diffusion
    /// time (on the shape rescaled to area A0); `default` takes the
    /// signature's first time.
    pub hks_t: Option<String>,
    /// File name of a posted model, for its extension.
    pub filename: Option<String>,
    /// obj, gltf, glb, off, ply or stl.
    pub format: Option<String>,
}

/// The repaired mesh as flat arrays, with k_t(x, x) per vertex when `t` is
/// given (the paper's Figures 1–3 colour shapes by it).
fn mesh_json(
    input: &Input<'_>,
    mesh: &LoadOptions,
    params: &PipelineParams,
    hks_t: Option<&str>,
) -> Result<Value, ApiError> {
    let loaded = heatseek_mesh::load(input, mesh)?;
    let times = match &params.signature {
        heatseek_descriptor::SignatureParams::Hks(h)
        | heatseek_descriptor::SignatureParams::LogHks(h) => h.times(),
        _ => heatseek_descriptor::HksParams::default().times(),
    };
    let t = match hks_t {
        None => None,
        Some("default") | Some("") => Some(times[0]),
        Some(v) => Some(
            v.parse::<f64>()
                .ok()
                .filter(|t| *t > 0.0 && t.is_finite())
                .ok_or_else(|| {
                    ApiError::bad_request(
                        "invalid_parameter",
                        format!("hks_t `{v}` is not a positive number"),
                    )
                })?,
        ),
    };
    let hks = match t {
        None => None,
        Some(t) => {
            // The same pipeline as an upload, for the same eigenbasis (no
            // thumbnail: only the spectrum is wanted).
            let params = PipelineParams {
                thumbnail_size: 0,
                ..params.clone()
            };
            let p = process(input, mesh, &params)?;
            let sp = &p.spectrum;
            let k = sp.eigenvalues.len();
            let weights: Vec<f64> = sp.eigenvalues.iter().map(|l| (-l * t).exp()).collect();
            Some((
                p.working,
                (0..sp.len())
                    .map(|x| {
                        (0..k)
                            .map(|j| weights[j] * sp.eigenvectors[(x, j)].powi(2))
                            .sum::<f64>()
                    })
                    .collect::<Vec<f64>>(),
            ))
        }
    };
    // With a signature the view is the working mesh the signature lives on
    // (simplified or refined, in the model's coordinates); without, the
    // model as loaded.
    let (shown, hks) = match hks {
        Some((working, h)) => (working, Some(h)),
        None => (loaded.mesh, None),
    };
    let vertices: Vec<f32> = shown
        .vertices
        .iter()
        .flat_map(|p| p.map(|c| c as f32))
        .collect();
    let faces: Vec<u32> = shown.faces.iter().flatten().copied().collect();
    Ok(json!({"vertices": vertices, "faces": faces, "hks": hks, "t": t, "times": times}))
}

/// A stored shape's repaired mesh (and heat kernel signature).
#[utoipa::path(get, path = "/shapes/{id}/mesh", tag = "shapes",
    params(("id" = u64, Path, description = "Shape id"), MeshParams),
    responses((status = 200, description = "{vertices: [x,y,z,…], faces: [i,j,k,…], hks: [k_t(x,x)…] | null, t, times}"),
        (status = 404, body = crate::views::ErrorBody)))]
pub async fn shape_mesh(
    State(s): State<SharedState>,
    Id(id): Id,
    Q(p): Q<MeshParams>,
) -> Result<Json<Value>, ApiError> {
    let store = s.store().clone();
    let (mesh, params) = (s.mesh.clone(), s.library.params().clone());
    let want = stored_estimate(&s, id).await?;
    let v = s
        .compute(
            move || want,
            move || {
                let (bytes, r) = stored_model(store.as_ref(), id)?;
                let input = Input {
                    bytes: &bytes,
                    name: r.file_name.as_deref(),
                    format: r.format.parse().ok(),
                    folder: None,
                };
                mesh_json(&input, &mesh, &params, p.hks_t.as_deref())
            },
        )
        .await?;
    Ok(Json(v))
}

/// A posted model's repaired mesh (and heat kernel signature): the query's
/// 3D view.
#[utoipa::path(post, path = "/mesh", tag = "search", params(MeshParams),
    request_body(content = Vec<u8>, description = "A model file", content_type = "application/octet-stream"),
    responses((status = 200, description = "{vertices, faces, hks, t, times}"), (status = 422, body = crate::views::ErrorBody)))]
pub async fn posted_mesh(
    State(s): State<SharedState>,
    Q(p): Q<MeshParams>,
    req: Request,
) -> Result<Json<Value>, ApiError> {
    check_length(req.headers(), s.config.max_body_bytes)?;
    let mut list = models(
        req,
        &ModelParams {
            name: None,
            format: p.format.clone(),
            filename: p.filename.clone(),
        },
        s.config.max_body_bytes,
    )
    .await?;
    if list.len() != 1 {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            "one_model",
            "send one model",
        ));
    }
    let m = list.remove(0);
    let (mesh, params) = (s.mesh.clone(), s.library.params().clone());
    let want = s.estimate(std::slice::from_ref(&m));
    let v = s
        .compute(want, move || {
            let input = Input {
                bytes: &m.bytes,
                name: m.file_name.as_deref(),
                format: m.format,
                folder: None,
            };
            mesh_json(&input, &mesh, &params, p.hks_t.as_deref())
        })
        .await?;
    Ok(Json(v))
}

/// The memory estimate of loading a stored model again: from its upload's
/// size and from the mesh its record says it loads to (a compressed glTF's
/// bytes do not bound it); 0 when the shape is unknown.
async fn stored_estimate(s: &SharedState, id: u64) -> Result<u64, ApiError> {
    let store = s.store().clone();
    let r = tokio::task::spawn_blocking(move || store.shape(id))
        .await
        .map_err(|e| ApiError::internal(e.to_string()))??;
    let params = s.library.params();
    Ok(r.map_or(0, |r| {
        let loaded = heatseek_ingest::admission::LOADER_BYTES_PER_VERTEX * r.stats.vertices as u64
            + heatseek_ingest::admission::LOADER_BYTES_PER_TRIANGLE * r.stats.faces as u64;
        heatseek_ingest::job_estimate(r.upload_bytes as usize, params).max(loaded)
    }))
}
