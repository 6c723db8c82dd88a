//! Models in a request body: raw bytes (format from `?format=`, the
//! Content-Type, the file name or the content) or `multipart/form-data` with
//! one or more files.

use axum::body::Bytes;
use axum::extract::{FromRequest, Multipart, Request};
use axum::http::{header, StatusCode};
use heatseek_mesh::Format;
use serde::Deserialize;

use crate::error::ApiError;

/// Query parameters describing an uploaded model.
#[derive(Debug, Default, Deserialize)]
pub struct ModelParams {
    /// Name of the shape (default: the file name).
    pub name: Option<String>,
    /// obj, gltf, glb, off, ply or stl; overrides Content-Type, file name and
    /// content.
    pub format: Option<String>,
    /// File name, used for its extension.
    pub filename: Option<String>,
}

pub struct Model {
    pub bytes: Bytes,
    /// A file name (from multipart, `filename` or `name`), for its extension.
    pub file_name: Option<String>,
    pub format: Option<Format>,
}

fn parse_format(f: &str) -> Result<Format, ApiError> {
    f.parse::<Format>().map_err(|_| {
        ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unknown_format",
            format!("unknown format `{f}` (expected obj, gltf, glb, off, ply or stl)"),
        )
    })
}

/// Generic content types say nothing about the format.
fn format_of_content_type(ct: &str) -> Result<Option<Format>, ApiError> {
    let essence = ct
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    if essence.is_empty()
        || essence == "application/octet-stream"
        || essence == "text/plain"
        || essence == "application/x-www-form-urlencoded"
    {
        return Ok(None);
    }
    match Format::from_content_type(&essence) {
        Some(f) => Ok(Some(f)),
        None => Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unknown_format",
            format!(
                "content type `{essence}` is not a mesh format (send model/obj, model/gltf-binary, \
                 model/stl, …, application/octet-stream with ?format=, or multipart/form-data)"
            ),
        )),
    }
}

/// A multipart error: the body limit (413) or a malformed body (400).
fn multipart_error(e: axum::extract::multipart::MultipartError, limit: u64) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        return too_large(limit);
    }
    ApiError::bad_request(
        "malformed_multipart",
        format!("malformed multipart body: {e}"),
    )
}

fn too_large(limit: u64) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "payload_too_large",
        format!("the request body is larger than the limit of {limit} bytes"),
    )
}

/// The models of a request; `limit` is the body size limit (for messages).
pub async fn models(
    req: Request,
    params: &ModelParams,
    limit: u64,
) -> Result<Vec<Model>, ApiError> {
    // Errors about the parameters are reported after the body is read (it
    // is within the size limit), so that a client still sending it sees the
    // answer rather than a reset connection.
    let explicit = params.format.as_deref().map(parse_format);
    let content_type = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let given_name = params.filename.clone().or_else(|| params.name.clone());
    if content_type
        .to_ascii_lowercase()
        .starts_with("multipart/form-data")
    {
        let explicit = explicit.transpose()?;
        let mut multipart = Multipart::from_request(req, &()).await.map_err(|e| {
            ApiError::bad_request(
                "malformed_multipart",
                format!("malformed multipart body: {e}"),
            )
        })?;
        let mut out = Vec::new();
        loop {
            let field = match multipart.next_field().await {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(e) => return Err(multipart_error(e, limit)),
            };
            let file_name = field.file_name().map(String::from);
            let field_type = field.content_type().map(String::from);
            // Text fields without a file name (a form's other inputs) are
            // not models.
            if file_name.is_none() && field_type.is_none() {
                continue;
            }
            let format = match explicit {
                Some(f) => Some(f),
                None => match field_type.as_deref() {
                    Some(ct) => format_of_content_type(ct).unwrap_or(None),
                    None => None,
                },
            };
            let bytes = field.bytes().await.map_err(|e| multipart_error(e, limit))?;
            out.push(Model {
                bytes,
                file_name: file_name.or_else(|| given_name.clone()),
                format,
            });
        }
        if out.is_empty() {
            return Err(ApiError::bad_request(
                "no_model",
                "the multipart body holds no file",
            ));
        }
        return Ok(out);
    }
    let bytes = Bytes::from_request(req, &()).await.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            too_large(limit)
        } else {
            ApiError::bad_request("malformed_request", format!("cannot read the body: {e}"))
        }
    })?;
    let format = match explicit.transpose()? {
        Some(f) => Some(f),
        None => format_of_content_type(&content_type)?,
    };
    if bytes.is_empty() {
        return Err(ApiError::bad_request(
            "empty_body",
            "the request body is empty: send a model file (OBJ, glTF/GLB, OFF, PLY, STL)",
        ));
    }
    Ok(vec![Model {
        bytes,
        file_name: given_name,
        format,
    }])
}

/// Refuses a declared Content-Length above the limit before reading any of
/// the body.
pub fn check_length(headers: &axum::http::HeaderMap, limit: u64) -> Result<(), ApiError> {
    if let Some(len) = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok())
    {
        if len > limit {
            return Err(too_large(limit));
        }
    }
    Ok(())
}

/// The original upload of a stored shape (with its name, for the format).
pub(crate) fn stored_model(
    store: &dyn heatseek_store::Store,
    id: u64,
) -> Result<(Vec<u8>, heatseek_store::ShapeRecord), ApiError> {
    let r = store
        .shape(id)?
        .ok_or_else(|| ApiError::not_found("shape_not_found", format!("shape {id} not found")))?;
    let bytes = match r.upload_kept {
        true => store.upload(&r.content_hash)?,
        false => None,
    }
    .ok_or_else(|| {
        ApiError::not_found(
            "model_not_kept",
            format!("the original file of shape {id} was not kept (store.keep_uploads)"),
        )
    })?;
    Ok((bytes, r))
}
