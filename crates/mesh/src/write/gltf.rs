//! glTF 2.0 writers: GLB, `.gltf` with an embedded `data:` buffer, and `.gltf`
//! with an external `.bin`.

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
}

impl Default for GltfOptions {
    fn default() -> Self {
        GltfOptions {
            matrix: None,
            indexed: true,
            parents: 0,
        }
    }
}

/// The JSON document and the binary buffer (4-byte aligned) of `mesh`.
fn document(mesh: &Mesh, opts: &GltfOptions, buffer_uri: Option<String>) -> (Value, Vec<u8>) {
    let inverse = opts.matrix.map(|m| invert_affine(&m));
    let place = |p: [f64; 3]| -> [f32; 3] {
        let q = match &inverse {
            Some(m) => {
                [0, 1, 2].map(|r| m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r])
            }
            None => p,
        };
        q.map(|c| c as f32)
    };
    // glTF renders a mirroring node (negative determinant) with reversed
    // winding, so its stored triangles are wound the other way round.
    let mirrored = opts.matrix.is_some_and(|m| determinant3(&m) < 0.0);
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|&[a, b, c]| if mirrored { [a, c, b] } else { [a, b, c] })
        .collect();
    let positions: Vec<[f32; 3]> = if opts.indexed {
        mesh.vertices.iter().map(|&p| place(p)).collect()
    } else {
        faces
            .iter()
            .flat_map(|f| f.map(|i| place(mesh.vertices[i as usize])))
            .collect()
    };
    let mut bin = Vec::new();
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in &positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
            bin.extend_from_slice(&p[k].to_le_bytes());
        }
    }
    let pos_len = bin.len();
    let mut views =
        vec![json!({"buffer": 0, "byteOffset": 0, "byteLength": pos_len, "target": 34962})];
    let mut accessors = vec![json!({
        "bufferView": 0, "componentType": 5126, "count": positions.len(), "type": "VEC3",
        "min": lo, "max": hi
    })];
    let mut primitive = json!({"attributes": {"POSITION": 0}, "mode": 4});
    if opts.indexed {
        for f in &faces {
            for &i in f {
                bin.extend_from_slice(&i.to_le_bytes());
            }
        }
        views.push(json!({"buffer": 0, "byteOffset": pos_len, "byteLength": bin.len() - pos_len, "target": 34963}));
        accessors.push(json!({"bufferView": 1, "componentType": 5125, "count": 3 * mesh.faces.len(), "type": "SCALAR"}));
        primitive["indices"] = json!(1);
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let mut nodes = vec![];
    let mut mesh_node = json!({"mesh": 0});
    if let Some(m) = opts.matrix {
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
    let doc = json!({
        "asset": {"version": "2.0", "generator": "heatseek"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": nodes,
        "meshes": [{"primitives": [primitive]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [buffer],
    });
    (doc, bin)
}

/// A GLB container of a JSON document and a binary chunk.
pub fn glb_container(doc: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json = serde_json::to_vec(doc).unwrap_or_default();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    let mut bin = bin.to_vec();
    while bin.len() % 4 != 0 {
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
