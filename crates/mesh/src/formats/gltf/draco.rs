//! `KHR_draco_mesh_compression`: a primitive whose triangles and attributes
//! are one Draco stream in a buffer view, decoded by `draco-core` (a pure
//! Rust decoder of the Draco bitstream, byte-compatible with Google's C++
//! Draco 1.5). Draco dequantizes positions itself, so the decoded values are
//! the mesh's positions within its quantization step (the bounding box
//! extent divided by 2^bits - 1, 14 bits by default in most encoders).
//!
//! The decoder's own ceilings are set to the load limits, so a stream that
//! claims millions of faces is refused before anything is allocated for it.

use draco_core::{DecodeLimits, DecoderBuffer, ErrorKind, Mesh, MeshDecoder};

use crate::{Format, LoadOptions, Location, MeshError};

pub(super) const EXTENSION: &str = "KHR_draco_mesh_compression";

/// A decoded primitive.
///
/// - `positions`  #P·3 coordinates
/// - `indices`    #T·3 corner indices into the positions
pub(super) struct Decoded {
    pub positions: Vec<f64>,
    pub indices: std::rc::Rc<Vec<u32>>,
}

/// Decodes `bytes`, taking the attribute whose Draco unique id is
/// `position_id` as POSITION; `path` names the extension in messages.
pub(super) fn decode(
    format: Format,
    bytes: &[u8],
    position_id: u64,
    opts: &LoadOptions,
    path: &str,
) -> Result<Decoded, MeshError> {
    let limits = DecodeLimits::default()
        .with_max_points(opts.max_vertices as u64)
        .with_max_faces(opts.max_faces as u64)
        // Positions, normals, texture coordinates, colours and tangents of
        // every vertex at the limit; the one ceiling that bounds memory.
        .with_max_decoded_bytes(decoded_bytes_limit(opts));
    let mut buffer = DecoderBuffer::new(bytes).with_limits(limits);
    let mut decoder = MeshDecoder::new();
    let mut mesh = Mesh::new();
    decoder
        .decode(&mut buffer, &mut mesh)
        .map_err(|e| draco_error(format, e, opts, path))?;
    let malformed = |msg: String| MeshError::malformed(format, Location::json(path), msg);
    let points = mesh.num_points();
    if points > opts.max_vertices {
        return Err(MeshError::TooManyVertices {
            count: points as u64,
            limit: opts.max_vertices,
        });
    }
    let attribute = u32::try_from(position_id)
        .ok()
        .and_then(|id| mesh.attribute_by_unique_id(id))
        .ok_or_else(|| {
            malformed(format!(
                "the Draco stream has no attribute with id {position_id} for POSITION"
            ))
        })?;
    if attribute.num_components() < 3 {
        return Err(malformed(format!(
            "the Draco POSITION attribute has {} components",
            attribute.num_components()
        )));
    }
    let positions: Vec<f64> = attribute
        .read_f32s(points, 3)
        .into_iter()
        .map(f64::from)
        .collect();
    let mut indices = Vec::with_capacity(mesh.num_faces() * 3);
    for face in mesh.faces() {
        for corner in face {
            if corner.0 as usize >= points {
                return Err(MeshError::IndexOutOfRange {
                    face: indices.len() / 3,
                    index: corner.0 as i64,
                    vertex_count: points,
                });
            }
            indices.push(corner.0);
        }
    }
    Ok(Decoded {
        positions,
        indices: std::rc::Rc::new(indices),
    })
}

fn decoded_bytes_limit(opts: &LoadOptions) -> u64 {
    (opts.max_vertices as u64).saturating_mul(64).max(1 << 20)
}

fn draco_error(
    format: Format,
    e: draco_core::DracoError,
    opts: &LoadOptions,
    path: &str,
) -> MeshError {
    let at = Location::json(path);
    match e.kind() {
        ErrorKind::LimitExceeded => {
            // "stream decodes N faces, over the caller's ceiling of M".
            let declared = e
                .message()
                .split_whitespace()
                .nth(2)
                .and_then(|n| n.parse::<u64>().ok())
                .unwrap_or(u64::MAX);
            if e.message().contains(" faces") {
                MeshError::TooManyFaces {
                    count: declared,
                    limit: opts.max_faces,
                }
            } else {
                // The decoded-bytes ceiling stands for the vertex limit at
                // 64 bytes a vertex.
                MeshError::TooManyVertices {
                    count: declared / 64,
                    limit: opts.max_vertices,
                }
            }
        }
        ErrorKind::UnsupportedVersion
        | ErrorKind::UnknownVersion
        | ErrorKind::UnsupportedFeature
        | ErrorKind::BitstreamVersionUnsupported => MeshError::Unsupported {
            format,
            feature: format!("{EXTENSION}: {e}"),
        },
        ErrorKind::AllocationExceedsInput | ErrorKind::Buffer => {
            MeshError::truncated(format, at, format!("the Draco stream is cut short: {e}"))
        }
        _ => MeshError::malformed(format, at, format!("the Draco stream does not decode: {e}")),
    }
}
