//! Formats and their detection.

use std::fmt;
use std::str::FromStr;

use crate::MeshError;

/// A supported input format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Obj,
    /// glTF 2.0 JSON (`.gltf`), buffers embedded as `data:` URIs or external.
    Gltf,
    /// glTF 2.0 binary container (`.glb`).
    Glb,
    Off,
    Ply,
    Stl,
}

impl Format {
    pub const ALL: [Format; 6] = [
        Format::Obj,
        Format::Gltf,
        Format::Glb,
        Format::Off,
        Format::Ply,
        Format::Stl,
    ];

    /// The lower-case name used in file extensions and in `?format=`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Obj => "obj",
            Format::Gltf => "gltf",
            Format::Glb => "glb",
            Format::Off => "off",
            Format::Ply => "ply",
            Format::Stl => "stl",
        }
    }

    /// The media type to serve an original upload with.
    pub fn content_type(self) -> &'static str {
        match self {
            Format::Obj => "model/obj",
            Format::Gltf => "model/gltf+json",
            Format::Glb => "model/gltf-binary",
            Format::Off => "model/off",
            Format::Ply => "model/ply",
            Format::Stl => "model/stl",
        }
    }

    /// The format a media type names, if any (`model/stl`, `application/sla`, …).
    pub fn from_content_type(content_type: &str) -> Option<Format> {
        let essence = content_type.split(';').next()?.trim().to_ascii_lowercase();
        Some(match essence.as_str() {
            "model/obj" | "text/x-obj" | "application/x-tgif" => Format::Obj,
            "model/gltf+json" => Format::Gltf,
            "model/gltf-binary" => Format::Glb,
            "model/off" | "application/x-off" => Format::Off,
            "model/ply" | "application/x-ply" | "text/x-ply" => Format::Ply,
            "model/stl"
            | "model/x.stl-binary"
            | "model/x.stl-ascii"
            | "application/sla"
            | "application/vnd.ms-pki.stl" => Format::Stl,
            _ => return None,
        })
    }

    /// The format of a file name's extension (case-insensitive), if any.
    pub fn from_file_name(name: &str) -> Option<Format> {
        let ext = name.rsplit_once('.')?.1;
        ext.parse().ok()
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Format::Obj => "OBJ",
            Format::Gltf => "glTF",
            Format::Glb => "GLB",
            Format::Off => "OFF",
            Format::Ply => "PLY",
            Format::Stl => "STL",
        })
    }
}

impl FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase();
        Format::ALL
            .into_iter()
            .find(|f| f.name() == lower)
            .ok_or_else(|| {
                format!("unknown format {s:?} (expected one of obj, gltf, glb, off, ply, stl)")
            })
    }
}

/// Chooses the format of an input: an explicit format wins, then the file name
/// extension, then the content's magic bytes ([`sniff`]).
pub fn detect_format(
    explicit: Option<Format>,
    name: Option<&str>,
    bytes: &[u8],
) -> Result<Format, MeshError> {
    if let Some(f) = explicit {
        return Ok(f);
    }
    if let Some(f) = name.and_then(Format::from_file_name) {
        return Ok(f);
    }
    sniff(bytes).ok_or_else(|| MeshError::UnknownFormat {
        name: name.unwrap_or("<upload>").to_string(),
        reason: "no known extension, and the content matches none of OBJ, glTF, GLB, OFF, PLY, STL"
            .into(),
    })
}

/// Guesses a format from content alone.
pub fn sniff(bytes: &[u8]) -> Option<Format> {
    // A GLB written out as base64 is still a GLB, so that its error can
    // say what it is.
    if bytes.starts_with(b"glTF") || crate::formats::gltf::is_base64_glb(bytes) {
        return Some(Format::Glb);
    }
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        if 84 + 50 * n == bytes.len() as u64 {
            return Some(Format::Stl);
        }
    }
    let text = skip_bom_and_space(bytes);
    if text.starts_with(b"ply") && matches!(text.get(3), Some(b'\n' | b'\r')) {
        return Some(Format::Ply);
    }
    if text.starts_with(b"{") {
        return Some(Format::Gltf);
    }
    if text.starts_with(b"solid") {
        return Some(Format::Stl);
    }
    let first_word: Vec<u8> = text
        .iter()
        .take_while(|c| !c.is_ascii_whitespace())
        .copied()
        .collect();
    let off_headers: [&[u8]; 7] = [
        b"OFF", b"COFF", b"NOFF", b"CNOFF", b"STOFF", b"STCOFF", b"4OFF",
    ];
    let (head, _) = crate::formats::off::split_glued_header(&first_word);
    if off_headers.contains(&head) {
        return Some(Format::Off);
    }
    // OBJ has no magic: look for its statements on the first lines that are
    // not comments.
    let head = &bytes[..bytes.len().min(4096)];
    let obj_words: [&[u8]; 10] = [
        b"v", b"vn", b"vt", b"f", b"o", b"g", b"s", b"mtllib", b"usemtl", b"vp",
    ];
    let mut saw_statement = false;
    for line in head.split(|&c| c == b'\n') {
        let line = skip_bom_and_space(line);
        if line.is_empty() || line[0] == b'#' {
            continue;
        }
        let word: Vec<u8> = line
            .iter()
            .take_while(|c| !c.is_ascii_whitespace())
            .copied()
            .collect();
        if !obj_words.contains(&word.as_slice()) {
            return None;
        }
        saw_statement = true;
    }
    saw_statement.then_some(Format::Obj)
}

fn skip_bom_and_space(b: &[u8]) -> &[u8] {
    let b = b.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(b);
    let start = b
        .iter()
        .position(|c| !c.is_ascii_whitespace())
        .unwrap_or(b.len());
    &b[start..]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explicit_beats_extension_beats_content() {
        let ply = b"ply\nformat ascii 1.0\n";
        assert_eq!(
            detect_format(Some(Format::Off), Some("a.stl"), ply).unwrap(),
            Format::Off
        );
        assert_eq!(
            detect_format(None, Some("a.STL"), ply).unwrap(),
            Format::Stl
        );
        assert_eq!(
            detect_format(None, Some("noext"), ply).unwrap(),
            Format::Ply
        );
        assert_eq!(
            detect_format(None, None, b"# c\nv 0 0 0\nf 1 1 1\n").unwrap(),
            Format::Obj
        );
        assert_eq!(
            detect_format(None, None, b"glTF\x02\0\0\0").unwrap(),
            Format::Glb
        );
        assert_eq!(
            detect_format(None, None, b"  {\"asset\":{}}").unwrap(),
            Format::Gltf
        );
        assert_eq!(detect_format(None, None, b"COFF\n").unwrap(), Format::Off);
        assert_eq!(
            detect_format(None, None, b"OFF3514 3546 0\n").unwrap(),
            Format::Off
        );
        assert_eq!(
            detect_format(None, None, b"solid x\n").unwrap(),
            Format::Stl
        );
        let err = detect_format(None, Some("x.bin"), b"\x00\x01garbage").unwrap_err();
        assert_eq!(err.code(), "unknown_format");
    }

    #[test]
    fn names_and_content_types() {
        for f in Format::ALL {
            assert_eq!(f.name().parse::<Format>().unwrap(), f);
            assert_eq!(Format::from_content_type(f.content_type()), Some(f));
        }
        assert!("fbx".parse::<Format>().is_err());
        assert_eq!(
            Format::from_content_type("application/sla; charset=x"),
            Some(Format::Stl)
        );
    }
}
