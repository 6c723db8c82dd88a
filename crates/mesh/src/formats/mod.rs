//! One parser per format, each from bytes to a [`RawMesh`] triangle soup.
//!
//! Shared rules: a declared count above the [`LoadOptions`] limits, or larger
//! than the remaining input could possibly hold, is refused before anything is
//! allocated for it; every index is range-checked; errors carry the line (text)
//! or byte offset (binary) where parsing stopped.

use std::path::Path;

use crate::{Format, LoadOptions, MeshError, RawMesh};
use text::check_limits;

mod text;

pub mod gltf;
pub mod obj;
pub mod off;
pub mod ply;
pub mod stl;

/// Parses `bytes` as `format`. `folder` is where a `.gltf` may read external
/// buffers from (`None`: external buffers are refused).
pub fn parse(
    format: Format,
    bytes: &[u8],
    folder: Option<&Path>,
    opts: &LoadOptions,
) -> Result<RawMesh, MeshError> {
    // The third-party parsers (tobj, gltf) are fuzzed through this entry
    // point, but a panic in them must still not take a server down: it is
    // turned into a malformed-file error.
    let parsed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match format {
        Format::Obj => obj::parse(bytes, opts),
        Format::Gltf | Format::Glb => gltf::parse(format, bytes, folder, opts),
        Format::Off => off::parse(bytes, opts),
        Format::Ply => ply::parse(bytes, opts),
        Format::Stl => stl::parse(bytes, opts),
    }));
    let raw = parsed.unwrap_or_else(|_| {
        Err(MeshError::malformed(
            format,
            crate::Location::Byte(0),
            "the parser rejected this input (internal error)",
        ))
    })?;
    check_limits(&raw, opts)?;
    Ok(raw)
}
