//! The part of a glTF 2.0 document that geometry depends on, and its parsing
//! from a `.gltf` JSON text or a `.glb` container.
//!
//! Only `asset`, `scene(s)`, `nodes`, `meshes`, `accessors`, `bufferViews`,
//! `buffers` and the extension lists are read. Materials, textures, images,
//! animations, cameras and skins are not deserialized at all, so an
//! out-of-spec material or an appearance extension cannot refuse a valid
//! mesh (the `gltf` crate's document model deserializes and validates every
//! part, which is why it is used here for the GLB container only). Every
//! field has the spec's default, unknown fields are ignored; what geometry
//! needs is validated where it is used, with the JSON path in the error.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_json::{Map, Value};

use crate::{Format, Location, MeshError};

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Document {
    pub asset: Option<Asset>,
    pub scene: Option<u64>,
    pub scenes: Vec<Scene>,
    pub nodes: Vec<Node>,
    pub meshes: Vec<Mesh>,
    pub accessors: Vec<Accessor>,
    #[serde(rename = "bufferViews")]
    pub buffer_views: Vec<BufferView>,
    pub buffers: Vec<Buffer>,
    #[serde(rename = "extensionsUsed")]
    pub extensions_used: Vec<String>,
    #[serde(rename = "extensionsRequired")]
    pub extensions_required: Vec<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Asset {
    /// A string by the spec; some 1.0 exporters wrote a number.
    pub version: Option<Value>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Scene {
    /// Optional in the spec: a scene may be empty.
    pub nodes: Vec<u64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Node {
    pub children: Vec<u64>,
    pub mesh: Option<u64>,
    /// Column-major 4×4.
    pub matrix: Option<[f64; 16]>,
    pub translation: Option<[f64; 3]>,
    /// Unit quaternion x, y, z, w.
    pub rotation: Option<[f64; 4]>,
    pub scale: Option<[f64; 3]>,
    pub extensions: Map<String, Value>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Mesh {
    pub primitives: Vec<Primitive>,
}

#[derive(Debug, Deserialize)]
#[serde(default)]
pub(super) struct Primitive {
    /// Semantic → accessor. Application semantics (`_FEATURE_ID_0`) and
    /// any other attribute are kept and simply not read.
    pub attributes: BTreeMap<String, u64>,
    pub indices: Option<u64>,
    pub mode: u64,
    pub extensions: Map<String, Value>,
}

impl Default for Primitive {
    fn default() -> Self {
        Primitive {
            attributes: BTreeMap::new(),
            indices: None,
            mode: 4,
            extensions: Map::new(),
        }
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Accessor {
    #[serde(rename = "bufferView")]
    pub buffer_view: Option<u64>,
    #[serde(rename = "byteOffset")]
    pub byte_offset: u64,
    #[serde(rename = "componentType")]
    pub component_type: u64,
    pub normalized: bool,
    pub count: u64,
    #[serde(rename = "type")]
    pub kind: String,
    pub sparse: Option<Sparse>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Sparse {
    pub count: u64,
    pub indices: SparseIndices,
    pub values: SparseValues,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct SparseIndices {
    #[serde(rename = "bufferView")]
    pub buffer_view: u64,
    #[serde(rename = "byteOffset")]
    pub byte_offset: u64,
    #[serde(rename = "componentType")]
    pub component_type: u64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct SparseValues {
    #[serde(rename = "bufferView")]
    pub buffer_view: u64,
    #[serde(rename = "byteOffset")]
    pub byte_offset: u64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct BufferView {
    pub buffer: u64,
    #[serde(rename = "byteOffset")]
    pub byte_offset: u64,
    #[serde(rename = "byteLength")]
    pub byte_length: u64,
    #[serde(rename = "byteStride")]
    pub byte_stride: Option<u64>,
    pub extensions: Map<String, Value>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct Buffer {
    #[serde(rename = "byteLength")]
    pub byte_length: u64,
    pub uri: Option<String>,
    pub extensions: Map<String, Value>,
}

/// A parsed file: the document and the GLB `BIN` chunk, if any.
pub(super) struct Parsed<'a> {
    pub doc: Document,
    pub bin: Option<&'a [u8]>,
}

/// Splits a GLB container (or takes a `.gltf` text) and deserializes the
/// geometry part of its JSON.
pub(super) fn parse_document(format: Format, bytes: &[u8]) -> Result<Parsed<'_>, MeshError> {
    let (json, bin) = if bytes.starts_with(b"glTF") {
        split_glb(format, bytes)?
    } else if format == Format::Glb && !bytes.trim_ascii_start().starts_with(b"{") {
        return Err(MeshError::malformed(
            format,
            Location::Byte(0),
            if is_base64_glb(bytes) {
                "a GLB file starts with the magic `glTF`; this one is a GLB written out \
                 as base64 text (it starts with `Z2xURg`, the magic in base64): decode \
                 it (`base64 -d`) and send the bytes"
            } else {
                "a GLB file starts with the magic `glTF`"
            },
        ));
    } else {
        (bytes, None)
    };
    let json = json.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(json);
    let mut de = serde_json::Deserializer::from_slice(json);
    match serde_path_to_error::deserialize::<_, Document>(&mut de) {
        Ok(doc) => {
            let version = doc.asset.as_ref().and_then(|a| a.version.clone());
            check_version(format, version)?;
            Ok(Parsed { doc, bin })
        }
        // glTF 1.0 keeps objects keyed by id where 2.0 has arrays, so it
        // usually fails here: say which version it is rather than where
        // the type error was (one more parse, only for a refused file).
        Err(e) => {
            check_version(format, probe_version(json))?;
            Err(json_error(format, e.path().to_string(), e.inner()))
        }
    }
}

/// Whether `bytes` are the base64 text of a GLB, bare or as a data URI
/// (`data:model/gltf-binary;base64,…`): found among real files saved from
/// web pages under a `.glb` name.
pub(crate) fn is_base64_glb(bytes: &[u8]) -> bool {
    let text = bytes.trim_ascii_start();
    let text = match text.strip_prefix(b"data:") {
        Some(uri) => match uri.iter().take(256).position(|&c| c == b',') {
            Some(comma) => &uri[comma + 1..],
            None => return false,
        },
        None => text,
    };
    // "glTF" followed by any byte whose top two bits are clear (the
    // version, 2, is): base64 encodes those 6 × 6 bits as `Z2xURg`.
    text.starts_with(b"Z2xURg")
}

/// The `asset.version` of a document that does not deserialize as 2.0.
fn probe_version(json: &[u8]) -> Option<Value> {
    #[derive(Deserialize)]
    struct Probe {
        asset: Option<ProbeAsset>,
    }
    #[derive(Deserialize)]
    struct ProbeAsset {
        version: Option<Value>,
    }
    serde_json::from_slice::<Probe>(json).ok()?.asset?.version
}

/// glTF 1.0 has another document layout (objects keyed by id instead of
/// arrays); say so instead of a type error deep inside it.
fn check_version(format: Format, version: Option<Value>) -> Result<(), MeshError> {
    let version = version.map(|v| match v {
        Value::String(s) => s,
        other => other.to_string(),
    });
    match version.as_deref() {
        // glTF 1.0 (and drafts before it) are another layout; anything else
        // (2.x, or an out-of-spec empty or missing version) is read as 2.0.
        Some(v) if v.starts_with('0') || v.starts_with('1') => Err(MeshError::Unsupported {
            format,
            feature: format!("glTF version {v} (only glTF 2.0 is read; convert 1.0 files with the Khronos glTF-Pipeline or Blender)"),
        }),
        _ => Ok(()),
    }
}

fn json_error(format: Format, path: String, e: &serde_json::Error) -> MeshError {
    let (line, column) = if e.line() > 0 {
        (Some(e.line()), Some(e.column()))
    } else {
        (None, None)
    };
    // A syntax error is a place in the text, not a value: no path.
    let path = if path == "." || e.is_syntax() || e.is_eof() {
        String::new()
    } else {
        path
    };
    let at = Location::Json { path, line, column };
    // serde_json appends " at line L column C" to its messages; the location
    // says it once.
    let message = e.to_string();
    let message = match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message,
    };
    if e.is_eof() {
        MeshError::truncated(format, at, format!("the JSON ends early: {message}"))
    } else {
        MeshError::malformed(format, at, format!("glTF JSON: {message}"))
    }
}

/// The JSON and BIN chunks of a GLB container (`gltf::binary::Glb`), with
/// the two header checks that gltf 1.4 lacks done first (found by fuzzing:
/// it subtracts 12 from the declared length unchecked, and slices chunk
/// lengths it has not bounded).
fn split_glb(format: Format, bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), MeshError> {
    if bytes.len() < 12 {
        return Err(MeshError::truncated(
            format,
            Location::Byte(bytes.len() as u64),
            "a GLB file needs a 12-byte header",
        ));
    }
    let word =
        |at: usize| u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let version = word(4);
    if version == 1 {
        return Err(MeshError::Unsupported {
            format,
            feature: "GLB version 1 (binary glTF 1.0; only glTF 2.0 is read)".into(),
        });
    }
    let declared = word(8);
    if declared < 12 {
        return Err(MeshError::malformed(
            format,
            Location::Byte(8),
            format!("the GLB header declares a total length of {declared} bytes"),
        ));
    }
    // Some exporters pad files past the declared length, or declare the
    // length before padding: read what the header declares when the file
    // holds it, and say where it ends when it does not.
    if declared as usize > bytes.len() {
        return Err(MeshError::truncated(
            format,
            Location::Byte(bytes.len() as u64),
            format!(
                "the GLB header declares {declared} bytes, the file has {}",
                bytes.len()
            ),
        ));
    }
    let bytes = &bytes[..declared as usize];
    let glb = ::gltf::binary::Glb::from_slice(bytes).map_err(|e| glb_error(format, bytes, e))?;
    // `from_slice` borrows both chunks from `bytes`.
    use std::borrow::Cow;
    let Cow::Borrowed(json) = glb.json else {
        return Err(MeshError::malformed(
            format,
            Location::Byte(12),
            "GLB JSON chunk",
        ));
    };
    let bin = match glb.bin {
        Some(Cow::Borrowed(b)) => Some(b),
        Some(Cow::Owned(_)) => {
            return Err(MeshError::malformed(
                format,
                Location::Byte(12),
                "GLB BIN chunk",
            ))
        }
        None => None,
    };
    Ok((json, bin))
}

fn glb_error(format: Format, bytes: &[u8], e: ::gltf::Error) -> MeshError {
    use ::gltf::binary::Error as B;
    let end = Location::Byte(bytes.len() as u64);
    match e {
        ::gltf::Error::Binary(B::Version(v)) => MeshError::Unsupported {
            format,
            feature: format!("GLB version {v}"),
        },
        ::gltf::Error::Binary(B::Magic(m)) => {
            MeshError::malformed(format, Location::Byte(0), format!("GLB magic {m:?}"))
        }
        ::gltf::Error::Binary(B::Length {
            length,
            length_read,
        }) => MeshError::truncated(
            format,
            end,
            format!("the GLB header declares {length} bytes of chunks, {length_read} follow"),
        ),
        ::gltf::Error::Binary(B::ChunkLength {
            ty,
            length,
            length_read,
        }) => MeshError::truncated(
            format,
            end,
            format!("the GLB {ty:?} chunk declares {length} bytes, {length_read} follow"),
        ),
        ::gltf::Error::Binary(B::ChunkType(ty)) => MeshError::malformed(
            format,
            Location::Byte(12),
            format!("unexpected GLB chunk {ty:?} (the JSON chunk must come first)"),
        ),
        ::gltf::Error::Binary(B::UnknownChunkType(ty)) => MeshError::malformed(
            format,
            Location::Byte(12),
            format!("unknown GLB chunk type {ty:?}"),
        ),
        // The crate reads chunk headers through `std::io::Read`: an I/O
        // error is the file ending inside one.
        ::gltf::Error::Io(e) => MeshError::truncated(format, end, format!("GLB container: {e}")),
        other => MeshError::malformed(format, Location::Byte(0), format!("GLB container: {other}")),
    }
}
