//! glTF 2.0 writers: GLB, `.gltf` with an embedded `data:` buffer, and `.gltf`
//! with an external `.bin`; the geometry plain, quantized
//! (`KHR_mesh_quantization`), sparse, or compressed (`EXT_meshopt_compression`
//! through meshoptimizer's encoders, `KHR_draco_mesh_compression` through
//! draco-core's), so that the tests can check every way of storing a mesh
//! against the plain one.

use base64::Engine as _;
use serde_json::{json, Value};

use crate::Mesh;

/// How a mesh is laid out in the written glTF.
#[derive(Debug, Clone)]
pub struct GltfOptions {
    /// Column-major 4×4 matrix on the mesh's node; the written positions are
    /// the mesh's vertices mapped by the inverse, so that loading (which
    /// applies the matrix) gives the mesh back.
    pub matrix: Option<[f64; 16]>,
    /// Write an index accessor; otherwise every triangle gets its own three
    /// vertices (non-indexed TRIANGLES).
    pub indexed: bool,
    /// Identity nodes above the mesh's node (a chain of this many parents).
    pub parents: usize,
    /// How positions (and indices) are stored.
    pub geometry: GltfGeometry,
    /// The faces are split over this many primitives of one mesh, all
    /// reading the same POSITION accessor (indexed meshes only; 0 or 1: one
    /// primitive).
    pub primitives: usize,
    /// Write POSITION's `min` and `max` (the spec requires them; some
    /// exporters leave them out).
    pub position_bounds: bool,
}

impl Default for GltfOptions {
    fn default() -> Self {
        GltfOptions {
            matrix: None,
            indexed: true,
            parents: 0,
            geometry: GltfGeometry::Plain,
            primitives: 1,
            position_bounds: true,
        }
    }
}

/// How a glTF stores the geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GltfGeometry {
    /// f32 positions, u32 indices.
    Plain,
    /// `KHR_mesh_quantization`: positions as normalized signed 16-bit
    /// integers over the bounding box, dequantized by the node's transform
    /// (error at most half a step, the box's half-extent / 32767, per axis).
    Quantized,
    /// POSITION as a sparse accessor: a base with every third vertex at the
    /// origin, and sparse substitutions putting them back.
    Sparse,
    /// `EXT_meshopt_compression` of positions (`exponential`: through the
    /// EXPONENTIAL filter, 24-bit mantissas) and indices (TRIANGLES codec);
    /// lossless without the filter.
    Meshopt { exponential: bool },
    /// `KHR_draco_mesh_compression`: positions quantized to `bits` bits over
    /// the bounding box (error at most half a step, the box's extent /
    /// (2^bits - 1), per axis), edgebreaker or sequential connectivity.
    Draco { bits: u8, edgebreaker: bool },
}

/// Appends `data` to `bin` at a 4-byte boundary; returns its offset.
fn push_aligned(bin: &mut Vec<u8>, data: &[u8]) -> usize {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let at = bin.len();
    bin.extend_from_slice(data);
    at
}

fn f32_bytes(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

fn u32_bytes(values: impl IntoIterator<Item = u32>) -> Vec<u8> {
    values.into_iter().flat_map(u32::to_le_bytes).collect()
}

fn bounds(positions: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// A column-major 4×4 matrix `a · b`.
fn mul16(a: &[f64; 16], b: &[f64; 16]) -> [f64; 16] {
    let mut out = [0.0; 16];
    for c in 0..4 {
        for r in 0..4 {
            out[4 * c + r] = (0..4).map(|k| a[4 * k + r] * b[4 * c + k]).sum();
        }
    }
    out
}

/// The JSON document and the binary buffer (4-byte aligned) of `mesh`.
fn document(mesh: &Mesh, opts: &GltfOptions, buffer_uri: Option<String>) -> (Value, Vec<u8>) {
    let inverse = opts.matrix.map(|m| invert_affine(&m));
    let place = |p: [f64; 3]| -> [f64; 3] {
        match &inverse {
            Some(m) => {
                [0, 1, 2].map(|r| m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r])
            }
            None => p,
        }
    };
    // glTF renders a mirroring node (negative determinant) with reversed
    // winding, so its stored triangles are wound the other way round.
    let mirrored = opts.matrix.is_some_and(|m| determinant3(&m) < 0.0);
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|&[a, b, c]| if mirrored { [a, c, b] } else { [a, b, c] })
        .collect();
    let local: Vec<[f64; 3]> = if opts.indexed {
        mesh.vertices.iter().map(|&p| place(p)).collect()
    } else {
        faces
            .iter()
            .flat_map(|f| f.map(|i| place(mesh.vertices[i as usize])))
            .collect()
    };
    let indices: Vec<u32> = if opts.indexed {
        faces.iter().flatten().copied().collect()
    } else {
        (0..local.len() as u32).collect()
    };
    let mut node_matrix = opts.matrix;
    let mut bin = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    let mut used: Vec<&str> = Vec::new();
    let mut buffers_extra: Vec<Value> = Vec::new();
    let mut primitive_ext: Option<Value> = None;
    let positions_f32: Vec<[f32; 3]> = local.iter().map(|p| p.map(|c| c as f32)).collect();
    let (lo, hi) = bounds(&positions_f32);
    let n = local.len();
    let mut view =
        |bin: &mut Vec<u8>, data: &[u8], stride: Option<usize>, target: Option<u32>| -> usize {
            let at = push_aligned(bin, data);
            let mut v = json!({"buffer": 0, "byteOffset": at, "byteLength": data.len()});
            if let Some(t) = target {
                v["target"] = json!(t);
            }
            if let Some(s) = stride {
                v["byteStride"] = json!(s);
            }
            views.push(v);
            views.len() - 1
        };
    let mut position = json!({"componentType": 5126, "count": n, "type": "VEC3"});
    if opts.position_bounds {
        position["min"] = json!(lo);
        position["max"] = json!(hi);
    }
    let mut index_views: Vec<(usize, usize, usize)> = Vec::new(); // (view, byte offset, count)
    let parts = if opts.indexed {
        opts.primitives.max(1)
    } else {
        1
    };
    match opts.geometry {
        GltfGeometry::Plain | GltfGeometry::Sparse => {
            let base: Vec<f32> = positions_f32
                .iter()
                .enumerate()
                .flat_map(|(i, p)| {
                    if opts.geometry == GltfGeometry::Sparse && i % 3 == 0 {
                        [0.0; 3]
                    } else {
                        *p
                    }
                })
                .collect();
            let v = view(&mut bin, &f32_bytes(base), None, Some(34962));
            position["bufferView"] = json!(v);
            if opts.geometry == GltfGeometry::Sparse {
                let targets: Vec<u32> = (0..n as u32).step_by(3).collect();
                let values: Vec<f32> = targets
                    .iter()
                    .flat_map(|&i| positions_f32[i as usize])
                    .collect();
                // Sparse views carry no target.
                let iv = view(&mut bin, &u32_bytes(targets.iter().copied()), None, None);
                let vv = view(&mut bin, &f32_bytes(values), None, None);
                position["sparse"] = json!({
                    "count": targets.len(),
                    "indices": {"bufferView": iv, "componentType": 5125},
                    "values": {"bufferView": vv}
                });
            }
            let iv = view(
                &mut bin,
                &u32_bytes(indices.iter().copied()),
                None,
                Some(34963),
            );
            index_views.extend(split_indices(iv, parts, indices.len()));
        }
        GltfGeometry::Quantized => {
            // q = round((p - centre) / half · 32767); the node maps q back:
            // p = centre + half · q / 32767 (normalized i16 reads q / 32767).
            let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] as f64 + hi[k] as f64));
            let half = [0, 1, 2].map(|k| (0.5 * (hi[k] as f64 - lo[k] as f64)).max(1e-30));
            let mut data = Vec::with_capacity(8 * n);
            for p in &local {
                for k in 0..3 {
                    let q = ((p[k] - centre[k]) / half[k] * 32767.0)
                        .round()
                        .clamp(-32767.0, 32767.0);
                    data.extend_from_slice(&(q as i16).to_le_bytes());
                }
                data.extend_from_slice(&[0, 0]); // pad the element to 8 bytes
            }
            let v = view(&mut bin, &data, Some(8), Some(34962));
            position = json!({
                "bufferView": v, "componentType": 5122, "normalized": true, "count": n, "type": "VEC3",
                "min": [-32767, -32767, -32767], "max": [32767, 32767, 32767]
            });
            if !opts.position_bounds {
                if let Some(o) = position.as_object_mut() {
                    o.remove("min");
                    o.remove("max");
                }
            }
            let dequantize = [
                half[0], 0.0, 0.0, 0.0, 0.0, half[1], 0.0, 0.0, 0.0, 0.0, half[2], 0.0, centre[0],
                centre[1], centre[2], 1.0,
            ];
            node_matrix = Some(match opts.matrix {
                Some(m) => mul16(&m, &dequantize),
                None => dequantize,
            });
            used.push("KHR_mesh_quantization");
            let iv = view(
                &mut bin,
                &u32_bytes(indices.iter().copied()),
                None,
                Some(34963),
            );
            index_views.extend(split_indices(iv, parts, indices.len()));
        }
        GltfGeometry::Meshopt { exponential } => {
            // The compressed streams live in buffer 0; the views point into
            // buffer 1, a fallback without data, and carry the extension.
            let raw_positions: Vec<u8> = if exponential {
                let rows: Vec<[f32; 3]> = positions_f32.clone();
                let encoded = ::meshopt::encoding::encode_filter_exp::<3>(
                    &rows,
                    24,
                    ::meshopt::encoding::EncodeExpMode::Separate,
                );
                encoded
                    .iter()
                    .flatten()
                    .flat_map(|w| w.to_le_bytes())
                    .collect()
            } else {
                f32_bytes(positions_f32.iter().flatten().copied())
            };
            let rows: Vec<[u8; 12]> = raw_positions
                .chunks_exact(12)
                .map(|c| {
                    let mut r = [0u8; 12];
                    r.copy_from_slice(c);
                    r
                })
                .collect();
            let vstream = ::meshopt::encoding::encode_vertex_buffer(&rows).unwrap_or_default();
            let istream = ::meshopt::encoding::encode_index_buffer(&indices, n).unwrap_or_default();
            let vat = push_aligned(&mut bin, &vstream);
            let iat = push_aligned(&mut bin, &istream);
            let mut vext = json!({"buffer": 0, "byteOffset": vat, "byteLength": vstream.len(),
                "byteStride": 12, "count": n, "mode": "ATTRIBUTES"});
            if exponential {
                vext["filter"] = json!("EXPONENTIAL");
            }
            views.push(
                json!({"buffer": 1, "byteOffset": 0, "byteLength": 12 * n, "byteStride": 12,
                "target": 34962, "extensions": {"EXT_meshopt_compression": vext}}),
            );
            views.push(
                json!({"buffer": 1, "byteOffset": 12 * n, "byteLength": 4 * indices.len(),
                "target": 34963, "extensions": {"EXT_meshopt_compression": {"buffer": 0,
                "byteOffset": iat, "byteLength": istream.len(), "byteStride": 4,
                "count": indices.len(), "mode": "TRIANGLES"}}}),
            );
            position["bufferView"] = json!(0);
            index_views.extend(split_indices(1, parts, indices.len()));
            buffers_extra.push(json!({"byteLength": 12 * n + 4 * indices.len(),
                "extensions": {"EXT_meshopt_compression": {"fallback": true}}}));
            used.push("EXT_meshopt_compression");
        }
        GltfGeometry::Draco { bits, edgebreaker } => {
            let stream = draco_stream(&positions_f32, &indices, bits, edgebreaker);
            let v = view(&mut bin, &stream, None, None);
            primitive_ext = Some(json!({"KHR_draco_mesh_compression": {
                "bufferView": v, "attributes": {"POSITION": 0}}}));
            // The accessors describe the decoded data and have no views.
            index_views.push((usize::MAX, 0, indices.len()));
            used.push("KHR_draco_mesh_compression");
        }
    }
    accessors.push(position);
    let mut primitives = Vec::new();
    for (view, offset, count) in index_views {
        let mut p = json!({"attributes": {"POSITION": 0}, "mode": 4});
        if opts.indexed || view == usize::MAX {
            let mut acc = json!({"componentType": 5125, "count": count, "type": "SCALAR"});
            if view != usize::MAX {
                acc["bufferView"] = json!(view);
                acc["byteOffset"] = json!(offset);
            }
            accessors.push(acc);
            p["indices"] = json!(accessors.len() - 1);
        }
        if let Some(e) = &primitive_ext {
            p["extensions"] = e.clone();
        }
        primitives.push(p);
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let mut nodes = vec![];
    let mut mesh_node = json!({"mesh": 0});
    if let Some(m) = node_matrix {
        mesh_node["matrix"] = json!(m);
    }
    for k in 0..opts.parents {
        nodes.push(json!({"children": [k + 1]}));
    }
    nodes.push(mesh_node);
    let mut buffer = json!({"byteLength": bin.len()});
    if let Some(uri) = buffer_uri {
        buffer["uri"] = json!(uri);
    }
    let mut buffers = vec![buffer];
    buffers.extend(buffers_extra);
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "heatseek"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": nodes,
        "meshes": [{"primitives": primitives}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": buffers,
    });
    if !used.is_empty() {
        doc["extensionsUsed"] = json!(used);
        doc["extensionsRequired"] = json!(used);
    }
    (doc, bin)
}

/// `(view, byte offset, count)` of `parts` index accessors that split `len`
/// indices (whole triangles) of one u32 view.
fn split_indices(view: usize, parts: usize, len: usize) -> Vec<(usize, usize, usize)> {
    let per_part = (len / 3).div_ceil(parts).max(1) * 3;
    (0..parts)
        .map(|k| {
            let from = (k * per_part).min(len);
            let to = ((k + 1) * per_part).min(len);
            (view, 4 * from, to - from)
        })
        .collect()
}

/// A Draco stream of a triangle mesh (positions #P, indices #T·3): draco's
/// unique id 0 is the position attribute.
fn draco_stream(positions: &[[f32; 3]], indices: &[u32], bits: u8, edgebreaker: bool) -> Vec<u8> {
    use draco_core::{
        DataType, EncoderBuffer, EncoderOptions, FaceIndex, GeometryAttributeType, MeshEncoder,
        PointAttribute, PointIndex,
    };
    let mut mesh = draco_core::Mesh::new();
    let mut position = PointAttribute::new();
    position.init(
        GeometryAttributeType::Position,
        3,
        DataType::Float32,
        false,
        positions.len(),
    );
    for (i, p) in positions.iter().enumerate() {
        position
            .buffer_mut()
            .write(i * 12, &f32_bytes(p.iter().copied()));
    }
    mesh.add_attribute(position);
    let nf = indices.len() / 3;
    mesh.set_num_faces(nf);
    for (f, t) in indices.chunks_exact(3).enumerate() {
        mesh.set_face(
            FaceIndex(f as u32),
            [PointIndex(t[0]), PointIndex(t[1]), PointIndex(t[2])],
        );
    }
    let mut options = EncoderOptions::new();
    if bits > 0 {
        options.set_attribute_quantization(0, bits as i32);
    }
    options.set_encoding_method(if edgebreaker { 1 } else { 0 });
    let mut encoder = MeshEncoder::new();
    encoder.set_mesh(mesh);
    let mut out = EncoderBuffer::new();
    match encoder.encode(&options, &mut out) {
        Ok(()) => out.data().to_vec(),
        Err(_) => Vec::new(),
    }
}

/// A GLB container of a JSON document and a binary chunk.
pub fn glb_container(doc: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json = serde_json::to_vec(doc).unwrap_or_default();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    out
}

/// Binary glTF (`.glb`).
pub fn glb(mesh: &Mesh, opts: &GltfOptions) -> Vec<u8> {
    let (doc, bin) = document(mesh, opts, None);
    glb_container(&doc, &bin)
}

/// `.gltf` JSON with the buffer embedded as a base64 `data:` URI.
pub fn gltf_embedded(mesh: &Mesh, opts: &GltfOptions) -> Vec<u8> {
    let (_, bin) = document(mesh, opts, None);
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let (doc, _) = document(mesh, opts, Some(uri));
    serde_json::to_vec_pretty(&doc).unwrap_or_default()
}

/// `.gltf` JSON referring to an external buffer file `bin_uri`; returns the
/// JSON and the buffer's bytes.
pub fn gltf_external(mesh: &Mesh, opts: &GltfOptions, bin_uri: &str) -> (Vec<u8>, Vec<u8>) {
    let (doc, bin) = document(mesh, opts, Some(bin_uri.to_string()));
    (serde_json::to_vec_pretty(&doc).unwrap_or_default(), bin)
}

/// Determinant of the linear part of a column-major affine 4×4 matrix.
fn determinant3(m: &[f64; 16]) -> f64 {
    let a = |r: usize, c: usize| m[4 * c + r];
    a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1))
        - a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0))
        + a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0))
}

/// Inverse of a column-major affine 4×4 matrix (last row 0 0 0 1).
#[allow(clippy::needless_range_loop)] // matrix indices read best as indices
fn invert_affine(m: &[f64; 16]) -> [f64; 16] {
    // Linear part A (a[r][c] = m[4c + r]) and translation t.
    let a = |r: usize, c: usize| m[4 * c + r];
    let det = determinant3(m);
    let mut inv = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            // Cofactor transpose.
            let (r1, r2) = ((c + 1) % 3, (c + 2) % 3);
            let (c1, c2) = ((r + 1) % 3, (r + 2) % 3);
            inv[r][c] = (a(r1, c1) * a(r2, c2) - a(r1, c2) * a(r2, c1)) / det;
        }
    }
    let t = [m[12], m[13], m[14]];
    let mut out = [0.0; 16];
    for r in 0..3 {
        for c in 0..3 {
            out[4 * c + r] = inv[r][c];
        }
        out[12 + r] = -(inv[r][0] * t[0] + inv[r][1] * t[1] + inv[r][2] * t[2]);
    }
    out[15] = 1.0;
    out
}
