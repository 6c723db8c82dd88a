//! glTF 2.0 (`.gltf` JSON and `.glb` binary) through the `gltf` crate's
//! document model; accessor data is read here, with every offset, stride and
//! count checked against the buffer, so a lying file gives an error instead of
//! a panic or a huge allocation.
//!
//! The default scene (or the first, or every root node when there is no
//! scene) is walked with the node transforms applied; every TRIANGLES,
//! TRIANGLE_STRIP and TRIANGLE_FAN primitive, indexed or not, is merged.
//! Buffers: the GLB `BIN` chunk and `data:` URIs always; external files only
//! when a folder is given (local bulk ingest), only inside that folder.

use std::path::{Component, Path};

use ::gltf as gl;
use base64::Engine as _;
use gl::accessor::{DataType, Dimensions};
use gl::mesh::Mode;

use super::{check_face_count, check_vertex_count};
use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

type Mat4 = [[f64; 4]; 4];

const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

pub fn parse(
    format: Format,
    bytes: &[u8],
    folder: Option<&Path>,
    opts: &LoadOptions,
) -> Result<RawMesh, MeshError> {
    let doc = parse_document(format, bytes)?;
    let mut ctx = Context {
        format,
        doc: &doc,
        folder,
        buffers: vec![None; doc.buffers().len()],
        raw: RawMesh::default(),
        opts,
    };
    // Which nodes to start from.
    let roots: Vec<usize> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().map(|n| n.index()).collect(),
        None => {
            let mut is_child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    is_child[c.index()] = true;
                }
            }
            (0..is_child.len()).filter(|&i| !is_child[i]).collect()
        }
    };
    let nodes: Vec<gl::Node> = doc.nodes().collect();
    let mut visited = vec![false; nodes.len()];
    let mut stack: Vec<(usize, Mat4, usize)> =
        roots.iter().rev().map(|&r| (r, IDENTITY, 1)).collect();
    while let Some((index, parent, depth)) = stack.pop() {
        if depth > opts.max_node_depth {
            return Err(MeshError::NestingTooDeep {
                limit: opts.max_node_depth,
            });
        }
        // glTF requires the node hierarchy to be disjoint trees; a node seen
        // twice is a cycle or a shared child, and would make the walk explode.
        if std::mem::replace(&mut visited[index], true) {
            return Err(MeshError::NestingTooDeep {
                limit: opts.max_node_depth,
            });
        }
        let node = &nodes[index];
        let local = node.transform().matrix().map(|col| col.map(f64::from));
        let world = mul(&parent, &local);
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                ctx.add_primitive(&prim, &world)?;
            }
        }
        for child in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((child.index(), world, depth + 1));
        }
    }
    if doc.nodes().len() == 0 {
        // A document of bare meshes, without nodes: take them as they are.
        for mesh in doc.meshes() {
            for prim in mesh.primitives() {
                ctx.add_primitive(&prim, &IDENTITY)?;
            }
        }
    }
    Ok(ctx.raw)
}

struct Context<'a> {
    format: Format,
    doc: &'a gl::Gltf,
    folder: Option<&'a Path>,
    buffers: Vec<Option<Vec<u8>>>,
    raw: RawMesh,
    opts: &'a LoadOptions,
}

impl Context<'_> {
    fn malformed(&self, msg: impl Into<String>) -> MeshError {
        MeshError::malformed(self.format, Location::Byte(0), msg)
    }

    fn add_primitive(&mut self, prim: &gl::Primitive<'_>, world: &Mat4) -> Result<(), MeshError> {
        let mode = prim.mode();
        if !matches!(
            mode,
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            self.raw.faces_skipped += 1;
            return Ok(());
        }
        let Some(pos) = prim.get(&gl::Semantic::Positions) else {
            return Err(self.malformed("a triangle primitive has no POSITION attribute"));
        };
        if pos.dimensions() != Dimensions::Vec3 {
            return Err(self.malformed("POSITION must be a VEC3 accessor"));
        }
        check_vertex_count((self.raw.vertices.len() + pos.count()) as u64, self.opts)?;
        let positions = self.read_accessor(&pos)?;
        let n = pos.count();
        let base = self.raw.vertices.len();
        for p in positions.chunks_exact(3) {
            let q = transform(world, [p[0], p[1], p[2]]);
            if !q.iter().all(|c| c.is_finite()) && p.iter().all(|c| c.is_finite()) {
                return Err(self.malformed("a node transform is not finite"));
            }
            self.raw.vertices.push(q);
        }
        let indices: Vec<u32> = match prim.indices() {
            Some(acc) => {
                if acc.dimensions() != Dimensions::Scalar
                    || !matches!(
                        acc.data_type(),
                        DataType::U8 | DataType::U16 | DataType::U32
                    )
                {
                    return Err(self.malformed("indices must be unsigned integer scalars"));
                }
                check_face_count(acc.count() as u64 / 3, self.opts)?;
                let values = self.read_accessor(&acc)?;
                let mut out = Vec::with_capacity(values.len());
                for (k, v) in values.into_iter().enumerate() {
                    if v >= n as f64 {
                        return Err(MeshError::IndexOutOfRange {
                            face: self.raw.polygons + k / 3,
                            index: v as i64,
                            vertex_count: n,
                        });
                    }
                    out.push(v as u32);
                }
                out
            }
            None => (0..n as u32).collect(),
        };
        // Triangles of a strip alternate winding; a mirroring transform
        // (negative determinant) flips every triangle's winding.
        let mirror = det3(world) < 0.0;
        let mut tri = |a: u32, b: u32, c: u32| {
            let (a, b, c) = (base as u32 + a, base as u32 + b, base as u32 + c);
            if mirror {
                self.raw.push_polygon(&[a, c, b]);
            } else {
                self.raw.push_polygon(&[a, b, c]);
            }
        };
        match mode {
            Mode::Triangles => {
                for t in indices.chunks_exact(3) {
                    tri(t[0], t[1], t[2]);
                }
            }
            Mode::TriangleStrip => {
                for i in 0..indices.len().saturating_sub(2) {
                    if i % 2 == 0 {
                        tri(indices[i], indices[i + 1], indices[i + 2]);
                    } else {
                        tri(indices[i + 1], indices[i], indices[i + 2]);
                    }
                }
            }
            _ => {
                for i in 1..indices.len().saturating_sub(1) {
                    tri(indices[0], indices[i], indices[i + 1]);
                }
            }
        }
        check_face_count(self.raw.faces.len() as u64, self.opts)?;
        Ok(())
    }

    /// Reads every component of an accessor as f64, bounds-checked.
    fn read_accessor(&mut self, acc: &gl::Accessor<'_>) -> Result<Vec<f64>, MeshError> {
        if acc.sparse().is_some() {
            return Err(MeshError::Unsupported {
                format: self.format,
                feature: "sparse accessors".into(),
            });
        }
        let Some(view) = acc.view() else {
            return Err(self.malformed("an accessor without a buffer view"));
        };
        let comp = match acc.data_type() {
            DataType::I8 | DataType::U8 => 1,
            DataType::I16 | DataType::U16 => 2,
            DataType::U32 | DataType::F32 => 4,
        };
        let dims = acc.dimensions().multiplicity();
        let elem = comp * dims;
        let stride = view.stride().unwrap_or(elem);
        if stride < elem {
            return Err(self.malformed("a buffer view's stride is smaller than its element"));
        }
        let count = acc.count();
        let format = self.format;
        let data = self.buffer(view.buffer().index())?;
        let view_end = view.offset().checked_add(view.length());
        if view_end.is_none_or(|e| e > data.len()) {
            return Err(MeshError::truncated(
                format,
                Location::Byte(data.len() as u64),
                "a buffer view reaches past the end of its buffer",
            ));
        }
        let start = view.offset().saturating_add(acc.offset());
        if count > 0 {
            let last_end = (count - 1)
                .checked_mul(stride)
                .and_then(|x| x.checked_add(start))
                .and_then(|x| x.checked_add(elem));
            if last_end.is_none_or(|e| e > view.offset() + view.length()) {
                return Err(MeshError::truncated(
                    format,
                    Location::Byte(start as u64),
                    "an accessor reaches past the end of its buffer view",
                ));
            }
        }
        let normalized = acc.normalized();
        let ty = acc.data_type();
        let mut out = Vec::with_capacity(count * dims);
        for i in 0..count {
            let at = start + i * stride;
            for k in 0..dims {
                let b = &data[at + k * comp..at + (k + 1) * comp];
                out.push(component(ty, b, normalized));
            }
        }
        Ok(out)
    }

    /// The bytes of buffer `index`, loaded on first use.
    fn buffer(&mut self, index: usize) -> Result<&[u8], MeshError> {
        if self.buffers[index].is_none() {
            let buffer = self
                .doc
                .buffers()
                .nth(index)
                .ok_or_else(|| self.malformed("missing buffer"))?;
            let data =
                match buffer.source() {
                    gl::buffer::Source::Bin => self.doc.blob.clone().ok_or_else(|| {
                        self.malformed("a buffer refers to a missing GLB BIN chunk")
                    })?,
                    gl::buffer::Source::Uri(uri) => self.load_uri(uri)?,
                };
            if data.len() < buffer.length() {
                return Err(MeshError::truncated(
                    self.format,
                    Location::Byte(data.len() as u64),
                    format!(
                        "buffer {index} holds {} bytes, its byteLength says {}",
                        data.len(),
                        buffer.length()
                    ),
                ));
            }
            self.buffers[index] = Some(data);
        }
        Ok(self.buffers[index].as_deref().unwrap_or(&[]))
    }

    fn load_uri(&self, uri: &str) -> Result<Vec<u8>, MeshError> {
        if let Some(rest) = uri.strip_prefix("data:") {
            let Some((meta, payload)) = rest.split_once(',') else {
                return Err(self.malformed("a data: URI without a comma"));
            };
            return if meta.ends_with(";base64") {
                base64::engine::general_purpose::STANDARD
                    .decode(payload.trim())
                    .map_err(|e| self.malformed(format!("a data: URI is not valid base64: {e}")))
            } else {
                Ok(percent_encoding::percent_decode_str(payload).collect())
            };
        }
        let Some(folder) = self.folder else {
            return Err(MeshError::ExternalReference {
                uri: uri.chars().take(200).collect(),
                reason: "uploaded models must embed their buffers (GLB, or data: URIs); external files are never read".into(),
            });
        };
        read_external(uri, folder)
    }
}

/// Reads the external file a glTF `uri` names, only if it is a relative path
/// that stays inside `folder` (no `..`, no absolute paths or schemes, no
/// symbolic link leading out).
fn read_external(uri: &str, folder: &Path) -> Result<Vec<u8>, MeshError> {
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
    let malformed = |m: String| MeshError::malformed(Format::Gltf, Location::Byte(0), m);
    let mut doc: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|e| malformed(format!("glTF JSON: {e}")))?;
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
    serde_json::to_vec(&doc).map_err(|e| malformed(format!("glTF JSON: {e}")))
}

fn component(ty: DataType, b: &[u8], normalized: bool) -> f64 {
    // KHR_mesh_quantization allows integer positions; `normalized` maps them
    // to [-1, 1] or [0, 1] as the spec says.
    match ty {
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::U16 => {
            let v = u16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                v / 65535.0
            } else {
                v
            }
        }
        DataType::I16 => {
            let v = i16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        DataType::U8 => {
            let v = b[0] as f64;
            if normalized {
                v / 255.0
            } else {
                v
            }
        }
        DataType::I8 => {
            let v = b[0] as i8 as f64;
            if normalized {
                (v / 127.0).max(-1.0)
            } else {
                v
            }
        }
    }
}

/// `a · b` for column-major 4×4 matrices (`m[col][row]`, as glTF stores them).
fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut out = [[0.0; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, x) in col.iter_mut().enumerate() {
            *x = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

fn transform(m: &Mat4, p: [f64; 3]) -> [f64; 3] {
    let mut q = [0.0; 3];
    for (r, qr) in q.iter_mut().enumerate() {
        *qr = m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r];
    }
    q
}

fn det3(m: &Mat4) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[2][1] * m[1][2])
        - m[1][0] * (m[0][1] * m[2][2] - m[2][1] * m[0][2])
        + m[2][0] * (m[0][1] * m[1][2] - m[1][1] * m[0][2])
}

/// `gltf::Gltf::from_slice`, with one check moved before the crate's own
/// validation: gltf-json 1.4 indexes the POSITION accessor of every primitive
/// before it has checked that the index exists, and panics on a file where it
/// does not (found by fuzzing).
///
/// Likewise the GLB header: gltf 1.4 subtracts 12 from its declared length
/// without checking it first (an overflow panic, also found by fuzzing).
fn parse_document(format: Format, bytes: &[u8]) -> Result<gl::Gltf, MeshError> {
    if bytes.starts_with(b"glTF") {
        if bytes.len() < 12 {
            return Err(MeshError::truncated(
                format,
                Location::Byte(bytes.len() as u64),
                "a GLB file needs a 12-byte header",
            ));
        }
        let declared = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        if declared < 12 {
            return Err(MeshError::malformed(
                format,
                Location::Byte(8),
                format!("the GLB header declares a total length of {declared} bytes"),
            ));
        }
    }
    let raw = gl::Gltf::from_slice_without_validation(bytes).map_err(|e| gltf_error(format, e))?;
    let root = raw.document.as_json();
    for mesh in &root.meshes {
        for prim in &mesh.primitives {
            for index in prim.attributes.values() {
                if index.value() >= root.accessors.len() {
                    return Err(MeshError::malformed(
                        format,
                        Location::Byte(0),
                        format!(
                            "a primitive refers to accessor {}, which does not exist",
                            index.value()
                        ),
                    ));
                }
            }
        }
    }
    let document =
        gl::Document::from_json(raw.document.into_json()).map_err(|e| gltf_error(format, e))?;
    Ok(gl::Gltf {
        document,
        blob: raw.blob,
    })
}

fn gltf_error(format: Format, e: gl::Error) -> MeshError {
    match e {
        gl::Error::Io(e) => MeshError::malformed(format, Location::Byte(0), e.to_string()),
        other => MeshError::malformed(format, Location::Byte(0), other.to_string()),
    }
}
