//! External buffers of a `.gltf` on disk (bulk ingest only): reading them
//! under strict rules, and embedding them as `data:` URIs so that the model
//! can be stored and loaded later without its folder.

use std::path::{Component, Path};

use base64::Engine as _;

use crate::{Format, Location, MeshError};

/// Reads the external file a glTF `uri` names, only if it is a relative path
/// that stays inside `folder` (no `..`, no absolute paths or schemes, no
/// symbolic link leading out).
pub(super) fn read_external(uri: &str, folder: &Path) -> Result<Vec<u8>, MeshError> {
    let external = |reason: &str| MeshError::ExternalReference {
        uri: uri.chars().take(200).collect(),
        reason: reason.into(),
    };
    let decoded = percent_encoding::percent_decode_str(uri)
        .decode_utf8()
        .map_err(|_| external("not UTF-8 after percent-decoding"))?;
    if decoded.contains(':') || decoded.contains('\\') {
        return Err(external(
            "only relative paths inside the model's folder are allowed",
        ));
    }
    let rel = Path::new(decoded.as_ref());
    if !rel
        .components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
    {
        return Err(external("only relative paths inside the model's folder are allowed (no `..`, no absolute paths)"));
    }
    let path = folder.join(rel);
    // A symbolic link could still point out of the folder.
    let inside = match (path.canonicalize(), folder.canonicalize()) {
        (Ok(p), Ok(f)) => p.starts_with(f),
        _ => false,
    };
    if !inside {
        return Err(external(
            "the file does not exist inside the model's folder",
        ));
    }
    std::fs::read(&path).map_err(|e| MeshError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// A `.gltf` whose external buffers (files inside `folder`, under the same
/// rules as loading) are embedded as `data:` URIs, so that it can be stored
/// and loaded later without its folder (bulk ingest). Other content, images
/// included, is kept as it is; a document without external buffers comes
/// back unchanged.
pub fn embed_external_buffers(bytes: &[u8], folder: &Path) -> Result<Vec<u8>, MeshError> {
    let malformed = |e: serde_json::Error| {
        let (line, column) = (e.line() > 0).then(|| (e.line(), e.column())).unzip();
        let at = Location::Json {
            path: String::new(),
            line,
            column,
        };
        MeshError::malformed(Format::Gltf, at, format!("glTF JSON: {e}"))
    };
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let mut doc: serde_json::Value = serde_json::from_slice(bytes).map_err(malformed)?;
    let mut changed = false;
    if let Some(buffers) = doc.get_mut("buffers").and_then(|b| b.as_array_mut()) {
        for b in buffers {
            let Some(uri) = b.get("uri").and_then(|u| u.as_str()) else {
                continue;
            };
            if uri.starts_with("data:") {
                continue;
            }
            let data = read_external(uri, folder)?;
            let encoded = base64::engine::general_purpose::STANDARD.encode(&data);
            b["uri"] = serde_json::Value::String(format!(
                "data:application/octet-stream;base64,{encoded}"
            ));
            changed = true;
        }
    }
    if !changed {
        return Ok(bytes.to_vec());
    }
    serde_json::to_vec(&doc).map_err(malformed)
}
