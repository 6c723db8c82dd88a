//! `EXT_meshopt_compression` (and its ratified twin `KHR_meshopt_compression`):
//! a buffer view whose bytes are a meshoptimizer stream in another buffer.
//! Decoding (the `meshopt` crate, meshoptimizer's decoders, which are safe
//! on untrusted input) gives the view's bytes; filters then turn octahedral,
//! quaternion, exponential or colour encodings back into plain components.
//!
//! meshoptimizer's C++ asserts on a stride or count it does not expect (an
//! abort, which no `catch_unwind` stops), so every parameter is checked
//! here against what the decoders accept before one is called.

use serde_json::{Map, Value};

use super::document::{Buffer, BufferView};

const NAMES: [&str; 2] = ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// The compression extension of a view, if it has one.
pub(super) fn extension(view: &BufferView) -> Option<(&'static str, &Map<String, Value>)> {
    NAMES.iter().find_map(|&n| {
        view.extensions
            .get(n)
            .and_then(Value::as_object)
            .map(|o| (n, o))
    })
}

/// Whether a buffer is a placeholder that only compressed views refer to
/// (its data exists only decompressed).
pub(super) fn is_fallback(buffer: &Buffer) -> bool {
    NAMES.iter().any(|&n| {
        buffer
            .extensions
            .get(n)
            .and_then(|e| e.get("fallback"))
            .and_then(Value::as_bool)
            == Some(true)
    })
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Mode {
    Attributes,
    Triangles,
    Indices,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Filter {
    None,
    Octahedral,
    Quaternion,
    Exponential,
    Color,
}

/// The extension's fields.
#[derive(Debug, Clone)]
pub(super) struct Params {
    pub buffer: u64,
    pub offset: u64,
    pub length: u64,
    pub stride: u64,
    pub count: u64,
    pub mode: Mode,
    pub filter: Filter,
}

impl Params {
    pub fn parse(ext: &Map<String, Value>) -> Result<Params, String> {
        let int = |key: &str, default: Option<u64>| -> Result<u64, String> {
            match ext.get(key) {
                Some(v) => v
                    .as_u64()
                    .ok_or_else(|| format!("{key} is not a non-negative integer")),
                None => default.ok_or_else(|| format!("{key} is missing")),
            }
        };
        let mode = match ext.get("mode").and_then(Value::as_str) {
            Some("ATTRIBUTES") => Mode::Attributes,
            Some("TRIANGLES") => Mode::Triangles,
            Some("INDICES") => Mode::Indices,
            other => return Err(format!("unknown mode {other:?}")),
        };
        let filter = match ext.get("filter").and_then(Value::as_str) {
            None | Some("NONE") => Filter::None,
            Some("OCTAHEDRAL") => Filter::Octahedral,
            Some("QUATERNION") => Filter::Quaternion,
            Some("EXPONENTIAL") => Filter::Exponential,
            Some("COLOR") => Filter::Color,
            Some(other) => return Err(format!("unknown filter {other:?}")),
        };
        let p = Params {
            buffer: int("buffer", None)?,
            offset: int("byteOffset", Some(0))?,
            length: int("byteLength", None)?,
            stride: int("byteStride", None)?,
            count: int("count", None)?,
            mode,
            filter,
        };
        p.check()?;
        Ok(p)
    }

    /// What the decoders accept (each would assert otherwise).
    fn check(&self) -> Result<(), String> {
        let s = self.stride;
        match self.mode {
            Mode::Attributes => {
                if s == 0 || s > 256 || !s.is_multiple_of(4) {
                    return Err(format!(
                        "byteStride {s}: attribute streams need a multiple of 4 up to 256"
                    ));
                }
                let ok = match self.filter {
                    Filter::None => true,
                    Filter::Octahedral | Filter::Color => s == 4 || s == 8,
                    Filter::Quaternion => s == 8,
                    Filter::Exponential => s.is_multiple_of(4),
                };
                if !ok {
                    return Err(format!(
                        "byteStride {s} does not suit filter {:?}",
                        self.filter
                    ));
                }
            }
            Mode::Triangles | Mode::Indices => {
                if s != 2 && s != 4 {
                    return Err(format!("byteStride {s}: index streams need 2 or 4"));
                }
                if self.filter != Filter::None {
                    return Err("index streams take no filter".into());
                }
                if self.mode == Mode::Triangles && !self.count.is_multiple_of(3) {
                    return Err(format!(
                        "count {} of a TRIANGLES stream is not a multiple of 3",
                        self.count
                    ));
                }
            }
        }
        Ok(())
    }

    /// Bytes the decoded view holds.
    pub fn output_len(&self) -> u64 {
        self.count.saturating_mul(self.stride)
    }

    /// The compressed bytes in `buffer`, if they lie inside it.
    pub fn source<'b>(&self, buffer: &'b [u8]) -> Option<&'b [u8]> {
        let start = usize::try_from(self.offset).ok()?;
        let end = start.checked_add(usize::try_from(self.length).ok()?)?;
        buffer.get(start..end)
    }
}

/// Decodes one stream; the result is `count × stride` bytes.
pub(super) fn decode(p: &Params, src: &[u8]) -> Result<Vec<u8>, String> {
    let count = usize::try_from(p.count).map_err(|_| "count too large".to_string())?;
    let stride = p.stride as usize;
    let mut out = vec![0u8; count * stride];
    // SAFETY: `out` holds count × stride bytes, as each decoder writes; the
    // source is a valid slice; strides and counts were checked against the
    // decoders' preconditions in `Params::check`.
    let rc = unsafe {
        match p.mode {
            Mode::Attributes => ::meshopt::ffi::meshopt_decodeVertexBuffer(
                out.as_mut_ptr().cast(),
                count,
                stride,
                src.as_ptr(),
                src.len(),
            ),
            Mode::Triangles => ::meshopt::ffi::meshopt_decodeIndexBuffer(
                out.as_mut_ptr().cast(),
                count,
                stride,
                src.as_ptr(),
                src.len(),
            ),
            Mode::Indices => ::meshopt::ffi::meshopt_decodeIndexSequence(
                out.as_mut_ptr().cast(),
                count,
                stride,
                src.as_ptr(),
                src.len(),
            ),
        }
    };
    if rc != 0 {
        return Err(format!(
            "the compressed {:?} stream does not decode (meshoptimizer error {rc})",
            p.mode
        ));
    }
    // SAFETY: as above; each filter rewrites count elements of `stride`
    // bytes in place, and the stride suits the filter (`Params::check`).
    unsafe {
        let ptr = out.as_mut_ptr().cast();
        match p.filter {
            Filter::None => {}
            Filter::Octahedral => ::meshopt::ffi::meshopt_decodeFilterOct(ptr, count, stride),
            Filter::Quaternion => ::meshopt::ffi::meshopt_decodeFilterQuat(ptr, count, stride),
            Filter::Exponential => ::meshopt::ffi::meshopt_decodeFilterExp(ptr, count, stride),
            Filter::Color => ::meshopt::ffi::meshopt_decodeFilterColor(ptr, count, stride),
        }
    }
    Ok(out)
}
