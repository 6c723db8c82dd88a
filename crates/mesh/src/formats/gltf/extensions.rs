//! Which glTF extensions geometry depends on.
//!
//! A file lists in `extensionsRequired` what a viewer must understand to
//! render it. Most of those only change appearance (materials, textures,
//! lights): the triangles are the same without them, so they are accepted.
//! The ones that change where the triangles are either are decoded here
//! ([`GEOMETRY_EXTENSIONS`]) or refuse the file with `unsupported_feature`
//! naming them ([`UNSUPPORTED_GEOMETRY`]). An unknown required extension is
//! accepted as long as the geometry reads without it; where an accessor the
//! geometry needs has no data, the error names it.

use super::document::Document;
use crate::{Format, MeshError};

/// Extensions that change the geometry and are decoded.
pub const GEOMETRY_EXTENSIONS: [&str; 5] = [
    "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",
    "KHR_meshopt_compression",
    "KHR_mesh_quantization",
    "EXT_mesh_gpu_instancing",
];

/// Extensions known to carry geometry some other way, not decoded.
const UNSUPPORTED_GEOMETRY: [(&str, &str); 2] = [
    (
        "KHR_gaussian_splatting",
        "Gaussian splats are a point cloud, not a surface",
    ),
    (
        "KHR_spz_gaussian_splats_compression",
        "Gaussian splats are a point cloud, not a surface",
    ),
];

/// Prefixes and names of extensions that only change appearance (or carry
/// metadata), checked so that a note can say which were ignored.
const APPEARANCE_PREFIXES: [&str; 10] = [
    "KHR_materials_",
    "KHR_texture_",
    "EXT_texture_",
    "KHR_lights_",
    "EXT_lights_",
    "KHR_techniques_",
    "MSFT_texture_",
    "KHR_xmp",
    "KHR_animation_",
    "KHR_node_",
];

/// Whether an extension is known to leave geometry alone.
pub(super) fn is_appearance(name: &str) -> bool {
    APPEARANCE_PREFIXES.iter().any(|p| name.starts_with(p))
        || matches!(
            name,
            "MSFT_lod"
                | "MSFT_packing_normalRoughnessMetallic"
                | "MSFT_packing_occlusionRoughnessMetallic"
                | "EXT_mesh_features"
                | "EXT_structural_metadata"
                | "CESIUM_primitive_outline"
                | "ADOBE_materials_thin_transparency"
                | "AGI_articulations"
                | "AGI_stk_metadata"
                | "FB_geometry_metadata"
        )
}

/// Refuses a file that requires a geometry extension heatseek cannot read;
/// returns the required extensions neither decoded nor known to be about
/// appearance (ignored, named if geometry turns out to be missing).
pub(super) fn check_required(format: Format, doc: &Document) -> Result<Vec<String>, MeshError> {
    let mut unknown = Vec::new();
    for name in &doc.extensions_required {
        if let Some((_, why)) = UNSUPPORTED_GEOMETRY.iter().find(|(n, _)| n == name) {
            return Err(MeshError::Unsupported {
                format,
                feature: format!("required extension {name} ({why})"),
            });
        }
        if GEOMETRY_EXTENSIONS.contains(&name.as_str()) || is_appearance(name) {
            continue;
        }
        unknown.push(name.chars().take(100).collect());
    }
    Ok(unknown)
}
