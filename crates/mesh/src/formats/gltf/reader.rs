//! Data behind a glTF document: buffers (loaded on first use), buffer views
//! (sliced, or decompressed by `EXT_meshopt_compression`), accessors (read
//! once each and cached, so that primitives and instances sharing one read
//! it once), and Draco streams.
//!
//! Every index the document holds is checked before it is followed, every
//! offset and length against the bytes behind it, and every count against
//! the load limits before anything is allocated for it.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;

use base64::Engine as _;
use serde_json::Value;

use super::accessor::{read_accessor, Values};
use super::document::{Accessor, Document};
use super::{draco, embed, meshopt};
use crate::{Format, LoadOptions, Location, MeshError};

pub(super) struct Reader<'a> {
    pub format: Format,
    doc: &'a Document,
    bin: Option<&'a [u8]>,
    folder: Option<&'a Path>,
    opts: &'a LoadOptions,
    /// Required extensions that are neither decoded nor about appearance.
    ignored: Vec<String>,
    buffers: Vec<Option<Cow<'a, [u8]>>>,
    decoded_views: HashMap<u64, Vec<u8>>,
    /// Bytes produced by meshopt decompression so far (bounded).
    decoded_bytes: u64,
    accessors: HashMap<u64, Rc<Values>>,
    index_lists: HashMap<u64, Rc<Vec<u32>>>,
    /// Draco streams by (buffer view, POSITION id): an instanced mesh is
    /// decoded once.
    draco: HashMap<(u64, u64), Rc<draco::Decoded>>,
}

impl<'a> Reader<'a> {
    pub fn new(
        format: Format,
        doc: &'a Document,
        bin: Option<&'a [u8]>,
        folder: Option<&'a Path>,
        opts: &'a LoadOptions,
        ignored: Vec<String>,
    ) -> Self {
        Reader {
            format,
            doc,
            bin,
            folder,
            opts,
            ignored,
            buffers: vec![None; doc.buffers.len()],
            decoded_views: HashMap::new(),
            decoded_bytes: 0,
            accessors: HashMap::new(),
            index_lists: HashMap::new(),
            draco: HashMap::new(),
        }
    }

    pub fn malformed(&self, path: impl Into<String>, msg: impl Into<String>) -> MeshError {
        MeshError::malformed(self.format, Location::json(path), msg)
    }

    /// Where geometry data is missing: names the required extensions that
    /// were not read, which probably hold it.
    fn missing_data(&self, path: String, what: String) -> MeshError {
        if self.ignored.is_empty() {
            self.malformed(path, what)
        } else {
            MeshError::Unsupported {
                format: self.format,
                feature: format!(
                    "required extension {} ({what}; the data is probably in that extension, which heatseek does not read)",
                    self.ignored.join(", ")
                ),
            }
        }
    }

    /// Most bytes meshopt decompression may produce for one file: as much as
    /// an uncompressed file at the vertex and face limits could hold
    /// (64 bytes of attributes per vertex, 4 per index).
    fn decode_budget(&self) -> u64 {
        (self.opts.max_vertices as u64)
            .saturating_mul(64)
            .saturating_add((self.opts.max_faces as u64).saturating_mul(12))
    }

    fn ensure_buffer(&mut self, b: u64, path: &str) -> Result<(), MeshError> {
        let doc = self.doc;
        let Some(buffer) = doc.buffers.get(b as usize) else {
            return Err(self.malformed(
                path,
                format!(
                    "names buffer {b}, but there are {} buffers",
                    doc.buffers.len()
                ),
            ));
        };
        if self.buffers[b as usize].is_some() {
            return Ok(());
        }
        let bpath = format!("buffers[{b}]");
        let data: Cow<'a, [u8]> = match &buffer.uri {
            None if b == 0 && self.bin.is_some() => Cow::Borrowed(self.bin.unwrap_or_default()),
            None => {
                let what = if meshopt::is_fallback(buffer) {
                    "a meshopt fallback buffer, which holds no data, is read without compression"
                        .to_string()
                } else if self.format == Format::Glb && b == 0 {
                    "the buffer refers to the GLB BIN chunk, which the file lacks".to_string()
                } else {
                    "the buffer has no uri, so no data".to_string()
                };
                return Err(self.missing_data(bpath, what));
            }
            Some(uri) => Cow::Owned(self.load_uri(uri, &bpath)?),
        };
        if (data.len() as u64) < buffer.byte_length {
            return Err(MeshError::truncated(
                self.format,
                Location::json(format!("{bpath}.byteLength")),
                format!(
                    "buffer {b} holds {} bytes, its byteLength says {}",
                    data.len(),
                    buffer.byte_length
                ),
            ));
        }
        self.buffers[b as usize] = Some(data);
        Ok(())
    }

    fn load_uri(&self, uri: &str, path: &str) -> Result<Vec<u8>, MeshError> {
        if let Some(rest) = uri.strip_prefix("data:") {
            let Some((meta, payload)) = rest.split_once(',') else {
                return Err(self.malformed(format!("{path}.uri"), "a data: URI without a comma"));
            };
            return if meta.ends_with(";base64") {
                base64::engine::general_purpose::STANDARD
                    .decode(payload.trim())
                    .map_err(|e| {
                        self.malformed(
                            format!("{path}.uri"),
                            format!("a data: URI is not valid base64: {e}"),
                        )
                    })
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
        embed::read_external(uri, folder)
    }

    /// Makes buffer view `v` readable (its buffer loaded, or its meshopt
    /// stream decoded); `path` is where the reference came from.
    fn ensure_view(&mut self, v: u64, path: &str) -> Result<(), MeshError> {
        let doc = self.doc;
        let Some(view) = doc.buffer_views.get(v as usize) else {
            return Err(self.malformed(
                path,
                format!(
                    "names bufferView {v}, but there are {} buffer views",
                    doc.buffer_views.len()
                ),
            ));
        };
        if self.decoded_views.contains_key(&v) {
            return Ok(());
        }
        let vpath = format!("bufferViews[{v}]");
        if let Some((name, ext)) = meshopt::extension(view) {
            let epath = format!("{vpath}.extensions.{name}");
            let params = meshopt::Params::parse(ext).map_err(|m| self.malformed(&epath, m))?;
            let out_len = params.output_len();
            if self.decoded_bytes.saturating_add(out_len) > self.decode_budget() {
                return Err(MeshError::TooManyVertices {
                    count: params.count,
                    limit: self.opts.max_vertices,
                });
            }
            self.ensure_buffer(params.buffer, &format!("{epath}.buffer"))?;
            let data = self.buffers[params.buffer as usize]
                .as_deref()
                .unwrap_or_default();
            let src = params.source(data).ok_or_else(|| {
                MeshError::truncated(
                    self.format,
                    Location::json(format!("{epath}.byteLength")),
                    format!(
                        "the compressed stream reaches past the end of buffer {} ({} bytes)",
                        params.buffer,
                        data.len()
                    ),
                )
            })?;
            let decoded = meshopt::decode(&params, src).map_err(|m| self.malformed(&epath, m))?;
            self.decoded_bytes += out_len;
            self.decoded_views.insert(v, decoded);
            return Ok(());
        }
        self.ensure_buffer(view.buffer, &format!("{vpath}.buffer"))?;
        let len = self.buffers[view.buffer as usize]
            .as_deref()
            .map_or(0, <[u8]>::len) as u64;
        let end = view.byte_offset.checked_add(view.byte_length);
        if end.is_none_or(|e| e > len) {
            return Err(MeshError::truncated(
                self.format,
                Location::json(vpath),
                format!(
                    "the buffer view reaches past the end of buffer {} ({len} bytes)",
                    view.buffer
                ),
            ));
        }
        Ok(())
    }

    /// The bytes of a view made readable by [`Self::ensure_view`].
    fn view_bytes(&self, v: u64) -> &[u8] {
        if let Some(d) = self.decoded_views.get(&v) {
            return d;
        }
        let Some(view) = self.doc.buffer_views.get(v as usize) else {
            return &[];
        };
        let Some(Some(data)) = self.buffers.get(view.buffer as usize) else {
            return &[];
        };
        let start = view.byte_offset as usize;
        data.get(start..start + view.byte_length as usize)
            .unwrap_or_default()
    }

    fn accessor_json(&self, a: u64, path: &str) -> Result<&'a Accessor, MeshError> {
        let doc = self.doc;
        doc.accessors.get(a as usize).ok_or_else(|| {
            self.malformed(
                path,
                format!(
                    "names accessor {a}, but there are {} accessors",
                    doc.accessors.len()
                ),
            )
        })
    }

    /// Reads accessor `a` (referenced at `path`) as f64 components, dense
    /// and sparse parts applied; cached.
    pub fn accessor(&mut self, a: u64, path: &str) -> Result<Rc<Values>, MeshError> {
        if let Some(v) = self.accessors.get(&a) {
            return Ok(v.clone());
        }
        let acc = self.accessor_json(a, path)?;
        // Vertex data: at most the vertex limit of elements (instance
        // transforms are bounded the same way).
        if acc.count > self.opts.max_vertices as u64 {
            return Err(MeshError::TooManyVertices {
                count: acc.count,
                limit: self.opts.max_vertices,
            });
        }
        let values = self.read(a, acc)?;
        let rc = Rc::new(values);
        self.accessors.insert(a, rc.clone());
        Ok(rc)
    }

    /// Reads an index accessor: unsigned integer scalars; cached.
    pub fn indices(&mut self, a: u64, path: &str) -> Result<Rc<Vec<u32>>, MeshError> {
        if let Some(v) = self.index_lists.get(&a) {
            return Ok(v.clone());
        }
        let acc = self.accessor_json(a, path)?;
        if acc.kind != "SCALAR" || !matches!(acc.component_type, 5121 | 5123 | 5125) {
            return Err(self.malformed(
                format!("accessors[{a}]"),
                "indices must be unsigned integer scalars (UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT)",
            ));
        }
        // A strip of n indices makes n - 2 triangles, a list n / 3.
        if acc.count > (self.opts.max_faces as u64).saturating_mul(3) {
            return Err(MeshError::TooManyFaces {
                count: acc.count / 3,
                limit: self.opts.max_faces,
            });
        }
        let values = self.read(a, acc)?;
        let list: Vec<u32> = values.values.iter().map(|&v| v as u32).collect();
        let rc = Rc::new(list);
        self.index_lists.insert(a, rc.clone());
        Ok(rc)
    }

    fn read(&mut self, a: u64, acc: &'a Accessor) -> Result<Values, MeshError> {
        let apath = format!("accessors[{a}]");
        if let Some(v) = acc.buffer_view {
            self.ensure_view(v, &format!("{apath}.bufferView"))?;
        } else if acc.sparse.is_none() && !self.ignored.is_empty() {
            // No data and no sparse substitution: zeros by the spec, unless
            // an extension we do not read was meant to fill it in.
            return Err(self.missing_data(apath, "an accessor without a buffer view".into()));
        }
        if let Some(s) = &acc.sparse {
            self.ensure_view(
                s.indices.buffer_view,
                &format!("{apath}.sparse.indices.bufferView"),
            )?;
            self.ensure_view(
                s.values.buffer_view,
                &format!("{apath}.sparse.values.bufferView"),
            )?;
        }
        let doc = self.doc;
        read_accessor(self.format, a, acc, &|v| {
            let stride = doc
                .buffer_views
                .get(v as usize)
                .and_then(|view| view.byte_stride);
            (self.view_bytes(v), stride)
        })
    }

    /// Decodes the Draco stream of a primitive's
    /// `KHR_draco_mesh_compression` extension (`ext`, at `path`); cached.
    pub fn draco(&mut self, ext: &Value, path: &str) -> Result<Rc<draco::Decoded>, MeshError> {
        let Some(view) = ext.get("bufferView").and_then(Value::as_u64) else {
            return Err(self.malformed(format!("{path}.bufferView"), "missing or not an index"));
        };
        let Some(position) = ext
            .get("attributes")
            .and_then(|a| a.get("POSITION"))
            .and_then(Value::as_u64)
        else {
            return Err(self.malformed(
                format!("{path}.attributes.POSITION"),
                "the Draco extension names no POSITION attribute",
            ));
        };
        if let Some(d) = self.draco.get(&(view, position)) {
            return Ok(d.clone());
        }
        self.ensure_view(view, &format!("{path}.bufferView"))?;
        let bytes = self.view_bytes(view);
        let decoded = Rc::new(draco::decode(
            self.format,
            bytes,
            position,
            self.opts,
            path,
        )?);
        self.draco.insert((view, position), decoded.clone());
        Ok(decoded)
    }
}
