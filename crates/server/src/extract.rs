//! Typed request parts with JSON errors (query parameters, path ids), and
//! the small helpers every handler uses.

use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use heatseek_ingest::Method;
use serde::de::DeserializeOwned;

use crate::error::ApiError;

/// Query parameters, with a JSON 400 when they do not parse.
pub struct Q<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for Q<T> {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, ApiError> {
        let query = parts.uri.query().unwrap_or("");
        serde_urlencoded_like(query).map(Q)
    }
}

/// Parses a query string through axum's Query (serde_urlencoded).
fn serde_urlencoded_like<T: DeserializeOwned>(query: &str) -> Result<T, ApiError> {
    let uri: axum::http::Uri = format!("/?{query}")
        .parse()
        .map_err(|_| ApiError::bad_request("malformed_query", "malformed query string"))?;
    axum::extract::Query::<T>::try_from_uri(&uri)
        .map(|q| q.0)
        .map_err(|e| ApiError::bad_request("invalid_parameter", e.body_text()))
}

/// A numeric id in the path, with a JSON 400 otherwise.
pub struct Id(pub u64);

impl<S: Send + Sync> FromRequestParts<S> for Id {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        let axum::extract::Path(raw) =
            axum::extract::Path::<String>::from_request_parts(parts, state)
                .await
                .map_err(|e| ApiError::bad_request("invalid_id", e.body_text()))?;
        raw.parse::<u64>().map(Id).map_err(|_| {
            ApiError::bad_request("invalid_id", format!("`{raw}` is not a numeric id"))
        })
    }
}

pub(crate) fn parse_method(m: Option<&str>) -> Result<Method, ApiError> {
    match m {
        None => Ok(Method::default()),
        Some(m) => m
            .parse()
            .map_err(|e: String| ApiError::bad_request("unknown_method", e)),
    }
}

pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("background work failed: {e}")))?
}
