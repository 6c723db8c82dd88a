//! Every error is JSON `{"error": {"code", "message"}}` with its status.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use heatseek_ingest::{LibraryError, PipelineError};
use heatseek_mesh::MeshError;
use heatseek_store::StoreError;

#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub message: String,
    pub retry_after: Option<u64>,
}

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            code,
            message: message.into(),
            retry_after: None,
        }
    }

    pub fn bad_request(code: &'static str, message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, code, message)
    }

    pub fn not_found(code: &'static str, message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, code, message)
    }

    pub fn busy(status: StatusCode, code: &'static str, message: impl Into<String>) -> ApiError {
        ApiError {
            retry_after: Some(1),
            ..ApiError::new(status, code, message)
        }
    }

    pub fn internal(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal_error", message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if self.status.is_server_error() {
            tracing::error!(code = self.code, message = %self.message, "request failed");
        }
        let body = serde_json::json!({"error": {"code": self.code, "message": self.message}});
        let mut r = (self.status, axum::Json(body)).into_response();
        if let Some(s) = self.retry_after {
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        r
    }
}

impl From<MeshError> for ApiError {
    fn from(e: MeshError) -> ApiError {
        let status = match &e {
            MeshError::UnknownFormat { .. } => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            MeshError::Empty => StatusCode::BAD_REQUEST,
            MeshError::TooManyVertices { .. }
            | MeshError::TooManyFaces { .. }
            | MeshError::TooManyInstances { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            MeshError::Io { .. } => StatusCode::INTERNAL_SERVER_ERROR,
            _ => StatusCode::UNPROCESSABLE_ENTITY,
        };
        ApiError::new(status, e.code(), e.to_string())
    }
}

impl From<PipelineError> for ApiError {
    fn from(e: PipelineError) -> ApiError {
        match e {
            PipelineError::Mesh(m) => m.into(),
            other if other.is_input_error() => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                other.code(),
                other.to_string(),
            ),
            other => ApiError::internal(other.to_string()),
        }
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        match e {
            StoreError::UploadTooLarge { .. } => ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload_too_large",
                e.to_string(),
            ),
            StoreError::NotFound(_) => ApiError::not_found("not_found", e.to_string()),
            StoreError::Unavailable(_) | StoreError::FeedPruned { .. } => ApiError {
                retry_after: Some(2),
                ..ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "store_unavailable",
                    format!(
                        "{e}; searches by model and by id still answer from memory, writes and \
                         store-backed reads need the store: retry later"
                    ),
                )
            },
            other => ApiError::internal(other.to_string()),
        }
    }
}

impl From<LibraryError> for ApiError {
    fn from(e: LibraryError) -> ApiError {
        match e {
            LibraryError::NoVocabulary(_) => {
                ApiError::new(StatusCode::CONFLICT, "no_vocabulary", e.to_string())
            }
            LibraryError::ShapeNotFound(_) => ApiError::not_found("shape_not_found", e.to_string()),
            LibraryError::Store(s) => s.into(),
            LibraryError::Pipeline(p) => p.into(),
            // (the server's own disk, not the request)
            LibraryError::Index(i @ heatseek_ingest::IndexError::RowsFile { .. }) => {
                ApiError::internal(i.to_string())
            }
            LibraryError::Index(i) => ApiError::bad_request(i.code(), i.to_string()),
            LibraryError::Training(m) => ApiError::new(StatusCode::CONFLICT, "training_failed", m),
            // Only Library::open returns it, before the server listens.
            LibraryError::SignatureMismatch { .. } => ApiError::internal(e.to_string()),
            LibraryError::NoExtrinsic => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "no_extrinsic_descriptor",
                e.to_string(),
            ),
        }
    }
}
